"""The rules of one game, as one value: visibility rule, stay move, connectivity and sight range.

:class:`Rules` is what the command line, map files and scenario files choose and what the solver,
the environments and the learners play. Its defaults are the thesis' game; every identity that
names a game (:meth:`Rules.identity`, the table cache key, data sets and checkpoints) carries
``moves`` and ``range`` only when they differ from the defaults, so artefacts of the default game
keep the identities they had before these rules existed.

In TOML (a map or a scenario file) the rules are flat keys or a ``[rules]`` table::

    rule = "thesis"           # flat keys, as in every scenario file
    pursuer_stay = true

    [rules]                   # or (and) a table; a key given both ways must agree
    rule = "thesis"           # visibility rule: thesis | interior
    pursuer_stay = true       # may the pursuer stay?
    moves = 8                 # 4 (default) or 8 (diagonal moves too, see pe_game.grid)
    range = 3                 # sight range in unit cells (default: unbounded)

``range`` is a positive number with at most two decimals (``3``, ``2.5``, ``4.25``): visibility
also needs the distance between centres to be at most ``range`` unit cells, tested exactly in
integers (see :mod:`pe_game.visibility`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from fractions import Fraction

RULE_NAMES: tuple[str, ...] = ("thesis", "interior")
MOVES: tuple[int, ...] = (4, 8)
#: Largest sight range accepted, in unit cells (maps are at most 1000 x 1000).
MAX_RANGE = 1500
#: A sight range is a multiple of ``1 / RANGE_DENOMINATOR`` unit cells (two decimals).
RANGE_DENOMINATOR = 100
#: Keys of a ``[rules]`` table.
TABLE_KEYS: tuple[str, ...] = ("rule", "pursuer_stay", "moves", "range")


class RulesError(ValueError):
    """Rules given in a file or on the command line are invalid; the message names key and value."""


def check_range(value, source: str = "rules", key: str = "range"):
    """A sight range as given (int, or float with at most two decimals), or None; else one line."""
    if value is None:
        return None
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and 0 < value <= MAX_RANGE
    if ok:
        frac = Fraction(str(value))
        ok = (frac * RANGE_DENOMINATOR).denominator == 1
    if not ok:
        raise RulesError(
            f"{source}: key {key!r} = {value!r}: a sight range is a number > 0 and <= {MAX_RANGE} "
            "unit cells with at most two decimals (e.g. 3 or 2.5)"
        )
    return int(value) if float(value).is_integer() else float(value)


@dataclass(frozen=True)
class Rules:
    """One game's rules.

    Attributes:
        rule: visibility rule, ``"thesis"`` (default) or ``"interior"`` (see
            :mod:`pe_game.visibility`).
        pursuer_stay: the pursuer may stay (default) or must move.
        moves: ``4`` (default) or ``8``: 8-connectivity for both players (the diagonal moves of
            :mod:`pe_game.grid`).
        sight_range: ``None`` (unbounded, default) or the sight range in unit cells.
    """

    rule: str = "thesis"
    pursuer_stay: bool = True
    moves: int = 4
    sight_range: int | float | None = None

    def __post_init__(self):
        check_values(self.rule, self.pursuer_stay, self.moves, self.sight_range)

    @property
    def range_fraction(self) -> Fraction | None:
        """The sight range as an exact fraction of unit cells, or None."""
        return None if self.sight_range is None else Fraction(str(self.sight_range))

    @property
    def is_default(self) -> bool:
        return self.moves == 4 and self.sight_range is None

    def variant(self) -> dict:
        """``{"moves": 8}`` / ``{"range": R}``: the fields that differ from the default game,
        the ones an identity carries besides ``rule`` and ``pursuer_stay``."""
        out: dict = {}
        if self.moves != 4:
            out["moves"] = self.moves
        if self.sight_range is not None:
            out["range"] = self.sight_range
        return out

    def identity(self) -> dict:
        """JSON-able fields: ``rule``, ``pursuer_stay`` and :meth:`variant`."""
        return {"rule": self.rule, "pursuer_stay": bool(self.pursuer_stay), **self.variant()}

    def label(self) -> str:
        """A short text for titles, e.g. ``thesis``, ``thesis m8 R3`` (the visibility rule and the
        variant; the default game's title is the rule alone, as it always was)."""
        parts = [self.rule]
        if self.moves != 4:
            parts.append(f"m{self.moves}")
        if self.sight_range is not None:
            parts.append(f"R{self.sight_range}")
        return " ".join(parts)

    def suffix(self) -> str:
        """``""`` for the default game, else e.g. ``-m8-R3``: appended to run folders
        (``res1-m8``) so a variant's data sets and networks never overwrite the default's."""
        return "".join(f"-{'m' if k == 'moves' else 'R'}{v}" for k, v in self.variant().items())

    def with_(self, **changes) -> Rules:
        """A copy with fields changed."""
        return replace(self, **changes)


def check_values(rule, pursuer_stay, moves, sight_range, source: str = "rules", prefix: str = "") -> None:
    """Validate rule values; a one-line :class:`RulesError` naming ``prefix + key`` otherwise."""
    if rule not in RULE_NAMES:
        raise RulesError(f"{source}: key '{prefix}rule' = {rule!r}: must be one of {', '.join(RULE_NAMES)}")
    if not isinstance(pursuer_stay, bool):
        raise RulesError(f"{source}: key '{prefix}pursuer_stay' = {pursuer_stay!r}: must be true or false")
    if isinstance(moves, bool) or moves not in MOVES:
        raise RulesError(f"{source}: key '{prefix}moves' = {moves!r}: must be 4 or 8")
    check_range(sight_range, source, f"{prefix}range")


def rules_from_data(data: dict, source: str, error: type[ValueError] = RulesError, base: Rules | None = None) -> Rules:
    """The rules of a parsed map or scenario file: the flat keys ``rule`` / ``pursuer_stay`` and a
    ``[rules]`` table (keys :data:`TABLE_KEYS`), on top of ``base`` (default :class:`Rules`).

    A key given both flat and in the table with different values, an unknown table key or a bad
    value is one line, raised as ``error``."""
    base = base or Rules()
    given: dict = {}
    for key in ("rule", "pursuer_stay"):
        if key in data:
            given[key] = data[key]
    table = data.get("rules", {})
    if not isinstance(table, dict):
        raise error(f"{source}: key 'rules' = {table!r}: must be a table ([rules] with keys)")
    for key, value in table.items():
        if key not in TABLE_KEYS:
            raise error(f"{source}: key 'rules.{key}' = {value!r}: unknown key (known: {', '.join(TABLE_KEYS)})")
        if key in given and given[key] != value:
            raise error(
                f"{source}: key 'rules.{key}' = {value!r} conflicts with {key} = {given[key]!r}; give it once"
            )
        given[key] = value
    fields = {"sight_range" if k == "range" else k: v for k, v in given.items()}
    valid = {f: getattr(base, f) for f in ("rule", "pursuer_stay", "moves", "sight_range")}
    for key, value in given.items():  # each given value checked under the name it was given by
        one = dict(valid)
        one.update({"sight_range" if key == "range" else key: value})
        try:
            check_values(**one, source=source, prefix="rules." if key in table else "")
        except RulesError as exc:
            raise error(str(exc)) from None
    return replace(base, **fields) if fields else base
