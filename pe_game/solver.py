"""The escape-length table ``E`` of the discrete game (thesis chapter 3).

``E[e, p]`` (evader at free cell ``e``, pursuer at ``p``) is ``0`` where ``p`` does not see ``e``,
otherwise ``1 + min over evader moves e' of max over pursuer replies p' of E[e', p']``, and
infinite where the pursuer keeps sight forever. Infinity is the sentinel :data:`INF` inside the
project and ``-1`` in exported files.

Two implementations:

* :func:`escape_table` -- retrograde analysis. States are decided in increasing ``E``: a
  pursuer-to-move node ``(e', p)`` is decided (value ``k``) once all its replies have ``E <= k``,
  counted down by a counter per node; an evader-to-move state gets ``k + 1`` from the first of
  its successors decided. Each level is a few vectorised gathers over the frontier only, so the
  whole table costs ``O(n^2 * moves)`` instead of Algorithm 2's ``O(n^6)``.
* :func:`literal_algorithm2` -- Algorithm 2 of the thesis in plain Python loops, the test and
  benchmark reference. Line 8's min-max is evaluated for every entry of the table at every ``k``,
  as written; two readings are made explicit: line 9 writes only entries that are still infinite
  (the zeros of lines 2-5 are final: without this guard an unseen state could be overwritten),
  and the loop stops at the first ``k`` that sets nothing (no later ``k`` could set anything,
  since ``min max = k - 1`` needs an entry equal to ``k - 1``).

Replies: with ``pursuer_stay`` (default, thesis eqs. 3.3-3.5) the pursuer may stay; without it
(the author's released program) it must move. An agent with no legal move at all stays put.

Variants (:class:`~pe_game.rules.Rules`): ``moves = 8`` gives both players the diagonal moves of
:mod:`pe_game.grid` (the evader's sweeps add four diagonal shifts, the pursuer's replies are nine
columns); a sight range changes only the visibility table. :func:`literal_solution` builds every
table of a variant by plain loops (moves, visibility with its range, Algorithm 2), the slow twin
of :func:`solve` for each rule set.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pe_game import cache as table_cache
from pe_game.grid import Grid
from pe_game.limits import check_memory
from pe_game.maps import GameMap, MapError
from pe_game.rules import Rules
from pe_game.visibility import check_rule, visibility_table

#: Sentinel for an infinite escape length (larger than any finite one).
INF = np.int32(2**30)


def evader_moves(grid: Grid) -> np.ndarray:
    """``(n, moves)`` successor table of the evader, -1 = illegal; a cell without moves stays."""
    moves = grid.evader_next.copy()
    stuck = (moves < 0).all(axis=1)
    moves[stuck, 0] = np.flatnonzero(stuck)
    return moves


def pursuer_replies(grid: Grid, pursuer_stay: bool = True) -> np.ndarray:
    """``(n, moves + 1)`` reply table of the pursuer by action, -1 = not a reply.

    Column 0 (stay) is the pursuer's own cell when ``pursuer_stay``; otherwise -1, except for a
    cell with no legal move, which stays.
    """
    replies = grid.pursuer_next.copy()
    if not pursuer_stay:
        replies[:, 0] = -1
        stuck = (replies < 0).all(axis=1)
        replies[stuck, 0] = np.flatnonzero(stuck)
    return replies


def escape_table(
    visible: np.ndarray,
    grid: Grid,
    replies: np.ndarray,
    progress: bool = False,
) -> np.ndarray:
    """``E`` by level sweeps of retrograde analysis; int32 ``(n, n)``, :data:`INF` where the pursuer wins.

    Level ``k`` holds ``done = (E <= k)``, stored as ``done[p, y, x]`` with the evader on the full
    subcell grid (blocked subcells never done). A pursuer-to-move node ``(e', p)`` is lost for the
    pursuer when every reply ``p'`` has ``done[p', e']`` (a gather of whole rows); a visible state
    ``(e, p)`` gets ``E = k + 1`` when one evader move reaches a lost node (one shifted slice per
    evader move, or with 8-connectivity one separable pass over the 3 x 3 neighbourhood: a move
    into a blocked subcell or off the map never reaches a lost node, and every move into a free
    subcell is legal, diagonals included, see :mod:`pe_game.grid`). Each level costs a
    dozen passes over ``n^2`` bytes; there are ``max finite E + 1`` levels.

    Args:
        visible: ``(n, n)`` bool, ``visible[e, p]`` = pursuer at ``p`` sees evader at ``e``.
        grid: the grid whose free cells index ``visible``; the evader moves on it (must move;
            a cell without any legal move stays).
        replies: ``(n, b)`` pursuer replies, -1 = not a reply (see :func:`pursuer_replies`).
        progress: show a progress bar over decided states.
    """
    n = len(visible)
    H, W = grid.shape
    rows, cols = grid.cells[:, 0], grid.cells[:, 1]
    vis = np.zeros((n, H, W), dtype=bool)  # vis[p, y, x]
    vis[:, rows, cols] = visible.T
    done = np.zeros((n + 1, H, W), dtype=bool)  # row n: sentinel for "not a reply"
    done[:n, rows, cols] = ~visible.T
    done[n] = True
    undecided = vis.copy()
    E_grid = np.zeros((n, H, W), dtype=np.int32)
    E_grid[vis] = INF
    rep = np.where(replies >= 0, replies, n)
    stuck = np.zeros((H, W), dtype=bool)
    stuck[rows, cols] = (grid.evader_next < 0).all(axis=1)
    lost = np.empty((n, H, W), dtype=bool)
    reach = np.empty((n, H, W), dtype=bool)
    square = grid.moves == 8 and min(H, W) >= 2
    rows3 = np.empty((n, H, W), dtype=bool) if square else None
    bar = _progress(progress, total=int(visible.sum()), desc="solve E")
    k = 0
    while True:
        np.logical_and(done[rep[:, 0]], done[rep[:, 1]], out=lost)
        for col in range(2, rep.shape[1]):
            lost &= done[rep[:, col]]
        if square:
            _square_ring(lost, reach, rows3)
        else:
            reach.fill(False)
            for dy, dx in grid.evader_deltas.tolist():  # reach[:, y, x] |= lost[:, y + dy, x + dx]
                reach[:, _part(-dy, H), _part(-dx, W)] |= lost[:, _part(dy, H), _part(dx, W)]
        if stuck.any():
            reach[:, stuck] |= lost[:, stuck]
        reach &= undecided
        k += 1
        count = int(np.count_nonzero(reach))
        if count == 0:
            break
        E_grid[reach] = k
        done[:n] |= reach
        undecided &= ~reach
        bar.update(count)
        bar.set_postfix(level=k, refresh=False)
    bar.close()
    return np.ascontiguousarray(E_grid[:, rows, cols].T)


def _square_ring(lost: np.ndarray, out: np.ndarray, rows3: np.ndarray) -> None:
    """``out[:, y, x]`` = OR of ``lost`` over the eight neighbours of ``(y, x)`` (the 3 x 3
    square without its centre, off-map = False): the eight evader moves of 8-connectivity as a
    separable pass, the horizontal pair ``h`` first, then ``h | (h | lost)`` one row up and down
    (five array passes instead of eight shifted ones). Needs ``H, W >= 2``."""
    h = out  # the horizontal neighbours, built in ``out``
    np.logical_or(lost[:, :, :-2], lost[:, :, 2:], out=h[:, :, 1:-1])
    h[:, :, 0] = lost[:, :, 1]
    h[:, :, -1] = lost[:, :, -2]
    np.logical_or(h, lost, out=rows3)  # the whole row triple x - 1 .. x + 1
    out[:, 1:] |= rows3[:, :-1]
    out[:, :-1] |= rows3[:, 1:]


def _part(shift: int, size: int) -> slice:
    """The slice of the indices ``j`` in ``[0, size)`` for which ``j - shift`` is in ``[0, size)``
    too (``shift`` is -1, 0 or 1)."""
    return slice(max(shift, 0), size + min(shift, 0))


def literal_algorithm2(visible: np.ndarray, evader_next: np.ndarray, replies: np.ndarray) -> np.ndarray:
    """Thesis Algorithm 2, loop for loop (plain Python; for tests and benchmarks only)."""
    n = len(visible)
    inf = int(INF)
    vis = visible.tolist()
    moves = [[int(m) for m in row if m >= 0] for row in evader_next]
    reps = [[int(m) for m in row if m >= 0] for row in replies]
    E = [[inf] * n for _ in range(n)]  # line 1
    for e in range(n):  # lines 2-5
        for p in range(n):
            if not vis[e][p]:
                E[e][p] = 0
    for k in range(1, n * n + 1):  # line 6
        updates = []
        for e in range(n):  # line 7: the entire table is visited
            row_moves = moves[e]
            for p in range(n):
                best = inf
                for e2 in row_moves:  # line 8: min over e' of max over p'
                    row = E[e2]
                    worst = max(row[p2] for p2 in reps[p])
                    if worst < best:
                        best = worst
                if best == k - 1 and E[e][p] == inf:
                    updates.append((e, p))
        for e, p in updates:  # line 9
            E[e][p] = k
        if not updates:
            break
    return np.array(E, dtype=np.int32)


def literal_move_tables(grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """``(evader_next, pursuer_next)`` of ``grid`` by plain loops: each delta of its connectivity
    from each free subcell is legal when the target is a free subcell and the segment between
    the centres does not enter an obstacle's open interior (the exact ``interior`` test of
    :mod:`pe_game.visibility`, move by move). The slow twin of :class:`~pe_game.grid.Grid`'s tables."""
    from pe_game.visibility import prepare_polygons, segments_blocked

    polygons = prepare_polygons(grid.map, 2 * grid.res)
    pts = grid.scaled_centres

    def table(deltas):
        out = np.full((grid.n, len(deltas)), -1, dtype=np.int64)
        for i, (y, x) in enumerate(grid.cells.tolist()):
            for a, (dy, dx) in enumerate(deltas.tolist()):
                j = int(grid.index_of_cells(np.array([y + dy, x + dx])))
                if j >= 0 and not segments_blocked(pts[i : i + 1], pts[j : j + 1], polygons, "interior", eps=0)[0]:
                    out[i, a] = j
        return out

    return table(grid.evader_deltas), table(grid.pursuer_deltas)


def literal_solution(game_map: GameMap | str, res: int = 1, rules: Rules | None = None) -> Solution:
    """Every table of a rule set by plain loops, the slow twin of :func:`solve` (small maps only).

    Moves: :func:`literal_move_tables`. Visibility: the exact segment test of the rule pair by
    pair, and the squared distance against the range in Python integers (``Fraction``). ``E``:
    :func:`literal_algorithm2` on those tables (a cell without moves stays; without
    ``pursuer_stay`` the pursuer must move unless it has no move).
    """
    from fractions import Fraction

    from pe_game.visibility import prepare_polygons, segments_blocked

    rules = rules or Rules()
    grid = Grid(game_map, res, rules.moves)
    scale = 2 * grid.res
    polygons = prepare_polygons(grid.map, scale)
    pts = grid.scaled_centres
    evader_next, pursuer_next = literal_move_tables(grid)
    limit = None if rules.sight_range is None else Fraction(str(rules.sight_range)) * scale
    visible = np.zeros((grid.n, grid.n), dtype=bool)
    for e in range(grid.n):
        for p in range(grid.n):
            dy, dx = int(pts[e][0] - pts[p][0]), int(pts[e][1] - pts[p][1])
            near = limit is None or dy * dy + dx * dx <= limit * limit
            clear = not segments_blocked(pts[p : p + 1], pts[e : e + 1], polygons, rules.rule, eps=0)[0]
            visible[e, p] = e == p or (near and clear)
    stuck = (evader_next < 0).all(axis=1)
    evader_next[stuck, 0] = np.flatnonzero(stuck)
    replies = pursuer_next.copy()
    if not rules.pursuer_stay:
        replies[:, 0] = -1
        lone = (replies < 0).all(axis=1)
        replies[lone, 0] = np.flatnonzero(lone)
    E = literal_algorithm2(visible, evader_next, replies)
    return Solution(grid, rules.rule, rules.pursuer_stay, visible, E, 0.0, 0.0, False, rules.sight_range)


def _progress(enabled: bool, total: int, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, unit="state")


@dataclass
class Solution:
    """A solved discrete game: visibility, ``E`` and the move tables that define them."""

    grid: Grid
    rule: str
    pursuer_stay: bool
    visible: np.ndarray  # (n, n) bool
    E: np.ndarray  # (n, n) int32, INF = infinite
    visibility_seconds: float
    solve_seconds: float
    from_cache: bool = False
    sight_range: int | float | None = None  # unit cells; None = unbounded

    @property
    def n(self) -> int:
        return self.grid.n

    @property
    def rules(self) -> Rules:
        """The rules this table was solved for (``moves`` is the grid's)."""
        return Rules(self.rule, self.pursuer_stay, self.grid.moves, self.sight_range)

    @cached_property
    def evader_next(self) -> np.ndarray:
        return evader_moves(self.grid)

    @cached_property
    def replies(self) -> np.ndarray:
        return pursuer_replies(self.grid, self.pursuer_stay)

    @cached_property
    def pursuer_set(self) -> np.ndarray:
        """``(n, n)`` bool: pursuer data-set states, ``p`` sees ``e'`` now or after one move."""
        out = self.visible.copy()
        nxt = self.grid.pursuer_next
        for col in range(1, nxt.shape[1]):
            ok = nxt[:, col] >= 0
            out[:, ok] |= self.visible[:, nxt[ok, col]]
        return out

    @property
    def visible_states(self) -> int:
        return int(self.visible.sum())

    @property
    def pursuer_states(self) -> int:
        return int(self.pursuer_set.sum())

    @property
    def infinite_states(self) -> int:
        return int((self.E == INF).sum())

    @property
    def max_finite(self) -> int:
        finite = self.E[self.E != INF]
        return int(finite.max()) if finite.size else 0

    def exported_E(self) -> np.ndarray:
        """``E`` with -1 for infinity (the ``.npz`` export convention)."""
        return np.where(self.E == INF, -1, self.E).astype(np.int32)

    def summary(self) -> dict:
        """The numbers ``pe-game solve --json`` prints (``moves`` / ``range`` only for a variant)."""
        return {
            "map": self.grid.map.name,
            "map_digest": self.grid.map.digest(),
            "res": self.grid.res,
            "rule": self.rule,
            "pursuer_stay": self.pursuer_stay,
            **self.rules.variant(),
            "free_cells": self.n,
            "states": self.n * self.n,
            "visible_states": self.visible_states,
            "pursuer_states": self.pursuer_states,
            "infinite_states": self.infinite_states,
            "max_finite": self.max_finite,
            "visibility_seconds": round(self.visibility_seconds, 6),
            "solve_seconds": round(self.solve_seconds, 6),
            "from_cache": self.from_cache,
        }


def solve_bytes(grid: Grid) -> int:
    """Estimated peak bytes of :func:`solve` on ``grid`` from scratch: the level sweeps hold about
    a dozen boolean and integer arrays of ``n x H x W`` (free cells times the subcell grid) and
    the visibility table ``n x n``; measured peaks were at most 2/3 of this (env1-env3, res 2-4)."""
    h, w = grid.shape
    return 40 * grid.n * h * w + 10 * grid.n * grid.n


def resolve_rules(game_map, rules: Rules | None, rule: str = "thesis", pursuer_stay: bool = True) -> Rules:
    """The rules a call plays: ``rules`` when given; else the map file's ``[rules]`` (default
    :class:`Rules`) with the keyword arguments ``rule`` / ``pursuer_stay`` applied where they
    differ from their defaults. ``game_map`` may be a map, a grid or anything else (no map rules)."""
    if rules is not None:
        return rules
    grid_map = getattr(game_map, "map", game_map)
    base = getattr(grid_map, "rules", None) or Rules()
    check_rule(rule)
    changes = {}
    if rule != "thesis":
        changes["rule"] = rule
    if not pursuer_stay:
        changes["pursuer_stay"] = False
    return base.with_(**changes) if changes else base


def rules_grid(game_map: GameMap | str | Grid, res: int, rules: Rules) -> Grid:
    """``game_map`` as a :class:`Grid` with ``rules.moves``; a given grid must already have them."""
    if isinstance(game_map, Grid):
        if game_map.moves != rules.moves:
            raise MapError(f"key 'moves' = {rules.moves}: the grid given has moves = {game_map.moves}")
        return game_map
    return Grid(game_map, res, rules.moves)


def solve(
    game_map: GameMap | str | Grid,
    res: int = 1,
    rule: str = "thesis",
    pursuer_stay: bool = True,
    cache: bool = True,
    progress: bool = False,
    *,
    rules: Rules | None = None,
) -> Solution:
    """Solve a map at a resolution: visibility table, then ``E``; cached on disk by content.

    ``rules`` (a :class:`~pe_game.rules.Rules`) replaces ``rule`` and ``pursuer_stay`` when given
    (see :func:`resolve_rules`). ``cache=False`` recomputes (and does not touch the cache), so the
    reported times are true.
    """
    rules = resolve_rules(game_map, rules, rule, pursuer_stay)
    rule, pursuer_stay, sight = rules.rule, rules.pursuer_stay, rules.sight_range
    grid = rules_grid(game_map, res, rules)
    if cache:
        hit = table_cache.load(grid, rule, pursuer_stay, sight)
        if hit is not None:
            E = np.where(hit.E < 0, INF, hit.E).astype(np.int32)
            return Solution(
                grid, rule, pursuer_stay, hit.visible, E, hit.visibility_seconds, hit.solve_seconds, True, sight
            )
    check_memory(
        solve_bytes(grid),
        f"solving {grid.map.name} at res {grid.res} ({grid.n} free subcells)",
        "use a lower resolution or a smaller map",
    )
    vt = visibility_table(grid, rule, sight)
    t0 = time.perf_counter()
    E = escape_table(vt.visible, grid, pursuer_replies(grid, pursuer_stay), progress)
    solution = Solution(grid, rule, pursuer_stay, vt.visible, E, vt.seconds, time.perf_counter() - t0, False, sight)
    if cache:
        table_cache.store_or_warn(solution)
    return solution
