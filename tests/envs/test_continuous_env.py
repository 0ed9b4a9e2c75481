"""The continuous-action tracking env: PettingZoo API, seed and render tests, box handling, motion."""

from __future__ import annotations

import math
import os
import warnings
from functools import partial

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test  # noqa: E402

from pe_game.continuous import ContinuousActionError  # noqa: E402
from pe_game.envs.continuous import ContinuousTrackingEnv  # noqa: E402
from pe_game.envs.continuous import env as aec_env
from pe_game.envs.parallel import EVADER, PURSUER  # noqa: E402


@pytest.fixture(autouse=True)
def _quiet_known_warnings():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="reset options \\['options'\\] ignored")
        warnings.filterwarnings("ignore", message="Agents have different")
        yield


def test_pettingzoo_api_seed_and_render():
    parallel_api_test(ContinuousTrackingEnv("env1", horizon=30), num_cycles=300)
    parallel_seed_test(partial(ContinuousTrackingEnv, map="env1", horizon=30), num_cycles=200)
    api_test(aec_env(map="env1", horizon=30), num_cycles=200)
    frames = []

    def env_fn(render_mode=None):
        return aec_env(map="env1", render_mode=render_mode, render_size=120)

    render_test(env_fn, custom_tests={"rgb_array": lambda f: frames.append(f) or True})
    assert len(frames) == 5 and all(f.shape[2] == 3 for f in frames)


def test_spaces_and_default_r_max():
    env = ContinuousTrackingEnv("env1", res=2)
    box = env.action_space(PURSUER)
    assert env.r_max == 0.5 and box.shape == (2,)
    assert np.allclose(box.high, [0.5, 2 * math.pi]) and np.allclose(box.low, 0)
    assert env.observation_space(EVADER).shape == (4,)
    assert "r_max=0.5" in repr(env)
    with pytest.raises(ValueError, match="r_max"):
        ContinuousTrackingEnv("env1", r_max=-1.0)


def test_motion_and_walls_in_the_env():
    env = ContinuousTrackingEnv("env1", horizon=10, r_max=3.0)
    env.reset(options={"state": [1.5, 3.5, 0.5, 3.5]})
    _, _, _, _, infos = env.step({EVADER: [3.0, 1.5 * math.pi]})  # down onto the obstacle's top edge
    assert abs(env.positions[0] - 2.0) <= 1e-8 and infos[EVADER]["illegal"]
    _, rewards, *_ = env.step({PURSUER: [0.25, 0.0]})  # pursuer right a quarter cell
    assert np.allclose(env.positions[2:], [0.5, 3.75]) and rewards[PURSUER] == 1.0
    assert env.time_step == 1


@pytest.mark.parametrize("action", [[1.5, 0.0], [-0.1, 0.0], [0.5, 7.0], [np.nan, 0.0], [0.5]])
def test_actions_outside_the_box_are_refused_and_change_nothing(action):
    env = ContinuousTrackingEnv("env1", horizon=10)
    env.reset(seed=3)
    before = env.state().copy()
    with pytest.raises(ContinuousActionError) as info:
        env.step({EVADER: action})
    assert "\n" not in str(info.value) and "evader_0" in str(info.value)
    with pytest.raises(ContinuousActionError):  # the idle agent's action must lie in the box too
        env.step({EVADER: [0.0, 0.0], PURSUER: action})
    assert np.array_equal(env.state(), before)


def test_single_agent_view_in_continuous_mode():
    from gymnasium.utils.env_checker import check_env

    from pe_game.envs.single_agent import SingleAgentEnv
    from pe_game.policies import PolicyContext, make_policy

    def make():
        loop = [[1, 1], [2, 1], [3, 1], [3, 2], [3, 3], [3, 4], [3, 5], [3, 6], [3, 7], [2, 7], [1, 7], [1, 6],
                [1, 5], [1, 4], [1, 3], [1, 2]]
        ctx = PolicyContext("evader", "env1", 1)
        evader = make_policy({"kind": "loop", "loop": loop}, ctx)
        return SingleAgentEnv("pursuer", evader, continuous=True, map="env1", horizon=33,
                              reset_options={"states": [[1.5, 1.5, 1.5, 2.5], [3.5, 3.5, 4.5, 3.5]]})

    check_env(make(), skip_render_check=True)
    env = make()
    obs, info = env.reset(seed=0)
    total, done = 0.0, False
    while not done:  # chase: straight at the evader, one cell a step
        d = obs[:2].astype(float) - obs[2:].astype(float)
        action = [min(1.0, float(np.hypot(*d))), float(np.mod(np.arctan2(-d[0], d[1]), 2 * math.pi))]
        obs, r, term, trunc, info = env.step(action)
        total += r
        done = term or trunc
    assert total == 33.0 and not info["opponent_illegal"]
    with pytest.raises(ValueError, match="no mask"):
        env.action_masks()
    with pytest.raises(ContinuousActionError):
        env.reset(seed=1)
        env.step([2.0, 0.0])
