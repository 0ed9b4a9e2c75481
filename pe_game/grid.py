"""The discrete game board: free (sub)cells of a map at resolution ``r`` and their move tables.

At resolution ``r`` each unit cell is split into ``r x r`` subcells; subcell ``(i, j)`` has centre
``((i + 0.5) / r, (j + 0.5) / r)`` in unit coordinates. Free subcells are numbered in row-major
order; every per-state table of the project is indexed by these numbers.

Actions (thesis section 4.1): the evader must move, ``0 right, 1 up, 2 left, 3 down``; the pursuer
may also stay, ``0 stay, 1 right, 2 up, 3 left, 4 down``. A move between two free neighbouring
subcell centres never enters an obstacle (both subcells lie outside every obstacle's interior and
the segment lies in their union), so legality on the grid is "the neighbour is a free subcell".

With ``moves = 8`` (8-connectivity, both players) the diagonal moves follow the four straight
ones, counter-clockwise from up-right: evader ``4 up-right, 5 up-left, 6 down-left,
7 down-right``, pursuer ``5 up-right, 6 up-left, 7 down-left, 8 down-right`` (so actions 0..3 of
the evader and 0..4 of the pursuer mean what they mean with 4 moves). A diagonal move is one
subcell along each axis (``sqrt(2) / r`` long).

**Corner rule.** A diagonal move is legal when its target subcell is free and the segment between
the two centres does not enter any obstacle's *open* interior. Obstacles are unions of unit cells,
so each subcell lies wholly inside or outside every obstacle; the segment runs through the open
squares of its two end subcells and their one shared corner point. A point of an obstacle's open
interior has a neighbourhood inside the obstacle, which would meet the free end squares, so the
corner point is never interior and the rule reduces to "the target subcell is free". In
particular a diagonal that squeezes between two obstacles touching at that corner (both side
subcells blocked, one by each) is legal, as is a diagonal that cuts past one obstacle's convex
corner: the segment only touches their boundaries. ``tests/core/test_rules.py`` checks this
against the exact interior test of :mod:`pe_game.visibility`.
"""

from __future__ import annotations

from enum import IntEnum
from functools import cached_property

import numpy as np

from pe_game.maps import GameMap, MapError, load_map

#: Largest resolution accepted (subcells per unit side).
MAX_RESOLUTION = 64


class EvaderAction(IntEnum):
    """Evader actions, thesis encoding (eq. 3.1). Deltas are ``(dy, dx)`` in subcells."""

    RIGHT = 0
    UP = 1
    LEFT = 2
    DOWN = 3


class PursuerAction(IntEnum):
    """Pursuer actions, thesis encoding (eq. 3.2). Deltas are ``(dy, dx)`` in subcells."""

    STAY = 0
    RIGHT = 1
    UP = 2
    LEFT = 3
    DOWN = 4


#: (dy, dx) per evader action, in subcell steps.
EVADER_DELTAS = np.array([[0, 1], [-1, 0], [0, -1], [1, 0]], dtype=np.int64)
#: (dy, dx) per pursuer action, in subcell steps (row 0 = stay).
PURSUER_DELTAS = np.array([[0, 0], [0, 1], [-1, 0], [0, -1], [1, 0]], dtype=np.int64)
N_EVADER_ACTIONS = 4
N_PURSUER_ACTIONS = 5
#: (dy, dx) of the diagonal moves with 8-connectivity: up-right, up-left, down-left, down-right.
DIAGONAL_DELTAS = np.array([[-1, 1], [-1, -1], [1, -1], [1, 1]], dtype=np.int64)
#: (dy, dx) per evader / pursuer action, by connectivity (4 or 8).
EVADER_DELTAS_BY_MOVES = {4: EVADER_DELTAS, 8: np.concatenate([EVADER_DELTAS, DIAGONAL_DELTAS])}
PURSUER_DELTAS_BY_MOVES = {4: PURSUER_DELTAS, 8: np.concatenate([PURSUER_DELTAS, DIAGONAL_DELTAS])}


def n_actions(moves: int = 4) -> dict[str, int]:
    """Number of actions of each agent with ``moves``-connectivity (4 -> 4 and 5, 8 -> 8 and 9)."""
    return {"evader": moves, "pursuer": moves + 1}


def check_moves(moves) -> int:
    """Validate a connectivity (4 or 8)."""
    if isinstance(moves, bool) or moves not in EVADER_DELTAS_BY_MOVES:
        raise MapError(f"key 'moves' = {moves!r}: must be 4 or 8")
    return int(moves)


def check_resolution(res) -> int:
    """Validate a resolution (an integer in ``[1, MAX_RESOLUTION]``)."""
    if isinstance(res, bool) or not isinstance(res, int | np.integer):
        raise MapError(f"resolution {res!r}: must be an integer >= 1")
    if not 1 <= int(res) <= MAX_RESOLUTION:
        raise MapError(f"resolution {res!r}: must be between 1 and {MAX_RESOLUTION}")
    return int(res)


class Grid:
    """Free subcells of ``game_map`` at resolution ``res``, moves with ``moves``-connectivity.

    Attributes:
        map, res: the map and resolution.
        shape: ``(height * res, width * res)`` subcells.
        cells: ``(n, 2)`` int64 ``(row, col)`` of each free subcell, row-major order.
        centres: ``(n, 2)`` float64 ``(y, x)`` centres in unit coordinates.
        index: ``shape`` int64 array, free-subcell number or -1 where blocked.
        moves: 4 or 8 (connectivity of both players).
        evader_deltas, pursuer_deltas: ``(A, 2)`` int64 ``(dy, dx)`` per action, in subcells.
        evader_next: ``(n, moves)`` int64, neighbour number per evader action, -1 if illegal.
        pursuer_next: ``(n, moves + 1)`` int64, per pursuer action (column 0 = stay = self), -1 if
            illegal.
    """

    def __init__(self, game_map: GameMap | str, res: int = 1, moves: int = 4):
        self.map = load_map(game_map)
        self.res = check_resolution(res)
        self.moves = check_moves(moves)
        self.evader_deltas = EVADER_DELTAS_BY_MOVES[self.moves]
        self.pursuer_deltas = PURSUER_DELTAS_BY_MOVES[self.moves]
        r = self.res
        blocked = np.repeat(np.repeat(self.map.blocked_cells(), r, axis=0), r, axis=1)
        self.shape = blocked.shape
        self.free = ~blocked
        self.cells = np.argwhere(self.free).astype(np.int64)
        self.n = len(self.cells)
        self.index = np.full(self.shape, -1, dtype=np.int64)
        self.index[self.cells[:, 0], self.cells[:, 1]] = np.arange(self.n)
        self.centres = (self.cells + 0.5) / r
        self.evader_next = self._neighbours(self.evader_deltas)
        self.pursuer_next = self._neighbours(self.pursuer_deltas)

    def _neighbours(self, deltas: np.ndarray) -> np.ndarray:
        target = self.cells[:, None, :] + deltas[None, :, :]
        rows, cols = target[..., 0], target[..., 1]
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        out = np.full(rows.shape, -1, dtype=np.int64)
        out[inside] = self.index[rows[inside], cols[inside]]
        return out

    @cached_property
    def scaled_centres(self) -> np.ndarray:
        """Centres times ``2 r`` as exact integers (``2 i + 1``), for exact geometry."""
        return 2 * self.cells + 1

    def cell_of_point(self, points: np.ndarray) -> np.ndarray:
        """Number of the free subcell containing each ``(y, x)`` point, -1 if outside or blocked.

        A point on a subcell boundary belongs to the subcell below/right of it (floor rule).
        """
        pts = np.asarray(points, dtype=np.float64)
        finite = np.isfinite(pts).all(axis=-1)
        sub = np.floor(np.where(finite[..., None], pts, -1.0) * self.res).astype(np.int64)
        rows, cols = sub[..., 0], sub[..., 1]
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        out = np.full(rows.shape, -1, dtype=np.int64)
        out[inside] = self.index[rows[inside], cols[inside]]
        return out

    def points_to_cells(self, points: np.ndarray) -> np.ndarray:
        """Free subcell containing each ``(y, x)`` point (``(N, 2)``), for policies defined on cells.

        The subcell whose square contains the point; a point on a boundary between subcells goes
        to the lower/right one, or, when that one is blocked or off the map, to a free neighbour
        above/left (points of the free space on an obstacle edge or the map border). -1 if none
        is free.
        """
        pts = np.asarray(points, dtype=np.float64)
        cells = self.cell_of_point(pts)
        tiny = 1e-9
        for dy, dx in ((-tiny, 0.0), (0.0, -tiny), (-tiny, -tiny)):
            missing = cells < 0
            if not missing.any():
                break
            cells[missing] = self.cell_of_point(pts[missing] + np.array([dy, dx]))
        return cells

    def index_of_cells(self, cells: np.ndarray) -> np.ndarray:
        """Free-subcell numbers of integer ``(row, col)`` subcells (-1 where not free)."""
        c = np.asarray(cells, dtype=np.int64)
        inside = (c[..., 0] >= 0) & (c[..., 0] < self.shape[0]) & (c[..., 1] >= 0) & (c[..., 1] < self.shape[1])
        out = np.full(c.shape[:-1], -1, dtype=np.int64)
        out[inside] = self.index[c[..., 0][inside], c[..., 1][inside]]
        return out

    def __repr__(self) -> str:
        moves = "" if self.moves == 4 else f", moves={self.moves}"
        return f"Grid({self.map.name!r}, res={self.res}{moves}, free={self.n})"
