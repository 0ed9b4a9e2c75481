"""The identity of a game: map, resolution, visibility rule and the pursuer's stay move.

:class:`GameSpec` is what a table, a data set or a checkpoint is made for. Its
:meth:`~GameSpec.identity` names the map by its geometry digest, so a renamed copy of a map file
is the same game.
"""

from __future__ import annotations

from dataclasses import dataclass

from pe_game.maps import GameMap


@dataclass(frozen=True)
class GameSpec:
    """One discrete game: ``map`` at resolution ``res`` (subcells per unit side) under visibility
    ``rule`` (``thesis`` | ``interior``), the pursuer's replies including staying when
    ``pursuer_stay``."""

    map: GameMap
    res: int = 1
    rule: str = "thesis"
    pursuer_stay: bool = True

    def identity(self) -> dict:
        """JSON-able fields that two artefacts of the same game share."""
        return {
            "map": self.map.name,
            "map_digest": self.map.digest(),
            "res": int(self.res),
            "rule": self.rule,
            "pursuer_stay": bool(self.pursuer_stay),
        }
