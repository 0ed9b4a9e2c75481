"""``pe-game bench NAME``: run a benchmark, print a table or JSON."""

from __future__ import annotations

import importlib
import json
from importlib.metadata import entry_points

from pe_game.cli.base import add_parser

EXAMPLES = """  pe-game bench solver
  pe-game bench solver --json > bench_solver.json
  pe-game bench solver --quick      # small maps only, seconds"""


def benchmarks() -> dict[str, str]:
    """Known benchmarks: name -> 'module:function'."""
    from pe_game.benchmarks import BENCHMARKS

    found = dict(BENCHMARKS)
    for ep in entry_points(group="pe_game.benchmarks"):
        found.setdefault(ep.name, ep.value)
    return dict(sorted(found.items()))


def register(subparsers) -> None:
    p = add_parser(subparsers, "bench", "run a benchmark (JSON with --json)", EXAMPLES)
    p.add_argument("name", metavar="NAME", help="benchmark: " + ", ".join(benchmarks()))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="a reduced run (for smoke tests)")
    p.add_argument("--out", metavar="FILE", help="also write the JSON result to FILE")
    p.set_defaults(func=run)


def run(args) -> int:
    from pe_game.atomic import write_json_atomic

    known = benchmarks()
    if args.name not in known:
        raise ValueError(f"unknown benchmark {args.name!r}: known are {', '.join(known)}")
    module, _, func = known[args.name].partition(":")
    result = getattr(importlib.import_module(module), func)(args)
    if args.out:
        write_json_atomic(args.out, result)
    if args.json:
        print(json.dumps(result))
    else:
        print(format_result(result))
    return 0


def format_result(result: dict) -> str:
    """A Markdown table of ``result['rows']`` when present, else indented JSON."""
    rows = result.get("rows")
    if not rows:
        return json.dumps(result, indent=2)
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in rows:
        lines.append("| " + " | ".join(_fmt(row.get(c)) for c in cols) + " |")
    notes = {k: v for k, v in result.items() if k != "rows"}
    if notes:
        lines.append("")
        lines.append(json.dumps(notes, indent=2))
    return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)
