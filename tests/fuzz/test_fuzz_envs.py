"""Property tests of the environments under drawn actions: out-of-range, ill-typed and masked-out
moves. A bad action is refused with a one-line ``ValueError`` and leaves the state as it was; an
in-range illegal move leaves the mover in place and is reported; after every step the positions
lie in the free space and the mask of the mover offers a legal move."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pe_game.envs.batched import BatchedTrackingEnv
from pe_game.envs.parallel import EVADER, PURSUER, Phase, TrackingEnv

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MAPS = st.sampled_from(["env1", "env3"])

action = st.one_of(
    st.integers(-2, 6),
    st.integers(-2, 6).map(np.int64),
    st.booleans(),
    st.floats(-1, 6),
    st.sampled_from([None, "1", np.array([1]), np.array([1.0]), np.array([1, 2]), [1]]),
)


def _check_invariants(env: TrackingEnv, obs: dict) -> None:
    pos = env.positions.reshape(1, 4)
    assert env.game.in_free_space(pos[:, :2])[0] and env.game.in_free_space(pos[:, 2:])[0]
    mover = EVADER if env.phase == Phase.EVADER else PURSUER
    mask = obs[mover]["action_mask"]
    assert mask.dtype == np.int8 and mask.any()
    legal = env.game.masks(pos[:, :2] if mover == EVADER else pos[:, 2:], mover.split("_")[0])[0]
    assert (mask.astype(bool) == legal).all() or not legal.any()


@FAST
@given(MAPS, st.integers(0, 5), st.lists(st.tuples(action, action), min_size=1, max_size=30))
def test_tracking_env_under_drawn_actions(map_name, seed, moves):
    env = TrackingEnv(map_name, horizon=15)
    obs, _ = env.reset(seed=seed)
    _check_invariants(env, obs)
    for a_e, a_p in moves:
        if not env.agents:
            obs, _ = env.reset(seed=seed)
        before = env.state().copy()
        mover_is_evader = env.phase == Phase.EVADER
        mask = obs[EVADER if mover_is_evader else PURSUER]["action_mask"]
        try:
            obs, rewards, terms, truncs, infos = env.step({EVADER: a_e, PURSUER: a_p})
        except ValueError as exc:
            assert "\n" not in str(exc) and str(exc)
            assert (env.state() == before).all()  # refused: nothing changed
            continue
        chosen = int(np.asarray(a_e if mover_is_evader else a_p).reshape(()))
        moved = env.positions[:2] if mover_is_evader else env.positions[2:]
        was = before[:2] if mover_is_evader else before[2:4]
        illegal = infos[EVADER if mover_is_evader else PURSUER]["illegal"]
        assert illegal == (not mask[chosen])
        if illegal:  # the documented rule: an illegal move leaves the mover in place
            assert np.allclose(moved, was)
        assert rewards[PURSUER] == -rewards[EVADER] or rewards[PURSUER] == 0
        _check_invariants(env, obs)


dtypes = st.sampled_from([torch.int64, torch.int32, torch.uint8, torch.float32, torch.bool])


@FAST
@given(MAPS, st.integers(1, 6), st.lists(st.tuples(dtypes, st.integers(-2, 6), st.integers(-2, 6)), min_size=1,
                                         max_size=12))
def test_batched_env_under_drawn_actions(map_name, n, moves):
    env = BatchedTrackingEnv(map_name, num_envs=n, horizon=10, seed=0)
    td = env.reset()
    for dtype, lo, hi in moves:
        gen = torch.Generator().manual_seed(lo * 31 + hi)
        acts = {g: torch.randint(min(lo, hi), max(lo, hi) + 1, (n, 1), generator=gen).to(dtype)
                for g in ("evader", "pursuer")}
        for g, a in acts.items():
            td.set((g, "action"), a)
        before = env.positions.copy()
        phase = env.phase
        try:
            out = env.step(td)
        except ValueError as exc:
            assert "\n" not in str(exc) and str(exc)
            assert (env.positions == before).all() and env.phase == phase
            continue
        pos = env.positions
        assert env.game.in_free_space(pos[:, :2]).all() and env.game.in_free_space(pos[:, 2:]).all()
        group = "evader" if phase == Phase.EVADER else "pursuer"
        mask = td.get((group, "action_mask")).reshape(n, -1).numpy()
        chosen = acts[group].reshape(n).long().numpy()
        stayed = ~mask[np.arange(n), chosen]
        cols = slice(0, 2) if group == "evader" else slice(2, 4)
        assert np.allclose(pos[stayed, cols], before[stayed, cols])
        td = out["next"]
        if td.get("done").any():
            td = env.reset()
        for g in ("evader", "pursuer"):
            assert td.get((g, "action_mask")).reshape(n, -1).any(dim=1).all()
