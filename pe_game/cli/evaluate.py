"""``pe-game evaluate``: play scenario files and write reports (JSON, Markdown, PNG)."""

from __future__ import annotations

import json
from contextlib import nullcontext
from pathlib import Path

from pe_game.cli.base import add_allow_python_argument, add_parser

EXAMPLES = """  pe-game evaluate scenarios/env1/res1/dmp.toml
  pe-game evaluate scenarios/env1/res1/{evader,pursuer,simultaneous,generalization}.toml --out runs/env1-res1
  pe-game evaluate scenarios/env1/res1/evader.toml --set evader.kind=dmp --json   # DMP stands in for the SMP
  pe-game evaluate my_scenario.toml --set games=1000 --set seed=3
  pe-game evaluate scenarios/env1/res2/generalization.toml --exact-truth   # also against the exact game"""


def register(subparsers) -> None:
    p = add_parser(subparsers, "evaluate", "play scenario files and write reports", EXAMPLES)
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO.toml", help="scenario files (see pe_game.analysis.scenario)")
    p.add_argument("--out", metavar="DIR", help="report folder (default runs/evaluate/<scenario name>, or "
                   "runs/evaluate/comparison for several)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted, TOML value), e.g. evader.kind=dmp; repeatable")
    p.add_argument("--json", action="store_true", help="print the summary JSON (an object, or a list for several)")
    p.add_argument("--no-plots", dest="plots", action="store_false", help="skip PNG plots (faster)")
    p.add_argument("--exact-truth", action="store_true",
                   help="also score against the exact value of the continuous game from each start "
                   "(= --set output.exact_truth=true; beyond the thesis, slow on large maps)")
    add_allow_python_argument(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from pe_game.analysis.report import comparison_markdown
    from pe_game.analysis.scenario import load_scenario, parse_overrides
    from pe_game.atomic import (
        atomic_folder,
        check_replaceable,
        write_json_atomic,
        write_text_atomic,
    )

    overrides = parse_overrides(args.overrides)
    if args.exact_truth:
        overrides["output.exact_truth"] = True
    scenarios = [load_scenario(path, overrides, args.allow_python) for path in args.scenarios]
    names = [s.name for s in scenarios]
    if len(set(names)) != len(names):
        raise ValueError(f"scenario names repeat ({names}); give each scenario file a distinct 'name'")
    several = len(scenarios) > 1
    root = Path(args.out) if args.out else Path("runs/evaluate") / ("comparison" if several else scenarios[0].name)
    check_replaceable(root)  # before the games are played
    with atomic_folder(root) if several else nullcontext(root) as stage:
        summaries = [_evaluate(scn, stage / scn.name if several else stage, root / scn.name if several else root, args)
                     for scn in scenarios]
        if several:
            write_text_atomic(stage / "comparison.md", comparison_markdown(summaries))
            write_json_atomic(stage / "comparison.json", [_brief(s) for s in summaries])
    if several and not args.json:
        print(f"comparison of {len(summaries)} scenarios -> {root}/comparison.md")
    if args.json:
        briefs = [_brief(s) for s in summaries]
        print(json.dumps(briefs if several else briefs[0]))
    return 0


def _evaluate(scn, out_dir: Path, shown_dir: Path, args) -> dict:
    """Play one scenario, write its report folder ``out_dir`` (``shown_dir`` once in place),
    print its line; its summary."""
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.analysis.report import write_scenario_report

    result = run_scenario(scn, progress=not args.json)
    summary = write_scenario_report(result, out_dir, plots=args.plots)
    if not args.json:
        c = summary["confusion"]
        line = (f"{scn.name}: {summary['evader']} vs {summary['pursuer']}, {summary['games']} games: "
                f"X={c['X']} Y={c['Y']} Z={c['Z']} W={c['W']}, mean escape {summary['mean_escape']:.2f} "
                f"(DMPs {summary['mean_escape_dmp']:.2f}) in {result.seconds:.2f} s -> {shown_dir}/report.md")
        if "thesis" in summary:
            t = summary["thesis"]["confusion"]
            line += f"\n    thesis: X={t['X']} Y={t['Y']} Z={t['Z']} W={t['W']}"
        if "variant" in summary:
            line += f"\n    {summary['variant']['text']}"
        if "exact_truth" in summary:
            e = summary["exact_truth"]["confusion"]
            line += f"\n    against the exact value of each start: X={e['X']} Y={e['Y']} Z={e['Z']} W={e['W']}"
        print(line)
    return summary


def _brief(s: dict) -> dict:
    keys = ("scenario", "games", "confusion", "mean_escape", "mean_escape_dmp", "off_diagonal", "agreement",
            "evader", "pursuer", "horizon", "seed", "thesis", "exact_truth", "difference_histogram", "variant")
    return {k: s[k] for k in keys if k in s}
