"""The rules of the tracking game on arrays of games: one implementation for every batch size.

Positions are float64 ``(N, 2)`` arrays of ``(y, x)`` unit coordinates. One **time step**
(thesis 3.2) is two phases:

1. evader phase: the evader moves ``1 / r`` in one of four directions (it must move), deciding on
   ``(e_t, p_t)``;
2. pursuer phase: the pursuer stays or moves ``1 / r``, deciding on ``(e_{t+1}, p_t)``; then, if
   it does not see the evader, the evader has **escaped** (the game ends). The escape length is
   the number of time steps until escape (0 if not visible at the start).

A move is legal when the mover stays inside the map (closed rectangle) and its straight path does
not enter an obstacle's open interior. An illegal move leaves the mover in place and is flagged.

Speed: a position that sits on a subcell centre (within ``1e-9``) is recognised and the exact
precomputed tables are used (visibility table, move tables); other positions (e.g. after a
Gaussian perturbation) use the continuous geometric tests of :mod:`pe_game.visibility`, which
agree with the tables at centres. Positions reached by moves from a centre are put back exactly
on the next centre, so no rounding drift accumulates.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pe_game.grid import EVADER_DELTAS, PURSUER_DELTAS, Grid
from pe_game.maps import GameMap
from pe_game.solver import INF, Solution, solve
from pe_game.visibility import ContinuousVisibility, check_rule

#: Distance (unit coordinates) under which a point counts as sitting on a subcell centre.
SNAP_TOL = 1e-9
_DIAGONALS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])


class Game:
    """Static, precomputed tables of one game (map, resolution, rule) and its vectorised rules.

    Nothing here holds per-game state; every method maps arrays to new arrays.
    """

    def __init__(
        self,
        game_map: GameMap | str,
        res: int = 1,
        rule: str = "thesis",
        pursuer_stay: bool = True,
        solution: Solution | None = None,
    ):
        check_rule(rule)
        self.grid = solution.grid if solution is not None else Grid(game_map, res)
        self.map = self.grid.map
        self.res = self.grid.res
        self.rule = rule
        self.pursuer_stay = pursuer_stay
        self._solution = solution
        self.continuous = ContinuousVisibility(self.map, rule)
        self.bounds = np.array([self.map.height, self.map.width], dtype=np.float64)
        self._blocked_cells = self.map.blocked_cells()

    @cached_property
    def solution(self) -> Solution:
        """The solved table (visibility and ``E``), computed or loaded from the cache once."""
        if self._solution is None:
            self._solution = solve(self.grid, rule=self.rule, pursuer_stay=self.pursuer_stay)
        return self._solution

    @property
    def visible_table(self) -> np.ndarray:
        return self.solution.visible

    # -- positions -------------------------------------------------------------------------

    def snap(self, points: np.ndarray) -> np.ndarray:
        """Free-subcell number of points that sit on a subcell centre, else -1."""
        pts = np.asarray(points, dtype=np.float64)
        sub = np.rint(pts * self.res - 0.5)
        on_centre = (np.abs(pts - (sub + 0.5) / self.res) <= SNAP_TOL).all(axis=-1)
        cells = self.grid.index_of_cells(sub.astype(np.int64))
        return np.where(on_centre, cells, -1)

    def in_free_space(self, points: np.ndarray) -> np.ndarray:
        """True for finite points inside the map (closed) and outside every obstacle's interior.

        A point is inside an obstacle when four probes at distance ``1e-7`` around it (the four
        diagonal directions) all fall in blocked unit cells: exact away from ``1e-7`` of a
        corner, and points on an obstacle edge or the map border count as free.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        ok = np.isfinite(pts).all(axis=1)
        ok &= (pts >= 0).all(axis=1) & (pts <= self.bounds).all(axis=1)
        probes = np.where(ok[:, None], pts, 0)[:, None, :] + 1e-7 * _DIAGONALS
        cells = np.floor(probes).astype(np.int64)
        size = np.array([self.map.height, self.map.width])
        in_map = ((cells >= 0) & (cells < size)).all(axis=-1)
        cells = np.clip(cells, 0, size - 1)
        blocked = self._blocked_cells[cells[..., 0], cells[..., 1]] & in_map
        return ok & ~blocked.all(axis=1)

    # -- visibility ------------------------------------------------------------------------

    def visible(self, p: np.ndarray, e: np.ndarray) -> np.ndarray:
        """True where the pursuer at ``p`` sees the evader at ``e`` (``(N, 2)`` arrays)."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        e = np.asarray(e, dtype=np.float64).reshape(-1, 2)
        cp, ce = self.snap(p), self.snap(e)
        on_grid = (cp >= 0) & (ce >= 0)
        out = np.empty(len(p), dtype=bool)
        out[on_grid] = self.visible_table[ce[on_grid], cp[on_grid]]
        off = ~on_grid
        if off.any():
            out[off] = self.continuous.visible(p[off], e[off])
        return out

    # -- moves -----------------------------------------------------------------------------

    def _targets(self, pos: np.ndarray, deltas: np.ndarray) -> np.ndarray:
        return pos[:, None, :] + deltas[None, :, :] / self.res

    def masks(self, pos: np.ndarray, agent: str) -> np.ndarray:
        """``(N, A)`` bool legal-move mask for ``agent`` (``"evader"`` 4 moves, ``"pursuer"`` 5)."""
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        deltas = EVADER_DELTAS if agent == "evader" else PURSUER_DELTAS
        table = self.grid.evader_next if agent == "evader" else self.grid.pursuer_next
        cells = self.snap(pos)
        on = cells >= 0
        out = np.empty((len(pos), len(deltas)), dtype=bool)
        out[on] = table[cells[on]] >= 0
        off = np.flatnonzero(~on)
        if off.size:
            start = np.repeat(pos[off], len(deltas), axis=0)
            end = self._targets(pos[off], deltas).reshape(-1, 2)
            inside = (end >= 0).all(axis=1) & (end <= self.bounds).all(axis=1)
            clear = self.continuous.path_clear(start, end) & self.in_free_space(end)
            out[off] = (inside & clear).reshape(len(off), len(deltas))
        return out

    def move(self, pos: np.ndarray, actions: np.ndarray, agent: str) -> tuple[np.ndarray, np.ndarray]:
        """Apply actions; returns ``(new positions, illegal flags)``. Illegal moves stay put.

        Actions outside the action range count as illegal.
        """
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        actions = np.asarray(actions).reshape(-1)
        deltas = EVADER_DELTAS if agent == "evader" else PURSUER_DELTAS
        table = self.grid.evader_next if agent == "evader" else self.grid.pursuer_next
        n_act = len(deltas)
        in_range = (actions >= 0) & (actions < n_act)
        a = np.where(in_range, actions, 0).astype(np.int64)
        legal = self.masks(pos, agent)[np.arange(len(pos)), a] & in_range
        new = pos.copy()
        cells = self.snap(pos)
        on = legal & (cells >= 0)
        new[on] = self.grid.centres[table[cells[on], a[on]]]
        off = legal & (cells < 0)
        new[off] = pos[off] + deltas[a[off]] / self.res
        return new, ~legal

    # -- ground truth ----------------------------------------------------------------------

    def escape_length(self, e: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``E`` of the cells containing the points (int64, -1 = infinite); see :func:`points_to_cells`."""
        from pe_game.policies.base import points_to_cells

        ce = points_to_cells(self.grid, e)
        cp = points_to_cells(self.grid, p)
        out = np.full(len(ce), -1, dtype=np.int64)
        ok = (ce >= 0) & (cp >= 0)
        vals = self.solution.E[ce[ok], cp[ok]]
        out[ok] = np.where(vals == INF, -1, vals)
        return out


def evader_observation(e: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Thesis evader input ``[e_y, e_x, p_y, p_x]`` as float32 ``(N, 4)``."""
    return np.concatenate([e, p], axis=-1).astype(np.float32)


def pursuer_observation(e_next: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Thesis pursuer input ``[e'_y, e'_x, p_y, p_x]`` (evader already moved) as float32 ``(N, 4)``."""
    return np.concatenate([e_next, p], axis=-1).astype(np.float32)


@dataclass
class BatchResult:
    """Outcome of :func:`play`: per game escape length (-1 = kept in sight to the horizon)."""

    escape: np.ndarray  # (N,) int64
    trajectory: np.ndarray | None  # (T + 1, N, 4) float64 [e_y, e_x, p_y, p_x] or None
    illegal: np.ndarray  # (N, 2) int64 count of illegal moves (evader, pursuer)


def play(
    game: Game,
    evader,
    pursuer,
    e0: np.ndarray,
    p0: np.ndarray,
    horizon: int,
    record: bool = False,
    seed: int | None = None,
) -> BatchResult:
    """Play a batch of games between two policies (objects with ``reset`` and ``act``).

    Policies are always asked for the whole batch (so per-game state stays aligned); games that
    have ended ignore their actions and stay where they ended.
    """
    e = np.array(e0, dtype=np.float64).reshape(-1, 2)
    p = np.array(p0, dtype=np.float64).reshape(-1, 2)
    n = len(e)
    evader.reset(n, seed)
    pursuer.reset(n, None if seed is None else seed + 1)
    escape = np.where(game.visible(p, e), -1, 0).astype(np.int64)
    alive = escape < 0
    illegal = np.zeros((n, 2), dtype=np.int64)
    frames = [np.concatenate([e, p], axis=1)] if record else None
    for t in range(1, horizon + 1):
        if not alive.any():
            break
        mask_e = game.masks(e, "evader")
        a = np.asarray(evader.act(evader_observation(e, p), mask_e.astype(np.int8)), dtype=np.int64)
        e_new, bad_e = game.move(e, a, "evader")
        e = np.where(alive[:, None], e_new, e)
        mask_p = game.masks(p, "pursuer")
        b = np.asarray(pursuer.act(pursuer_observation(e, p), mask_p.astype(np.int8)), dtype=np.int64)
        p_new, bad_p = game.move(p, b, "pursuer")
        p = np.where(alive[:, None], p_new, p)
        illegal[:, 0] += bad_e & alive
        illegal[:, 1] += bad_p & alive
        lost = alive & ~game.visible(p, e)
        escape[lost] = t
        alive &= ~lost
        if record:
            frames.append(np.concatenate([e, p], axis=1))
    traj = np.stack(frames) if record else None
    return BatchResult(escape, traj, illegal)
