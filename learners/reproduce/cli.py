"""``pe-game reproduce``: arguments and entry."""

from __future__ import annotations

from pathlib import Path

from learners.executors import add_executor_arguments, executor_from_args, run_failures


def add_arguments(parser) -> None:
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="env1 end to end with reduced budgets (default)")
    mode.add_argument("--full", action="store_true", help="every thesis map and resolution, thesis budgets")
    parser.add_argument("--maps", metavar="LIST", help="comma-separated maps to include, e.g. env1,env3")
    parser.add_argument("--out", metavar="DIR", default=None, help="output folder (default runs/reproduce-quick|full)")
    add_executor_arguments(parser)
    parser.add_argument("--force", metavar="STEP", action="append", default=[],
                        help="redo a step (or every step under a prefix, e.g. smp); repeatable")


def run(args) -> int:
    from learners.reproduce.budget import FULL, QUICK
    from learners.reproduce.plan import check_force, reproduce

    budget = FULL if args.full else QUICK
    maps = [m.strip() for m in args.maps.split(",") if m.strip()] if args.maps else None
    if maps:
        known = {m for m, _ in budget.pairs}
        unknown = [m for m in maps if m not in known]
        if unknown:
            raise ValueError(f"--maps {args.maps!r}: {unknown[0]!r} is not in the --{budget.name} plan "
                             f"(maps: {', '.join(sorted(known))})")
    executor = executor_from_args(args)
    check_force(tuple(args.force), budget, maps)
    out = Path(args.out or f"runs/reproduce-{budget.name}")
    with run_failures():
        try:
            if args.ray is not None:
                executor.start()  # a cluster that cannot be joined fails before anything is written
            # a number of local jobs stays a number (the pipeline makes and closes their processes)
            reproduce(budget, out, maps, tuple(args.force), executor if args.ray is not None else args.jobs)
        finally:
            executor.close()
    return 0
