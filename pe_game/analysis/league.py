"""League tables: every evader of a league against every pursuer, with exact exploitability beside.

A league file is TOML. Its game and games keys are those of a scenario file
(:mod:`pe_game.analysis.scenario`); instead of one ``[evader]`` and one ``[pursuer]`` it lists
several of each, every one a policy spec with a ``label``::

    name = "env1-res1-league"             # optional, defaults to the file stem
    description = "..."
    map = "env1"                          # built-in name or path to a map .toml
    res = 1
    rule = "thesis"
    pursuer_stay = true
    games = "thesis"                      # an integer, or "thesis" = eq. 4.1 sample size
    horizon = 200                         # time steps before a game counts as "no escape"
    seed = 0

    [initial]                             # any [initial] table of a scenario file
    mode = "visible-cells"

    [exploit]                             # exact exploitability of every policy
    horizon = 100                         # H of the H-step game (time steps)
    offsets = 16                          # shifted-lattice games per policy (0: cell centres only)

    [[evaders]]
    label = "DMP"
    kind = "dmp"

    [[pursuers]]
    label = "SMP"
    kind = "smp"
    checkpoint = "{runs}/smp/env1/res1/pursuer.safetensors"
    train = "pe-game train smp env1 --agent pursuer"   # optional: how to make the checkpoint

**A pair is a scenario.** Pair ``(e, p)`` is the scenario with the league's keys, ``[evader]`` = ``e``'s
spec and ``[pursuer]`` = ``p``'s spec (every key but ``label`` and ``train``):
:func:`pair_scenario`. Its numbers are those of ``pe-game evaluate`` of that scenario, game for
game. The start states depend on the seed and ``[initial]`` only, so every pair plays the same
starts.

**Numbers.** Per pair: the mean time in view (escape length, no escape counting as the horizon;
time steps) and the escape rate (share of games that end in an escape within the horizon). The
reference beside every pair is the value of the game from the same starts under optimal play (the
DMP pair): ``min(E, horizon)`` of each start's cells, or of the exact shifted-lattice game when a
start lies off its cell centre (:func:`pe_game.offset_game.exact_escape_lengths`). Per policy: its
mean over the league, its best opponent (the one it scores best against: the lowest time in view
for an evader, the highest for a pursuer) and its worst, and its exact exploitability
(:func:`pe_game.analysis.exploit.exploit`: mean gap to the best response in the H-step game, over
the visible cell states) at the cell centres and, with ``offsets``, over that many
shifted-lattice games from perturbed starts (:mod:`pe_game.analysis.offsets`).

**Missing checkpoints.** A spec whose checkpoint file does not exist is *missing*: the league names
it, says how to train it (its ``train`` key, else the policy kind's own hint), and plays the rest.

**Cache.** Each pair and each policy's exploitability is cached in ``OUT/cache/`` by a digest of
what determines it (the game, the games, the specs with each checkpoint file's SHA-256 in place
of its path, a ``python`` kind's ``.py`` file by its SHA-256 too, :data:`LEAGUE_VERSION`), each file
written atomically as it is done: a killed run resumes from there, a changed checkpoint replays
exactly its pairs. (A ``python`` kind's installed module is keyed by its name only.)

Every problem with the file is one :class:`LeagueError` line naming the file, the field and the value.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pe_game import __version__
from pe_game.analysis.evaluate import confusion_matrix, initial_states
from pe_game.analysis.scenario import Scenario, ScenarioError, parse_scenario, python_allowed
from pe_game.atomic import write_json_atomic
from pe_game.limits import MAX_HORIZON
from pe_game.policies.base import PolicyContext, PolicyError
from pe_game.resources import read_toml
from pe_game.solver import INF

#: Bump when a cached pair or exploitability record changes meaning.
LEAGUE_VERSION = "1"
#: Most policies on one side of a league.
MAX_SIDE = 32
#: Most shifted-lattice games per policy in ``[exploit] offsets``.
MAX_OFFSETS = 1024
DEFAULT_EXPLOIT_HORIZON = 100
SIDES = {"evader": "evaders", "pursuer": "pursuers"}
SCENARIO_KEYS = ("name", "description", "map", "res", "rule", "pursuer_stay", "games", "horizon", "seed", "initial")
KNOWN_KEYS = set(SCENARIO_KEYS) | {"exploit", *SIDES.values()}
ENTRY_KEYS = ("label", "train")
#: Labels appear in tables and figures: at most this many characters.
MAX_LABEL = 40


class LeagueError(ScenarioError):
    """A league file is invalid; the message names the file, the field and the value."""


@dataclass(frozen=True)
class Entry:
    """One policy of a league: ``field`` locates it in the file (``evaders[2]``), ``spec`` is the
    policy spec (kind + parameters), ``train`` the command that makes its checkpoint (or None),
    ``untrained`` marks a checkpoint that this run does not provide (see :func:`load_league`)."""

    agent: str
    field: str
    label: str
    spec: dict
    train: str | None = None
    untrained: bool = False


@dataclass
class League:
    """A validated league: ``base`` holds the game and games keys (its policies are placeholders)."""

    name: str
    description: str
    path: Path | None
    base: Scenario
    evaders: list[Entry]
    pursuers: list[Entry]
    exploit_horizon: int = DEFAULT_EXPLOIT_HORIZON
    offsets: int = 0

    @property
    def source(self) -> str:
        return str(self.path) if self.path else f"<league {self.name}>"

    def side(self, agent: str) -> list[Entry]:
        return self.evaders if agent == "evader" else self.pursuers


def load_league(path: str | Path, checkpoints: dict | None = None, allow_python: bool | None = None,
                overrides: dict | None = None) -> League:
    """Read and validate a league file.

    ``checkpoints`` maps each side (``"evader"``, ``"pursuer"``) to ``{label: path}``: checkpoint paths
    that replace the file's (a pipeline that trained them); a label mapped to None is *untrained*:
    reported missing with its ``train`` hint. Each label must be one of that side's entries with a
    checkpoint. ``overrides`` maps dotted keys to values that replace the file's (``games``,
    ``exploit.offsets``), validated as the file's own. ``allow_python``: as :func:`pe_game.analysis.scenario.load_scenario`."""
    path = Path(path)
    if not path.is_file():
        raise LeagueError(f"{path}: league file not found")
    data = read_toml(path, LeagueError)
    for key, value in (overrides or {}).items():
        *tables, last = key.split(".")
        node = data
        for part in tables:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise LeagueError(f"{path}: override {key!r}: {part!r} is not a table")
        node[last] = value
    league = parse_league(data, path, checkpoints)
    league.base = replace(league.base, allow_python=python_allowed(allow_python))
    return league


def parse_league(data: dict, path: Path | None = None, checkpoints: dict | None = None) -> League:
    """Validate a parsed league dict (see :func:`load_league`)."""
    src = str(path) if path else "<league>"

    def fail(key, value, why):
        raise LeagueError(f"{src}: key {key!r} = {value!r}: {why}")

    for key in data:
        if key not in KNOWN_KEYS:
            fail(key, data[key], f"unknown key (known: {', '.join(sorted(KNOWN_KEYS))})")
    scenario = {k: data[k] for k in SCENARIO_KEYS if k in data} | {"evader": "dmp", "pursuer": "dmp"}
    try:
        base = parse_scenario(scenario, path)
    except ScenarioError as exc:
        raise LeagueError(str(exc).replace("<scenario>", src)) from None
    horizon, offsets = _parse_exploit(data.get("exploit", {}), fail)
    sides = {agent: _parse_side(data, agent, fail) for agent in SIDES}
    if checkpoints:
        sides = _apply_checkpoints(sides, checkpoints, src)
    return League(base.name, base.description, path, base, sides["evader"], sides["pursuer"], horizon, offsets)


def _parse_exploit(table, fail) -> tuple[int, int]:
    if not isinstance(table, dict):
        fail("exploit", table, "must be a table ([exploit] with horizon and offsets)")
    for key in table:
        if key not in ("horizon", "offsets"):
            fail(f"exploit.{key}", table[key], "unknown key (known: horizon, offsets)")
    horizon = table.get("horizon", DEFAULT_EXPLOIT_HORIZON)
    if isinstance(horizon, bool) or not isinstance(horizon, int) or not 1 <= horizon <= MAX_HORIZON:
        fail("exploit.horizon", horizon, f"must be an integer between 1 and {MAX_HORIZON} (time steps)")
    offsets = table.get("offsets", 0)
    if isinstance(offsets, bool) or not isinstance(offsets, int) or not 0 <= offsets <= MAX_OFFSETS:
        fail("exploit.offsets", offsets, f"must be an integer between 0 and {MAX_OFFSETS} (shifted-lattice games)")
    return horizon, offsets


def _parse_side(data: dict, agent: str, fail) -> list[Entry]:
    key = SIDES[agent]
    items = data.get(key)
    if not isinstance(items, list) or not items:
        fail(key, items, f"needs at least one {agent} spec ([[{key}]] tables with label and kind)")
    if len(items) > MAX_SIDE:
        fail(key, f"<{len(items)} specs>", f"at most {MAX_SIDE} {agent}s in one league")
    entries, seen = [], {}
    for i, item in enumerate(items):
        where = f"{key}[{i}]"
        if not isinstance(item, dict) or not isinstance(item.get("kind"), str):
            fail(where, item, "a policy spec is a table with kind = \"NAME\" (and a label)")
        label = item.get("label", item["kind"])
        if not isinstance(label, str) or not label.strip() or len(label) > MAX_LABEL or "|" in label \
                or not label.isprintable():
            fail(f"{where}.label", label, f"a label is printable text of 1 to {MAX_LABEL} characters without '|'")
        if label in seen:
            fail(f"{where}.label", label, f"duplicate label (also {seen[label]}); give each {agent} its own label")
        seen[label] = where
        train = item.get("train")
        if train is not None and not isinstance(train, str):
            fail(f"{where}.train", train, "must be the command that trains the checkpoint (a string)")
        if item["kind"] == "human":
            fail(f"{where}.kind", "human", "a league plays its games unattended; the human kind cannot be in one")
        spec = {k: v for k, v in item.items() if k not in ENTRY_KEYS}
        entries.append(Entry(agent, where, label, spec, train))
    return entries


def _apply_checkpoints(sides: dict, checkpoints: dict, src: str) -> dict:
    out = {}
    for agent in checkpoints:
        if agent not in SIDES:
            raise LeagueError(f"{src}: checkpoints for {agent!r}: the sides are {', '.join(SIDES)}")
        labels = {e.label for e in sides[agent] if "checkpoint" in e.spec}
        for label in checkpoints[agent]:
            if label not in labels:
                raise LeagueError(f"{src}: checkpoint for the {agent} {label!r}: no {agent} of the league with a "
                                  "checkpoint has that label")
    for agent, entries in sides.items():
        given = checkpoints.get(agent, {})
        out[agent] = []
        for e in entries:
            if e.label in given:
                path = given[e.label]
                e = replace(e, untrained=True) if path is None else replace(e, spec={**e.spec, "checkpoint": str(path)})
            out[agent].append(e)
    return out


def pair_scenario(league: League, evader: Entry, pursuer: Entry) -> Scenario:
    """The scenario of one pair: the league's game and games with these two policies."""
    return replace(league.base, name=f"{league.name}-{evader.label}-vs-{pursuer.label}", evader=dict(evader.spec),
                   pursuer=dict(pursuer.spec), description=f"{evader.label} vs {pursuer.label} in {league.name}")


# -- the players ---------------------------------------------------------------------------------


@dataclass
class Player:
    """An entry built for play: its ``policy``, or ``missing`` (a one-line reason) when its
    checkpoint does not exist; ``identity`` is its spec with each checkpoint path replaced by the
    file's SHA-256 (the cache key)."""

    entry: Entry
    policy: object | None
    missing: str | None
    identity: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        return self.entry.label


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _checkpoint_path(entry: Entry, ctx: PolicyContext) -> Path | None:
    given = entry.spec.get("checkpoint")
    if not isinstance(given, str):
        return None
    path = ctx.resolve(given)
    return path / f"{entry.agent}.safetensors" if path.is_dir() else path


def build_player(league: League, entry: Entry, game) -> Player:
    """Build one entry's policy for ``game`` (errors name the league file and the entry's field)."""
    from pe_game.policies import make_policy

    scn = league.base
    ctx = PolicyContext(entry.agent, scn.game_map, scn.res, scn.rule, scn.pursuer_stay, scn.base_dir,
                        f"{league.source}: {entry.field} (label {entry.label!r})", game, scn.allow_python)
    path = _checkpoint_path(entry, ctx)
    hint = f"; train it with '{entry.train}'" if entry.train else ""
    if entry.untrained:
        return Player(entry, None, f"{ctx.source}: not trained by this run{hint}")
    try:
        policy = make_policy(entry.spec, ctx)
    except PolicyError as exc:
        if path is not None and not path.exists() and str(path) in str(exc):
            if not hint:
                return Player(entry, None, str(exc))
            given = entry.spec["checkpoint"]
            return Player(entry, None, f"{ctx.source}: field 'checkpoint' = {given!r}: {path} not found{hint}")
        raise
    identity = dict(entry.spec)
    if path is not None:
        identity["checkpoint"] = {"sha256": file_digest(path)}
    code = str(entry.spec.get("callable", "")).rpartition(":")[0]
    if entry.spec["kind"] == "python" and code.endswith(".py"):  # a file's code is part of the policy
        identity["callable"] = {"target": entry.spec["callable"], "sha256": file_digest(ctx.resolve(code))}
    return Player(entry, policy, None, identity)


def build_players(league: League, game) -> dict[str, list[Player]]:
    """Every entry of both sides built (every error raised here, before any game is played)."""
    return {agent: [build_player(league, e, game) for e in league.side(agent)] for agent in SIDES}


# -- playing -------------------------------------------------------------------------------------


@dataclass
class Starts:
    """The start states every pair plays: ``states`` ``(N, 4)``, ``origin`` ``(N, 2)`` cells,
    ``truth`` ``E`` of the origin cells and ``value`` the exact value of each start (both ``(N,)``,
    -1 = infinite); ``at_centres``: every start lies on the centres of its origin cells."""

    states: np.ndarray
    origin: np.ndarray
    truth: np.ndarray
    value: np.ndarray
    at_centres: bool = True


def league_starts(league: League, game) -> Starts:
    """The start states of the league (those of each pair's scenario) and their values."""
    states, origin = initial_states(league.base, game)
    E = game.solution.E[origin[:, 0], origin[:, 1]]
    truth = np.where(E == INF, -1, E).astype(np.int64)
    grid = game.grid
    cells = [grid.points_to_cells(states[:, 0:2]), grid.points_to_cells(states[:, 2:4])]
    at_centres = (np.array_equal(cells[0], origin[:, 0]) and np.array_equal(cells[1], origin[:, 1])
                  and np.allclose(states[:, 0:2], grid.centres[cells[0]], rtol=0, atol=1e-12)
                  and np.allclose(states[:, 2:4], grid.centres[cells[1]], rtol=0, atol=1e-12))
    if at_centres:
        value = truth
    else:
        from pe_game.offset_game import exact_escape_lengths

        value = exact_escape_lengths(game.solution, states[:, 0:2], states[:, 2:4])
    return Starts(states, origin, truth, value, bool(at_centres))


def capped(lengths: np.ndarray, horizon: int) -> np.ndarray:
    """Escape lengths (-1 = none) with no escape, or one after the horizon, counted as the horizon."""
    lengths = np.asarray(lengths)
    return np.where((lengths >= 0) & (lengths <= horizon), lengths, horizon)


def play_pair(league: League, game, starts: Starts, evader: Player, pursuer: Player) -> dict:
    """Play one pair's games as ``pe-game evaluate`` plays its scenario; the pair's record."""
    from pe_game.game import play

    scn = league.base
    result = play(game, evader.policy, pursuer.policy, starts.states[:, 0:2], starts.states[:, 2:4], scn.horizon,
                  seed=scn.seed)
    escape = result.escape
    conf = confusion_matrix(starts.truth, escape)
    n = len(escape)
    return {
        "evader": evader.label,
        "pursuer": pursuer.label,
        "evader_name": evader.policy.name,
        "pursuer_name": pursuer.policy.name,
        "games": n,
        "mean_time_in_view": round(float(capped(escape, scn.horizon).mean()), 6),
        "escaped": int((escape >= 0).sum()),
        "escape_rate": round(float((escape >= 0).sum()) / n, 6),
        "confusion": conf,
        "off_diagonal": conf["Y"] + conf["Z"],
        "illegal_moves": {"evader": int(result.illegal[:, 0].sum()), "pursuer": int(result.illegal[:, 1].sum())},
        "escape": escape.tolist(),
    }


def _digest(payload: dict) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def game_identity(league: League) -> dict:
    """What every record of the league depends on besides the policies."""
    scn = league.base
    ident = {k: v for k, v in scn.describe().items() if k not in ("name", "description", "evader", "pursuer", "map")}
    if scn.initial["mode"] == "file":
        ident["initial_file"] = file_digest(scn.base_dir / scn.initial["file"])
    return {"league_version": LEAGUE_VERSION, "pe_game": __version__, **ident}


class RecordCache:
    """JSON records in ``folder/KIND/DIGEST.json``, each written atomically; an unreadable or
    foreign file counts as absent."""

    def __init__(self, folder: Path | None):
        self.folder = None if folder is None else Path(folder)

    def get(self, kind: str, digest: str) -> dict | None:
        if self.folder is None:
            return None
        path = self.folder / kind / f"{digest}.json"
        try:
            saved = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return saved.get("record") if isinstance(saved, dict) and saved.get("digest") == digest else None

    def put(self, kind: str, digest: str, key: dict, record: dict) -> dict:
        """Store ``record``; returns it as read back from JSON (so fresh and cached records agree)."""
        record = json.loads(json.dumps(record))
        if self.folder is not None:
            write_json_atomic(self.folder / kind / f"{digest}.json", {"digest": digest, "key": key, "record": record})
        return record


# -- exploitability ------------------------------------------------------------------------------


def player_exploitability(league: League, solution, player: Player) -> dict:
    """Exact exploitability of one policy: at the cell centres and over ``league.offsets``
    shifted-lattice games (time steps per visible state, H = ``league.exploit_horizon``)."""
    from pe_game.analysis.exploit import exploit

    agent, H, seed = player.entry.agent, league.exploit_horizon, league.base.seed
    x = exploit(solution, player.policy, agent, horizon=H, seed=seed)
    s = x.summary(solution, worst=0)
    free = s["horizon_free"]
    out = {"horizon": H, "deterministic": s["deterministic"], "mean_gap": round(s["mean_gap"], 6),
           "max_gap": round(s["max_gap"], 6), "exploitable_share": round(s["exploitable_share"], 6),
           "off_rule_states": s["off_rule_states"]}
    if agent == "pursuer":
        out |= {"held_share": round(free["held_share"], 6), "leaks": free["leaks"]}
    else:
        out |= {"caught_share": round(free["caught_share"], 6)}
    if league.offsets:
        from pe_game.analysis.offsets import offset_exploitability

        off = offset_exploitability(solution, **{agent: player.policy}, n_games=league.offsets, seed=seed, horizon=H)
        a = off.aggregate()[f"{agent}_mean_gap"]
        out["offsets"] = {"games": league.offsets, **{k: round(v, 6) for k, v in a.items()}}
        if agent == "pursuer":
            out["offsets"]["held_enough_share"] = round(off.held_enough_share, 6)
    return out


# -- the whole league ----------------------------------------------------------------------------


@dataclass
class LeagueRun:
    """What :func:`run_league` measured: the records, the players, and how the work went."""

    league: League
    players: dict[str, list[Player]]
    starts: Starts
    pairs: dict[tuple[str, str], dict]
    exploitability: dict[tuple[str, str], dict]
    played: int
    cached: int
    seconds: float


def run_league(league: League, cache_folder: Path | None = None, log=None) -> LeagueRun:
    """Play every pair of present policies and measure every present policy, reusing and filling
    the cache in ``cache_folder`` (None: no cache). ``log`` gets one line per pair."""
    from pe_game.game import Game

    t0 = time.perf_counter()
    scn = league.base
    game = Game(scn.game_map, scn.res, scn.rule, scn.pursuer_stay)
    players = build_players(league, game)
    starts = league_starts(league, game)
    cache = RecordCache(cache_folder)
    ident = game_identity(league)
    pairs, played, cached = {}, 0, 0
    present = {a: [p for p in players[a] if p.policy is not None] for a in SIDES}
    total = len(present["evader"]) * len(present["pursuer"])
    for ev in present["evader"]:
        for pu in present["pursuer"]:
            key = {"game": ident, "evader": ev.identity, "pursuer": pu.identity}
            digest = _digest(key)
            record = cache.get("pairs", digest)
            hit = record is not None
            if not hit:
                record = cache.put("pairs", digest, key, play_pair(league, game, starts, ev, pu))
            record = {**record, "evader": ev.label, "pursuer": pu.label}
            pairs[(ev.label, pu.label)] = record
            played, cached = played + (not hit), cached + hit
            if log:
                log(f"pair {played + cached}/{total} {ev.label} vs {pu.label}: mean time in view "
                    f"{record['mean_time_in_view']:.2f}, escape rate {record['escape_rate']:.3f}"
                    + (" (cached)" if hit else ""))
    exploits = {}
    for agent in SIDES:
        for p in present[agent]:
            key = {"game": ident, "exploit": {"horizon": league.exploit_horizon, "offsets": league.offsets},
                   "agent": agent, "policy": p.identity}
            digest = _digest(key)
            record = cache.get("exploit", digest)
            if record is None:
                record = cache.put("exploit", digest, key, player_exploitability(league, game.solution, p))
            exploits[(agent, p.label)] = record
    return LeagueRun(league, players, starts, pairs, exploits, played, cached, time.perf_counter() - t0)


__all__ = [
    "LEAGUE_VERSION",
    "Entry",
    "League",
    "LeagueError",
    "LeagueRun",
    "Player",
    "build_players",
    "load_league",
    "pair_scenario",
    "parse_league",
    "play_pair",
    "run_league",
]
