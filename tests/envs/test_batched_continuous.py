"""The batched continuous env equals the single continuous env game for game, step for step."""

from __future__ import annotations

import numpy as np
import pytest

from pe_game.continuous import TWO_PI, ContinuousActionError
from pe_game.envs.batched_continuous import BatchedContinuousEnv
from pe_game.envs.continuous import ContinuousTrackingEnv
from pe_game.envs.parallel import EVADER, PURSUER
from pe_game.rules import Rules

N = 6


def _actions(rng: np.random.Generator, r_max: float) -> np.ndarray:
    """Random box actions, with the box's corners (stay, the longest step, phi = 2 pi) among them."""
    a = np.stack([rng.random(N) * r_max, rng.random(N) * TWO_PI], axis=1)
    a[0] = (0.0, 1.0)
    a[1] = (r_max, np.float32(TWO_PI))
    return a


@pytest.mark.parametrize(("res", "r_max"), [(1, None), (2, 1.5)])
def test_batched_equals_single_step_for_step(res, r_max):
    """Same starts (the single envs' seeded resets, perturbed off the centres), same actions:
    the same exact positions, rewards, ends and wall stops; ended games restart between time
    steps from the single env's next seeded reset."""
    opts = {"init": "perturbed", "sd": 0.2}
    singles = [ContinuousTrackingEnv("env1", res, horizon=9, r_max=r_max, reset_options=opts) for _ in range(N)]
    starts = np.array([env.reset(seed=i) and env.positions for i, env in enumerate(singles)])
    batch = BatchedContinuousEnv("env1", res, num_envs=N, horizon=9, r_max=r_max)
    batch.reset(states=starts)
    rng = np.random.default_rng(0)
    restarts = shorts = 0
    for phase in range(60):
        a = _actions(rng, batch.r_max)
        obs, reward, term, trunc = batch.step(a)
        for i, env in enumerate(singles):
            if not env.agents:
                continue
            mover = PURSUER if phase % 2 else EVADER
            o, rew, te, tr, info = env.step({mover: a[i]})
            assert np.array_equal(batch.positions[i], env.positions)
            assert np.array_equal(obs[i], o[PURSUER])
            assert (reward[i], term[i], trunc[i]) == (rew[PURSUER], te[PURSUER], tr[PURSUER])
            assert batch.stopped_short[i] == info[mover]["illegal"]
            shorts += int(info[mover]["illegal"])
        if phase % 2:
            ended = np.array([not env.agents for env in singles])
            assert np.array_equal(ended, batch.done)
            if ended.any():
                new = np.array([singles[i].reset(seed=int(100 + phase * N + i)) and singles[i].positions
                                for i in np.flatnonzero(ended)])
                batch.reset(ended, new)
                restarts += int(ended.sum())
    assert restarts > 0 and shorts > 0  # both paths were taken


def test_ended_games_stay_put_and_draws_are_seeded():
    env = BatchedContinuousEnv("env1", num_envs=50, horizon=2, seed=3)
    first = env.reset()
    assert np.array_equal(first, BatchedContinuousEnv("env1", num_envs=50, horizon=2, seed=3).reset())
    stay = np.zeros((50, 2))
    for _ in range(4):
        env.step(stay)
    _, reward, term, trunc = env.step(stay)  # a fifth phase: every game is over and stays put
    assert env.done.all() and trunc.all() and not term.any() and not reward.any()
    assert np.array_equal(env.positions.astype(np.float32), first) and (env.time_steps == 2).all()


def test_bad_input_is_one_line_and_changes_nothing():
    env = BatchedContinuousEnv("env1", num_envs=3)
    with pytest.raises(ValueError, match="call reset"):
        env.step(np.zeros((3, 2)))
    env.reset()
    before = env.positions
    for bad in ([[0, 0], [0, 0], [1.5, 0]], [[0, 0], [0, 0], [0, 7]], [[0, 0], [np.nan, 0], [0, 0]], np.zeros((2, 2))):
        with pytest.raises(ContinuousActionError, match="^actions for 'evader'") as info:
            env.step(bad)
        assert "\n" not in str(info.value)
    assert np.array_equal(env.positions, before) and env.phase == 0
    env.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="partial reset"):
        env.reset(np.array([True, False, False]))
    with pytest.raises(ValueError, match="slip"):
        BatchedContinuousEnv("env1", rules=Rules(slip=0.1))


def test_bench_continuous_quick(capsys):
    import json

    from pe_game.cli import main

    assert main(["bench", "continuous", "--quick", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["batched_time_steps_per_s"] > 0 and out["single_time_steps_per_s"] > 0
    assert out["discrete_time_steps_per_s"] > 0 and out["batch"] == 1024
