"""The identity of a game: map, resolution and rules (visibility rule, the pursuer's stay move,
connectivity, sight range, action slip, number of pursuers).

:class:`GameSpec` is what a table, a data set or a checkpoint is made for. Its
:meth:`~GameSpec.identity` names the map by its geometry digest, so a renamed copy of a map file
is the same game; it carries ``moves``, ``range``, ``slip`` and ``pursuers`` only when they differ
from the default
(:meth:`pe_game.rules.Rules.variant`), so the identities of default games never changed.
"""

from __future__ import annotations

from dataclasses import dataclass

from pe_game.maps import GameMap
from pe_game.rules import Rules


@dataclass(frozen=True)
class GameSpec:
    """One discrete game: ``map`` at resolution ``res`` (subcells per unit side) under visibility
    ``rule`` (``thesis`` | ``interior``), the pursuer's replies including staying when
    ``pursuer_stay``."""

    map: GameMap
    res: int = 1
    rule: str = "thesis"
    pursuer_stay: bool = True
    moves: int = 4
    sight_range: int | float | None = None
    slip: float = 0.0
    pursuers: int = 1

    @classmethod
    def of(cls, game_map: GameMap, res: int, rules: Rules) -> GameSpec:
        """The spec of ``game_map`` at ``res`` under ``rules``."""
        return cls(game_map, res, rules.rule, rules.pursuer_stay, rules.moves, rules.sight_range, rules.slip,
                   rules.pursuers)

    @property
    def rules(self) -> Rules:
        return Rules(self.rule, bool(self.pursuer_stay), self.moves, self.sight_range, self.slip, self.pursuers)

    def identity(self) -> dict:
        """JSON-able fields that two artefacts of the same game share."""
        return {
            "map": self.map.name,
            "map_digest": self.map.digest(),
            "res": int(self.res),
            "rule": self.rule,
            "pursuer_stay": bool(self.pursuer_stay),
            **self.rules.variant(),
        }
