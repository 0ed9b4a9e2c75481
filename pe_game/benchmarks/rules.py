"""``pe-game bench rules``: each game variant against the default rules, on the same map, in one run.

For each rule set of :data:`VARIANTS` (the default first) and each (map, resolution) of
:data:`CASES`: the solver's time from scratch (visibility table + ``E``, no cache, least of
:data:`REPEATS` interleaved runs, wall and process CPU) and its ratio to the default's CPU time
(the target is at most :data:`SOLVER_TARGET`);
then, on :data:`ENV_MAP` at resolution 1, the ParallelEnv's and the batched env's time steps per
second with random legal actions (:mod:`pe_game.benchmarks.env`), and their ratio to the default.
Random play escapes sooner under a sight range, so the ParallelEnv resets more often (a reset
draws a state, about as costly as a few steps): ``parallel_episodes`` (episodes in the
measurement) shows it.
``rows`` holds the solver's rows, ``env_rows`` the environments'. Rates are wall-clock on
whatever the machine is doing; ``load_average_1min_before`` says how busy it was.
"""

from __future__ import annotations

import os
import time

from pe_game.benchmarks.env import bench_batched, bench_parallel
from pe_game.grid import Grid
from pe_game.rules import Rules
from pe_game.solver import escape_table, pursuer_replies
from pe_game.visibility import visibility_table

VARIANTS = {
    "default": Rules(),
    "moves8": Rules(moves=8),
    "range3": Rules(sight_range=3),
    "moves8+range3": Rules(moves=8, sight_range=3),
}
CASES = [("env1", 2), ("env2", 2), ("env3", 1), ("env3", 2), ("env4", 2)]
QUICK_CASES = [("env1", 1)]
ENV_MAP = "env3"
REPEATS = 5
SOLVER_TARGET = 2.0


def solver_seconds(map_name: str, res: int, rules: Rules) -> dict:
    """Seconds (wall and process CPU) of the visibility table and of ``E``, from scratch."""
    grid = Grid(map_name, res, rules.moves)
    replies = pursuer_replies(grid, rules.pursuer_stay)
    w0, c0 = time.perf_counter(), time.process_time()
    vt = visibility_table(grid, rules.rule, rules.sight_range)
    w1, c1 = time.perf_counter(), time.process_time()
    escape_table(vt.visible, grid, replies)
    w2, c2 = time.perf_counter(), time.process_time()
    return {"visibility_s": w1 - w0, "solve_s": w2 - w1, "total_s": w2 - w0,
            "visibility_cpu_s": c1 - c0, "solve_cpu_s": c2 - c1, "total_cpu_s": c2 - c0}


def solver_rows(cases, repeats: int = REPEATS) -> list[dict]:
    """One row per (map, res, variant): the least seconds of ``repeats`` runs, the variants
    interleaved (so a busy machine slows them alike), and the ratios to the default's process
    CPU seconds (less sensitive to other work on the machine than wall time)."""
    rows = []
    for map_name, res in cases:
        best: dict[str, dict] = {}
        for _ in range(repeats):
            for name, rules in VARIANTS.items():
                t = solver_seconds(map_name, res, rules)
                best[name] = {k: min(v, best.get(name, t)[k]) for k, v in t.items()}
        base = best["default"]
        for name, t in best.items():
            rows.append({
                "map": map_name, "res": res, "variant": name,
                **{k: round(v, 4) for k, v in t.items()},
                "total_cpu_vs_default": round(t["total_cpu_s"] / base["total_cpu_s"], 2),
                "solve_cpu_vs_default": round(t["solve_cpu_s"] / base["solve_cpu_s"], 2),
            })
    return rows


def env_rows(seconds: float, batch: int) -> list[dict]:
    """ParallelEnv and batched-env time steps per second per variant, and ratios to the default."""
    rows = []
    base = None
    for name, rules in VARIANTS.items():
        p = bench_parallel(seconds, ENV_MAP, rules)
        par = p["parallel_time_steps_per_s"]
        bat = bench_batched(seconds, batch, ENV_MAP, rules)["batched_time_steps_per_s"]
        base = base or (par, bat)
        rows.append({
            "map": ENV_MAP, "res": 1, "variant": name,
            "parallel_time_steps_per_s": round(par), "batched_time_steps_per_s": round(bat),
            "parallel_vs_default": round(par / base[0], 2), "batched_vs_default": round(bat / base[1], 2),
            "parallel_episodes": p["parallel_episodes"],
        })
    return rows


def run(args) -> dict:
    quick = getattr(args, "quick", False)
    out: dict = {"benchmark": "rules"}
    if hasattr(os, "getloadavg"):
        out["load_average_1min_before"] = round(os.getloadavg()[0], 2)
    solver_seconds("env1", 1, Rules())  # first-call imports and allocations out of the timings
    solver = solver_rows(QUICK_CASES, 1) if quick else solver_rows(CASES)
    envs = env_rows(0.05 if quick else 2.0, 64 if quick else 4096)
    worst = max(r["total_cpu_vs_default"] for r in solver)
    out.update(
        solver_target=SOLVER_TARGET,
        solver_worst_ratio=worst,
        solver_meets_target=bool(worst <= SOLVER_TARGET),
        rows=solver,
        env_rows=envs,
    )
    return out
