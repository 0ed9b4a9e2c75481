"""``pe-game maps``: the built-in maps with size, free cells and an ASCII preview."""

from __future__ import annotations

import json

from pe_game.cli.base import add_parser

EXAMPLES = """  pe-game maps
  pe-game maps --json
  pe-game maps path/to/my_map.toml   # validate and preview your own map"""


def register(subparsers) -> None:
    p = add_parser(subparsers, "maps", "list built-in maps (or check given map files)", EXAMPLES)
    p.add_argument("maps", nargs="*", metavar="MAP", help="map names or .toml paths (default: all built-in)")
    p.add_argument("--res", type=int, default=1, help="resolution for the free-cell count (default 1)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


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
