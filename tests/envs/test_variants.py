"""The environments under game variants (8 moves, sight range): PettingZoo API, seed and render
tests, Gymnasium and torchrl checkers, action spaces that follow the rules, DMP play equal to E."""

from __future__ import annotations

import os
import warnings
from functools import partial

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from pe_game.envs.batched import BatchedTrackingEnv  # noqa: E402
from pe_game.envs.parallel import EVADER, PURSUER, Phase, TrackingEnv  # noqa: E402
from pe_game.envs.parallel import env as aec_env  # noqa: E402
from pe_game.envs.single_agent import SingleAgentEnv  # noqa: E402
from pe_game.game import Game  # noqa: E402
from pe_game.policies import PolicyContext, make_policy  # noqa: E402
from pe_game.rules import Rules  # noqa: E402
from pe_game.solver import INF  # noqa: E402
from pe_game.states import cell_state_pool  # noqa: E402

VARIANTS = {"moves8": Rules(moves=8), "range3": Rules(sight_range=3), "both": Rules(moves=8, sight_range=2.5)}


@pytest.fixture(autouse=True)
def _quiet_known_warnings():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="reset options \\['options'\\] ignored")
        warnings.filterwarnings("ignore", message="Agents have different")
        yield


@pytest.mark.parametrize("key", VARIANTS)
def test_pettingzoo_api_seed_and_render(key):
    rules = VARIANTS[key]
    parallel_api_test(TrackingEnv(map="env1", horizon=30, rules=rules), num_cycles=300)
    parallel_seed_test(partial(TrackingEnv, map="env1", horizon=30, rules=rules), num_cycles=200)
    parallel_seed_test(partial(TrackingEnv, map="env1", res=2, rules=rules, reset_options={"init": "perturbed"}))
    api_test(aec_env(map="env1", horizon=30, rules=rules), num_cycles=200)
    frames = []

    def env_fn(render_mode=None):
        return aec_env(map="env1", render_mode=render_mode, render_size=120, rules=rules)

    render_test(env_fn, custom_tests={"rgb_array": lambda f: frames.append(f) or True})
    assert len(frames) == 5 and all(f.shape[2] == 3 for f in frames)


def test_action_spaces_follow_the_rules():
    env = TrackingEnv(map="env1", rules=Rules(moves=8))
    assert env.action_space(EVADER).n == 8 and env.action_space(PURSUER).n == 9
    obs, _ = env.reset(seed=0)
    assert obs[EVADER]["action_mask"].shape == (8,) and obs[PURSUER]["action_mask"].shape == (9,)
    assert "moves=8" in repr(env)
    with pytest.raises(ValueError, match="out of range"):
        env.step({EVADER: 8})
    default = TrackingEnv(map="env1")
    assert default.action_space(EVADER).n == 4 and default.action_space(PURSUER).n == 5
    with pytest.raises(ValueError, match="the Game given plays"):
        TrackingEnv(map=Game("env1"), rules=Rules(moves=8))
    batched = BatchedTrackingEnv("env1", num_envs=4, rules=Rules(moves=8), seed=0)
    assert batched.action_spec[("evader", "action")].space.n == 8
    assert batched.action_spec[("pursuer", "action")].space.n == 9


@pytest.mark.parametrize("key", ["moves8", "range3"])
def test_single_agent_and_batched_checkers(key):
    rules = VARIANTS[key]
    game = Game("env1", rules=rules)
    opponent = make_policy("dmp", PolicyContext("pursuer", game.map, 1, game=game))
    check_env(SingleAgentEnv("evader", opponent, map=game, horizon=20), skip_render_check=True)
    check_env_specs(BatchedTrackingEnv(game, num_envs=6, horizon=10, seed=0), seed=0)


@pytest.mark.parametrize("key", VARIANTS)
def test_dmp_through_the_env_escapes_after_E(key):
    """Theorem 1 through the ParallelEnv, on a sample of visible cell states."""
    game = Game("env1", rules=VARIANTS[key])
    sol = game.solution
    ev, pu = (make_policy("dmp", PolicyContext(a, game.map, 1, game=game)) for a in ("evader", "pursuer"))
    env = TrackingEnv(map=game, horizon=sol.max_finite + 3)
    pool = cell_state_pool(game)
    pool = pool[np.random.default_rng(0).choice(len(pool), 60, replace=False)]
    for ce, cp in pool:
        state = [*game.grid.centres[ce], *game.grid.centres[cp]]
        obs, _ = env.reset(options={"state": state})
        while env.agents:
            mover, policy = (EVADER, ev) if env.phase == Phase.EVADER else (PURSUER, pu)
            a = int(policy.act(obs[mover]["observation"][None], obs[mover]["action_mask"][None])[0])
            obs, _, terms, _, _ = env.step({mover: a})
        E = sol.E[ce, cp]
        assert (env.time_step == E and terms[PURSUER]) if E != INF else env.time_step == env.horizon


def test_renderer_draws_the_bounded_region_and_names_the_rules():
    from pe_game.render import Renderer
    from tests.render.test_render import check_region

    game = Game("env3", rules=Rules(moves=8, sight_range=3))
    r = Renderer(game, size=300)
    assert r.title.endswith("(thesis m8 R3)")
    pool = cell_state_pool(game)
    ce, cp = pool[np.random.default_rng(1).choice(len(pool))]
    state = np.array([*game.grid.centres[ce], *game.grid.centres[cp]])
    seen = game.visible_table[:, cp]
    assert seen.sum() < Game("env3").visible_table[:, cp].sum()  # the range hides part of the view
    check_region(r.draw(state, time_step=1), r, game, state, seen)
