"""The PettingZoo ParallelEnv (pe_game.envs.parallel.TrackingEnv): ecosystem checkers, rules, seeding, bad input."""

from __future__ import annotations

import warnings
from functools import partial
from types import SimpleNamespace

import numpy as np
import pytest
from pettingzoo.test import max_cycles_test, parallel_api_test, parallel_seed_test

import pe_game.envs.parallel as env_module
from pe_game.envs.parallel import EVADER, PURSUER, Phase, TrackingEnv
from pe_game.game import Game
from pe_game.grid import Grid
from pe_game.maps import builtin_map_names
from pe_game.policies import PolicyContext, make_policy
from pe_game.states import cell_state_pool

MAPS = builtin_map_names()


@pytest.fixture(autouse=True)
def _quiet_known_warnings():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="reset options \\['options'\\] ignored")
        warnings.filterwarnings("ignore", message="Agents have different")
        yield


def safe_state(name: str, steps: int = 2) -> list[float]:
    """A cell state ``e == p`` that no pair of ``steps``-move sequences (illegal = stay) can break."""
    grid = Grid(name, 1)
    vis = Game(name).visible_table

    def reach(c: int, table: np.ndarray) -> set[int]:
        cells = {c}
        for _ in range(steps):
            cells |= {int(n) for x in cells for n in table[x] if n >= 0}
        return cells

    for c in range(grid.n):
        re, rp = reach(c, grid.evader_next), reach(c, grid.pursuer_next)
        if vis[np.ix_(sorted(re), sorted(rp))].all():
            y, x = grid.centres[c]
            return [y, x, y, x]
    raise AssertionError(f"no safe state on {name}")


@pytest.mark.parametrize("name", MAPS)
def test_pettingzoo_parallel_api_and_seed(name):
    parallel_api_test(TrackingEnv(map=name, horizon=40), num_cycles=1000)
    parallel_seed_test(partial(TrackingEnv, map=name, horizon=40), num_cycles=500)
    parallel_seed_test(partial(TrackingEnv, map=name, res=2, reset_options={"init": "perturbed"}))


@pytest.mark.parametrize("name", MAPS)
def test_pettingzoo_max_cycles(name):
    """``max_cycles`` counts env steps (half time steps); the start must survive 2 time steps."""
    options = {"state": safe_state(name)}
    module = SimpleNamespace(
        env=partial(env_module.env, map=name, reset_options=options),
        parallel_env=partial(env_module.parallel_env, map=name, reset_options=options),
    )
    max_cycles_test(module)


@pytest.mark.parametrize("name", MAPS)
def test_observations_in_spaces_random_play(name):
    env = TrackingEnv(map=name, res=2 if name == "env1" else 1, horizon=30)
    rng = np.random.default_rng(0)
    for episode in range(30):
        options = {"init": "perturbed"} if episode % 3 == 0 else None
        obs, infos = env.reset(seed=episode, options=options)
        while True:
            for agent in env.possible_agents:
                assert env.observation_space(agent).contains(obs[agent]), (agent, obs[agent])
                assert obs[agent]["observation"].dtype == np.float32
                assert obs[agent]["action_mask"].dtype == np.int8
            assert env.state_space.contains(env.state())
            mover = PURSUER if infos[EVADER]["phase"] == Phase.PURSUER else EVADER
            idle = EVADER if mover == PURSUER else PURSUER
            assert obs[idle]["action_mask"].tolist() == [1] + [0] * (
                len(obs[idle]["action_mask"]) - 1
            )
            assert obs[mover]["action_mask"].any()
            actions = {a: int(rng.integers(env.action_space(a).n)) for a in env.possible_agents}
            obs, rewards, terms, truncs, infos = env.step(actions)
            assert rewards[EVADER] == -rewards[PURSUER]
            if not env.agents:
                break


def test_ordered_step_rewards_and_infos():
    env = TrackingEnv(map="env1", horizon=10)
    obs, infos = env.reset(options={"state": [0.5, 0.5, 0.5, 9.5]})
    assert infos[EVADER] == {
        "phase": 0,
        "time_step": 0,
        "visible": True,
        "illegal": False,
        "illegal_moves": 0,
    }
    assert obs[EVADER]["action_mask"].tolist() == [1, 0, 0, 1]  # right, down (top-left corner)
    assert obs[PURSUER]["action_mask"].tolist() == [1, 0, 0, 0, 0]
    # evader phase: the evader moves right; the pursuer's action (left) is ignored
    obs, rewards, terms, truncs, infos = env.step({EVADER: 0, PURSUER: 3})
    assert env.positions.tolist() == [0.5, 1.5, 0.5, 9.5]
    assert (
        rewards == {EVADER: 0.0, PURSUER: 0.0}
        and not any(terms.values())
        and not any(truncs.values())
    )
    assert infos[PURSUER]["phase"] == Phase.PURSUER and infos[PURSUER]["time_step"] == 0
    # the pursuer observes e_{t+1} and p_t
    assert obs[PURSUER]["observation"].tolist() == [0.5, 1.5, 0.5, 9.5]
    assert obs[PURSUER]["action_mask"].tolist() == [1, 0, 0, 1, 1]  # stay, left, down
    assert obs[EVADER]["action_mask"].tolist() == [1, 0, 0, 0]
    # pursuer phase: an illegal move (up, off the map) leaves it in place and is reported
    obs, rewards, terms, truncs, infos = env.step({PURSUER: 2})
    assert env.positions.tolist() == [0.5, 1.5, 0.5, 9.5]
    assert rewards == {EVADER: -1.0, PURSUER: 1.0}
    assert infos[PURSUER]["illegal"] and infos[PURSUER]["illegal_moves"] == 1
    assert not infos[EVADER]["illegal"] and infos[EVADER]["time_step"] == 1
    assert env.state().tolist() == [0.5, 1.5, 0.5, 9.5, 0.0, 1.0]
    # the evader goes behind the obstacle: down twice, out of sight -> terminated
    env.step({EVADER: 3})
    env.step({PURSUER: 0})
    env.step({EVADER: 3})
    obs, rewards, terms, truncs, infos = env.step({PURSUER: 0})
    assert env.positions.tolist() == [2.5, 1.5, 0.5, 9.5]
    assert rewards == {EVADER: 0.0, PURSUER: 0.0}
    assert terms == {EVADER: True, PURSUER: True} and truncs == {EVADER: False, PURSUER: False}
    assert not infos[PURSUER]["visible"] and env.agents == []
    assert set(obs) == {EVADER, PURSUER}  # final observations for the agents that just ended
    assert len(env.trail) == 7


def _dmp_pair(game: Game):
    ctx = dict(game_map=game.map, res=game.res, rule=game.rule)
    return make_policy("dmp", PolicyContext("evader", **ctx)), make_policy(
        "dmp", PolicyContext("pursuer", **ctx)
    )


def play_env(env: TrackingEnv, evader, pursuer, state) -> tuple[int, bool, float]:
    """Play a whole episode through the env; (time steps, terminated, pursuer return)."""
    obs, _ = env.reset(options={"state": state})
    total = 0.0
    while True:
        mover, policy = (EVADER, evader) if env.phase == Phase.EVADER else (PURSUER, pursuer)
        o = obs[mover]
        a = int(policy.act(o["observation"][None], o["action_mask"][None])[0])
        obs, rewards, terms, truncs, _ = env.step({mover: a})
        total += rewards[PURSUER]
        if not env.agents:
            return env.time_step, terms[PURSUER], total


@pytest.mark.parametrize("name,res,count", [("env1", 1, 300), ("env3", 1, 150), ("env2", 2, 60)])
def test_dmp_through_env_escapes_after_E(name, res, count):
    """Theorem 1 through the ParallelEnv: escape after exactly E[e0, p0] time steps, never if E = inf."""
    game = Game(name, res)
    evader, pursuer = _dmp_pair(game)
    sol = game.solution
    env = TrackingEnv(map=game, horizon=sol.max_finite + 3)
    pool = cell_state_pool(game)
    if count is not None:
        pool = pool[np.random.default_rng(0).choice(len(pool), count, replace=False)]
    E = sol.exported_E()[pool[:, 0], pool[:, 1]]
    assert (E != 0).all() and (E > 0).any()  # visible states: E >= 1 or infinite (-1)
    for (ce, cp), e_len in zip(pool, E, strict=True):
        state = [*game.grid.centres[ce], *game.grid.centres[cp]]
        steps, terminated, ret = play_env(env, evader, pursuer, state)
        if e_len < 0:
            assert not terminated and steps == env.horizon, state
        else:
            assert terminated and steps == e_len, (state, steps, e_len)
            assert ret == e_len - 1  # +1 for every time step the pursuer kept sight


def test_truncation_at_horizon_and_max_cycles():
    game = Game("env3")
    evader, pursuer = _dmp_pair(game)
    state = [1.5, 1.5, 0.5, 0.5]  # E = inf on env3
    assert game.escape_length(np.array([state[:2]]), np.array([state[2:]]))[0] == -1
    env = TrackingEnv(map=game, horizon=7)
    steps, terminated, ret = play_env(env, evader, pursuer, state)
    assert (steps, terminated, ret) == (7, False, 7.0)
    env = TrackingEnv(map=game, max_cycles=5)
    obs, _ = env.reset(options={"state": state})
    for k in range(5):
        mover, policy = (EVADER, evader) if env.phase == Phase.EVADER else (PURSUER, pursuer)
        o = obs[mover]
        obs, _, terms, truncs, _ = env.step(
            {mover: int(policy.act(o["observation"][None], o["action_mask"][None])[0])}
        )
        assert truncs[EVADER] == (k == 4) and not terms[EVADER]
    assert env.agents == [] and env.time_step == 2


def rollout(env: TrackingEnv, seed: int, episodes: int, options=None) -> list:
    rng = np.random.default_rng(seed)
    out = []
    obs, _ = env.reset(seed=seed, options=options)
    for _ in range(episodes):
        while env.agents:
            actions = {a: int(rng.integers(env.action_space(a).n)) for a in env.possible_agents}
            obs, rewards, terms, truncs, infos = env.step(actions)
            out.append(
                (
                    env.positions.tobytes(),
                    obs[EVADER]["observation"].tobytes(),
                    rewards,
                    terms,
                    truncs,
                    infos,
                )
            )
        obs, _ = env.reset()
    return out


def test_same_seed_same_trajectory_bit_for_bit():
    for options in (None, {"init": "perturbed"}, {"init": "distance", "distance": 1.5}):
        a = rollout(TrackingEnv(map="env1", res=2), 11, 6, options)
        b = rollout(TrackingEnv(map="env1", res=2), 11, 6, options)
        assert a == b
        c = rollout(TrackingEnv(map="env1", res=2), 12, 6, options)
        assert a != c


def test_reset_draws():
    env = TrackingEnv(map="env1", res=2)
    game = env.game
    for seed in range(20):
        env.reset(seed=seed)
        s = env.positions
        assert game.snap(s[None, :2])[0] >= 0 and game.snap(s[None, 2:])[0] >= 0
        env.reset(seed=seed, options={"init": "perturbed"})
        s = env.positions
        assert game.snap(s[None, :2])[0] < 0 and game.in_free_space(s[None, :2])[0]
        assert game.visible(s[None, 2:], s[None, :2])[0]
        env.reset(seed=seed, options={"init": "distance", "distance": 0.5})
        s = env.positions
        assert np.linalg.norm(s[:2] - s[2:]) <= 0.5 + 1e-12
    # constructor defaults apply when reset gives no state option; an option overrides them
    env = TrackingEnv(map="env1", reset_options={"state": [0.5, 0.5, 0.5, 1.5]})
    env.reset(seed=1)
    assert env.positions.tolist() == [0.5, 0.5, 0.5, 1.5]
    env.reset(seed=1, options={"state": [1.5, 0.5, 0.5, 1.5]})
    assert env.positions.tolist() == [1.5, 0.5, 0.5, 1.5]
    env = TrackingEnv(map="env1", reset_options={"init": "distance", "distance": 0})
    env.reset(seed=3, options={"distance": 1})  # merged with the defaults
    s = env.positions
    assert np.linalg.norm(s[:2] - s[2:]) <= 1 + 1e-12


def snapshot(env: TrackingEnv):
    return (
        env.positions.tobytes(),
        env.phase,
        env.time_step,
        list(env.agents),
        env.trail.tobytes(),
        env.state().tobytes(),
    )


def test_bad_step_input_raises_and_keeps_state():
    env = TrackingEnv(map="env1")
    with pytest.raises(ValueError, match="call reset"):
        env.step({EVADER: 0})
    with pytest.raises(ValueError, match="call reset"):
        env.state()
    env.reset(options={"state": [0.5, 0.5, 0.5, 9.5]})
    env.step({EVADER: 0})  # now in the pursuer phase
    before = snapshot(env)
    bad = [
        ({"pursuer_1": 0, PURSUER: 0}, "unknown agent 'pursuer_1'"),
        ({EVADER: 0}, "no action for 'pursuer_0'"),
        ({PURSUER: None}, "no action for 'pursuer_0'"),
        ({PURSUER: 5}, r"action 5 for 'pursuer_0': out of range, must be in \[0, 5\)"),
        ({PURSUER: -1}, "out of range"),
        ({PURSUER: 1.0}, "must be an integer, got float"),
        ({PURSUER: np.float32(1)}, "must be an integer"),
        ({PURSUER: True}, "must be an integer, got bool"),
        ({PURSUER: "1"}, "must be an integer, got str"),
        ({PURSUER: np.array([1, 2])}, "must be one integer"),
        ({PURSUER: 0, EVADER: 4}, r"action 4 for 'evader_0': out of range"),  # the idle agent too
        ({PURSUER: 0, EVADER: 0.5}, "must be an integer"),
        ([0, 0], "must be a dict"),
    ]
    for actions, message in bad:
        with pytest.raises(ValueError, match=message):
            env.step(actions)
        assert snapshot(env) == before
    # accepted forms of a valid action
    for ok in (np.int64(1), np.int32(1), np.array(1), np.array([1])):
        env.reset(options={"state": [0.5, 0.5, 0.5, 9.5]})
        env.step({EVADER: 0, PURSUER: None})
        env.step({PURSUER: ok})
        assert env.positions.tolist() == [0.5, 1.5, 0.5, 9.5]  # right is illegal at the border
    # step after the episode ended
    env.reset(options={"state": [1.5, 0.5, 0.5, 9.5]})
    env.step({EVADER: 3})
    env.step({PURSUER: 0})
    assert env.agents == []
    ended = snapshot(env)
    with pytest.raises(ValueError, match="episode is over; call reset"):
        env.step({EVADER: 0, PURSUER: 0})
    assert snapshot(env) == ended


def test_bad_reset_and_constructor_input():
    env = TrackingEnv(map="env1")
    env.reset(options={"state": [0.5, 0.5, 0.5, 9.5]})
    env.step({EVADER: 0})
    before = snapshot(env)
    for options, message in [
        ({"state": [2.5, 3.5, 0.5, 0.5]}, "inside an obstacle"),
        ({"state": [0.5, 0.5, 0.5, 10.5]}, "outside the map"),
        ({"state": [float("nan"), 0.5, 0.5, 0.5]}, "not finite"),
        ({"state": [4.5, 4.5, 0.5, 4.5]}, "does not see the evader"),
        ({"state": [0.5, 0.5]}, "must be"),
        ({"init": "anywhere"}, "init 'anywhere'"),
        ({"init": "distance", "distance": -1}, "distance -1"),
        ("state", "must be a dict"),
    ]:
        with pytest.raises(ValueError, match=message):
            env.reset(options=options)
        assert snapshot(env) == before
    with pytest.warns(UserWarning, match=r"reset options \['stat'\] ignored"):
        env.reset(options={"stat": [0.5, 0.5, 0.5, 0.5]})
    for kwargs, message in [
        ({"horizon": 0}, "horizon 0"),
        ({"horizon": 2.5}, "horizon 2.5"),
        ({"max_cycles": 0}, "max_cycles 0"),
        ({"render_mode": "ansi"}, "render_mode 'ansi'"),
        ({"res": 0}, "resolution 0"),
        ({"rule": "strict"}, "visibility rule 'strict'"),
        ({"map": "env9"}, "unknown map 'env9'"),
        ({"reset_options": {"init": "nowhere"}}, "init 'nowhere'"),
        ({"reset_options": [1]}, "reset_options"),
    ]:
        with pytest.raises(ValueError, match=message):
            TrackingEnv(**kwargs)
    with pytest.raises(ValueError, match="agent 'referee'"):
        env.observation_space("referee")


def test_torchrl_pettingzoo_wrapper_rollout_and_collector():
    import torch
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs
    from torchrl.modules import MaskedCategorical

    def make():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return PettingZooWrapper(TrackingEnv(map="env1", horizon=20), use_mask=True)

    env = make()
    assert set(env.group_map) == {"evader", "pursuer"}
    check_env_specs(env, seed=0)
    data = env.rollout(12)
    assert data["next", "pursuer", "reward"].shape[0] == data.shape[0]
    r = data["next", "pursuer", "reward"].flatten()
    torch.testing.assert_close(data["next", "evader", "reward"].flatten(), -r)

    class MaskedRandom(torch.nn.Module):
        def forward(self, mask_e, mask_p):
            out = []
            for mask in (mask_e, mask_p):
                dist = MaskedCategorical(logits=torch.zeros(mask.shape), mask=mask)
                out.append(dist.sample())
            return tuple(out)

    policy = TensorDictModule(
        MaskedRandom(),
        in_keys=[("evader", "action_mask"), ("pursuer", "action_mask")],
        out_keys=[("evader", "action"), ("pursuer", "action")],
    )
    collector = Collector(
        make, policy, frames_per_batch=40, total_frames=80, auto_register_policy_transforms=False
    )
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    for batch in batches:
        for group, n in (("evader", 4), ("pursuer", 5)):
            a = batch[group, "action"].reshape(-1)
            mask = batch[group, "action_mask"].reshape(-1, n)
            assert mask[torch.arange(len(a)), a].all()  # only legal actions were sampled
        assert (batch["next", "evader", "info", "illegal"] == 0).all()
        assert (batch["next", "pursuer", "info", "illegal"] == 0).all()


def test_env_benchmark_smoke():
    from pe_game.benchmarks import BENCHMARKS
    from pe_game.benchmarks.env import bench_batched, bench_parallel, bench_render, random_legal

    assert BENCHMARKS["env"] == "pe_game.benchmarks.env:run"
    mask = np.array([[1, 0, 1, 0], [0, 0, 0, 1], [1, 1, 1, 1]] * 4000, dtype=bool)
    actions = random_legal(mask, np.random.default_rng(0))
    assert mask[np.arange(len(mask)), actions].all()
    counts = np.bincount(actions[2::3], minlength=4)
    assert counts.min() > 0.2 * 4000 and counts.max() < 0.3 * 4000  # uniform over the legal ones
    par = bench_parallel(0.2)
    assert par["parallel_time_steps_per_s"] > 0 and par["parallel_episodes"] > 0
    bat = bench_batched(0.2, batch=256)
    assert bat["batched_time_steps_per_s"] > 0 and bat["batched_episodes"] > 0
    assert 0 < bat["batched_cpu_share"] <= 1.05
    ren = bench_render(0.2)
    assert ren["render_fps"] > 0 and ren["render_shape"] == [628, 600, 3]


def test_editing_a_returned_mask_changes_nothing_in_the_env():
    env = TrackingEnv(map="env1")
    obs, _ = env.reset(seed=0, options={"state": [0.5, 0.5, 0.5, 9.5]})
    before = obs[EVADER]["action_mask"].copy()
    assert before.tolist() == [1, 0, 0, 1]  # right and down from the corner
    obs[EVADER]["action_mask"][:] = 0
    obs[PURSUER]["action_mask"][:] = 0
    # what the env would hand out next (e.g. to the AEC view) is untouched
    assert env._observations()[EVADER]["action_mask"].tolist() == before.tolist()
    obs, _, _, _, infos = env.step({EVADER: 0, PURSUER: 0})  # right: legal whatever we wrote
    assert not infos[EVADER]["illegal"] and env.positions.tolist()[:2] == [0.5, 1.5]
