"""Scenario files: pair an evader policy with a pursuer policy on a map, and say which games.

A scenario is TOML (relative paths resolve against the scenario file's folder; a path
``{runs}/...`` starts at ``runs/`` in the working folder, where the trainers write)::

    name = "env1-res1-evader"            # optional, defaults to the file stem
    description = "SMP evader vs DMP pursuer (thesis 4.3, scenario 1)"
    map = "env1"                          # built-in name or path to a map .toml
    res = 1                               # resolution
    rule = "thesis"                       # visibility rule: thesis | interior
    pursuer_stay = true                   # solver option (see pe_game.solver)
    games = "thesis"                      # an integer, or "thesis" = eq. 4.1 sample size
    horizon = 200                         # time steps before a game counts as "no escape"
    seed = 0
    # actions = "continuous"              # a continuous pursuer (r, phi) against a discrete evader
    # r_max = 1.0                         # its largest step, unit cells (default 1 / res)

    [rules]                               # optional (pe_game.rules): also rule / pursuer_stay
    moves = 8                             # 4 (default) or 8-connectivity
    range = 3                             # sight range in unit cells (default unbounded)
    # slip = 0.1                          # action slip (pe_game.slip): any kinds, cell starts
    # pursuers = 2                        # two pursuers: dmp vs joint dmp, visible-cells starts

    [evader]                              # a policy spec: kind + parameters
    kind = "smp"
    checkpoint = "{runs}/smp/env1/res1/evader.safetensors"

    [pursuer]
    kind = "dmp"

    [initial]                             # initial states
    mode = "visible-cells"                # visible-cells | perturbed | distance | list | file
    replace = false                       # sample with replacement?
    # sd = 0.25                           # perturbed: Gaussian sd (default 1 / (4 r))
    # distance = 1.0                      # distance: 0 < evader-pursuer distance <= this (unit cells)
    # states = [[1.5, 1.5, 0.5, 0.5]]     # list: [e_y, e_x, p_y, p_x] in unit coordinates
    # file = "states.csv"                 # file: .csv / .npy with rows e_y, e_x, p_y, p_x

    [output]
    trajectories = false                  # keep every game's trajectory in the report folder
    exact_truth = false                   # also score against the exact value of the continuous
                                          # game from each start (beyond the thesis; see below)

    [thesis]                              # optional: the thesis' numbers for this set-up
    confusion = [118, 22, 0, 152]         # X, Y, Z, W of Table 4.6

``actions = "continuous"`` (top-level key, default ``"discrete"``): the pursuer plays the
continuous actions ``(r, phi)`` of :mod:`pe_game.continuous` (a continuous kind:
:data:`~pe_game.policies.continuous.CONTINUOUS_KINDS`, or ``python``), at most ``r_max`` unit
cells a time step (top-level key, default ``1 / res``), against an evader of any discrete kind;
the rules stay the default 4-connected, slip-free, one-pursuer game (a sight ``range`` may be
set). It is a scenario key, not a rule: the continuous game has no solved table of its own, so
no identity or table cache changes. A continuous kind in a discrete scenario, or a discrete kind
as the continuous pursuer, is one line naming the key.

``exact_truth``: the thesis' ground truth is ``E`` of the cells a start was drawn from. From a
perturbed start the continuous game is a different game (two shifted lattices,
:mod:`pe_game.offset_game`), whose exact DMP-vs-DMP escape length can differ; with this key the
report adds a second confusion matrix against that exact value. It costs one shifted-lattice solve
per distinct start (about 1 s for 300 starts on env1 res 1, minutes on env2 res 3); at cell
centres the two references agree.

Every problem is reported as a :class:`ScenarioError` naming the file, the key and the value.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pe_game.limits import MAX_GAMES, MAX_HORIZON
from pe_game.maps import GameMap, MapError, check_name, load_map, name_from_stem
from pe_game.policies.base import AGENTS, PolicyContext
from pe_game.policies.continuous import CONTINUOUS_KINDS
from pe_game.resources import read_toml
from pe_game.rules import Rules, rules_from_data

INITIAL_MODES = ("visible-cells", "perturbed", "distance", "list", "file")
#: Largest evader-pursuer distance bound of ``mode = "distance"`` (unit cells; maps are at most
#: 1000 x 1000, so any larger bound means "no bound").
MAX_DISTANCE = 1500
DEFAULT_HORIZON = 200


class ScenarioError(ValueError):
    """A scenario file is invalid; the message names file, key and value."""


def thesis_sample_size(n_states: int, e: float = 0.05, z: float = 1.96) -> int:
    """Eq. 4.1: ``m = N Z^2 / (4 e^2 (N - 1) + Z^2)``, rounded up (finite-population sample size)."""
    if n_states < 1:
        raise ValueError(f"sample size of a population of {n_states}: needs at least one state")
    return math.ceil(n_states * z * z / (4 * e * e * (n_states - 1) + z * z) - 1e-9)


@dataclass
class Scenario:
    """A validated scenario. ``evader``/``pursuer`` are policy spec dicts (kind + params)."""

    name: str
    path: Path | None
    game_map: GameMap
    res: int
    rule: str
    pursuer_stay: bool
    games: int | str
    horizon: int
    seed: int
    evader: dict
    pursuer: dict
    initial: dict
    output: dict = field(default_factory=dict)
    thesis: dict = field(default_factory=dict)
    description: str = ""
    raw: dict = field(default_factory=dict)
    allow_python: bool = True  # may a ``python`` policy kind of this scenario run its code?
    rules: Rules = field(default_factory=Rules)  # all of the game's rules (rule, pursuer_stay too)
    actions: str = "discrete"  # "discrete" or "continuous" (the pursuer's actions)
    r_max: float | None = None  # continuous actions: the pursuer's largest step, unit cells

    @property
    def base_dir(self) -> Path:
        return self.path.parent if self.path else Path.cwd()

    @property
    def source(self) -> str:
        return str(self.path) if self.path else f"<scenario {self.name}>"

    def context(self, agent: str, game=None) -> PolicyContext:
        """The policy context of one side of this scenario; ``game`` (a :class:`~pe_game.game.Game`
        of this scenario) lets the policy share its grid and solved table."""
        r_max = self.r_max if self.actions == "continuous" and agent == "pursuer" else None
        return PolicyContext(agent, self.game_map, self.res, self.rule, self.pursuer_stay, self.base_dir,
                             f"{self.source}: [{agent}]", game, self.allow_python, self.rules, r_max=r_max)

    def describe(self) -> dict:
        """The scenario as plain data (for reports): everything that determines the games."""
        return {
            "name": self.name,
            "description": self.description,
            "map": self.game_map.name,
            "map_digest": self.game_map.digest(),
            "res": self.res,
            "rule": self.rule,
            "pursuer_stay": self.pursuer_stay,
            **self.rules.variant(),
            **({"actions": self.actions, "r_max": self.r_max} if self.actions != "discrete" else {}),
            "games": self.games,
            "horizon": self.horizon,
            "seed": self.seed,
            "evader": self.evader,
            "pursuer": self.pursuer,
            "initial": self.initial,
        }


#: Set to 1 to let scenario files run the code of their ``python`` policy kinds.
ALLOW_PYTHON_ENV = "PE_GAME_ALLOW_PYTHON"


def python_allowed(allow_python: bool | None) -> bool:
    """``allow_python`` if given, else whether :data:`ALLOW_PYTHON_ENV` is set to 1 / true / yes."""
    if allow_python is not None:
        return bool(allow_python)
    return os.environ.get(ALLOW_PYTHON_ENV, "").strip().lower() in ("1", "true", "yes")


def load_scenario(path: str | Path, overrides: dict | None = None, allow_python: bool | None = None) -> Scenario:
    """Read and validate a scenario file; ``overrides`` maps dotted keys to values.

    A scenario file is data: its ``python`` policy kinds (which import and run code) are refused
    unless ``allow_python`` (or, when it is None, the environment variable
    :data:`ALLOW_PYTHON_ENV`) allows them."""
    path = Path(path)
    if not path.exists():
        raise ScenarioError(f"{path}: scenario file not found")
    data = read_toml(path, ScenarioError)
    for key, value in (overrides or {}).items():
        _set_dotted(data, key, value, path)
    return replace(parse_scenario(data, path), allow_python=python_allowed(allow_python))


def scenario_from_argument(text: str, allow_python: bool | None = None) -> Scenario | None:
    """The scenario a command-line ``.toml`` argument holds (a file with a ``map`` key), else None
    (a map name or a map file, which the map loader handles and reports)."""
    path = Path(text)
    if path.suffix != ".toml" or not path.is_file():
        return None
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return None
    return load_scenario(path, allow_python=allow_python) if "map" in data else None


def parse_overrides(items: list[str]) -> dict:
    """``["evader.kind=dmp", "games=10"]`` -> dict; values are TOML literals or bare strings."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE, e.g. evader.kind=dmp")
        key, _, text = item.partition("=")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[key.strip()] = value
    return out


def _set_dotted(data: dict, key: str, value, path: Path) -> None:
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"{path}: override {key!r}: {part!r} is not a table")
    if parts[0] in AGENTS and parts[-1] == "kind" and len(parts) == 2:
        node.clear()  # a new kind drops the old kind's parameters
    node[parts[-1]] = value


KNOWN_KEYS = {"name", "description", "map", "res", "rule", "pursuer_stay", "rules", "games", "horizon", "seed",
              "evader", "pursuer", "initial", "output", "thesis", "actions", "r_max"}
ACTION_KINDS = ("discrete", "continuous")


def parse_scenario(data: dict, path: Path | None = None) -> Scenario:
    """Validate a parsed scenario dict."""
    src = str(path) if path else "<scenario>"

    def fail(key, value, why):
        raise ScenarioError(f"{src}: key {key!r} = {value!r}: {why}")

    for key in data:
        if key not in KNOWN_KEYS:
            fail(key, data[key], f"unknown key (known: {', '.join(sorted(KNOWN_KEYS))})")
    if "map" not in data:
        raise ScenarioError(f"{src}: missing key 'map' (a built-in map name or a path)")
    map_spec = data["map"]
    if not isinstance(map_spec, str):
        fail("map", map_spec, "must be a map name or a path")
    base = path.parent if path else Path.cwd()
    candidate = base / map_spec
    try:
        game_map = load_map(candidate if map_spec.endswith(".toml") else map_spec)
    except MapError as exc:
        raise ScenarioError(f"{src}: key 'map' = {map_spec!r}: {exc}") from None
    res = data.get("res", 1)
    if not isinstance(res, int) or isinstance(res, bool) or not 1 <= res <= 64:
        fail("res", res, "must be an integer between 1 and 64")
    rule = data.get("rule", "thesis")
    if rule not in ("thesis", "interior"):
        fail("rule", rule, "must be 'thesis' or 'interior'")
    stay = data.get("pursuer_stay", True)
    if not isinstance(stay, bool):
        fail("pursuer_stay", stay, "must be true or false")
    rules = rules_from_data(data, src, ScenarioError, game_map.rules)
    rule, stay = rules.rule, rules.pursuer_stay
    games = data.get("games", "thesis")
    if games != "thesis" and (not isinstance(games, int) or isinstance(games, bool) or not 1 <= games <= MAX_GAMES):
        fail("games", games, f"must be an integer between 1 and {MAX_GAMES}, or \"thesis\" (eq. 4.1)")
    horizon = data.get("horizon", DEFAULT_HORIZON)
    if not isinstance(horizon, int) or isinstance(horizon, bool) or not 1 <= horizon <= MAX_HORIZON:
        fail("horizon", horizon, f"must be an integer between 1 and {MAX_HORIZON} (time steps)")
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        fail("seed", seed, "must be a non-negative integer")
    specs = {}
    for agent in AGENTS:
        spec = data.get(agent)
        if spec is None:
            raise ScenarioError(f"{src}: missing table [{agent}] (a policy spec, e.g. kind = \"dmp\")")
        if isinstance(spec, str):
            spec = {"kind": spec}
        if not isinstance(spec, dict) or not isinstance(spec.get("kind"), str):
            fail(agent, spec, "a policy spec needs kind = \"NAME\"")
        specs[agent] = dict(spec)
    for table in ("initial", "output", "thesis"):
        if table in data and not isinstance(data[table], dict):
            fail(table, data[table], f"must be a table ([{table}] with keys)")
    initial = dict(data.get("initial", {"mode": "visible-cells"}))
    _validate_initial(initial, fail, base)
    output = dict(data.get("output", {}))
    for key in output:
        if key not in ("trajectories", "exact_truth"):
            fail(f"output.{key}", output[key],
                 "unknown key (known: trajectories, exact_truth; the report folder is chosen with --out)")
    for key in ("trajectories", "exact_truth"):
        if key in output and not isinstance(output[key], bool):
            fail(f"output.{key}", output[key], "must be true or false")
    thesis = dict(data.get("thesis", {}))
    conf = thesis.get("confusion")
    if conf is not None and (
        not isinstance(conf, list) or len(conf) != 4
        or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in conf)
    ):
        fail("thesis.confusion", conf, "must be [X, Y, Z, W], four counts of games")
    name = check_name(data["name"], src) if "name" in data else name_from_stem(path.stem if path else "scenario")
    actions, r_max = _actions(data, res, fail)
    scn = Scenario(name, path, game_map, res, rule, stay, games, horizon, seed, specs["evader"], specs["pursuer"],
                   initial, output, thesis, str(data.get("description", "")), data, rules=rules,
                   actions=actions, r_max=r_max)
    check_variant(scn)
    return scn


def _actions(data: dict, res: int, fail) -> tuple[str, float | None]:
    """``(actions, r_max)`` of a scenario dict: ``"discrete"`` and None, or ``"continuous"`` and
    the largest step (default ``1 / res`` unit cells)."""
    actions = data.get("actions", "discrete")
    if actions not in ACTION_KINDS:
        fail("actions", actions, f"must be one of {', '.join(ACTION_KINDS)}")
    if "r_max" not in data:
        return actions, (1.0 / res if actions == "continuous" else None)
    r_max = data["r_max"]
    if actions != "continuous":
        fail("r_max", r_max, "the largest continuous step is set only with actions = \"continuous\"")
    if not _finite_number(r_max, 0, MAX_DISTANCE) or r_max == 0:
        fail("r_max", r_max, f"must be a number > 0 and <= {MAX_DISTANCE} (unit cells)")
    return actions, float(r_max)


#: Policy kinds a game variant's scenario plays (both sides), by variant (``None``: every kind).
VARIANT_KINDS = {"slip": None, "pursuers": ("dmp",)}


def check_variant(scn: Scenario) -> None:
    """Refuse, in one line naming the key, what a game variant's scenario does not play: more than
    two pursuers (the truth needs the exact solver), policy kinds other than :data:`VARIANT_KINDS`
    (two pursuers: the evader DMP against the joint pursuer DMP; a slip scenario plays every
    discrete kind, its ``dmp`` sides as the slip DMPs, which have no ``offsets`` parameter), starts
    off cell centres (``perturbed``; two pursuers: ``visible-cells`` only), trajectories and
    ``exact_truth``; and the continuous-action scenarios' limits (:func:`check_continuous`). A
    continuous kind plays only in a continuous-action scenario."""
    if scn.actions == "continuous":
        check_continuous(scn)
        return

    def fail(key, value, why):
        raise ScenarioError(f"{scn.source}: key {key!r} = {value!r}: {why}")

    for agent, spec in (("evader", scn.evader), ("pursuer", scn.pursuer)):
        if spec["kind"] in CONTINUOUS_KINDS:
            fail(f"{agent}.kind", spec["kind"], "a continuous-action kind plays only in a scenario with "
                 "actions = \"continuous\" (this one is discrete)")
    rules = scn.rules
    variant = "pursuers" if rules.pursuers != 1 else "slip" if rules.slip > 0 else None
    if variant is None:
        return
    if rules.pursuers > 2:
        fail("rules.pursuers", rules.pursuers, "a scenario scores against the exact solver, which handles "
             "at most 2 pursuers")
    what = f"a scenario with {variant} = {getattr(rules, variant)}"
    kinds = VARIANT_KINDS[variant]
    for agent, spec in (("evader", scn.evader), ("pursuer", scn.pursuer)):
        if kinds is not None and spec["kind"] not in kinds:
            fail(f"{agent}.kind", spec["kind"], f"{what} plays {' or '.join(kinds)} only (the kinds that work: "
                 f"{', '.join(kinds)})")
        if variant == "slip" and spec["kind"] == "dmp" and spec.get("offsets", "cell") != "cell":
            fail(f"{agent}.offsets", spec["offsets"], f"{what} plays its dmp sides as the slip DMPs, which "
                 "play the cell they are in (leave offsets out)")
    modes = ("visible-cells",) if variant == "pursuers" else ("visible-cells", "distance", "list", "file")
    if scn.initial["mode"] not in modes:
        fail("initial.mode", scn.initial["mode"], f"{what} starts from cell states ({', '.join(modes)})")
    for key in ("trajectories", "exact_truth"):
        if scn.output.get(key, False):
            fail(f"output.{key}", True, f"not recorded for {what}")


def check_continuous(scn: Scenario) -> None:
    """A continuous-action scenario's limits, each one line naming the key: the default rules
    but for a sight range (no ``moves = 8``, slip or second pursuer), a continuous pursuer kind
    (or ``python``, checked once built), a discrete evader kind, no ``exact_truth``."""

    def fail(key, value, why):
        raise ScenarioError(f"{scn.source}: key {key!r} = {value!r}: {why}")

    rules, kinds = scn.rules, CONTINUOUS_KINDS
    what = "a scenario with actions = \"continuous\""
    for key, value, default in (("moves", rules.moves, 4), ("slip", rules.slip, 0.0), ("pursuers", rules.pursuers, 1)):
        if value != default:
            fail(f"rules.{key}", value, f"{what} plays the default {key} ({default:g}) only: a continuous pursuer "
                 "against one 4-connected evader, moves carried out as chosen")
    if scn.pursuer["kind"] not in kinds and scn.pursuer["kind"] != "python":
        fail("pursuer.kind", scn.pursuer["kind"], f"{what} needs a continuous pursuer (the kinds that work: "
             f"{', '.join(sorted(kinds))}, or python returning one)")
    if scn.evader["kind"] in kinds:
        fail("evader.kind", scn.evader["kind"], f"{what} plays a discrete evader (e.g. loop or dmp); "
             f"{scn.evader['kind']} is a continuous pursuer kind")
    if scn.output.get("exact_truth", False):
        fail("output.exact_truth", True, f"not computed for {what} (the truth column is E of the start cells)")


def _validate_initial(initial: dict, fail, base: Path) -> None:
    mode = initial.get("mode", "visible-cells")
    initial["mode"] = mode
    if mode not in INITIAL_MODES:
        fail("initial.mode", mode, f"must be one of {', '.join(INITIAL_MODES)}")
    allowed = {"mode", "replace", "sd", "distance", "states", "file"}
    for key in initial:
        if key not in allowed:
            fail(f"initial.{key}", initial[key], f"unknown key (known: {', '.join(sorted(allowed))})")
    if not isinstance(initial.get("replace", False), bool):
        fail("initial.replace", initial["replace"], "must be true or false")
    if "sd" in initial and not _finite_number(initial["sd"], 0):
        fail("initial.sd", initial["sd"], "must be a finite non-negative number (unit cells)")
    if mode == "distance":
        d = initial.get("distance")
        if not _finite_number(d, 0, MAX_DISTANCE):
            fail("initial.distance", d,
                 f"mode 'distance' needs distance = a number between 0 and {MAX_DISTANCE} (unit cells)")
    if mode == "list":
        states = initial.get("states")
        if not isinstance(states, list) or not states:
            fail("initial.states", states, "mode 'list' needs states = [[e_y, e_x, p_y, p_x], ...]")
        for i, s in enumerate(states):
            if not (isinstance(s, list) and len(s) == 4 and all(_finite_number(v) for v in s)):
                fail(f"initial.states[{i}]", s, "a state is [e_y, e_x, p_y, p_x] (finite numbers)")
    if mode == "file":
        f = initial.get("file")
        if not isinstance(f, str) or Path(f).suffix not in (".csv", ".npy"):
            fail("initial.file", f, "mode 'file' needs file = \"path.csv\" or \"path.npy\"")
        if not (base / f).is_file():
            fail("initial.file", f, f"file {base / f} not found")


def _finite_number(value, low: float | None = None, high: float | None = None) -> bool:
    """Whether ``value`` is an int or float (not a bool), finite, and inside ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return False
    return (low is None or value >= low) and (high is None or value <= high)


def read_states_file(path: Path) -> np.ndarray:
    """Rows ``e_y, e_x, p_y, p_x`` from ``.npy`` or ``.csv`` (header line optional)."""
    if path.suffix == ".npy":
        arr = np.load(path, allow_pickle=False)
    elif path.suffix == ".csv":
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
        if lines and not lines[0].lstrip()[0].isdigit() and lines[0].lstrip()[0] not in "-.":
            lines = lines[1:]
        try:
            arr = np.array([[float(v) for v in ln.split(",")] for ln in lines])
        except ValueError as exc:
            raise ScenarioError(f"{path}: not a CSV of numbers: {exc}") from None
    else:
        raise ScenarioError(f"{path}: initial-state files are .npy or .csv")
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ScenarioError(f"{path}: expected rows of 4 numbers (e_y, e_x, p_y, p_x), got shape {arr.shape}")
    return arr.astype(np.float64)
