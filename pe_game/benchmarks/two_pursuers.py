"""``pe-game bench two-pursuers``: the exact two-pursuer solver and env against the single-pursuer
ones, in one run.

Per built-in map at resolution 1 (no cache: visibility and ``E`` recomputed):

* ``single_s`` -- visibility + ``E`` of the single-pursuer game (:func:`pe_game.solver.solve`);
* ``two_s`` -- ``E2`` on ``n^3`` states from that visibility (:func:`pe_game.two_pursuers.solve_two`,
  wall time of an untraced run), ``two_peak_MB`` -- the peak of memory traced (tracemalloc) by a
  second run, ``levels`` and ``max_finite``;
* the infinite region the second pursuer adds (:func:`pe_game.two_pursuers.added_region`).

``maxrss_MB`` is the process' peak resident memory at the end (``resource.getrusage``, Linux
KiB), everything included. Env throughput on env3 (horizon 101, random legal actions, episodes
reset as they end): :class:`~pe_game.envs.parallel.TrackingEnv` by
:func:`pe_game.benchmarks.env.bench_parallel` and :class:`~pe_game.envs.two_pursuers.TwoPursuerEnv`
by the same loop, and :class:`~pe_game.envs.batched_two.BatchedTwoPursuerEnv` at batch 4096
(``two_batched_*``; ``two_batched_over_single`` = batched over single two-pursuer rate, same
run), time steps per second of wall time and per CPU second.
"""

from __future__ import annotations

import os
import time
import tracemalloc

import numpy as np

from pe_game.benchmarks.env import BATCH, HORIZON, MAP, bench_parallel, random_legal
from pe_game.envs.two_pursuers import EVADER, PURSUERS
from pe_game.grid import Grid
from pe_game.solver import solve
from pe_game.two_pursuers import added_region, solve_two

FULL = ("env1", "env2", "env3", "env4")
QUICK = ("env1", "env2")
#: The stated target for env3 at resolution 1 (seconds, bytes).
TARGET_SECONDS, TARGET_BYTES = 60.0, 4 << 30


def measure(map_name: str, res: int = 1) -> dict:
    """One row: single-pursuer solve, ``E2`` solve, its traced peak, and the added region."""
    grid = Grid(map_name, res)
    t0 = time.perf_counter()
    single = solve(grid, cache=False)
    t_single = time.perf_counter() - t0
    two = solve_two(grid, single=single)
    tracemalloc.start()
    solve_two(grid, single=single)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    row = {
        "map": map_name, "res": res, "free_cells": grid.n, "states": grid.n**3,
        "single_s": round(t_single, 4), "two_s": round(two.solve_seconds, 3),
        "two_peak_MB": round(peak / 2**20, 1), "levels": two.levels,
        "max_finite": two.summary()["max_finite"],
    }
    region = added_region(two)
    row.update({k: region[k] for k in (
        "single_infinite_share", "two_infinite_share", "added_share", "added_of_lost",
        "cell_held_share_one", "cell_held_share_two",
    )})
    return row


def bench_two(seconds: float) -> dict:
    """Time steps per second of :class:`TwoPursuerEnv` with random legal actions (the loop of
    :func:`~pe_game.benchmarks.env.bench_parallel`, both pursuers drawn in the pursuer phase)."""
    from pe_game.envs.two_pursuers import TwoPursuerEnv

    env = TwoPursuerEnv(map=MAP, horizon=HORIZON)
    rng = np.random.default_rng(0)
    u = rng.random(1 << 16).tolist()
    obs, infos = env.reset(seed=0)
    k = time_steps = episodes = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while True:
        for _ in range(500):
            movers = PURSUERS if infos[EVADER]["phase"] else (EVADER,)
            actions = {}
            for agent in movers:
                legal = [i for i, ok in enumerate(obs[agent]["action_mask"].tolist()) if ok]
                actions[agent] = legal[int(u[k] * len(legal))]
                k = (k + 1) & 0xFFFF
            obs, _, _, _, infos = env.step(actions)
            time_steps += movers == PURSUERS
            if not env.agents:
                episodes += 1
                obs, infos = env.reset()
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    cpu = time.process_time() - c0
    return {
        "two_time_steps_per_s": time_steps / elapsed,
        "two_cpu_share": cpu / elapsed,
        "two_time_steps_per_cpu_s": time_steps / cpu,
        "two_episodes": episodes,
    }


def bench_two_batched(seconds: float, batch: int = BATCH) -> dict:
    """Game time steps per second of :class:`~pe_game.envs.batched_two.BatchedTwoPursuerEnv` at
    batch ``batch`` with random legal actions (:func:`~pe_game.benchmarks.env.random_legal`, in
    the timed loop), games that end restarted between time steps (drawn starts)."""
    from pe_game.envs.batched_two import BatchedTwoPursuerEnv

    env = BatchedTwoPursuerEnv(MAP, num_envs=batch, horizon=HORIZON, seed=0)
    rng = np.random.default_rng(0)
    obs = env.reset()
    env_steps = episodes = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while True:
        for _ in range(20):
            movers = (EVADER,) if env.phase == 0 else PURSUERS
            obs, _, term, trunc = env.step({a: random_legal(obs["action_mask"][a], rng) for a in movers})
            env_steps += 1
            if env.phase == 0:
                ended = term | trunc
                if ended.any():
                    episodes += int(ended.sum())
                    obs = env.reset_games(ended)
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    cpu = time.process_time() - c0
    return {
        "two_batched_time_steps_per_s": env_steps * batch / 2 / elapsed,
        "two_batched_cpu_share": cpu / elapsed,
        "two_batched_time_steps_per_cpu_s": env_steps * batch / 2 / cpu,
        "two_batched_episodes": episodes,
    }


def run(args) -> dict:
    """Solver rows for the maps (``args.quick``: env1 and env2, shorter env runs), env rates."""
    import resource

    quick = getattr(args, "quick", False)
    out: dict = {"benchmark": "two-pursuers"}
    if hasattr(os, "getloadavg"):
        out["load_average_1min_before"] = round(os.getloadavg()[0], 2)
    solve_two("env1", single=solve("env1", cache=False))  # first-call imports and allocations out of the timings
    rows = [measure(m) for m in (QUICK if quick else FULL)]
    out["rows"] = rows
    out["maxrss_MB"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    seconds = 0.5 if quick else 3.0
    env = {**bench_parallel(seconds), **bench_two(seconds), **bench_two_batched(seconds)}
    env["two_over_single"] = env["two_time_steps_per_s"] / env["parallel_time_steps_per_s"]
    env["two_batched_over_single"] = env["two_batched_time_steps_per_s"] / env["two_time_steps_per_s"]
    out["env"] = {k: round(v, 3 if k.endswith(("_share", "_single")) else 1) if isinstance(v, float) else v
                  for k, v in env.items()}
    env3 = next((r for r in rows if r["map"] == "env3"), None)
    if env3 is not None:
        out["meets_target_env3"] = bool(env3["two_s"] < TARGET_SECONDS and out["maxrss_MB"] * 2**20 < TARGET_BYTES)
    out["note"] = ("two_s: E2 alone from the single game's visibility; single_s: visibility + E; "
                   "env rates on env3, horizon 101")
    return out
