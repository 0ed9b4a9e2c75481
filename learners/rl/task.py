"""The pursuer-RL task of thesis chapter 5 as data: map, evader loop, cap, states, hyperparameters.

A task file (``scenarios/rl/env1.toml``, ``scenarios/rl/env3.toml``, or any path) holds:

============================  =====================================================================
``map``, ``res``              map name or path, resolution (the loop is given at this resolution)
``cap``                       episode cap in time steps (thesis: 2 x loop length + 1)
``loop``                      closed 4-connected loop of ``[row, col]`` free cells the evader walks
``s0``                        fixed start state ``[e_y, e_x, p_y, p_x]`` (unit coordinates)
``test_states``               greedy test states of the generalized set-up
``handpicked_states``         training states of the hand-picked set-up (may be empty)
``[generalized]``             ``states`` (count), ``positions`` (``continuous``/``cells``), ``seed``
``[evaluation]``              ``states``, ``max_distance`` (unit lengths), ``seed``
``[hyperparameters]``         the thesis' values (Tables 5.1 / 5.5), every one required:
                              ``episodes``, ``batch_size``, ``alpha``, ``gamma``, ``eps_max``,
                              ``eps_min``, ``decay``
``[rules]``                   optional game rules (:mod:`pe_game.rules`) on top of the map file's,
                              e.g. ``moves = 8``: the pursuer then has 9 actions (0 stay, 1-4 the
                              straight moves, 5-8 the diagonals); the loop evader still walks
                              its 4-connected loop. A slip or several pursuers are refused.
============================  =====================================================================

Every state's evader must sit on a loop cell centre (the loop evader is defined there) and its
pursuer in the free space; the loop must stay in the free space and be 4-connected and closed.
Violations raise :class:`RLConfigError` naming the file, the field and the value. The thesis'
reported numbers for a task (its mean escape lengths, training hours) are read from
:func:`pe_game.thesis.rl`, never from the task file.

State samplers (seeded, pure functions of the task and the seed):

* :func:`generalized_states` - evader uniform over the loop cells, pursuer uniform over the free
  space (``continuous``) or over the free cell centres (``cells``), redrawn until it sees the
  evader (a state where the pursuer cannot see the evader ends before any decision);
* :func:`evaluation_states` - the complementary evaluation: evader uniform over the loop cells,
  pursuer uniform in the disc of radius ``max_distance`` around it, in free space, seeing it;
  ``positions="cells"`` draws a free cell centre other than the evader's within that distance
  (centre to centre) that sees it, the cell states of :func:`pe_game.states.distance_cell_states`
  with the evader on the loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from pe_game.analysis.scenario import MAX_DISTANCE
from pe_game.game import Game
from pe_game.grid import MAX_RESOLUTION
from pe_game.limits import MAX_GAMES, MAX_HORIZON
from pe_game.maps import MapError, check_name, load_map, name_from_stem
from pe_game.policies.base import PolicyError
from pe_game.policies.builtin import validate_loop
from pe_game.resources import read_toml, scenarios_dir
from pe_game.rules import Rules, RulesError, rules_from_data

STATE_KINDS = ("fixed", "handpicked", "generalized")
POSITION_KINDS = ("continuous", "cells")
_FLOAT_HYPER = ("alpha", "gamma", "eps_max", "eps_min", "decay")


class RLConfigError(ValueError):
    """A task file or task value is invalid; the message names source, field and value."""


@dataclass(frozen=True)
class Hyperparameters:
    """The training hyperparameters of a task (thesis Tables 5.1 / 5.5), read from its file.

    Attributes:
        episodes: total training episodes ``T``.
        batch_size: episodes per update.
        alpha: learning rate of the optimiser.
        gamma: discount of the Monte-Carlo returns.
        eps_max, eps_min, decay: ``eps(t) = eps_min + (eps_max - eps_min) exp(-decay t)``,
            ``t`` = episode index (0-based).
    """

    episodes: int
    batch_size: int
    alpha: float
    gamma: float
    eps_max: float
    eps_min: float
    decay: float

    def validate(self, source: str = "<hyperparameters>") -> Hyperparameters:
        """Raise :class:`RLConfigError` for values outside their domain; returns self."""
        for name in _FLOAT_HYPER:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise RLConfigError(f"{source}: field {name!r} = {value!r}: must be a finite number")
        checks = [
            ("episodes", 1 <= self.episodes <= MAX_EPISODES, f"must be between 1 and {MAX_EPISODES}"),
            ("batch_size", self.batch_size >= 1, "must be >= 1"),
            ("alpha", self.alpha > 0, "must be > 0"),
            ("gamma", 0 <= self.gamma <= 1, "must be in [0, 1]"),
            ("eps_max", 0 <= self.eps_max <= 1, "must be in [0, 1]"),
            ("eps_min", 0 <= self.eps_min <= self.eps_max, "must be in [0, eps_max]"),
            ("decay", self.decay >= 0, "must be >= 0"),
        ]
        for name, ok, why in checks:
            if not ok:
                raise RLConfigError(f"{source}: field {name!r} = {getattr(self, name)!r}: {why}")
        return self


@dataclass(frozen=True)
class RLTask:
    """A validated task (see the module docstring). Arrays are float64 ``(N, 4)`` states."""

    name: str
    source: str
    map_spec: str
    res: int
    cap: int
    loop: list[list[int]]
    s0: np.ndarray
    test_states: np.ndarray
    handpicked_states: np.ndarray
    generalized_count: int
    generalized_positions: str
    generalized_seed: int
    evaluation_count: int
    evaluation_distance: float
    evaluation_seed: int
    hyperparameters: Hyperparameters
    rules: Rules | None = None

    @cached_property
    def game(self) -> Game:
        """The game played: the map at ``res`` under :attr:`rules` (None: the map file's rules)."""
        return Game(load_map(self.map_spec), self.res, rules=self.rules)

    @property
    def moves(self) -> int:
        """Connectivity of both players (4 or 8)."""
        return self.game.rules.moves

    @cached_property
    def loop_cells(self) -> np.ndarray:
        """Free-cell numbers of the loop, in walking order (int64 ``(L,)``)."""
        return validate_loop(self.game.grid, self.loop, f"{self.source}: loop")

    @property
    def map_digest(self) -> str:
        return self.game.map.digest()

    def loop_phase(self, evader: np.ndarray) -> np.ndarray:
        """Loop index of each evader position (``(N, 2)``), -1 where it is not on a loop centre.

        A cell visited twice by the loop maps to its first visit (as :class:`LoopPolicy` does).
        """
        cells = self.game.snap(np.asarray(evader, dtype=np.float64).reshape(-1, 2))
        first = np.full(self.game.grid.n, -1, dtype=np.int64)
        for i, c in reversed(list(enumerate(self.loop_cells.tolist()))):
            first[c] = i
        return np.where(cells >= 0, first[np.maximum(cells, 0)], -1)

    def check_states(self, states: np.ndarray, what: str) -> np.ndarray:
        """Validate ``(N, 4)`` states: evader on a loop centre, pursuer in free space."""
        arr = np.asarray(states, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 4 or not np.isfinite(arr).all():
            raise RLConfigError(
                f"{self.source}: field {what!r}: states must be [e_y, e_x, p_y, p_x] lists of finite numbers"
            )
        bad_e = np.flatnonzero(self.loop_phase(arr[:, :2]) < 0)
        if bad_e.size:
            i = int(bad_e[0])
            raise RLConfigError(
                f"{self.source}: field '{what}[{i}]' = {arr[i].tolist()}: the evader must sit on the centre of a loop cell"
            )
        bad_p = np.flatnonzero(~self.game.in_free_space(arr[:, 2:]))
        if bad_p.size:
            i = int(bad_p[0])
            raise RLConfigError(
                f"{self.source}: field '{what}[{i}]' = {arr[i].tolist()}: the pursuer lies outside the free space "
                f"(inside an obstacle or off the {self.game.map.height}x{self.game.map.width} map)"
            )
        return arr

    def training_states(self, kind: str) -> np.ndarray:
        """The training start states of a set-up (``fixed``, ``handpicked``, ``generalized``)."""
        if kind == "fixed":
            return self.s0[None, :].copy()
        if kind == "handpicked":
            if len(self.handpicked_states) == 0:
                raise RLConfigError(
                    f"{self.source}: no 'handpicked_states' in this task; use --states fixed or generalized"
                )
            return self.handpicked_states.copy()
        if kind == "generalized":
            return generalized_states(
                self, self.generalized_count, self.generalized_seed, self.generalized_positions
            )
        raise RLConfigError(f"states {kind!r}: must be one of {', '.join(STATE_KINDS)}")

    def test_states_for(self, kind: str) -> np.ndarray:
        """Test states of a set-up: ``s0`` for fixed / hand-picked (thesis 5.2.1), else the list."""
        return (
            self.s0[None, :].copy() if kind in ("fixed", "handpicked") else self.test_states.copy()
        )


def _get(data: dict, key: str, kind, source: str, default=None, low=None, high=None, table: str = ""):
    """``data[key]`` as ``kind`` (int, float or str; a float finite), inside ``[low, high]``; errors
    name the field ``table.key``."""
    where = f"{source}: field {table + key!r}"
    if key not in data:
        if default is not None:
            return default
        raise RLConfigError(f"{source}: missing field {key!r}")
    value = data[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise RLConfigError(f"{where} = {value!r}: must be {kind.__name__}")
    if kind is float and not math.isfinite(value):
        raise RLConfigError(f"{where} = {value!r}: must be a finite number")
    if (low is not None and value < low) or (high is not None and value > high):
        bound = f"between {low} and {high}" if low is not None and high is not None else f">= {low}"
        raise RLConfigError(f"{where} = {value!r}: must be {bound}")
    return value


#: The fields of a task file, and of its tables.
TASK_FIELDS = ("name", "map", "res", "cap", "loop", "s0", "test_states", "handpicked_states", "generalized",
               "evaluation", "hyperparameters", "rules")
TABLE_FIELDS = {"generalized": ("states", "positions", "seed"), "evaluation": ("states", "max_distance", "seed")}
#: Most training or evaluation states a task (or a run's override) may ask for.
MAX_STATES = MAX_GAMES
#: Most training episodes a task (or a run's override) may ask for.
MAX_EPISODES = 100_000_000


def _table(data: dict, key: str, source: str, known) -> dict:
    """The table ``data[key]`` (empty if absent), with only ``known`` keys."""
    table = data.get(key, {})
    if not isinstance(table, dict):
        raise RLConfigError(f"{source}: field {key!r} = {table!r}: must be a table ([{key}] with keys)")
    extra = sorted(set(table) - set(known))
    if extra:
        raise RLConfigError(f"{source}: field '{key}.{extra[0]}': unknown (known: {', '.join(sorted(known))})")
    return table


def _states(data: dict, key: str, source: str, default) -> np.ndarray:
    """``data[key]`` as float64 ``(N, 4)`` states (a flat list of 4 numbers for ``s0``)."""
    value = data.get(key, default)
    ok = isinstance(value, list) and all(
        isinstance(v, int | float) and not isinstance(v, bool) for row in value
        for v in (row if isinstance(row, list) and key != "s0" else [row])
    )
    rows = [value] if key == "s0" else value
    if not ok or not all(isinstance(row, list) and len(row) == 4 for row in rows):
        shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
        raise RLConfigError(f"{source}: field {key!r} = {shown}: must be {'a list' if key == 's0' else 'lists'} "
                            "[e_y, e_x, p_y, p_x] of numbers")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


def resolve_task_path(spec: str | Path) -> Path:
    """Task file of a name (``env1`` -> ``scenarios/rl/env1.toml``) or a path."""
    p = Path(spec)
    try:
        if p.suffix == ".toml" or p.exists():
            if not p.exists():
                raise RLConfigError(f"{spec}: task file not found")
            return p
        builtin = scenarios_dir() / "rl" / f"{spec}.toml"
        found = builtin.exists()
    except OSError as exc:  # e.g. a name longer than the file system allows
        shown = str(spec) if len(str(spec)) <= 80 else str(spec)[:77] + "..."
        raise RLConfigError(f"RL task {shown!r}: not a usable task name or path ({exc.strerror or exc})") from None
    if not found:
        known = ", ".join(sorted(q.stem for q in (scenarios_dir() / "rl").glob("*.toml")))
        raise RLConfigError(
            f"unknown RL task {str(spec)!r}: built-in tasks are {known}; or give a path to a .toml file"
        )
    return builtin


def load_task(spec: str | Path) -> RLTask:
    """Load and validate a task file (a built-in name such as ``env1`` or a path)."""
    path = resolve_task_path(spec)
    source = str(path)
    data = read_toml(path, RLConfigError)
    return parse_task(data, source, default_name=path.stem, base_dir=path.parent)


def parse_task(
    data: dict, source: str = "<task>", default_name: str = "task", base_dir: Path | None = None
) -> RLTask:
    """Validate a task given as a dict (the parsed TOML); see the module docstring."""
    extra = sorted(set(data) - set(TASK_FIELDS))
    if extra:
        raise RLConfigError(f"{source}: field {extra[0]!r}: unknown (known: {', '.join(sorted(TASK_FIELDS))})")
    map_spec = _get(data, "map", str, source)
    if base_dir is not None and map_spec.endswith(".toml") and not Path(map_spec).is_absolute():
        map_spec = str(base_dir / map_spec)
    try:
        game_map = load_map(map_spec)
    except MapError as exc:
        raise RLConfigError(f"{source}: field 'map' = {map_spec!r}: {exc}") from None
    rules = None
    if "rules" in data:
        rules = check_rules(rules_from_data({"rules": data["rules"]}, source, RLConfigError, base=game_map.rules),
                            source)
    gen = _table(data, "generalized", source, TABLE_FIELDS["generalized"])
    ev = _table(data, "evaluation", source, TABLE_FIELDS["evaluation"])
    hp_data = _table(data, "hyperparameters", source, [f.name for f in fields(Hyperparameters)])
    hp = Hyperparameters(
        **{k: _get(hp_data, k, float if k in _FLOAT_HYPER else int, f"{source}: hyperparameters")
           for k in (f.name for f in fields(Hyperparameters))}
    ).validate(source)
    positions = _get(gen, "positions", str, source, default="continuous", table="generalized.")
    if positions not in POSITION_KINDS:
        raise RLConfigError(
            f"{source}: field 'generalized.positions' = {positions!r}: must be one of {', '.join(POSITION_KINDS)}"
        )
    task = RLTask(
        name=check_name(data["name"], source) if "name" in data else name_from_stem(default_name),
        source=source,
        map_spec=map_spec,
        res=_get(data, "res", int, source, default=1, low=1, high=MAX_RESOLUTION),
        cap=_get(data, "cap", int, source, low=1, high=MAX_HORIZON),
        loop=data.get("loop"),
        s0=_states(data, "s0", source, []).reshape(-1) if "s0" in data else np.zeros(0),
        test_states=_states(data, "test_states", source, []),
        handpicked_states=_states(data, "handpicked_states", source, []),
        generalized_count=_get(gen, "states", int, source, default=100, low=1, high=MAX_STATES,
                               table="generalized."),
        generalized_positions=positions,
        generalized_seed=_get(gen, "seed", int, source, default=0, low=0, table="generalized."),
        evaluation_count=_get(ev, "states", int, source, default=100, low=1, high=MAX_STATES, table="evaluation."),
        evaluation_distance=_get(ev, "max_distance", float, source, default=1.0, table="evaluation."),
        evaluation_seed=_get(ev, "seed", int, source, default=0, low=0, table="evaluation."),
        hyperparameters=hp,
        rules=rules,
    )
    return validate_task(task)


def check_rules(rules: Rules, source: str = "rules") -> Rules:
    """``rules`` when an RL task can be played under them (a deterministic one-pursuer game); else
    a one-line :class:`RLConfigError` naming the key."""
    try:
        return rules.require_table_game("RL pursuers", source)
    except RulesError as exc:
        raise RLConfigError(str(exc)) from None


def with_moves(task: RLTask, moves: int, source: str = "command line") -> RLTask:
    """The same task played with ``moves``-connectivity (4 or 8); other rules stay the task's."""
    if isinstance(moves, bool) or moves not in (4, 8):
        raise RLConfigError(f"{source}: key '--moves' = {moves!r}: must be 4 or 8")
    base = task.rules if task.rules is not None else task.game.rules
    if base.moves == moves:
        return task
    return validate_task(replace(task, rules=check_rules(base.with_(moves=moves), source)))


def validate_task(task: RLTask) -> RLTask:
    """Check the rules, the loop and every listed state (see the module docstring); returns the task."""
    check_rules(task.game.rules, task.source)
    try:
        task.loop_cells  # noqa: B018  (validates the loop)
    except PolicyError as exc:
        raise RLConfigError(str(exc)) from None
    if task.s0.shape != (4,):
        raise RLConfigError(
            f"{task.source}: field 's0' = {task.s0.tolist()}: must be [e_y, e_x, p_y, p_x]"
        )
    task.check_states(task.s0[None], "s0")
    if len(task.test_states) == 0:
        raise RLConfigError(f"{task.source}: field 'test_states': at least one state is needed")
    task.check_states(task.test_states, "test_states")
    if len(task.handpicked_states):
        task.check_states(task.handpicked_states, "handpicked_states")
    for key, value in (
        ("generalized.states", task.generalized_count),
        ("evaluation.states", task.evaluation_count),
    ):
        if not 1 <= value <= MAX_STATES:
            raise RLConfigError(f"{task.source}: field {key!r} = {value}: must be between 1 and {MAX_STATES}")
    if not 0 < task.evaluation_distance <= MAX_DISTANCE:
        raise RLConfigError(
            f"{task.source}: field 'evaluation.max_distance' = {task.evaluation_distance}: must be > 0 and <= {MAX_DISTANCE}"
        )
    return task


def with_loop(task: RLTask, loop) -> RLTask:
    """The same task with another loop (validated, with the states re-checked)."""
    return validate_task(replace(task, loop=loop))


# -- samplers -----------------------------------------------------------------------------------


def _loop_evaders(task: RLTask, rng: np.random.Generator, n: int) -> np.ndarray:
    centres = task.game.grid.centres[task.loop_cells]
    return centres[rng.integers(0, len(centres), size=n)]


def generalized_states(
    task: RLTask, n: int, seed: int, positions: str = "continuous"
) -> np.ndarray:
    """``n`` random training states (see the module docstring), float64 ``(n, 4)``."""
    if positions not in POSITION_KINDS:
        raise RLConfigError(f"positions {positions!r}: must be one of {', '.join(POSITION_KINDS)}")
    game = task.game
    rng = np.random.default_rng(seed)
    out = np.empty((0, 4))
    for _ in range(1000):
        m = 4 * (n - len(out)) + 16
        e = _loop_evaders(task, rng, m)
        if positions == "cells":
            p = game.grid.centres[rng.integers(0, game.grid.n, size=m)]
        else:
            p = rng.uniform(0, 1, size=(m, 2)) * game.bounds
            p = p[game.in_free_space(p)]
            e = e[: len(p)]
        ok = game.visible(p, e)
        out = np.concatenate([out, np.concatenate([e[ok], p[ok]], axis=1)])
        if len(out) >= n:
            return out[:n]
    raise RLConfigError(f"{task.source}: could not draw {n} visible training states")


def evaluation_states(
    task: RLTask,
    n: int | None = None,
    seed: int | None = None,
    max_distance: float | None = None,
    positions: str = "continuous",
) -> np.ndarray:
    """The complementary evaluation states (thesis Figs. 5.14 / 5.25), float64 ``(n, 4)``.

    Defaults come from the task's ``[evaluation]`` table. ``continuous``: pursuer uniform in the
    disc of radius ``max_distance`` (area-uniform), in free space, seeing the evader. ``cells``:
    a free cell centre other than the evader's within ``max_distance`` of it (centre to centre)
    that sees it (uniform over those cells).
    """
    n = task.evaluation_count if n is None else n
    seed = task.evaluation_seed if seed is None else seed
    d = task.evaluation_distance if max_distance is None else max_distance
    if positions not in POSITION_KINDS:
        raise RLConfigError(f"positions {positions!r}: must be one of {', '.join(POSITION_KINDS)}")
    game = task.game
    rng = np.random.default_rng(seed)
    out = np.empty((0, 4))
    centres = game.grid.centres
    for _ in range(1000):
        m = 4 * (n - len(out)) + 16
        e = _loop_evaders(task, rng, m)
        if positions == "cells":
            dist = np.linalg.norm(centres[None, :, :] - e[:, None, :], axis=-1)
            near = (dist <= d + 1e-9) & (dist > 1e-9)  # two distinct cells, as pe_game.states
            u = rng.random(near.shape)
            pick = np.argmax(np.where(near, u, -1.0), axis=1)
            p = centres[pick]
        else:
            r = d * np.sqrt(rng.random(m))
            phi = rng.uniform(0, 2 * np.pi, size=m)
            p = e + np.stack([r * np.sin(phi), r * np.cos(phi)], axis=1)
            keep = game.in_free_space(p)
            p, e = p[keep], e[keep]
        ok = game.visible(p, e)
        out = np.concatenate([out, np.concatenate([e[ok], p[ok]], axis=1)])
        if len(out) >= n:
            return out[:n]
    raise RLConfigError(f"{task.source}: could not draw {n} visible evaluation states")
