"""Exact values of the continuous game from off-centre positions (beyond the thesis).

Moves are one subcell long, so a player that starts at ``centre + d`` (``|d| < 1/(2r)`` on each
axis) stays at ``centre' + d`` for the whole game: the continuous game from an off-centre state is
the discrete game on two shifted lattices. Obstacles are unions of unit cells, so a move between
shifted points is legal exactly when the grid move between their cells is; only visibility
changes. Solving that discrete game with the shifted visibility gives the exact escape length of
the continuous game from that state (the thesis' generalization scenario starts there).

:class:`OffsetGames` solves and caches one game per offset pair ``(d_e, d_p)``; the ``dmp``
policy kind with ``offsets = "exact"`` plays its DMPs, and :func:`exact_escape_lengths` gives the
value of every state, e.g. to tell how far an *optimal* pair can agree with the cell reference.

A sight range carries over (the shifted visibility keeps it). With ``moves = 8`` the argument
fails: a shifted diagonal next to an obstacle corner enters the obstacle while the cell move does
not, so :class:`OffsetGames` refuses 8-connectivity with a one-line error.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from pe_game.grid import Grid
from pe_game.solver import INF, Solution, escape_table
from pe_game.visibility import ContinuousVisibility

#: offsets are rounded to this many decimals to key the games: policies see float32
#: observations (about 1e-6 absolute on these maps), so two positions of one game must share a key
OFFSET_DECIMALS = 5


def shifted_visibility(grid: Grid, continuous: ContinuousVisibility, d_e: np.ndarray, d_p: np.ndarray) -> np.ndarray:
    """``(n, n)`` bool ``[e, p]``: the pursuer at ``centre[p] + d_p`` sees the evader at ``centre[e] + d_e``."""
    c, n = grid.centres, grid.n
    e_index, p_index = np.repeat(np.arange(n), n), np.tile(np.arange(n), n)
    return continuous.visible(c[p_index] + np.asarray(d_p), c[e_index] + np.asarray(d_e)).reshape(n, n)


class OffsetGames:
    """Solutions of the shifted-lattice games of one solved game, cached by offset pair.

    Args:
        solution: the cell game (grid, rule, pursuer stay); its own table is the zero offset.
        max_cached: most offset solutions kept (least recently used ones are dropped).
    """

    def __init__(self, solution: Solution, max_cached: int = 4096):
        if solution.grid.moves != 4:
            raise ValueError(
                f"key 'moves' = {solution.grid.moves}: shifted-lattice (offset) games are exact for "
                "4 moves only (a shifted diagonal may cut an obstacle corner)"
            )
        self.base = solution
        self.grid = solution.grid
        self.continuous = ContinuousVisibility(self.grid.map, solution.rule, solution.sight_range)
        self.max_cached = max_cached
        self._cache: OrderedDict[tuple, Solution] = OrderedDict()
        self._ids: dict[tuple, int] = {}
        self._keys: list[tuple] = []
        self._last_keys: np.ndarray | None = None
        self._last_ids: np.ndarray | None = None

    def offsets(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(cells (N,), offsets (N, 2))``: the free subcell holding each point, and point - centre."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        cells = self.grid.points_to_cells(pts)
        if (cells < 0).any():
            bad = pts[cells < 0][0]
            raise ValueError(f"point {bad.tolist()} lies outside the free space")
        return cells, pts - self.grid.centres[cells]

    def solution(self, d_e: np.ndarray, d_p: np.ndarray) -> Solution:
        """The discrete game with the evader shifted by ``d_e`` and the pursuer by ``d_p``."""
        key = tuple(np.round(np.concatenate([d_e, d_p]), OFFSET_DECIMALS).tolist())
        if not any(key):
            return self.base
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        visible = shifted_visibility(self.grid, self.continuous, d_e, d_p)
        E = escape_table(visible, self.grid, self.base.replies)
        sol = Solution(self.grid, self.base.rule, self.base.pursuer_stay, visible, E, 0.0, 0.0,
                       sight_range=self.base.sight_range)
        self._cache[key] = sol
        if len(self._cache) > self.max_cached:
            self._cache.popitem(last=False)
        return sol

    def group_ids(self, e: np.ndarray, p: np.ndarray, ce: np.ndarray, cp: np.ndarray) -> np.ndarray:
        """``(N,)`` id of each state's offset game (see :meth:`by_id`); ``ce``/``cp`` = their cells.

        Ids are stable for the life of this object, so per-game tables can be indexed by them.
        """
        d = np.concatenate(
            [np.asarray(e, np.float64) - self.grid.centres[ce], np.asarray(p, np.float64) - self.grid.centres[cp]],
            axis=1,
        )
        keys = np.round(d, OFFSET_DECIMALS)
        if self._last_keys is not None and self._last_keys.shape == keys.shape and (self._last_keys == keys).all():
            return self._last_ids
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        ids = np.empty(len(uniq), dtype=np.int64)
        for i, row in enumerate(uniq):
            key = tuple(row.tolist())
            if key not in self._ids:
                self._ids[key] = len(self._keys)
                self._keys.append(key)
            ids[i] = self._ids[key]
        self._last_keys, self._last_ids = keys, ids[inverse.reshape(-1)]
        return self._last_ids

    @property
    def count(self) -> int:
        """Number of offset games given an id so far."""
        return len(self._keys)

    def by_id(self, game_id: int) -> Solution:
        """The solution of the offset game with this id."""
        key = np.asarray(self._keys[game_id])
        return self.solution(key[:2], key[2:])

    def groups(self, e: np.ndarray, p: np.ndarray):
        """Yield ``(rows, solution, e_cells, p_cells)`` for the states sharing an offset pair."""
        ce, _ = self.offsets(e)
        cp, _ = self.offsets(p)
        ids = self.group_ids(e, p, ce, cp)
        for g in np.unique(ids):
            rows = np.flatnonzero(ids == g)
            yield rows, self.by_id(int(g)), ce[rows], cp[rows]


def shared_offset_games(solution: Solution) -> OffsetGames:
    """The one :class:`OffsetGames` of ``solution`` (both players' policies share its solves)."""
    games = solution.__dict__.get("_offset_games")
    if games is None:
        games = OffsetGames(solution)
        solution.__dict__["_offset_games"] = games
    return games


def exact_escape_lengths(solution: Solution, e: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Exact escape length of the continuous game from each state ``(e, p)``, -1 = never."""
    games = shared_offset_games(solution)
    out = np.empty(len(np.asarray(e).reshape(-1, 2)), dtype=np.int64)
    for rows, sol, ce, cp in games.groups(e, p):
        vals = sol.E[ce, cp]
        out[rows] = np.where(vals == INF, -1, vals)
    return out
