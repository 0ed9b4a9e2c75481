"""``pe-game solve``: the escape-length table of a map, with a summary or JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pe_game.cli.base import add_game_arguments, add_parser, rules_from_args

EXAMPLES = """  pe-game solve env1
  pe-game solve env3 --res 2 --json
  pe-game solve env3 --no-pursuer-stay --json      # the author's released program (no stay)
  pe-game solve my_map.toml --res 3 --export E.npz  # E int32 (-1 = infinite) and cells
  pe-game solve env2 --res 3 --no-cache            # recompute and report true times
  pe-game solve env1 --moves 8 --range 3 --json     # 8-connectivity, sight range 3 cells"""


def register(subparsers) -> None:
    p = add_parser(subparsers, "solve", "solve the discrete game: visibility and escape table E", EXAMPLES)
    p.add_argument("map", metavar="MAP", help="built-in map name (see 'pe-game maps') or path to a map .toml")
    add_game_arguments(p, "pursuer must move in the min-max recursion (the released program)")
    p.add_argument("--export", metavar="FILE.npz", help="write E (int32, -1 = infinite) and cells (row, col)")
    p.add_argument("--no-cache", dest="cache", action="store_false", help="recompute; don't read or write the cache")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    p.set_defaults(func=run)


def run(args) -> int:
    from pe_game.cache import atomic_savez
    from pe_game.grid import Grid
    from pe_game.maps import load_map
    from pe_game.solver import solve

    game_map = load_map(args.map)
    rules = rules_from_args(args, game_map)
    grid = Grid(game_map, args.res, rules.moves)
    show_progress = not args.json
    solution = solve(grid, rules=rules, cache=args.cache, progress=show_progress)
    summary = solution.summary()
    if args.export:
        path = Path(args.export)
        if path.suffix != ".npz":
            raise ValueError(f"--export {args.export!r}: the file name must end in .npz")
        if not path.parent.exists():
            raise ValueError(f"--export {args.export!r}: folder {path.parent} does not exist")
        atomic_savez(path, E=solution.exported_E(), cells=grid.cells)
        summary["export"] = str(path)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(format_summary(solution))
    if args.export:
        print(f"wrote {args.export}: E int32 ({grid.n} x {grid.n}, -1 = infinite), cells ({grid.n} x 2)")
    return 0


def format_summary(solution) -> str:
    """A short human summary with an ASCII picture of the map."""
    from pe_game.solver import INF

    s = solution.summary()
    E = solution.E
    finite = E[(E != INF) & solution.visible]
    hist = np.bincount(finite, minlength=s["max_finite"] + 1) if finite.size else np.zeros(1, int)
    source = "cache" if s["from_cache"] else "computed"
    lines = [
        f"{s['map']} at resolution {s['res']} (rule {s['rule']}, pursuer {'may' if s['pursuer_stay'] else 'may not'} stay"
        + "".join(f", {k} {v}" for k, v in solution.rules.variant().items()) + ")",
        solution.grid.map.ascii(),
        "",
        f"  free cells         {s['free_cells']:>10,}",
        f"  states             {s['states']:>10,}",
        f"  visible states     {s['visible_states']:>10,}   (evader data set)",
        f"  pursuer states     {s['pursuer_states']:>10,}   (pursuer data set)",
        f"  infinite states    {s['infinite_states']:>10,}   (pursuer keeps sight forever)",
        f"  largest finite E   {s['max_finite']:>10}",
        f"  time               visibility {s['visibility_seconds']:.3f} s, solve {s['solve_seconds']:.3f} s ({source})",
        "  finite E (visible) " + " ".join(f"{k}:{v}" for k, v in enumerate(hist) if v),
    ]
    return "\n".join(lines)
