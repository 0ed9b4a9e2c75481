"""The rules of one game, as one value: visibility rule, stay move, connectivity, sight range,
action slip and the number of pursuers.

:class:`Rules` is what the command line, map files and scenario files choose and what the solver,
the environments and the learners play. Its defaults are the thesis' game; every identity that
names a game (:meth:`Rules.identity`, the table cache key, data sets and checkpoints) carries
``moves``, ``range``, ``slip`` and ``pursuers`` only when they differ from the defaults, so
artefacts of the default game keep the identities they had before these rules existed. (The
table cache key carries ``moves`` and ``range`` only: the deterministic one-pursuer table ``E``
does not depend on the slip or the number of pursuers.)

In TOML (a map or a scenario file) the rules are flat keys or a ``[rules]`` table::

    rule = "thesis"           # flat keys, as in every scenario file
    pursuer_stay = true

    [rules]                   # or (and) a table; a key given both ways must agree
    rule = "thesis"           # visibility rule: thesis | interior
    pursuer_stay = true       # may the pursuer stay?
    moves = 8                 # 4 (default) or 8 (diagonal moves too, see pe_game.grid)
    range = 3                 # sight range in unit cells (default: unbounded)
    slip = 0.1                # action slip probability in [0, 1) (default 0, see pe_game.slip)
    pursuers = 2              # number of pursuers (default 1, see pe_game.two_pursuers)

``range`` is a positive number with at most two decimals (``3``, ``2.5``, ``4.25``): visibility
also needs the distance between centres to be at most ``range`` unit cells, tested exactly in
integers (see :mod:`pe_game.visibility`).

``slip = q``: each player's chosen move is replaced, with probability ``q``, by a move drawn
uniformly from its own move set (:mod:`pe_game.slip` states the rules and the order of random
draws). ``pursuers = k``: ``k`` pursuers; the exact solver and every table-backed tool handle at
most 2 (:mod:`pe_game.two_pursuers`), and a slip with more than one pursuer is refused.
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
TABLE_KEYS: tuple[str, ...] = ("rule", "pursuer_stay", "moves", "range", "slip", "pursuers")
#: Most pursuers a table-backed tool (exact solver, DMPs, scenarios) handles.
MAX_EXACT_PURSUERS = 2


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
        slip: probability in ``[0, 1)`` that a chosen move is replaced by a uniform one of the
            mover's move set (default 0: deterministic moves; stored as a float).
        pursuers: number of pursuers, an integer >= 1 (default 1).
    """

    rule: str = "thesis"
    pursuer_stay: bool = True
    moves: int = 4
    sight_range: int | float | None = None
    slip: float = 0.0
    pursuers: int = 1

    def __post_init__(self):
        check_values(self.rule, self.pursuer_stay, self.moves, self.sight_range, slip=self.slip,
                     pursuers=self.pursuers)
        object.__setattr__(self, "slip", float(self.slip))
        object.__setattr__(self, "pursuers", int(self.pursuers))

    @property
    def range_fraction(self) -> Fraction | None:
        """The sight range as an exact fraction of unit cells, or None."""
        return None if self.sight_range is None else Fraction(str(self.sight_range))

    @property
    def is_default(self) -> bool:
        return self.moves == 4 and self.sight_range is None and self.slip == 0 and self.pursuers == 1

    @property
    def table_rules(self) -> Rules:
        """The rules of the deterministic one-pursuer table ``E`` (slip 0, one pursuer), which
        every variant builds on."""
        return replace(self, slip=0.0, pursuers=1) if self.slip or self.pursuers != 1 else self

    def require_table_game(self, what: str, source: str = "rules", slip_ok: bool = False) -> Rules:
        """These rules, when they are a deterministic one-pursuer game (the game ``what`` is
        made for; ``slip_ok``: or its slip game); else a one-line :class:`RulesError` naming the key."""
        if self.slip and not slip_ok:
            raise RulesError(f"{source}: key 'slip' = {self.slip}: {what} are made for the deterministic game (slip 0)")
        if self.pursuers != 1:
            raise RulesError(f"{source}: key 'pursuers' = {self.pursuers}: {what} are made for the one-pursuer game")
        return self

    def variant(self) -> dict:
        """``{"moves": 8}`` / ``{"range": R}`` / ``{"slip": q}`` / ``{"pursuers": k}``: the fields
        that differ from the default game, the ones an identity carries besides ``rule`` and
        ``pursuer_stay``."""
        out: dict = {}
        if self.moves != 4:
            out["moves"] = self.moves
        if self.sight_range is not None:
            out["range"] = self.sight_range
        if self.slip != 0:
            out["slip"] = self.slip
        if self.pursuers != 1:
            out["pursuers"] = self.pursuers
        return out

    def identity(self) -> dict:
        """JSON-able fields: ``rule``, ``pursuer_stay`` and :meth:`variant`."""
        return {"rule": self.rule, "pursuer_stay": bool(self.pursuer_stay), **self.variant()}

    def label(self) -> str:
        """A short text for titles, e.g. ``thesis``, ``thesis m8 R3``, ``thesis s0.1``,
        ``thesis p2`` (the visibility rule and the variant; the default game's title is the rule
        alone, as it always was)."""
        return " ".join([self.rule] + [f"{_LETTERS[k]}{v}" for k, v in self.variant().items()])

    def suffix(self) -> str:
        """``""`` for the default game, else e.g. ``-m8-R3`` / ``-s0.1`` / ``-p2``: appended to run
        folders (``res1-m8``) so a variant's data sets and networks never overwrite the default's."""
        return "".join(f"-{_LETTERS[k]}{v}" for k, v in self.variant().items())

    def with_(self, **changes) -> Rules:
        """A copy with fields changed."""
        return replace(self, **changes)


_LETTERS = {"moves": "m", "range": "R", "slip": "s", "pursuers": "p"}


def check_slip_value(value, source: str = "rules", key: str = "slip") -> float:
    """A slip probability as a float: a number in ``[0, 1)``; else a one-line :class:`RulesError`."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not 0 <= value < 1:
        raise RulesError(f"{source}: key {key!r} = {value!r}: a slip is a probability in [0, 1) (e.g. 0.1)")
    return float(value)


def check_pursuers_value(value, source: str = "rules", key: str = "pursuers", exact: bool = False) -> int:
    """A number of pursuers as an int (>= 1; at most :data:`MAX_EXACT_PURSUERS` when ``exact``,
    i.e. where the exact solver is asked for); else a one-line :class:`RulesError`."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise RulesError(f"{source}: key {key!r} = {value!r}: the number of pursuers is an integer >= 1")
    if exact and value > MAX_EXACT_PURSUERS:
        raise RulesError(f"{source}: key {key!r} = {value!r}: the exact solver handles at most "
                         f"{MAX_EXACT_PURSUERS} pursuers")
    return int(value)


def check_values(rule, pursuer_stay, moves, sight_range, source: str = "rules", prefix: str = "", *,
                 slip=0.0, pursuers=1) -> None:
    """Validate rule values; a one-line :class:`RulesError` naming ``prefix + key`` otherwise."""
    if rule not in RULE_NAMES:
        raise RulesError(f"{source}: key '{prefix}rule' = {rule!r}: must be one of {', '.join(RULE_NAMES)}")
    if not isinstance(pursuer_stay, bool):
        raise RulesError(f"{source}: key '{prefix}pursuer_stay' = {pursuer_stay!r}: must be true or false")
    if isinstance(moves, bool) or moves not in MOVES:
        raise RulesError(f"{source}: key '{prefix}moves' = {moves!r}: must be 4 or 8")
    check_range(sight_range, source, f"{prefix}range")
    check_slip_value(slip, source, f"{prefix}slip")
    check_pursuers_value(pursuers, source, f"{prefix}pursuers")
    if slip and pursuers != 1:
        raise RulesError(f"{source}: key '{prefix}slip' = {slip!r} with pursuers = {pursuers!r}: "
                         "a slip is supported with one pursuer only")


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
    valid = {f: getattr(base, f) for f in ("rule", "pursuer_stay", "moves", "sight_range", "slip", "pursuers")}
    for key, value in given.items():  # each given value checked under the name it was given by
        one = dict(valid)
        one.update({"sight_range" if key == "range" else key: value})
        try:
            check_values(**one, source=source, prefix="rules." if key in table else "")
        except RulesError as exc:
            raise error(str(exc)) from None
    merged = {**valid, **fields}
    try:  # the combination (a slip with several pursuers), named as the slip was given
        check_values(**merged, source=source, prefix="rules." if "slip" in table else "")
    except RulesError as exc:
        raise error(str(exc)) from None
    return replace(base, **fields) if fields else base
