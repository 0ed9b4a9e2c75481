"""The two-pursuer ParallelEnv: PettingZoo's checkers, the ordered step, DMP play equals E2, bad input."""

from __future__ import annotations

import warnings
from functools import partial

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test

from pe_game.envs.parallel import Phase
from pe_game.envs.two_pursuers import EVADER, PURSUERS, TwoPursuerEnv
from pe_game.envs.two_pursuers import env as aec_env
from pe_game.maps import builtin_map_names
from pe_game.solver import INF
from pe_game.two_pursuers import evader_dmp_two, pursuers_dmp_two

MAPS = builtin_map_names()
P0, P1 = PURSUERS
#: env1: evader bottom left, pursuer_0 beside it, pursuer_1 far right; E2 infinite.
START = [4.5, 0.5, 4.5, 1.5, 0.5, 9.5]


@pytest.fixture(autouse=True)
def _quiet_known_warnings():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="reset options \\['options'\\] ignored")
        warnings.filterwarnings("ignore", message="Agents have different")
        yield


@pytest.mark.parametrize("name", MAPS)
def test_pettingzoo_parallel_api_and_seed(name):
    parallel_api_test(TwoPursuerEnv(map=name, horizon=40), num_cycles=1000)
    parallel_seed_test(partial(TwoPursuerEnv, map=name, horizon=40), num_cycles=500)


def test_aec_api_and_render_headless():
    api_test(aec_env(map="env1", horizon=40), num_cycles=300)

    def env_fn(render_mode=None):
        return aec_env(map="env1", render_mode=render_mode, render_size=200)

    frames = []
    render_test(env_fn, custom_tests={"rgb_array": lambda f: frames.append(f) or True})
    assert len(frames) == 5 and all(f.shape == (128, 200, 3) and f.mean() > 0 for f in frames)


def test_render_shows_both_pursuers_and_the_union_region():
    env = TwoPursuerEnv(map="env1", render_mode="rgb_array", render_size=200)
    env.reset(options={"state": START})
    frame = env.render()
    px = 20  # pixels per cell: 200 // 10
    bar = 28

    def pixel(y, x):
        return frame[bar + int(y * px), int(x * px)].tolist()

    assert pixel(4.5, 1.5) == [30, 60, 220] and pixel(0.5, 9.5) == [255, 255, 255]  # diamond; white centre
    assert pixel(4.5, 0.5) == [220, 30, 30]  # evader
    vis = env.game.visible_table
    region = env._renderer.visible_cells(env.positions[2:6])
    assert np.array_equal(region, vis[:, env._cells[1]] | vis[:, env._cells[2]])
    env.close()


def test_ordered_step_pursuers_see_the_new_evader_cell():
    env = TwoPursuerEnv(map="env1")
    obs, infos = env.reset(options={"state": START})
    assert infos[EVADER]["phase"] == Phase.EVADER
    assert obs[P0]["action_mask"].tolist() == [1, 0, 0, 0, 0]  # idle: only action 0
    obs, rewards, terms, _, infos = env.step({EVADER: 1})  # up
    assert obs[P0]["observation"].tolist()[:2] == [3.5, 0.5] == obs[P1]["observation"].tolist()[:2]
    assert infos[P1]["phase"] == Phase.PURSUER and rewards == dict.fromkeys(env.possible_agents, 0.0)
    assert obs[EVADER]["action_mask"].tolist() == [1, 0, 0, 0]
    with pytest.raises(ValueError, match="no action for 'pursuer_1'"):
        env.step({P0: 0})
    obs, rewards, terms, _, infos = env.step({P0: 2, P1: 3})  # up, left
    assert env.positions.tolist() == [3.5, 0.5, 3.5, 1.5, 0.5, 8.5]
    assert rewards == {EVADER: -1.0, P0: 1.0, P1: 1.0} and not any(terms.values())
    assert env.state().tolist() == [3.5, 0.5, 3.5, 1.5, 0.5, 8.5, 0.0, 1.0]


@pytest.mark.parametrize("name", ["env1", "env2"])
def test_dmp_through_env_escapes_after_E2(name):
    """The env's rules equal the solved game: DMPs played through env steps escape after E2."""
    env = TwoPursuerEnv(map=name, horizon=60)
    sol = env.solution
    rng = np.random.default_rng(0)
    E = sol.E
    finite = np.argwhere((E > 0) & (E < INF))
    picks = finite[rng.choice(len(finite), 25, replace=False)]
    for e, p0, p1 in picks:
        env.reset(options={"state": sol.grid.centres[[e, p0, p1]].reshape(6).tolist()})
        steps = 0
        while env.agents:
            c = env._cells
            a = int(evader_dmp_two(sol, c[:1], c[1:2], c[2:3])[0])
            env.step({EVADER: a})
            c = env._cells
            a0, a1 = pursuers_dmp_two(sol, c[:1], c[1:2], c[2:3])
            _, _, terms, _, _ = env.step({P0: int(a0[0]), P1: int(a1[0])})
            steps += 1
        assert terms[EVADER] and steps == E[e, p0, p1]


def test_same_seed_same_draws_of_seen_cell_states():
    a, b = TwoPursuerEnv(map="env2"), TwoPursuerEnv(map="env2")
    starts = []
    for seed in range(30):
        a.reset(seed=seed)
        b.reset(seed=seed)
        assert a.positions.tolist() == b.positions.tolist()
        starts.append(tuple(a._cells.tolist()))
    vis = a.game.visible_table
    assert all(vis[e, p0] or vis[e, p1] for e, p0, p1 in starts) and len(set(starts)) == 30


def test_truncation_at_horizon():
    env = TwoPursuerEnv(map="env1", horizon=2)
    env.reset(options={"state": [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]})
    for _ in range(2):
        env.step({EVADER: 0})
        _, _, terms, truncs, _ = env.step({P0: 1, P1: 1})  # both follow right
    assert truncs[EVADER] and not terms[EVADER] and env.agents == []
    with pytest.raises(ValueError, match="the episode is over"):
        env.step({EVADER: 0})


@pytest.mark.parametrize(
    ("state", "message"),
    [
        ([4.5, 0.5, 4.5, 1.5], "must be 6 numbers"),
        ([4.5, 0.5, 4.5, 1.5, 0.5, "x"], "must be 6 numbers"),
        ([2.5, 3.5, 4.5, 1.5, 0.5, 9.5], "inside an obstacle"),
        ([4.5, 0.5, 4.5, 1.5, 0.5, 11.0], "outside the map"),
        ([0.5, 5.5, 4.5, 5.5, 4.5, 4.5], "neither pursuer sees the evader"),
    ],
)
def test_bad_states_are_one_line(state, message):
    env = TwoPursuerEnv(map="env1")
    with pytest.raises(ValueError, match=message) as info:
        env.reset(options={"state": state})
    assert "\n" not in str(info.value)


def test_bad_actions_keep_the_state():
    env = TwoPursuerEnv(map="env1")
    with pytest.raises(ValueError, match="call reset"):
        env.step({EVADER: 0})
    env.reset(options={"state": START})
    before = env.state().tolist()
    for actions, message in (
        ({EVADER: 4}, "out of range"),
        ({EVADER: 1.0}, "must be an integer"),
        ({EVADER: 0, P0: 7}, "out of range"),
        ({"pursuer_2": 0, EVADER: 0}, "unknown agent 'pursuer_2'"),
        ({P0: 0, P1: 0}, "no action for 'evader'"),
        ([0], "must be a dict"),
    ):
        with pytest.raises(ValueError, match=message):
            env.step(actions)
        assert env.state().tolist() == before
    with pytest.raises(ValueError, match="init 'perturbed'"):
        env.reset(options={"init": "perturbed"})


def test_two_pursuer_benchmark_smoke():
    from pe_game.benchmarks import BENCHMARKS
    from pe_game.benchmarks.two_pursuers import bench_two, measure

    assert BENCHMARKS["two-pursuers"] == "pe_game.benchmarks.two_pursuers:run"
    row = measure("env1")
    assert row["states"] == 45**3 and row["two_s"] > 0 and row["added_share"] == 0.21
    out = bench_two(0.2)
    assert out["two_time_steps_per_s"] > 0 and out["two_episodes"] > 0


@pytest.mark.parametrize("rules", [{"moves": 8}, {"sight_range": 3}])
def test_variant_env_plays_its_E2(rules):
    """Under moves 8 or a sight range the env's moves, masks and sight are the solved game's:
    DMPs through env steps escape after E2; the spaces follow the move set."""
    from pe_game.rules import Rules

    env = TwoPursuerEnv(map="env1", horizon=60, rules=Rules(**rules))
    sol = env.solution
    m = 8 if rules.get("moves") == 8 else 4
    assert env.action_space(EVADER).n == m and env.action_space(P1).n == m + 1
    assert sol.grid.moves == m and sol.single.sight_range == rules.get("sight_range")
    assert "moves=8" in repr(env) if m == 8 else "range=3" in repr(env)
    E = sol.E
    finite = np.argwhere((E > 0) & (E < INF))
    picks = finite[np.random.default_rng(1).choice(len(finite), 12, replace=False)]
    for e, p0, p1 in picks:
        env.reset(options={"state": sol.grid.centres[[e, p0, p1]].reshape(6).tolist()})
        steps = 0
        while env.agents:
            c = env._cells
            env.step({EVADER: int(evader_dmp_two(sol, c[:1], c[1:2], c[2:3])[0])})
            c = env._cells
            a0, a1 = pursuers_dmp_two(sol, c[:1], c[1:2], c[2:3])
            _, _, terms, _, _ = env.step({P0: int(a0[0]), P1: int(a1[0])})
            steps += 1
        assert terms[EVADER] and steps == E[e, p0, p1]


def test_rules_with_three_pursuers_refused_in_one_line():
    from pe_game.rules import Rules

    with pytest.raises(ValueError, match="key 'pursuers' = 3") as info:
        TwoPursuerEnv(map="env1", rules=Rules(pursuers=3))
    assert "\n" not in str(info.value)
