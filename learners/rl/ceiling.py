"""The exact ceiling of chapter 5: the best response to the loop evader.

:func:`loop_ceiling` is a dynamic programme over (loop index, pursuer lattice point) with the cap
as horizon. It is exact for any start point: the pursuer from ``p0`` moves on the lattice
``p0 + Z^2 / r``, so one programme per distinct lattice offset covers continuous starts too.
:class:`CeilingPolicy` plays it on cell states (a check that the programme is achievable).
"""

from __future__ import annotations

import numpy as np

from learners.rl.task import RLConfigError, RLTask


def _lattice(task: RLTask, offset: np.ndarray):
    """Free points ``(k + offset) / r`` of the map and their pursuer successors ``(n, A)`` (``A`` = 5,
    or 9 with ``moves = 8``; a diagonal's legality off the centres is the game's continuous rule,
    :meth:`pe_game.game.Game.masks`)."""
    game, r = task.game, task.res
    h, w = game.map.height * r, game.map.width * r
    ky = np.arange(h + 1)
    kx = np.arange(w + 1)
    ky = ky[(ky + offset[0]) <= h]
    kx = kx[(kx + offset[1]) <= w]
    grid = np.stack(np.meshgrid(ky, kx, indexing="ij"), axis=-1).reshape(-1, 2)
    pts = (grid + offset) / r
    free = game.in_free_space(pts)
    grid, pts = grid[free], pts[free]
    index = np.full((h + 2, w + 2), -1, dtype=np.int64)
    index[grid[:, 0], grid[:, 1]] = np.arange(len(grid))
    tgt = grid[:, None, :] + game.grid.pursuer_deltas[None]
    inside = (tgt >= 0).all(-1) & (tgt[..., 0] <= h) & (tgt[..., 1] <= w)
    succ = np.full(inside.shape, -1, dtype=np.int64)
    succ[inside] = index[tgt[..., 0][inside], tgt[..., 1][inside]]
    legal = game.masks(pts, "pursuer")
    succ = np.where(legal & (succ >= 0), succ, -1)
    succ[:, 0] = np.arange(len(grid))
    return grid, pts, index, succ


def ceiling_tables(task: RLTask, offset=(0.5, 0.5), horizon: int | None = None):
    """Dynamic programme of the best response to the loop on one lattice.

    Returns ``(pts, index, succ, V)`` with ``V[h, i, q]`` = most time steps in view within ``h``
    steps, evader at loop index ``i``, pursuer at lattice point ``q`` (before the evader moves).
    ``offset = (0.5, 0.5)`` is the lattice of the cell centres.
    """
    horizon = task.cap if horizon is None else horizon
    offset = np.asarray(offset, dtype=np.float64)
    _, pts, index, succ = _lattice(task, offset)
    loop_c = task.game.grid.centres[task.loop_cells]
    n, L = len(pts), len(loop_c)
    vis = task.game.visible(
        np.repeat(pts[None], L, 0).reshape(-1, 2), np.repeat(loop_c, n, 0)
    ).reshape(L, n)
    V = np.zeros((horizon + 1, L, n), dtype=np.int64)
    safe = np.maximum(succ, 0)
    for hh in range(1, horizon + 1):
        gain = np.where(vis, 1 + V[hh - 1], 0)  # (L, n): value of being at q' with evader at i'
        gain_next = np.roll(gain, -1, axis=0)  # row i: evader moves to i + 1
        cand = np.where(succ[None] >= 0, gain_next[:, safe], -1)  # (L, n, A)
        V[hh] = cand.max(axis=2)
    return pts, index, succ, V, vis


def loop_ceiling(task: RLTask, states: np.ndarray, horizon: int | None = None) -> np.ndarray:
    """Exact best-response time in view against the loop from each state, int64 ``(N,)``.

    The pursuer from ``p0`` moves on the lattice ``p0 + Z^2 / r``, so one dynamic programme per
    distinct lattice offset is exact for continuous starts too. States where the pursuer does
    not see the evader at the start score 0.
    """
    st = task.check_states(states, "states")
    horizon = task.cap if horizon is None else horizon
    r = task.res
    scaled = st[:, 2:] * r
    off = np.round(scaled - np.floor(scaled + 1e-9), 9)
    off = np.where(off >= 1, 0.0, off)
    k = np.rint(scaled - off).astype(np.int64)
    phase = task.loop_phase(st[:, :2])
    seen = task.game.visible(st[:, 2:], st[:, :2])
    out = np.zeros(len(st), dtype=np.int64)
    uniq, inv = np.unique(off, axis=0, return_inverse=True)
    for g, o in enumerate(uniq):
        sel = np.flatnonzero(inv.reshape(-1) == g)
        _, index, _, V, _ = ceiling_tables(task, o, horizon)
        q = index[k[sel, 0], k[sel, 1]]
        if (q < 0).any():
            raise RLConfigError(
                f"ceiling: pursuer start {st[sel[q < 0][0]].tolist()} is not a lattice point of the free space"
            )
        out[sel] = V[horizon, phase[sel], q]
    return np.where(seen, out, 0)


class CeilingPolicy:
    """The exact best response to the loop on cell states, as a :class:`Policy` (for checks).

    It counts its own time steps from ``reset``, so it must play a game from its first step with
    the horizon it was built for (``play(..., horizon=task.cap)``).
    """

    agent = "pursuer"
    name = "ceiling-pursuer"

    def __init__(self, task: RLTask, horizon: int | None = None):
        self.task = task
        self.horizon = task.cap if horizon is None else horizon
        _, self.index, self.succ, self.V, self.vis = ceiling_tables(task, (0.5, 0.5), self.horizon)
        self.t = 0

    def reset(self, n_games: int, seed: int | None = None) -> None:
        self.t = 0

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        rem = self.horizon - self.t  # decisions left including this one
        self.t += 1
        r = self.task.res
        ph = self.task.loop_phase(obs[:, :2].astype(np.float64))  # evader already at i + 1
        k = np.floor(obs[:, 2:].astype(np.float64) * r).astype(np.int64)
        q = self.index[k[:, 0], k[:, 1]]
        gain = np.where(self.vis, 1 + self.V[max(rem - 1, 0)], 0)  # (L, n)
        cand = np.where(self.succ[q] >= 0, gain[ph[:, None], np.maximum(self.succ[q], 0)], -1)
        return np.argmax(cand, axis=1).astype(np.int64)
