"""``pe-game bench env``: throughput of the environments and the renderer.

Measured in one run, on env3 at resolution 1, one thread:

* ``parallel_time_steps_per_s`` -- :class:`~pe_game.envs.parallel.TrackingEnv` time steps (two env steps
  each) per second, random legal actions (uniform over the mask), episodes reset as they end;
* ``batched_time_steps_per_s`` -- game time steps per second of
  :class:`~pe_game.envs.batched.BatchedTrackingEnv` at batch 4096 through torchrl's
  ``step_and_maybe_reset`` (partial resets included), ``torch.set_num_threads(1)``, random
  legal actions for the moving group;
* ``ratio`` -- batched over parallel;
* ``render_fps`` -- ``rgb_array`` frames per second at 600 px (board, visibility region, trails,
  agents, text), the state changing every frame.

The action sampling is part of the timed loop in every case; for the batched env,
``batched_time_steps_per_s_without_sampling`` also leaves the sampling's time out. Rates are
wall-clock; ``*_cpu_share`` (process CPU time over wall time, 1.0 = a whole core) tells how
much a busy machine slowed them down, and ``*_per_cpu_s`` are the same counts per second of
this process's CPU time (what one free core would give, less cache and memory contention).
"""

from __future__ import annotations

import os
import time
from functools import lru_cache

import numpy as np

MAP = "env3"
HORIZON = 101
BATCH = 4096
RENDER_SIZE = 600
TARGETS = {
    "parallel_time_steps_per_s": 10_000,
    "batched_time_steps_per_s": 1_000_000,
    "ratio": 50,
    "render_fps": 200,
}


@lru_cache
def _legal_tables(n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """Per mask bit pattern: its legal actions in order (padded) and how many (at least 1)."""
    patterns = 1 << n_actions
    pick = np.zeros((patterns, n_actions), dtype=np.int64)
    count = np.ones(patterns)
    for pattern in range(patterns):
        legal = [a for a in range(n_actions) if pattern >> a & 1]
        pick[pattern, : len(legal)] = legal
        count[pattern] = max(1, len(legal))
    return pick, count


def random_legal(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Uniform random legal actions for a ``(N, A)`` bool mask, ``A <= 9`` (a row without a legal
    action gets 0): the row's bit pattern indexes its list of legal actions."""
    n, a = mask.shape
    pick, count = _legal_tables(a)
    if a <= 8:
        bits = mask.astype(np.uint8, copy=False) @ (1 << np.arange(a, dtype=np.uint8))
    else:
        bits = mask.astype(np.uint16) @ (1 << np.arange(a, dtype=np.uint16))
    bits = bits.astype(np.int64)
    choice = (rng.random(n) * np.take(count, bits)).astype(np.int64)
    return np.take(pick.reshape(-1), bits * a + choice)


def bench_parallel(seconds: float, game_map=MAP, rules=None) -> dict:
    """Time steps per second of the ParallelEnv with random legal actions (``rules``: a
    :class:`~pe_game.rules.Rules`, default the default game)."""
    from pe_game.envs.parallel import EVADER, PURSUER, TrackingEnv

    env = TrackingEnv(map=game_map, horizon=HORIZON, rules=rules)
    rng = np.random.default_rng(0)
    u = rng.random(1 << 16).tolist()
    obs, infos = env.reset(seed=0)
    k = env_steps = time_steps = episodes = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while True:
        for _ in range(500):
            mover = PURSUER if infos[EVADER]["phase"] else EVADER
            legal = [i for i, ok in enumerate(obs[mover]["action_mask"].tolist()) if ok]
            action = legal[int(u[k] * len(legal))]
            k = (k + 1) & 0xFFFF
            obs, _, _, _, infos = env.step({mover: action})
            env_steps += 1
            time_steps += mover == PURSUER
            if not env.agents:
                episodes += 1
                obs, infos = env.reset()
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    return {
        "parallel_time_steps_per_s": time_steps / elapsed,
        "parallel_cpu_share": (time.process_time() - c0) / elapsed,
        "parallel_time_steps_per_cpu_s": time_steps / (time.process_time() - c0),
        "parallel_env_steps_per_s": env_steps / elapsed,
        "parallel_episodes": episodes,
    }


def bench_batched(seconds: float, batch: int = BATCH, game_map=MAP, rules=None) -> dict:
    """Game time steps per second of the batched torchrl env (``step_and_maybe_reset``)."""
    import torch

    from pe_game.envs.batched import BatchedTrackingEnv

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = BatchedTrackingEnv(game_map, num_envs=batch, horizon=HORIZON, seed=0, rules=rules)
        rng = np.random.default_rng(0)
        td = env.reset()
        idle = {
            "evader": torch.zeros(batch, 1, dtype=torch.int64),
            "pursuer": torch.zeros(batch, 1, dtype=torch.int64),
        }
        env_steps = episodes = 0
        sampling = 0.0
        t0, c0 = time.perf_counter(), time.process_time()
        while True:
            for _ in range(20):
                ts = time.perf_counter()
                group = "evader" if int(td["phase"][0, 0]) == 0 else "pursuer"
                other = "pursuer" if group == "evader" else "evader"
                mask = td.get((group, "action_mask"))[:, 0, :].numpy()
                td.set((group, "action"), torch.from_numpy(random_legal(mask, rng))[:, None])
                td.set((other, "action"), idle[other])
                sampling += time.perf_counter() - ts
                out, td = env.step_and_maybe_reset(td)
                env_steps += 1
                if group == "pursuer":
                    episodes += int(out.get(("next", "done")).sum())
            elapsed = time.perf_counter() - t0
            if elapsed >= seconds:
                break
    finally:
        torch.set_num_threads(threads)
    cpu = time.process_time() - c0
    return {
        "batched_time_steps_per_s": env_steps * batch / 2 / elapsed,
        "batched_cpu_share": cpu / elapsed,
        "batched_time_steps_per_cpu_s": env_steps * batch / 2 / cpu,
        "batched_env_steps_per_s": env_steps / elapsed,
        "batched_time_steps_per_s_without_sampling": env_steps * batch / 2 / (elapsed - sampling),
        "batched_episodes": episodes,
        "batch": batch,
    }


def bench_render(seconds: float) -> dict:
    """``rgb_array`` frames per second at 600 px, along a random game."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    from pe_game.envs.parallel import EVADER, PURSUER, TrackingEnv

    env = TrackingEnv(map=MAP, horizon=HORIZON, render_mode="rgb_array", render_size=RENDER_SIZE)
    rng = np.random.default_rng(1)
    obs, infos = env.reset(seed=1)
    frame = env.render()  # builds the background and loads E once
    frames = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while True:
        for _ in range(20):
            mover = PURSUER if infos[EVADER]["phase"] else EVADER
            legal = np.flatnonzero(obs[mover]["action_mask"])
            obs, _, _, _, infos = env.step({mover: int(rng.choice(legal))})
            if not env.agents:
                obs, infos = env.reset()
            frame = env.render()
            frames += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    env.close()
    cpu = time.process_time() - c0
    return {
        "render_fps": frames / elapsed,
        "render_cpu_share": cpu / elapsed,
        "render_frames_per_cpu_s": frames / cpu,
        "render_shape": list(frame.shape),
    }


def run(args) -> dict:
    """Run the three measurements (``args.quick``: shorter) and compare with the targets."""
    seconds = 0.5 if getattr(args, "quick", False) else 3.0
    out: dict = {"map": MAP, "horizon": HORIZON, "seconds_per_measurement": seconds}
    if hasattr(os, "getloadavg"):  # context: the rates fall on a machine busy with other work
        out["load_average_1min_before"] = round(os.getloadavg()[0], 2)
    out.update(bench_parallel(seconds))
    out.update(bench_batched(seconds))
    out["ratio"] = out["batched_time_steps_per_s"] / out["parallel_time_steps_per_s"]
    out.update(bench_render(seconds))
    out["targets"] = dict(TARGETS)
    out["meets_targets"] = {k: bool(out[k] >= v) for k, v in TARGETS.items()}
    for k, v in out.items():
        if isinstance(v, float):
            out[k] = round(v, 2 if k.endswith("_share") else 1)
    return out
