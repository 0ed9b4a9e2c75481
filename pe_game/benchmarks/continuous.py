"""``pe-game bench continuous``: throughput of the continuous-action envs beside the default one.

Measured in one run, on env3 at resolution 1, one thread, random actions in every case (their
drawing is part of the timed loop), episodes restarted as they end:

* ``single_time_steps_per_s`` -- :class:`~pe_game.envs.continuous.ContinuousTrackingEnv` time
  steps (two env steps each) per second, actions ``(r, phi)`` uniform in the box;
* ``batched_time_steps_per_s`` -- game time steps per second of
  :class:`~pe_game.envs.batched_continuous.BatchedContinuousEnv` at batch :data:`BATCH`, the
  same actions, ended games restarted by a partial reset after each time step;
* ``discrete_time_steps_per_s`` -- the default :class:`~pe_game.envs.parallel.TrackingEnv`
  with random legal actions (the loop of ``pe-game bench env``);
* ``ratio`` -- batched over single.

Rates are wall-clock; ``*_per_cpu_s`` are the same counts per second of this process's CPU time
(what one free core would give).
"""

from __future__ import annotations

import os
import time

import numpy as np

from pe_game.continuous import TWO_PI

MAP = "env3"
HORIZON = 101
BATCH = 1024


def _rates(name: str, time_steps: int, elapsed: float, cpu: float) -> dict:
    return {f"{name}_time_steps_per_s": time_steps / elapsed, f"{name}_time_steps_per_cpu_s": time_steps / cpu}


def bench_single(seconds: float) -> dict:
    """Time steps per second of the single continuous env."""
    from pe_game.envs.continuous import ContinuousTrackingEnv
    from pe_game.envs.parallel import EVADER, PURSUER

    env = ContinuousTrackingEnv(MAP, horizon=HORIZON)
    rng = np.random.default_rng(0)
    u = (rng.random((1 << 14, 2)) * [env.r_max, TWO_PI]).tolist()
    _, infos = env.reset(seed=0)
    k = time_steps = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while (elapsed := time.perf_counter() - t0) < seconds:
        for _ in range(200):
            mover = PURSUER if infos[EVADER]["phase"] else EVADER
            _, _, _, _, infos = env.step({mover: u[k]})
            k = (k + 1) & 0x3FFF
            time_steps += mover == PURSUER
            if not env.agents:
                _, infos = env.reset()
    return _rates("single", time_steps, elapsed, time.process_time() - c0)


def bench_batched(seconds: float, batch: int = BATCH) -> dict:
    """Game time steps per second of the batched continuous env."""
    from pe_game.envs.batched_continuous import BatchedContinuousEnv

    env = BatchedContinuousEnv(MAP, num_envs=batch, horizon=HORIZON, seed=0)
    rng = np.random.default_rng(0)
    scale = np.array([env.r_max, TWO_PI])
    env.reset()
    steps = episodes = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while (elapsed := time.perf_counter() - t0) < seconds:
        for _ in range(10):
            env.step(rng.random((batch, 2)) * scale)
            _, _, term, trunc = env.step(rng.random((batch, 2)) * scale)
            steps += 1
            ended = term | trunc
            if ended.any():
                episodes += int(ended.sum())
                env.reset(ended)
    out = _rates("batched", steps * batch, elapsed, time.process_time() - c0)
    return {**out, "batched_episodes": episodes, "batch": batch}


def run(args) -> dict:
    """The three measurements (``args.quick``: shorter), in one run."""
    from pe_game.benchmarks.env import bench_parallel

    seconds = 0.5 if getattr(args, "quick", False) else 3.0
    out: dict = {"map": MAP, "horizon": HORIZON, "seconds_per_measurement": seconds}
    if hasattr(os, "getloadavg"):  # context: the rates fall on a machine busy with other work
        out["load_average_1min_before"] = round(os.getloadavg()[0], 2)
    out.update(bench_single(seconds))
    out.update(bench_batched(seconds))
    discrete = bench_parallel(seconds)
    out["discrete_time_steps_per_s"] = discrete["parallel_time_steps_per_s"]
    out["discrete_time_steps_per_cpu_s"] = discrete["parallel_time_steps_per_cpu_s"]
    out["ratio"] = out["batched_time_steps_per_s"] / out["single_time_steps_per_s"]
    for k, v in out.items():
        if isinstance(v, float):
            out[k] = round(v, 1)
    return out
