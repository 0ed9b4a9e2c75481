"""``pe-game dataset MAP --res R``: build and write the evader and pursuer data sets of the DMPs.

Writes ``OUT/{map}/res{r}/evader.npz``, ``pursuer.npz`` (see :mod:`learners.datasets`) and
``labels.png`` (label distribution, thesis Fig. 4.5), and prints the sizes (beside the thesis'
for the built-in maps) and the label distribution.
"""

from __future__ import annotations

import json
from pathlib import Path

from pe_game.cli.base import add_game_arguments, add_slip_arguments, rules_from_args, slip_from_args

DEFAULT_OUT = Path("runs") / "datasets"


def add_arguments(parser) -> None:
    parser.add_argument(
        "map", metavar="MAP", help="built-in map name (see 'pe-game maps') or path to a map .toml"
    )
    add_game_arguments(parser, "solve with a pursuer that must move (the released program)")
    add_slip_arguments(parser, "the slip game's sets, labelled by the slip DMPs (written under res{r}-s{q})")
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output root (default {DEFAULT_OUT})"
    )
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object instead of tables"
    )


def thesis_sizes_for(game_map) -> dict[int, tuple[int, int]] | None:
    """Thesis sizes by res when ``game_map`` has the geometry of the built-in map of its name."""
    from pe_game import thesis
    from pe_game.maps import builtin_map_names, load_map

    if (
        game_map.name not in builtin_map_names()
        or load_map(game_map.name).digest() != game_map.digest()
    ):
        return None
    return {r: v for (m, r), v in thesis.dataset_sizes().items() if m == game_map.name}


def run(args) -> int:
    from learners.datasets import (
        build_datasets,
        build_slip_datasets,
        dataset_path,
        distribution_table,
        plot_distribution,
        save_dataset,
    )
    from learners.smp_cli import check_writable
    from pe_game.grid import Grid
    from pe_game.maps import load_map
    from pe_game.solver import solve

    game_map = load_map(args.map)
    rules, horizon = slip_from_args(args, rules_from_args(args, game_map))
    rules = rules.require_table_game("the SMP data sets", str(args.map), slip_ok=True)
    grid = Grid(game_map, args.res, rules.moves)
    folder = args.out / grid.map.name / f"res{grid.res}{rules.suffix()}"
    check_writable(folder, "--out")
    sol = solve(grid, rules=rules.table_rules, progress=not args.json)
    datasets = build_slip_datasets(sol, rules.slip, horizon) if rules.slip else build_datasets(sol)
    paths = {
        agent: save_dataset(dataset_path(args.out, grid.map.name, grid.res, agent, rules.suffix()), ds)
        for agent, ds in datasets.items()
    }
    title = f"{grid.map.name} res {grid.res}: label distribution ({rules.label()} visibility)"
    png = plot_distribution(datasets, folder / "labels.png", title)
    thesis = (thesis_sizes_for(grid.map) or {}).get(grid.res) if rules.is_default else None
    out = {
        "map": grid.map.name,
        "map_digest": grid.map.digest(),
        "res": grid.res,
        "rule": args.rule,
        "pursuer_stay": args.pursuer_stay,
        **rules.variant(),
        "sizes": {a: len(ds) for a, ds in datasets.items()},
        "thesis_sizes": None
        if thesis is None
        else dict(zip(("evader", "pursuer"), thesis, strict=True)),
        "label_counts": {a: ds.label_counts().tolist() for a, ds in datasets.items()},
        "files": {**{a: str(p) for a, p in paths.items()}, "labels_png": str(png)},
    }
    if args.json:
        print(json.dumps(out))
        return 0
    for i, (agent, ds) in enumerate(datasets.items()):
        ref = (
            ""
            if thesis is None
            else f" (thesis {thesis[i]}{', equal' if thesis[i] == len(ds) else ', DIFFERENT'})"
        )
        print(f"{agent:8s} {len(ds):8d} states{ref} -> {paths[agent]}")
    print()
    print(distribution_table(datasets))
    print(f"\nlabel distribution plot: {png}")
    return 0
