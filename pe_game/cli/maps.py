"""``pe-game maps``: the built-in maps with size, free cells and an ASCII preview; and
``pe-game maps generate``: procedural maps (:mod:`pe_game.mapgen`) written as map files, with
statistics of the set and a contact sheet."""

from __future__ import annotations

import json
from pathlib import Path

from pe_game.cli.base import add_game_arguments, add_parser, add_word_command

EXAMPLES = """  pe-game maps
  pe-game maps --json
  pe-game maps path/to/my_map.toml   # validate and preview your own map
  pe-game maps generate --count 50 --seed 0 --out runs/maps/s0   # procedural maps (see its --help)"""

GENERATE_HELP = "write procedural maps (rectangles, L, T and U obstacles) as map files, with statistics"
GENERATE_EXAMPLES = """  pe-game maps generate --count 50 --seed 0                    runs/maps/s0/gen-s0-0000.toml ... + maps.json + maps.png
  pe-game maps generate --count 20 --size 20x30 --density 0.3 --out runs/maps/big
  pe-game maps generate --count 200 --sizes 5x10 10x10 15x15 --seed 3 --json
"""

#: Where ``pe-game maps generate`` writes without ``--out`` (``{seed}`` is the seed).
DEFAULT_GENERATE_OUT = "runs/maps/s{seed}"


def register(subparsers) -> None:
    p = add_parser(subparsers, "maps", "list built-in maps (or check given map files)", EXAMPLES)
    p.add_argument("maps", nargs="*", metavar="MAP", help="map names or .toml paths (default: all built-in)")
    p.add_argument("--res", type=int, default=1, help="resolution for the free-cell count (default 1)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)
    add_word_command(p, "generate", GENERATE_HELP, GENERATE_EXAMPLES, add_generate_arguments)


def run(args) -> int:
    from pe_game.grid import Grid
    from pe_game.maps import builtin_map_names, load_map

    names = args.maps or builtin_map_names()
    rows = []
    for name in names:
        m = load_map(name)
        grid = Grid(m, args.res)
        rows.append({"name": m.name, "height": m.height, "width": m.width, "obstacles": len(m.obstacles),
                     "res": args.res, "free_cells": grid.n, "digest": m.digest(), "description": m.description,
                     "source": m.source})
        if not args.json:
            print(f"{m.name}: {m.height} x {m.width}, {len(m.obstacles)} obstacle polygons, "
                  f"{grid.n} free cells at res {args.res}  ({m.description or 'no description'})")
            print("  " + m.ascii().replace("\n", "\n  "))
            print()
    if args.json:
        print(json.dumps(rows))
    return 0


def add_generate_arguments(p) -> None:
    """The flags of ``pe-game maps generate``."""
    from pe_game import mapgen

    p.add_argument("--count", type=int, default=10, help="number of maps (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed; map i of a seed is the same for any --count (default 0)")
    sizes = p.add_mutually_exclusive_group()
    sizes.add_argument("--size", metavar="HxW", help="one size for every map, e.g. 15x15")
    default_sizes = " ".join(f"{h}x{w}" for h, w in mapgen.DEFAULT_SIZES)
    sizes.add_argument("--sizes", metavar="HxW", nargs="+",
                       help=f"sizes drawn uniformly per map (default {default_sizes}); sides "
                       f"{mapgen.MIN_SIDE}-{mapgen.MAX_SIDE}")
    p.add_argument("--density", type=float, default=mapgen.DEFAULT_DENSITY,
                   help=f"share of obstacle cells, 0-{mapgen.MAX_DENSITY} (default {mapgen.DEFAULT_DENSITY})")
    p.add_argument("--out", metavar="DIR", help=f"output folder (default {DEFAULT_GENERATE_OUT})")
    add_game_arguments(p, "statistics with a pursuer that must move")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=run_generate)


def _sizes(args) -> list[tuple[int, int]]:
    from pe_game import mapgen

    if args.size is not None:
        return [mapgen.parse_size(args.size, "--size")]
    if args.sizes is None:
        return list(mapgen.DEFAULT_SIZES)
    words = [w for item in args.sizes for w in item.replace(",", " ").split()]
    return [mapgen.parse_size(w, "--sizes") for w in words]


def map_stats(game_map, res: int = 1, rule: str = "thesis", pursuer_stay: bool = True) -> dict:
    """A generated map's statistics: obstacles, free cells at ``res``, the share of visible states
    whose ``E`` is infinite, the largest finite ``E`` (time steps); solved without the cache."""
    from pe_game.solver import solve

    sol = solve(game_map, res=res, rule=rule, pursuer_stay=pursuer_stay, cache=False)
    return {"name": game_map.name, "height": game_map.height, "width": game_map.width,
            "obstacles": len(game_map.obstacles), "free_cells": sol.n,
            "infinite_share": round(sol.infinite_states / max(1, sol.visible_states), 6),
            "max_finite_E": sol.max_finite, "digest": game_map.digest()}


def summary(rows: list[dict]) -> dict:
    """``{statistic: {"min", "median", "max"}}`` over the rows of :func:`map_stats`."""
    import numpy as np

    out = {}
    for key in ("obstacles", "free_cells", "infinite_share", "max_finite_E"):
        v = np.array([r[key] for r in rows], dtype=float)
        out[key] = {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max())}
    return out


def _check_out(out: Path, names: set[str]) -> None:
    """Refuse a folder holding map files this run does not write (a later data set would read them)."""
    from pe_game.mapgen import GenerateError

    if out.exists() and not out.is_dir():
        raise GenerateError(f"--out {out}: is a file, not a folder")
    other = sorted(p.name for p in out.glob("*.toml") if p.stem not in names) if out.is_dir() else []
    if other:
        shown = ", ".join(other[:3]) + (", ..." if len(other) > 3 else "")
        raise GenerateError(f"--out {out}: holds {len(other)} map files this run would not write ({shown}); "
                            "choose a new or empty folder")


def run_generate(args) -> int:
    from pe_game import mapgen
    from pe_game.analysis.map_sheet import contact_sheet
    from pe_game.atomic import write_json_atomic, write_text_atomic

    sizes = _sizes(args)
    if args.seed < 0:
        raise mapgen.GenerateError(f"--seed {args.seed}: must be >= 0")
    mapgen.check_settings(sizes, args.density, args.count, "--sizes" if args.sizes else "--size")
    out = Path(args.out or DEFAULT_GENERATE_OUT.format(seed=args.seed))
    maps = mapgen.generate_maps(args.count, args.seed, sizes, args.density)
    _check_out(out, {m.name for m in maps})
    rows = []
    for m in maps:
        write_text_atomic(out / f"{m.name}.toml", m.to_toml())
        rows.append(map_stats(m, args.res, args.rule, args.pursuer_stay) | {"file": f"{m.name}.toml"})
    captions = [f"{r['name'][-4:]} {r['height']}x{r['width']}\ninf {100 * r['infinite_share']:.0f}% "
                f"maxE {r['max_finite_E']}" for r in rows]
    sheet = contact_sheet(maps, out / "maps.png", captions,
                          f"{len(maps)} maps, seed {args.seed}, density {args.density}")
    result = {"seed": args.seed, "count": args.count, "sizes": [f"{h}x{w}" for h, w in sizes],
              "density": args.density, "res": args.res, "rule": args.rule, "pursuer_stay": args.pursuer_stay,
              "summary": summary(rows), "maps": rows}
    write_json_atomic(out / "maps.json", result)
    if args.json:
        print(json.dumps(result | {"out": str(out), "sheet": str(sheet)}))
        return 0
    print(f"{len(maps)} maps -> {out}/ (maps.json, contact sheet {sheet.name})")
    print(f"{'statistic':32s} {'min':>8s} {'median':>8s} {'max':>8s}")
    labels = {"obstacles": "obstacles", "free_cells": f"free cells (res {args.res})",
              "infinite_share": "share of infinite-E states", "max_finite_E": "largest finite E"}
    for key, stats in result["summary"].items():
        fmt = "{:8.3f}" if key == "infinite_share" else "{:8.0f}"
        print(f"{labels[key]:32s} " + " ".join(fmt.format(stats[s]) for s in ("min", "median", "max")))
    return 0
