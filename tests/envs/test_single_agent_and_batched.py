"""Learner views: AEC (PettingZoo api/render tests), single-agent Gymnasium, batched torchrl env."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec
from tensordict import TensorDict
from torchrl.envs import EnvBase
from torchrl.envs.utils import check_env_specs, step_mdp

from pe_game.envs.batched import BatchedTrackingEnv
from pe_game.envs.parallel import EVADER, PURSUER, Phase, TrackingEnv
from pe_game.envs.parallel import env as aec_env
from pe_game.envs.single_agent import SingleAgentEnv
from pe_game.game import Game
from pe_game.maps import builtin_map_names
from pe_game.policies import PolicyContext, make_policy
from pe_game.policies.base import PolicyError
from pe_game.states import visible_cell_states

MAPS = builtin_map_names()
ENV1_LOOP = [
    [1, 1],
    [2, 1],
    [3, 1],
    [3, 2],
    [3, 3],
    [3, 4],
    [3, 5],
    [3, 6],
    [3, 7],
    [2, 7],
    [1, 7],
    [1, 6],
    [1, 5],
    [1, 4],
    [1, 3],
    [1, 2],
]  # thesis_facts.toml [rl.env1], (row, col) cells


@pytest.fixture(autouse=True)
def _quiet_known_warnings():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="reset options \\['options'\\] ignored")
        warnings.filterwarnings("ignore", message="Agents have different")
        yield


def policy(kind, agent: str, game: Game):
    return make_policy(kind, PolicyContext(agent, game.map, game.res, game.rule))


# -- AEC view ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", MAPS)
def test_aec_api_and_render(name):
    api_test(aec_env(map=name, horizon=40), num_cycles=500)

    def env_fn(render_mode=None):
        return aec_env(map=name, render_mode=render_mode, render_size=200)

    frames = []
    render_test(env_fn, custom_tests={"rgb_array": lambda f: frames.append(f) or True})
    assert len(frames) == 5 and all(f.shape[2] == 3 and f.mean() > 0 for f in frames)


def test_aec_cycle_is_one_phase():
    par = TrackingEnv(map="env1")
    aec = parallel_to_aec(par)
    aec.reset(options={"state": [0.5, 0.5, 0.5, 9.5]})
    assert aec.agent_selection == EVADER
    aec.step(0)  # evader: right
    assert par.positions.tolist() == [
        0.5,
        0.5,
        0.5,
        9.5,
    ]  # nothing happens before the cycle is complete
    aec.step(3)  # the idle pursuer's action is ignored
    assert par.positions.tolist() == [0.5, 1.5, 0.5, 9.5] and par.phase == Phase.PURSUER


# -- single-agent Gymnasium view ---------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:.*alternative render modes")
def test_single_agent_check_env_both_sides():
    game = Game("env1")
    pursuer_env = SingleAgentEnv(
        "pursuer",
        make_policy({"kind": "loop", "loop": ENV1_LOOP}, PolicyContext("evader", game.map, 1)),
        map=game,
        horizon=33,
    )
    check_env(pursuer_env, skip_render_check=True)
    evader_env = SingleAgentEnv(
        "evader", policy("dmp", "pursuer", game), map=game, horizon=33, render_mode="rgb_array"
    )
    check_env(evader_env)
    obs, info = evader_env.reset(seed=0)
    assert evader_env.observation_space.contains(obs) and evader_env.action_masks().dtype == bool


def test_single_agent_dmp_escape_matches_E():
    """Pursuer side, DMP evader opponent, the learner playing DMP: E[e0, p0] - 1 rewards, then escape."""
    game = Game("env3")
    learner = policy("dmp", "pursuer", game)
    env = SingleAgentEnv("pursuer", policy("dmp", "evader", game), map=game, horizon=200)
    states = visible_cell_states(game, 3, 60)
    E = game.escape_length(states[:, 0:2], states[:, 2:4])
    for state, e_len in zip(states, E, strict=True):
        obs, info = env.reset(seed=1, options={"state": state.tolist()})
        assert info["time_step"] == 0 and info["phase"] == Phase.PURSUER  # the evader has moved
        total, steps = 0.0, 0
        while True:
            a = int(learner.act(obs["observation"][None], obs["action_mask"][None])[0])
            obs, reward, term, trunc, info = env.step(a)
            total, steps = total + reward, steps + 1
            if term or trunc:
                break
        if e_len < 0:
            assert trunc and not term and steps == 200
        else:
            assert term and steps == e_len and total == e_len - 1
    with pytest.raises(ValueError, match="episode is over"):
        env.step(0)


def test_single_agent_bad_input():
    game = Game("env1")
    with pytest.raises(ValueError, match="agent 'referee'"):
        SingleAgentEnv("referee", policy("dmp", "pursuer", game), map=game)
    with pytest.raises(PolicyError, match="opponent of the evader is the pursuer"):
        SingleAgentEnv("evader", policy("dmp", "evader", game), map=game)
    env = SingleAgentEnv("evader", policy("random", "pursuer", game), map=game)
    env.reset(seed=0)
    before = env.env.positions
    for bad in (4, -1, 1.5, "up", None):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
        np.testing.assert_array_equal(env.env.positions, before)


# -- batched torchrl env -----------------------------------------------------------------------


def test_batched_check_env_specs_and_rollout():
    env = BatchedTrackingEnv("env1", num_envs=16, horizon=12, seed=0)
    check_env_specs(env, seed=0)
    check_env_specs(
        BatchedTrackingEnv("env3", res=1, num_envs=5, reset_options={"init": "perturbed"}, seed=1)
    )
    data = env.rollout(40, break_when_any_done=False)
    assert data.batch_size == torch.Size([16, 40])
    phases = data["phase"][0, :, 0]
    assert phases.tolist() == [0, 1] * 20
    r = data["next", "pursuer", "reward"]
    assert ((r == 0) | (r == 1)).all() and (r[:, 0::2] == 0).all()
    torch.testing.assert_close(data["next", "evader", "reward"], -r)
    assert data["next", "done"].any()  # some games ended and were reset along the way
    obs = data["next", "pursuer", "observation"]
    m = env.game.map
    assert (
        (obs >= 0).all()
        and (obs[..., 0::2] <= m.height).all()
        and (obs[..., 1::2] <= m.width).all()
    )


def test_batched_collector_with_masked_random_policy():
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.modules import MaskedCategorical

    class MaskedRandom(torch.nn.Module):
        def forward(self, mask_e, mask_p):
            return tuple(
                MaskedCategorical(logits=torch.zeros(m.shape), mask=m).sample()
                for m in (mask_e, mask_p)
            )

    policy = TensorDictModule(
        MaskedRandom(),
        in_keys=[("evader", "action_mask"), ("pursuer", "action_mask")],
        out_keys=[("evader", "action"), ("pursuer", "action")],
    )
    collector = Collector(
        lambda: BatchedTrackingEnv("env1", num_envs=32, horizon=10, seed=0),
        policy,
        frames_per_batch=32 * 20,
        total_frames=32 * 40,
        auto_register_policy_transforms=False,
    )
    batches = list(collector)
    collector.shutdown()
    assert [b.batch_size for b in batches] == [torch.Size([32, 20])] * 2
    for b in batches:
        assert b["next", "done"].any()
        for group, n in (("evader", 4), ("pursuer", 5)):
            a = b[group, "action"].reshape(-1)
            assert b[group, "action_mask"].reshape(-1, n)[torch.arange(len(a)), a].all()


def _random_legal(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    u = rng.random(mask.shape) * mask
    return u.argmax(axis=-1)


@pytest.mark.parametrize("name,res,init", [("env3", 1, "visible-cells"), ("env1", 2, "perturbed")])
def test_batched_parity_with_parallel_env(name, res, init):
    """Same starts and actions: identical positions, rewards and dones at every env step."""
    n, steps = 16, 90
    game = Game(name, res)
    rng = np.random.default_rng(7)
    options = {"init": init}
    starts = []  # per game, the exact (float64) starts of its successive episodes
    for i in range(n):
        e = TrackingEnv(map=game, reset_options=options)
        row = []
        for k in range(30):
            e.reset(seed=100 * i + k)
            row.append(e.positions)
        starts.append(row)
    horizon = 15
    batched = BatchedTrackingEnv(game, num_envs=n, horizon=horizon)
    singles = [TrackingEnv(map=game, horizon=horizon) for _ in range(n)]
    episode = [0] * n
    td = batched.reset(
        TensorDict({"init_state": torch.tensor(np.stack([s[0] for s in starts]))}, [n]),
        set_state=True,
    )
    for i, env in enumerate(singles):
        env.reset(options={"state": starts[i][0]})
    ends = 0
    for _ in range(steps):
        acts = {
            "evader": rng.integers(0, 4, size=n),  # not masked: illegal moves must agree too
            "pursuer": rng.integers(0, 5, size=n),
        }
        td.set(("evader", "action"), torch.from_numpy(acts["evader"])[:, None])
        td.set(("pursuer", "action"), torch.from_numpy(acts["pursuer"])[:, None])
        out = batched.step(td)["next"]
        for i, env in enumerate(singles):
            _, rewards, terms, truncs, _ = env.step(
                {EVADER: int(acts["evader"][i]), PURSUER: int(acts["pursuer"][i])}
            )
            assert env.positions.tolist() == batched.positions[i].tolist()
            assert rewards[PURSUER] == float(out["pursuer", "reward"][i, 0, 0])
            assert rewards[EVADER] == float(out["evader", "reward"][i, 0, 0])
            assert terms[PURSUER] == bool(out["terminated"][i, 0]) and truncs[PURSUER] == bool(
                out["truncated"][i, 0]
            )
            np.testing.assert_array_equal(
                env._observations()[PURSUER]["observation"],
                out["pursuer", "observation"][i, 0].numpy(),
            )
        done = out["done"][:, 0].numpy()
        if done.any():
            ends += int(done.sum())
            for i in np.flatnonzero(done):
                episode[i] += 1
                singles[i].reset(options={"state": starts[i][episode[i]]})
            init = torch.tensor(np.stack([starts[i][episode[i]] for i in range(n)]))
            td = batched.reset(
                TensorDict({"init_state": init, "_reset": out["done"].clone()}, [n]), set_state=True
            )
        else:
            td = out
    assert ends > n  # episodes ended (and restarted) during the comparison


def test_batched_fast_maybe_reset_equals_generic_reset():
    """The env's maybe_reset (replace) and torchrl's generic one (masked merge) give the same data."""
    fast = BatchedTrackingEnv("env3", num_envs=64, horizon=20, seed=5)
    slow = BatchedTrackingEnv("env3", num_envs=64, horizon=20, seed=5)
    rng = np.random.default_rng(0)
    td_f, td_s = fast.reset(), slow.reset()
    resets = 0
    for _ in range(60):
        a_e = torch.from_numpy(_random_legal(td_f["evader", "action_mask"][:, 0].numpy(), rng))[
            :, None
        ]
        a_p = torch.from_numpy(_random_legal(td_f["pursuer", "action_mask"][:, 0].numpy(), rng))[
            :, None
        ]
        for td in (td_f, td_s):
            td.set(("evader", "action"), a_e.clone())
            td.set(("pursuer", "action"), a_p.clone())
        _, td_f = fast.step_and_maybe_reset(td_f)
        out = slow.step(td_s)
        td_s = EnvBase.maybe_reset(slow, step_mdp(out, exclude_action=True))
        resets += int(out["next", "done"].sum())
        keys = [*fast.full_observation_spec.keys(True, True), *fast.done_keys]
        assert (td_f.select(*keys) == td_s.select(*keys)).all()
        np.testing.assert_array_equal(fast.positions, slow.positions)
    assert resets > 10


def test_batched_bad_input_keeps_state():
    env = BatchedTrackingEnv("env1", num_envs=4, horizon=50, seed=0)
    with pytest.raises(ValueError, match="call reset"):
        _ = env.positions
    td = env.reset()
    before = env.positions.copy()
    good_e, good_p = torch.zeros(4, 1, dtype=torch.int64), torch.zeros(4, 1, dtype=torch.int64)
    for group, value, message in [
        ("evader", torch.full((4, 1), 4), r"\('evader', 'action'\): 4 out of range \[0, 4\)"),
        ("pursuer", torch.full((4, 1), -1), "-1 out of range"),
        ("evader", torch.zeros(4, 1), "must be an integer tensor"),
        ("pursuer", torch.zeros(4, 1, dtype=torch.bool), "must be an integer tensor"),
    ]:
        bad = td.clone()
        bad.set(("evader", "action"), good_e)
        bad.set(("pursuer", "action"), good_p)
        bad.set((group, "action"), value)
        with pytest.raises(ValueError, match=message):
            env._step(bad)
        np.testing.assert_array_equal(env.positions, before)
        assert env.phase == Phase.EVADER
    td.set(("evader", "action"), good_e)
    td.set(("pursuer", "action"), good_p)
    out = env.step(td)["next"]
    with pytest.raises(ValueError, match="partial reset is only allowed between time steps"):
        env.reset(TensorDict({"_reset": torch.tensor([[True], [False], [False], [False]])}, [4]))
    assert env.phase == Phase.PURSUER
    with pytest.raises(ValueError, match="inside an obstacle"):
        env.reset(
            TensorDict(
                {"init_state": torch.tensor([[2.5, 3.5, 0.5, 0.5]] * 4, dtype=torch.float64)}, [4]
            ),
            set_state=True,
        )
    assert env.phase == Phase.PURSUER
    # a game that is over must be reset before the next step
    env2 = BatchedTrackingEnv("env1", num_envs=2, seed=0)
    td = env2.reset(
        TensorDict(
            {"init_state": torch.tensor([[1.5, 0.5, 0.5, 9.5]] * 2, dtype=torch.float64)}, [2]
        ),
        set_state=True,
    )
    for a_e, a_p in ((3, 0), (0, 0)):
        td.set(("evader", "action"), torch.full((2, 1), a_e))
        td.set(("pursuer", "action"), torch.full((2, 1), a_p))
        out = env2.step(td)["next"]
        td = out
    assert out["terminated"].all()
    with pytest.raises(ValueError, match="is over; reset it first"):
        env2.step(td)
    for kwargs, message in [
        ({"num_envs": 0}, "num_envs 0"),
        ({"horizon": -3}, "horizon -3"),
        ({"reset_options": {"init": "x"}}, "init 'x'"),
    ]:
        with pytest.raises(ValueError, match=message):
            BatchedTrackingEnv("env1", **kwargs)


def test_batched_seeding_reproducible():
    def run(seed):
        env = BatchedTrackingEnv(
            "env1", res=2, num_envs=8, seed=seed, reset_options={"init": "perturbed"}
        )
        torch.manual_seed(0)
        data = env.rollout(30, break_when_any_done=False)
        return env.positions.copy(), data["next", "pursuer", "observation"].clone()

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a[0], b[0])
    assert torch.equal(a[1], b[1]) and not torch.equal(a[1], c[1])
