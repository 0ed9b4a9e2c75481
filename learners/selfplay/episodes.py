"""One iteration's games: each player's explored first decisions against the best response.

One :class:`~pe_game.envs.batched.BatchedTrackingEnv` holds ``2 N`` games: block A (the first
``N``) where the evader learns, block B where the pursuer learns.

* Block A: the start state is uniform over the visible states with finite ``E`` (where ``E`` is
  infinite the evader's gap is 0 whatever it does); the greedy evader network plays the
  pursuer's best response ``BR_p``.
* Block B: the start state lies where ``E`` is infinite with probability ``focus`` (where one
  leak of the pursuer lets the best-responding evader out of the whole region that sight can be
  kept in forever), else uniform over the visible states; the evader's first move is uniform
  over its legal moves, so that every pursuer decision state ``(e', p)`` occurs; then the
  evader's best response ``BR_e`` plays the greedy pursuer network.

The learner's first decision in each game is the exploring one (exploring starts): an action
uniform over its legal non-greedy moves; every later decision of both sides is deterministic.
The return ``G`` is the escape time (time steps, capped at ``H``); the baseline ``b`` is the
return of the greedy action in the same state, read exactly off the oracle's values (evader:
``W(s)``; pursuer at ``(e', p)``: ``1 + V(e', p_g)``, ``p_g`` the greedy move; both capped), so
``G - b`` is the exact advantage ``Q(s, a) - Q(s, greedy)`` of the explored action (greedy
decisions give ``G == b`` in every game).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from learners.selfplay.oracle import Tables
from pe_game.game import Game
from pe_game.solver import INF, Solution


@dataclass
class Decisions:
    """One player's explored decisions of an iteration: ``obs`` float32 ``(N, 4)``, ``mask``
    bool ``(N, A)``, ``action`` int64 ``(N,)``, ``ret`` / ``base`` float64 ``(N,)`` escape
    lengths (time steps) of the explored and of the greedy first action, ``greedy`` int64,
    ``cells`` int64 ``(N, 2)`` the decision state ``(e, p)`` (``(e', p)`` for the pursuer)."""

    obs: np.ndarray
    mask: np.ndarray
    action: np.ndarray
    greedy: np.ndarray
    ret: np.ndarray
    base: np.ndarray
    cells: np.ndarray

    def advantages(self, agent: str, horizon: int) -> np.ndarray:
        """``(N,)`` float32 advantage in units of ``H``: positive = better for ``agent``."""
        diff = (self.ret - self.base) / horizon
        return (-diff if agent == "evader" else diff).astype(np.float32)


def make_env(game: Game, episodes: int, horizon: int):
    """The batched torchrl env of a run: ``2 * episodes`` games (block A, then block B)."""
    from pe_game.envs.batched import BatchedTrackingEnv

    return BatchedTrackingEnv(game, num_envs=2 * episodes, horizon=horizon)


def _cells(grid, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell numbers of the two points of centre observations ``(N, 4)`` (-1 off the grid)."""
    sub = np.floor(np.asarray(obs, dtype=np.float64) * grid.res).astype(np.int64)
    return grid.index[sub[:, 0], sub[:, 1]], grid.index[sub[:, 2], sub[:, 3]]


def _uniform_choice(rng: np.random.Generator, allowed: np.ndarray) -> np.ndarray:
    """Per row, a uniformly random column among the True ones of ``allowed`` (``(N, A)``)."""
    u = rng.random(allowed.shape)
    return np.argmax(np.where(allowed, u, -1.0), axis=1).astype(np.int64)


def _explore(rng: np.random.Generator, mask: np.ndarray, greedy: np.ndarray) -> np.ndarray:
    """Uniform over the legal non-greedy actions; the greedy one where it is the only legal one."""
    others = mask & (np.arange(mask.shape[1])[None, :] != greedy[:, None])
    pick = _uniform_choice(rng, others)
    return np.where(others.any(axis=1), pick, greedy)


def _reset(env, sol: Solution, rng: np.random.Generator, focus: float) -> TensorDict:
    """Draw the start states of both blocks and reset ``env`` to them."""
    n, N = sol.n, env.num_envs // 2
    visible = np.flatnonzero(sol.visible.ravel())
    finite = np.flatnonzero((sol.visible & (sol.E != INF)).ravel())
    if finite.size == 0:  # every visible state has infinite E: block A plays uniform visible states
        finite = visible
    infinite = np.flatnonzero((sol.visible & (sol.E == INF)).ravel())
    start_b = rng.choice(visible, N)
    if focus > 0 and infinite.size:
        start_b = np.where(rng.random(N) < focus, rng.choice(infinite, N), start_b)
    start = np.concatenate([rng.choice(finite, N), start_b])
    e0, p0 = np.divmod(start, n)
    S = np.concatenate([sol.grid.centres[e0], sol.grid.centres[p0]], axis=1)
    env.set_seed(int(rng.integers(2**31)))
    return env.reset(TensorDict({"init_state": torch.from_numpy(S)}, batch_size=[env.num_envs]), set_state=True)


def collect(env, sol: Solution, tables: Tables, rng: np.random.Generator, explore: bool = True,
            focus: float = 0.0) -> dict[str, Decisions]:
    """Play one iteration's games (module docstring); returns both players' decisions.

    ``env`` is a :class:`~pe_game.envs.batched.BatchedTrackingEnv` of ``2 N`` games over
    ``sol``'s game, driven with ``step_and_maybe_reset``; games that end are reset by torchrl and
    ignored from then on. ``explore=False`` plays the greedy action at the decision too (then
    ``ret == base`` exactly).
    """
    B = env.num_envs
    N, H = B // 2, env.horizon
    td = _reset(env, sol, rng, focus)
    pursuer_learns = np.arange(B) >= N
    steps = np.zeros(B, dtype=np.int64)
    active = np.ones(B, dtype=bool)
    rec = {}
    for k in range(2 * H):
        group, idle = ("evader", "pursuer") if k % 2 == 0 else ("pursuer", "evader")
        obs = td[group, "observation"][:, 0].numpy()
        mask = td[group, "action_mask"][:, 0].numpy().astype(bool)
        i, j = _cells(sol.grid, obs)
        if group == "evader":
            a = np.where(pursuer_learns, tables.br_e[i, j], tables.greedy_e[i, j])
        else:
            a = np.where(pursuer_learns, tables.greedy_p[i, j], tables.br_p[i, j])
        if k == 0:  # block B: the evader's first move is uniform (pursuer decision states (e', p))
            a[N:] = _uniform_choice(rng, mask[N:])
        if k < 2:  # the learner's first decision: block A at k = 0, block B at k = 1
            own = slice(0, N) if group == "evader" else slice(N, B)
            greedy = a[own].copy()
            if explore:
                a[own] = _explore(rng, mask[own], greedy)
            rec[group] = (obs[own].copy(), mask[own].copy(), a[own].copy(), greedy, np.stack([i[own], j[own]], axis=1))
        td[group, "action"] = torch.from_numpy(a)[:, None]
        td[idle, "action"] = torch.zeros(B, 1, dtype=torch.int64)
        out, td = env.step_and_maybe_reset(td)
        if group == "pursuer":
            steps += active
            active &= ~out["next", "done"][:, 0].numpy()
            if not active.any():
                break
    ret = np.minimum(steps, H).astype(np.float64)
    return {"evader": _evader_decisions(tables, rec["evader"], ret[:N], H),
            "pursuer": _pursuer_decisions(sol, tables, rec["pursuer"], ret[N:], H)}


def _evader_decisions(tables: Tables, rec: tuple, ret: np.ndarray, H: int) -> Decisions:
    obs, mask, action, greedy, cells = rec
    base = np.minimum(tables.W[cells[:, 0], cells[:, 1]], float(H))
    return Decisions(obs, mask, action, greedy, ret, base, cells)


def _pursuer_decisions(sol: Solution, tables: Tables, rec: tuple, ret: np.ndarray, H: int) -> Decisions:
    obs, mask, action, greedy, cells = rec
    e_next, p = cells[:, 0], cells[:, 1]
    p_g = sol.grid.pursuer_next[p, greedy]
    p_g = np.where(p_g >= 0, p_g, p)
    base = np.minimum(1.0 + tables.V[e_next, p_g], float(H))
    return Decisions(obs, mask, action, greedy, ret, base, cells)
