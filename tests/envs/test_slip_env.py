"""Action slip through the environments: at slip 0 nothing changes (no random number drawn); at
slip q the env replays the slip module's simulator draw for draw, and DMP vs DMP escapes after
the slip value in expectation (Theorem 1 in expectation, a statistical test)."""

from __future__ import annotations

import numpy as np
import pytest

from pe_game.envs.batched import BatchedTrackingEnv
from pe_game.envs.parallel import EVADER, PURSUER, TrackingEnv
from pe_game.game import Game
from pe_game.rules import Rules
from pe_game.slip import evader_dmp, pursuer_dmp, simulate, solve_slip
from pe_game.solver import INF


def _episode(env: TrackingEnv, sol, state, seed: int, actions=None) -> int:
    """Play one episode with the slip DMPs (``actions``: fixed chosen actions instead); the
    number of time steps played."""
    env.reset(seed=seed, options={"state": state})
    H = env.horizon
    while env.agents:
        e, p = env.game.snap(env.positions[0:2][None]), env.game.snap(env.positions[2:4][None])
        k = H - env.time_step
        if env.phase == 0:
            a = evader_dmp(sol, e, p, k)[0] if actions is None else actions[0]
            env.step({EVADER: int(a)})
        else:
            b = pursuer_dmp(sol, e, p, k)[0] if actions is None else actions[1]
            env.step({PURSUER: int(b)})
    return env.time_step


def _starts(game: Game, count: int, seed: int, finite: bool = False) -> np.ndarray:
    """``count`` distinct visible cell states (with ``finite``: of finite ``E``)."""
    E = game.solution.E
    e, p = np.nonzero(game.solution.visible & ((E < INF) if finite else True))
    pick = np.random.default_rng(seed).choice(len(e), count, replace=False)
    return e[pick], p[pick]


def test_slip_zero_draws_nothing_and_plays_the_default_game():
    runs = []
    for rules in (Rules(), Rules(slip=0.0)):
        env = TrackingEnv("env1", horizon=30, rules=rules)
        env.reset(seed=3)
        trail = []
        for t in range(20):
            if not env.agents:
                break
            mover = EVADER if env.phase == 0 else PURSUER
            env.step({mover: t % (4 if mover == EVADER else 5)})
            trail.append(env.positions)
        runs.append((np.array(trail), env.np_random.random()))  # the same generator state after
    assert np.array_equal(runs[0][0], runs[1][0]) and runs[0][1] == runs[1][1]


@pytest.mark.parametrize("q", [0.15, 0.5])
def test_env_replays_the_slip_simulator_draw_for_draw(q):
    game = Game("env1", rules=Rules(slip=q))
    sol = solve_slip(game.solution, q, horizon=25)
    env = TrackingEnv(game, horizon=25)
    centres = game.grid.centres
    es, ps = _starts(game, 12, 1)
    for i, (e, p) in enumerate(zip(es, ps, strict=True)):
        state = [*centres[e], *centres[p]]
        steps = _episode(env, sol, state, seed=100 + i)
        want = simulate(sol, np.array([e]), np.array([p]), np.random.default_rng(100 + i))[0]
        assert steps == want


def test_slip_moves_the_pursuer_even_when_it_chooses_to_stay():
    """A pursuer that always chooses to stay moves at slip 0.9 (it stays at slip 0)."""
    game = Game("env1", rules=Rules(slip=0.9))
    env = TrackingEnv(game, horizon=10)
    sol = solve_slip(game.solution, 0.9, horizon=10)
    centres = game.grid.centres
    e, p = _starts(game, 1, 5)
    moved = 0
    for seed in range(10):
        obs, _ = env.reset(seed=seed, options={"state": [*centres[e[0]], *centres[p[0]]]})
        env.step({EVADER: int(np.flatnonzero(obs[EVADER]["action_mask"])[0])})
        before = env.positions[2:4]
        env.step({PURSUER: 0})
        moved += not np.array_equal(before, env.positions[2:4])
    assert moved > 0
    assert sol.horizon == 10


def test_theorem1_in_expectation_through_the_env():
    """DMP vs DMP under slip: the mean of min(T, H) over seeded episodes is the slip value V_H of
    the starts, within 4 standard errors (the test fails with probability about 6e-5 when right).
    Starts of finite E, where the slip changes the value most: an env that drops the slip (or
    slips one player only) is off by more than that."""
    q, H, games = 0.3, 15, 400
    game = Game("env1", rules=Rules(slip=q))
    sol = solve_slip(game.solution, q, horizon=H)
    env = TrackingEnv(game, horizon=H)
    centres = game.grid.centres
    es, ps = _starts(game, 8, 2, finite=True)
    played, value = [], []
    for i in range(games):
        e, p = es[i % len(es)], ps[i % len(ps)]
        played.append(_episode(env, sol, [*centres[e], *centres[p]], seed=10_000 + i))
        value.append(sol.value[e, p])
    diff = np.array(played, dtype=float) - np.array(value)
    se = diff.std(ddof=1) / np.sqrt(games)
    assert abs(diff.mean()) <= 4 * se + 1e-12, (diff.mean(), se)


def test_batched_env_slips_with_its_generator_and_not_at_slip_zero():
    import torch
    from tensordict import TensorDict

    def run(rules):
        env = BatchedTrackingEnv("env1", num_envs=16, horizon=50, rules=rules, seed=4)
        env.reset()
        out = []
        for _ in range(6):
            td = TensorDict({"evader": {"action": torch.zeros(16, 1, dtype=torch.int64)},
                             "pursuer": {"action": torch.zeros(16, 1, dtype=torch.int64)}}, [16])
            env.step(td)
            out.append(env.positions.copy())
            if env._done.any():
                break
        return np.array(out), env._rng.random()

    a, b, c = run(Rules()), run(Rules(slip=0.0)), run(Rules(slip=0.5))
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert not np.array_equal(a[0][: len(c[0])], c[0][: len(a[0])]) and a[1] != c[1]


def test_more_than_one_pursuer_is_refused_by_the_single_pursuer_envs():
    with pytest.raises(ValueError, match=r"key 'pursuers' = 2: this environment has one pursuer"):
        TrackingEnv("env1", rules=Rules(pursuers=2))
    with pytest.raises(ValueError, match=r"key 'pursuers' = 2"):
        BatchedTrackingEnv("env1", rules=Rules(pursuers=2))


@pytest.mark.parametrize("stay", [True, False])
def test_slip_off_the_centres_keeps_both_players_in_free_space(stay):
    env = TrackingEnv("env1", horizon=30, rules=Rules(slip=0.5, pursuer_stay=stay),
                      reset_options={"init": "perturbed"})
    env.reset(seed=1)
    for _ in range(300):
        if not env.agents:
            env.reset()
        env.step({EVADER if env.phase == 0 else PURSUER: 0})
        pos = env.positions.reshape(2, 2)
        assert env.game.in_free_space(pos).all() and env.game.snap(pos).max() == -1  # off-centre throughout
