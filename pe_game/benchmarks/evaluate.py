"""Scenario-runner benchmark: the four thesis scenarios of env1 res 1 (292 games each, DMPs
standing in for the SMPs) and 10,000 games on env3 res 2, timed end to end (policies built,
states drawn, games played; tables loaded from the cache, as a user's second run would)."""

from __future__ import annotations

import time

from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.scenario import load_scenario, parse_overrides
from pe_game.resources import scenarios_dir

DMP = ["evader.kind=dmp", "pursuer.kind=dmp"]


def _timed(path, overrides) -> dict:
    scn = load_scenario(path, parse_overrides(overrides))
    run_scenario(scn)  # warm: solve/cache, imports
    t0 = time.perf_counter()
    result = run_scenario(scn)
    seconds = time.perf_counter() - t0
    return {"scenario": scn.name, "games": result.games, "seconds": round(seconds, 4),
            "games_per_s": round(result.games / seconds, 1), "confusion": result.confusion()}


def run(args) -> dict:
    root = scenarios_dir()
    rows = [_timed(root / f"env1/res1/{k}.toml", DMP) for k in ("evader", "pursuer", "simultaneous", "generalization")]
    total = sum(r["seconds"] for r in rows)
    big_games = 1000 if getattr(args, "quick", False) else 10_000
    big = _timed(root / "env3/res2/simultaneous.toml", [*DMP, f"games={big_games}", "initial.replace=true"])
    rows.append(big)
    return {
        "benchmark": "evaluate",
        "env1_res1_four_scenarios_s": round(total, 4),
        "target_env1_four_scenarios_s": 5.0,
        f"env3_res2_{big_games}_games_s": big["seconds"],
        "target_env3_res2_10000_games_s": 30.0,
        "rows": [{k: v for k, v in r.items() if k != "confusion"} | r["confusion"] for r in rows],
    }
