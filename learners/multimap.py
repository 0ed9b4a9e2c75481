"""The multi-map data set: exact labels of both players on many maps, sharded, resumable.

``pe-game dataset multimap MAPS... --out DIR`` solves every map (:func:`pe_game.solver.solve`),
draws ``offset_games`` shifted-lattice games per map (:mod:`pe_game.offset_game`: the evader's
and the pursuer's lattices moved by ``d_e`` / ``d_p``, normal with sd ``offset_sd / res`` per
axis, clipped inside the subcell; drawn from ``numpy.random.default_rng([offset_seed, digest])``
of the map, so a map's games do not depend on the other maps) and labels every decision state
of each game (game 0 is the cell game):

========  ======================================  ===========================================
agent     states (cell pairs)                     labels per row
========  ======================================  ===========================================
evader    ``(e, p)``: ``p`` sees ``e``            ``optimal``: bit ``a`` set when move ``a`` keeps
                                                  the exact value; ``E`` = ``E[e, p]``
pursuer   ``(e', p)``: ``p`` sees ``e'`` now or   bit ``b`` set when reply ``b`` keeps the value;
          after one move                          ``E`` = ``max over replies E[e', p_b]``
========  ======================================  ===========================================

(optimal sets as :func:`learners.distill.targets.optimal_sets`: every move of the evader is
optimal where ``E`` is infinite). Per row also ``legal`` (bit mask of legal moves) and
``infinite`` (``E`` infinite; ``E`` is then -1). ``E`` counts time steps.

Layout of ``DIR``: ``manifest.json`` (settings, every map with its geometry and digest, every
shard with its maps, row counts, bytes and content digest) and ``shards/shard-NNNNN.npz``, each
holding ``maps_per_shard`` consecutive maps. Arrays of a shard, per ``A`` in evader, pursuer:
``A_states`` int32 ``(N, 2)``, ``A_optimal`` / ``A_legal`` uint8 ``(N,)``, ``A_E`` int32,
``A_infinite`` bool, ``A_segments`` int64 ``(S, 4)`` = (map index in the data set, game index,
first row, end row); and ``offsets`` float32 ``(maps, offset_games + 1, 4)`` = ``(d_e, d_p)``
in unit coordinates. A state's positions are its cells' centres plus its game's offsets
(:func:`positions`).

The content digest is SHA-256 over every array's name, dtype, shape and bytes: the same maps and
settings give the same digests. Shards are built as steps of the executors
(:mod:`learners.executors`: inline, ``--jobs N`` processes or ``--ray``), each written atomically;
the manifest is rewritten after each shard. A re-run with the same maps and settings keeps every
shard whose file gives the manifest's digest and rebuilds the others (missing, corrupted,
or written but not yet in the manifest).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

#: Bump when what a shard contains changes.
MULTIMAP_VERSION = "1"
AGENTS = ("evader", "pursuer")
ROW_ARRAYS = ("states", "optimal", "legal", "E", "infinite")
#: Most offset games per map.
MAX_OFFSET_GAMES = 256
STEP = "learners.multimap:build_shard"


class MultimapError(ValueError):
    """A multimap data set, its folder or its settings are unusable; the message says which."""


@dataclass(frozen=True)
class MultimapSettings:
    """What a data set is made with (besides its maps): the game (``res``, ``rule``,
    ``pursuer_stay``), ``offset_games`` per map, their ``offset_seed`` and ``offset_sd``
    (subcells), and ``maps_per_shard``."""

    res: int = 1
    rule: str = "thesis"
    pursuer_stay: bool = True
    offset_games: int = 4
    offset_seed: int = 1
    offset_sd: float = 0.25
    maps_per_shard: int = 10

    def check(self) -> MultimapSettings:
        """``self``, or a one-line :class:`MultimapError` naming the flag and value."""
        for flag, value, low, high in (("--offset-games", self.offset_games, 0, MAX_OFFSET_GAMES),
                                       ("--maps-per-shard", self.maps_per_shard, 1, 10_000),
                                       ("--offset-seed", self.offset_seed, 0, 2**63 - 1)):
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise MultimapError(f"{flag} {value!r}: must be an integer between {low} and {high}")
        if not 0.0 <= float(self.offset_sd) < 0.5:
            raise MultimapError(f"--offset-sd {self.offset_sd!r}: must be in [0, 0.5) subcells")
        return self


def content_digest(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 (hex) over each array's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _bits(mask: np.ndarray) -> np.ndarray:
    """``(N, A)`` bool -> ``(N,)`` uint8 with bit ``a`` set where ``mask[:, a]``."""
    return (mask.astype(np.uint8) << np.arange(mask.shape[1], dtype=np.uint8)).sum(axis=1).astype(np.uint8)


def _offsets(game_map, settings: MultimapSettings) -> list[tuple[np.ndarray, np.ndarray]]:
    from learners.distill.targets import draw_offsets

    digest = game_map.digest()
    rng = np.random.default_rng([settings.offset_seed, int(digest[:8], 16), int(digest[8:], 16)])
    return draw_offsets(settings.res, settings.offset_games, rng, settings.offset_sd)


def label_map(game_map, settings: MultimapSettings) -> tuple[dict[str, list[dict]], np.ndarray]:
    """Labels of one map: per agent one dict of row arrays per game (cell game first), and the
    ``(games, 4)`` offsets ``(d_e, d_p)``."""
    from learners.distill.targets import action_values, cell_game, optimal_sets, shifted_games
    from pe_game.solver import INF, solve

    sol = solve(game_map, res=settings.res, rule=settings.rule, pursuer_stay=settings.pursuer_stay)
    games = [cell_game(sol)] + shifted_games(sol, _offsets(game_map, settings))
    out = {agent: [] for agent in AGENTS}
    for game in games:
        for agent in AGENTS:
            states, _, mask = game.batch(agent)
            optimal = optimal_sets(game.solution, agent, states, mask)
            if agent == "evader":
                value = game.solution.E[states[:, 0], states[:, 1]].astype(np.int64)
            else:
                value = action_values(game.solution, agent, states).max(axis=1)
            infinite = value >= int(INF)
            out[agent].append({"states": states.astype(np.int32), "optimal": _bits(optimal),
                               "legal": _bits(mask), "E": np.where(infinite, -1, value).astype(np.int32),
                               "infinite": infinite})
    offsets = np.array([np.concatenate([g.d_e, g.d_p]) for g in games], dtype=np.float32)
    return out, offsets


def shard_arrays(maps: list, first: int, settings: MultimapSettings) -> dict[str, np.ndarray]:
    """Every array of one shard (see the module docstring); ``first`` = index of ``maps[0]``."""
    parts = {agent: {k: [] for k in ROW_ARRAYS} for agent in AGENTS}
    segments = {agent: [] for agent in AGENTS}
    rows = dict.fromkeys(AGENTS, 0)
    offsets = []
    for k, game_map in enumerate(maps):
        labels, offs = label_map(game_map, settings)
        offsets.append(offs)
        for agent in AGENTS:
            for g, table in enumerate(labels[agent]):
                n = len(table["E"])
                segments[agent].append((first + k, g, rows[agent], rows[agent] + n))
                rows[agent] += n
                for key in ROW_ARRAYS:
                    parts[agent][key].append(table[key])
    arrays = {"offsets": np.stack(offsets).astype(np.float32)}
    for agent in AGENTS:
        for key in ROW_ARRAYS:
            arrays[f"{agent}_{key}"] = np.concatenate(parts[agent][key])
        arrays[f"{agent}_segments"] = np.array(segments[agent], dtype=np.int64).reshape(-1, 4)
    return arrays


def build_shard(out_dir: Path, *, name: str, first: int, maps: list[dict], settings: dict) -> dict:
    """The step of one shard: label ``maps`` (map geometries as in a map file, indices from
    ``first``) and write ``out_dir/NAME.npz`` atomically; returns its digest, bytes and rows."""
    from pe_game.cache import atomic_savez
    from pe_game.maps import parse_map

    t0 = time.perf_counter()
    config = MultimapSettings(**settings).check()
    game_maps = [parse_map(m, source=f"map {first + k} of shard {name}") for k, m in enumerate(maps)]
    arrays = shard_arrays(game_maps, first, config)
    path = Path(out_dir) / f"{name}.npz"
    atomic_savez(path, compressed=True, **arrays)
    return {"name": name, "file": f"shards/{name}.npz", "maps": [first, first + len(maps)],
            "sha256": content_digest(arrays), "bytes": path.stat().st_size,
            "rows": {a: int(len(arrays[f"{a}_E"])) for a in AGENTS},
            "seconds": round(time.perf_counter() - t0, 3)}


def read_shard(path: Path, sha256: str | None = None) -> dict[str, np.ndarray]:
    """A shard's arrays; :class:`MultimapError` when the file is unreadable or, given ``sha256``,
    its content digest differs (corrupted, half-written by something else, or of another build)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # OSError, ValueError, zipfile.BadZipFile, EOFError on damaged files
        raise MultimapError(f"{path}: not a readable shard ({type(exc).__name__}: {exc})") from None
    if sha256 is not None and content_digest(arrays) != sha256:
        raise MultimapError(f"{path}: content digest differs from the manifest's (corrupted or edited)")
    return arrays


def collect_maps(specs: list[str]) -> list:
    """The maps named by ``specs`` (built-in names, ``.toml`` files, or folders: every ``*.toml``
    in them, in name order); a folder without map files is a one-line error."""
    from pe_game.maps import load_map

    out = []
    for spec in specs:
        path = Path(spec)
        if path.is_dir():
            files = sorted(path.glob("*.toml"))
            if not files:
                raise MultimapError(f"{spec}: folder holds no .toml map files")
            out += [load_map(f) for f in files]
        else:
            out.append(load_map(spec))
    if not out:
        raise MultimapError("give at least one map, map file or folder of map files")
    return out


def _map_entry(index: int, game_map) -> dict:
    return {"index": index, "name": game_map.name, "digest": game_map.digest(),
            "source": game_map.source, "geometry": game_map.geometry() | {"name": game_map.name}}


def plan(maps: list, settings: MultimapSettings) -> dict:
    """The manifest of a data set before any shard is built (``shards`` empty)."""
    per = settings.maps_per_shard
    return {"version": MULTIMAP_VERSION, "settings": asdict(settings),
            "maps": [_map_entry(i, m) for i, m in enumerate(maps)],
            "shard_names": [f"shard-{k:05d}" for k in range((len(maps) + per - 1) // per)],
            "shards": {}, "complete": False}


def _same_build(old: dict, new: dict) -> str | None:
    """The first field in which two manifests' builds differ, else None."""
    for key in ("version", "settings", "shard_names"):
        if old.get(key) != new[key]:
            return key
    if [m["digest"] for m in old.get("maps", [])] != [m["digest"] for m in new["maps"]]:
        return "maps"
    return None


def resume_manifest(out: Path, manifest: dict, overwrite: bool) -> dict:
    """``manifest`` with the shards of ``out``'s manifest whose files still give their digests."""
    path = out / "manifest.json"
    if not path.exists():
        return manifest
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise MultimapError(f"{path}: not a readable manifest ({exc}); use --overwrite") from None
    differs = _same_build(old, manifest)
    if differs is not None:
        if not overwrite:
            raise MultimapError(f"{out}: holds a multimap data set with another {differs!r}; use --overwrite "
                                "or another --out")
        for stale in (out / "shards").glob("shard-*.npz"):  # the replaced build's shards
            stale.unlink()
        return manifest
    for name, entry in old.get("shards", {}).items():
        try:
            read_shard(out / entry["file"], entry["sha256"])
        except (MultimapError, KeyError, TypeError):
            continue
        manifest["shards"][name] = entry
    return manifest


def build(out: Path, maps: list, settings: MultimapSettings, executor, overwrite: bool = False,
          log=print) -> dict:
    """Build (or resume) the data set of ``maps`` in ``out`` with ``executor``; returns the manifest."""
    from pe_game.atomic import write_json_atomic

    settings.check()
    out = Path(out)
    manifest = resume_manifest(out, plan(maps, settings), overwrite)
    names = manifest["shard_names"]
    todo = [k for k, name in enumerate(names) if name not in manifest["shards"]]
    log(f"{len(maps)} maps, {len(names)} shards: {len(names) - len(todo)} kept, {len(todo)} to build "
        f"({executor.describe()})")
    (out / "shards").mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "manifest.json", manifest)
    executor.start()
    executor.bind(out)
    per = settings.maps_per_shard
    pending, running = list(todo), {}
    try:
        while pending or running:
            while pending and executor.can_take(1, [1] * len(running)):
                k = pending.pop(0)
                kwargs = {"name": names[k], "first": k * per, "settings": asdict(settings),
                          "maps": [m["geometry"] for m in manifest["maps"][k * per:(k + 1) * per]]}
                running[executor.submit(names[k], STEP, out / "shards", kwargs, 1, {})] = names[k]
            for handle in executor.wait(list(running), timeout=30.0):
                name = running.pop(handle)
                entry = executor.outcome(handle).result
                manifest["shards"][name] = entry
                write_json_atomic(out / "manifest.json", manifest)
                log(f"{name}: {entry['rows']['evader']} evader + {entry['rows']['pursuer']} pursuer rows, "
                    f"{entry['bytes']} bytes, {entry['seconds']:.1f} s")
    finally:
        executor.cancel(list(running))
        executor.close()
    manifest["complete"] = True
    write_json_atomic(out / "manifest.json", manifest)
    return manifest


def positions(manifest: dict, arrays: dict[str, np.ndarray], agent: str) -> np.ndarray:
    """``(N, 4)`` float32 ``[e_y, e_x, p_y, p_x]`` of ``agent``'s rows of one shard (unit
    coordinates): the cells' centres plus the offsets of each row's game."""
    from pe_game.grid import Grid
    from pe_game.maps import parse_map

    res = manifest["settings"]["res"]
    first = int(arrays[f"{agent}_segments"][0, 0]) if len(arrays[f"{agent}_segments"]) else 0
    states = arrays[f"{agent}_states"]
    out = np.empty((len(states), 4), dtype=np.float64)
    grids: dict[int, Grid] = {}
    for m, g, lo, hi in arrays[f"{agent}_segments"].tolist():
        if m not in grids:
            grids[m] = Grid(parse_map(manifest["maps"][m]["geometry"]), res)
        c = grids[m].centres
        out[lo:hi] = np.concatenate([c[states[lo:hi, 0]], c[states[lo:hi, 1]]], axis=1)
        out[lo:hi] += arrays["offsets"][m - first, g]
    return out.astype(np.float32)


# -- command line ------------------------------------------------------------------------------

DEFAULT_OUT = Path("runs") / "datasets" / "multimap"
HELP = "exact labels of both players on many maps (optimal-action bit masks, E, infinite flag), sharded and resumable"
EXAMPLES = """  pe-game maps generate --count 50 --seed 0 --out runs/maps/s0
  pe-game dataset multimap runs/maps/s0 --out runs/datasets/multimap/s0      manifest.json + shards/*.npz
  pe-game dataset multimap runs/maps/s0 --jobs 2 --offset-games 8            two shards at a time
  pe-game dataset multimap runs/maps/s0 env1 env3 --ray auto                 shards as Ray tasks
"""


def add_arguments(parser) -> None:
    """The flags of ``pe-game dataset multimap``."""
    from learners.executors import add_executor_arguments
    from pe_game.cli.base import add_game_arguments

    d = MultimapSettings()
    parser.add_argument("maps", nargs="+", metavar="MAPS",
                        help="built-in map names, map .toml files or folders of them (every *.toml, in name order)")
    add_game_arguments(parser, "labels for a pursuer that must move")
    parser.add_argument("--offset-games", type=int, default=d.offset_games,
                        help=f"shifted-lattice games per map besides the cell game (default {d.offset_games})")
    parser.add_argument("--offset-seed", type=int, default=d.offset_seed, help=f"seed of the offsets (default {d.offset_seed})")
    parser.add_argument("--offset-sd", type=float, default=d.offset_sd,
                        help=f"sd of the offsets, subcells (default {d.offset_sd})")
    parser.add_argument("--maps-per-shard", type=int, default=d.maps_per_shard,
                        help=f"maps per shard file and per step (default {d.maps_per_shard})")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a data set of other maps or settings in --out (default: refuse)")
    add_executor_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print the build's summary as one JSON object")


def summarize(manifest: dict) -> dict:
    """Totals of a built data set: maps, shards, rows per agent, bytes on disk."""
    shards = manifest["shards"].values()
    return {"maps": len(manifest["maps"]), "shards": len(manifest["shard_names"]),
            "rows": {a: sum(s["rows"][a] for s in shards) for a in AGENTS},
            "bytes": sum(s["bytes"] for s in shards), "complete": manifest["complete"]}


def run(args) -> int:
    from learners.executors import executor_from_args
    from learners.smp_cli import check_writable

    settings = MultimapSettings(args.res, args.rule, args.pursuer_stay, args.offset_games, args.offset_seed,
                                args.offset_sd, args.maps_per_shard).check()
    maps = collect_maps(args.maps)
    check_writable(args.out, "--out")
    t0 = time.perf_counter()
    manifest = build(args.out, maps, settings, executor_from_args(args), args.overwrite,
                     log=(lambda *a: None) if args.json else print)
    out = summarize(manifest) | {"seconds": round(time.perf_counter() - t0, 2), "out": str(args.out)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{out['maps']} maps in {out['shards']} shards: {out['rows']['evader']} evader and "
              f"{out['rows']['pursuer']} pursuer rows, {out['bytes']} bytes, {out['seconds']} s -> {args.out}/manifest.json")
    return 0
