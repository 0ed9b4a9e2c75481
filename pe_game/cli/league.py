"""``pe-game league LEAGUE.toml``: every evader against every pursuer, with exact exploitability.

Writes ``OUT/report/`` whole (``report.md``, ``report.html``, ``report.json``, ``payoff.png``,
``escape.png``; :mod:`pe_game.analysis.league_report`) and keeps each pair's and each policy's
records in ``OUT/cache/`` (:mod:`pe_game.analysis.league`), so a second run, or one after a kill,
plays only what is not there yet.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from pe_game.cli.base import add_allow_python_argument, add_parser

EXAMPLES = """  pe-game league scenarios/env1/res1/league.toml         # the built-in env1 league -> runs/league/env1-res1-league
  pe-game league scenarios/env3/res1/league.toml --out runs/league-env3
  pe-game league my_league.toml --json                    # the report's JSON on stdout"""


def register(subparsers) -> None:
    p = add_parser(subparsers, "league", "every evader against every pursuer: payoff and escape tables, "
                   "exact exploitability", EXAMPLES)
    p.add_argument("league", metavar="LEAGUE.toml", help="a league file (see pe_game.analysis.league)")
    p.add_argument("--out", metavar="DIR", help="output folder (default runs/league/<league name>): "
                   "report/ and cache/")
    p.add_argument("--json", action="store_true", help="print the report's JSON instead of the text lines")
    add_allow_python_argument(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from pe_game.analysis.league import load_league, run_league
    from pe_game.analysis.league_report import write_league_report
    from pe_game.atomic import check_replaceable

    t0 = time.perf_counter()
    league = load_league(args.league, allow_python=args.allow_python)
    out = Path(args.out) if args.out else Path("runs") / "league" / league.name
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    check_replaceable(out / "report")  # before the games are played
    result = run_league(league, out / "cache", log=None if args.json else print)
    summary = write_league_report(result, out / "report")
    if args.json:
        print(json.dumps(summary))
        return 0
    for line in summary["missing"]:
        print(f"missing: {line}")
    v = summary["value"]
    print(f"{league.name}: {len(summary['evaders'])} evaders x {len(summary['pursuers'])} pursuers, "
          f"{summary['definition']['games_played']} games per pair; {result.played} pairs played, {result.cached} "
          f"from the cache; value {v['mean_time_in_view']:.2f} (escape rate {v['escape_rate']:.3f}); "
          f"{time.perf_counter() - t0:.1f} s -> {out / 'report' / 'report.md'}")
    return 0
