"""The identity of a game: map, resolution, visibility rule and the pursuer's stay move.

:class:`GameSpec` is what a table, a data set or a checkpoint is made for. Its
:meth:`~GameSpec.identity` names the map by its geometry digest, so a renamed copy of a map file
is the same game.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

from pe_game.maps import GameMap, load_map
from pe_game.visibility import check_rule


@dataclass(frozen=True)
class GameSpec:
    """One discrete game: ``map`` at resolution ``res`` (subcells per unit side) under visibility
    ``rule`` (``thesis`` | ``interior``), the pursuer's replies including staying when
    ``pursuer_stay``."""

    map: GameMap
    res: int = 1
    rule: str = "thesis"
    pursuer_stay: bool = True

    @classmethod
    def of(
        cls, game_map: GameMap | str, res: int = 1, rule: str = "thesis", pursuer_stay: bool = True
    ) -> GameSpec:
        """A checked spec from a map (object, built-in name or file path) and the three options."""
        if isinstance(res, bool) or not isinstance(res, int) or res < 1:
            raise ValueError(f"res {res!r}: must be an integer >= 1")
        return cls(load_map(game_map), res, check_rule(rule), bool(pursuer_stay))

    def identity(self) -> dict:
        """JSON-able fields that two artefacts of the same game share."""
        return {
            "map": self.map.name,
            "map_digest": self.map.digest(),
            "res": int(self.res),
            "rule": self.rule,
            "pursuer_stay": bool(self.pursuer_stay),
        }

    def digest(self) -> str:
        """SHA-256 of the identity without the map's name."""
        fields = {k: v for k, v in self.identity().items() if k != "map"}
        return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()
