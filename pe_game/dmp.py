"""Deterministic motion policies (DMPs, thesis section 3.2) and a discrete game runner.

All functions work on arrays of free-cell numbers (a batch of games) and return action arrays in
the thesis encoding (:class:`~pe_game.grid.EvaderAction`, :class:`~pe_game.grid.PursuerAction`).
The pursuer replies considered are those of the solved table (with or without staying), so that
DMP against DMP realises ``E`` exactly (Theorem 1) for either ``pursuer_stay`` option.

Evader, ``E[e, p]`` finite (eq. 3.4): the move ``e'`` minimising ``max_{p'} E[e', p']`` over the
pursuer's replies ``p'``; ties to the lowest action index. The same rule is applied at ``E = 0``
(the game is already over there; it only matters for completeness).

Evader, ``E[e, p]`` infinite (the thesis allows any strategy; default = the author's released
code): the move minimising ``E[e', p]`` (pursuer assumed to stay); ties to the largest distance
from the pursuer, then to the lowest action index.

Pursuer, given the evader's new cell ``e'`` and its own cell ``p`` (the data-set form, equal to
eqs. 3.3 and 3.5 whenever the evader plays its DMP): stay if ``E[e', p]`` is infinite (and
staying is a reply); otherwise the reply maximising ``E[e', p']``, ties to the one closest to
``e'`` (Euclidean distance of centres), then to the lowest action index.

Illegal moves never win a comparison. Distances are compared exactly, as integer squared
distances in subcell units.
"""

from __future__ import annotations

import numpy as np

from pe_game.grid import PursuerAction
from pe_game.solver import INF, Solution

_NEVER = np.int64(np.iinfo(np.int64).max)


def _dist2(grid, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = grid.cells[a] - grid.cells[b]
    return (d * d).sum(axis=-1)


def evader_values(sol: Solution, e: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``(N, 4)`` int64: ``max over replies p' of E[e', p']`` per evader action (INF+ if illegal)."""
    e = np.asarray(e, dtype=np.int64)
    p = np.asarray(p, dtype=np.int64)
    moves = sol.grid.evader_next[e]  # (N, 4)
    reps = sol.replies[p]  # (N, 5)
    out = np.full(moves.shape, int(INF) + 1, dtype=np.int64)
    for a in range(moves.shape[1]):
        legal = moves[:, a] >= 0
        e2 = np.where(legal, moves[:, a], 0)
        vals = np.where(reps >= 0, sol.E[e2[:, None], np.where(reps >= 0, reps, 0)], -1)
        out[legal, a] = vals.max(axis=1)[legal]
    return out


def evader_dmp(sol: Solution, e: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Evader DMP actions for games at cells ``e`` (evader) and ``p`` (pursuer)."""
    e = np.asarray(e, dtype=np.int64)
    p = np.asarray(p, dtype=np.int64)
    values = evader_values(sol, e, p)
    finite_action = np.argmin(values, axis=1)
    # infinite case: minimise E[e', p], ties to the largest distance from the pursuer
    moves = sol.grid.evader_next[e]
    legal = moves >= 0
    e2 = np.where(legal, moves, 0)
    stay_vals = np.where(legal, sol.E[e2, p[:, None]].astype(np.int64), _NEVER)
    dist = _dist2(sol.grid, e2, np.broadcast_to(p[:, None], e2.shape))
    best = stay_vals == stay_vals.min(axis=1, keepdims=True)
    infinite_action = np.argmax(np.where(best, dist, -1), axis=1)  # first of the farthest
    return np.where(sol.E[e, p] == INF, infinite_action, finite_action).astype(np.int64)


def pursuer_dmp(sol: Solution, e_next: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Pursuer DMP actions knowing the evader's new cells ``e_next``; pursuer at cells ``p``."""
    e_next = np.asarray(e_next, dtype=np.int64)
    p = np.asarray(p, dtype=np.int64)
    reps = sol.replies[p]  # (N, 5)
    legal = reps >= 0
    r = np.where(legal, reps, 0)
    vals = np.where(legal, sol.E[e_next[:, None], r].astype(np.int64), -1)
    dist = _dist2(sol.grid, r, np.broadcast_to(e_next[:, None], r.shape))
    best = vals == vals.max(axis=1, keepdims=True)
    action = np.argmin(np.where(best, dist, _NEVER), axis=1)  # first of the closest
    stay = (sol.E[e_next, p] == INF) & legal[:, PursuerAction.STAY]
    return np.where(stay, PursuerAction.STAY, action).astype(np.int64)


def play_discrete(
    sol: Solution,
    e0: np.ndarray,
    p0: np.ndarray,
    horizon: int,
    evader=evader_dmp,
    pursuer=pursuer_dmp,
    record: bool = False,
):
    """Play games on cells (thesis time step: evader moves, then the pursuer sees ``e_{t+1}``).

    ``evader(sol, e, p)`` and ``pursuer(sol, e_next, p)`` return action arrays; an illegal action
    leaves the mover in place. Returns the escape length per game (0 if not visible at the start,
    -1 if sight is kept for ``horizon`` time steps) and, with ``record``, the ``(T + 1, N, 2)``
    cell trajectories of evader and pursuer.
    """
    e = np.array(e0, dtype=np.int64, copy=True)
    p = np.array(p0, dtype=np.int64, copy=True)
    n = len(e)
    escape = np.where(sol.visible[e, p], -1, 0)
    alive = escape == -1
    path_e, path_p = [e.copy()], [p.copy()]
    grid = sol.grid
    for t in range(1, horizon + 1):
        if not alive.any():
            break
        idx = np.flatnonzero(alive)
        a = evader(sol, e[idx], p[idx])
        nxt = grid.evader_next[e[idx], a]
        e[idx] = np.where(nxt >= 0, nxt, e[idx])
        b = pursuer(sol, e[idx], p[idx])
        nxt = grid.pursuer_next[p[idx], b]
        p[idx] = np.where(nxt >= 0, nxt, p[idx])
        lost = ~sol.visible[e[idx], p[idx]]
        escape[idx[lost]] = t
        alive[idx[lost]] = False
        if record:
            path_e.append(e.copy())
            path_p.append(p.copy())
    assert len(escape) == n
    if record:
        return escape, np.stack([np.stack(path_e), np.stack(path_p)], axis=-1)
    return escape
