"""The batched two-pursuer env equals TwoPursuerEnv step for step under the same actions."""

from __future__ import annotations

import numpy as np
import pytest

from pe_game.benchmarks.env import random_legal
from pe_game.envs.batched_two import BatchedTwoPursuerEnv
from pe_game.envs.parallel import Phase
from pe_game.envs.two_pursuers import AGENTS, EVADER, PURSUERS, TwoPursuerEnv
from pe_game.rules import Rules

N = 24


def _starts(env: BatchedTwoPursuerEnv, rng) -> np.ndarray:
    """Seen cell states, a third of them moved off the centres by a quarter subcell (still free, seen)."""
    env.reset(seed=3)
    s = env.positions
    for k in range(0, N, 3):
        moved = s[k] + rng.choice([-0.25, 0.0, 0.25], size=6) / env.game.res
        try:
            env.reset_games(np.arange(N) == k, moved[None])
            s[k] = moved
        except ValueError:  # inside an obstacle or unseen: keep the centre state
            pass
    return s


@pytest.mark.parametrize(("game_map", "rules"), [("env1", None), ("env2", Rules(moves=8)), ("env1", Rules(sight_range=4))])
def test_batched_equals_single_step_for_step(game_map, rules):
    rng = np.random.default_rng(0)
    batched = BatchedTwoPursuerEnv(game_map, num_envs=N, horizon=25, rules=rules)
    starts = _starts(batched, rng)
    obs = batched.reset(states=starts)
    singles = [TwoPursuerEnv(map=batched.game, horizon=25) for _ in range(N)]
    for env, s in zip(singles, starts, strict=True):
        env.reset(options={"state": s.tolist()})
    live = np.ones(N, dtype=bool)
    for _ in range(2 * 25):
        movers = (EVADER,) if batched.phase == Phase.EVADER else PURSUERS
        actions = {a: random_legal(obs["action_mask"][a], rng) for a in movers}
        for a in movers:  # now and then an illegal in-range move (the mover stays)
            actions[a][rng.random(N) < 0.1] = batched.n_actions[a] - 1
        obs, rewards, term, trunc = batched.step(actions)
        for k in np.flatnonzero(live):
            o, r, te, tr, info = singles[k].step({a: int(actions[a][k]) for a in movers})
            assert np.array_equal(singles[k].positions, batched.positions[k])
            assert all(np.array_equal(o[a]["action_mask"].astype(bool), obs["action_mask"][a][k]) for a in AGENTS)
            assert np.array_equal(o[EVADER]["observation"], obs["observation"][k])
            assert all(r[a] == rewards[a][k] for a in AGENTS) and (te[EVADER], tr[EVADER]) == (term[k], trunc[k])
            assert info[EVADER]["illegal_moves"] == batched.illegal_moves[k, 0]
        if batched.phase == Phase.EVADER and batched.done.any():
            ended = batched.done
            live &= ~ended
            obs = batched.reset_games(ended)  # restarted games are no longer compared
    assert (~live).any()  # episodes ended (and were compared up to their end)


def test_draws_are_seen_and_seeded_and_bad_input_is_one_line():
    a, b = BatchedTwoPursuerEnv("env2", num_envs=300, seed=5), BatchedTwoPursuerEnv("env2", num_envs=300, seed=5)
    a.reset()
    b.reset()
    assert np.array_equal(a.positions, b.positions)
    vis = a.game.visible_table
    c = a._cells
    assert (vis[c[:, 0], c[:, 1]] | vis[c[:, 0], c[:, 2]]).all()
    before = a.positions
    for actions, message in (({EVADER: np.zeros(300, dtype=np.int64) + 4}, "out of range"),
                             ({EVADER: np.zeros(300)}, "integers"), ({PURSUERS[0]: np.zeros(300, dtype=int)}, "no actions")):
        with pytest.raises(ValueError, match=message) as info:
            a.step(actions)
        assert "\n" not in str(info.value) and np.array_equal(a.positions, before)
    a.step({EVADER: random_legal(a.observations()["action_mask"][EVADER], np.random.default_rng(0))})
    with pytest.raises(ValueError, match="partial reset"):
        a.reset_games(np.arange(300) == 0)
    with pytest.raises(ValueError, match="neither pursuer sees"):
        BatchedTwoPursuerEnv("env1").reset(states=[[0.5, 5.5, 4.5, 5.5, 4.5, 4.5]])


def test_batched_two_benchmark_smoke():
    from pe_game.benchmarks.two_pursuers import bench_two_batched

    out = bench_two_batched(0.05, batch=64)
    assert out["two_batched_time_steps_per_s"] > 0 and out["two_batched_episodes"] >= 0
