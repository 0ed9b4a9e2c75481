"""The game with two pursuers and one evader: exact escape length ``E2`` on ``n^3`` cell states.

A state is ``(e, p0, p1)`` (free-cell numbers of the evader and the two pursuers). The evader is
**seen** when either pursuer sees it (the single-pursuer visibility table, pursuer by pursuer;
pursuers do not block sight). One time step:

1. the evader moves (it must move; a cell without a legal move stays), knowing ``(e, p0, p1)``;
2. both pursuers move **at once** (each stays or moves), both knowing the evader's new cell
   ``e'`` and each other's cell: one joint reply ``(p0', p1')`` out of up to ``5 x 5``;
3. if neither pursuer sees the evader, the evader has escaped.

``E2[e, p0, p1]`` is ``0`` where the evader is not seen, otherwise
``1 + min over e' of max over joint replies (p0', p1') of E2[e', p0', p1']``, and infinite
(:data:`~pe_game.solver.INF`) where the pursuers keep sight forever. The pursuers are one team
with one objective and full information, so letting ``pursuer_1`` move after seeing
``pursuer_0``'s move gives the same value (a max over ``p0'`` of a max over ``p1'`` is the max
over the pairs): the simultaneous joint reply loses nothing and keeps one time step one
evader phase and one pursuer phase, as in the single-pursuer game.

Both pursuers use the same reply table (:func:`pe_game.solver.pursuer_replies`, with or without
staying) and the evader the same move table (:func:`pe_game.solver.evader_moves`), both read from
the :class:`~pe_game.grid.Grid`, so the solver follows the grid's move set. ``E2`` is symmetric in
the two pursuers.

Two implementations, equal on every state:

* :func:`escape_table_two` -- retrograde analysis by level sweeps, vectorised, chunked over the
  evader's cell; uint8 (boolean) working tables and an int32 result.
* :func:`literal_escape_two` -- the recursion as written, in plain Python loops (tests only).

The exact solver handles at most :data:`MAX_EXACT_PURSUERS` pursuers (:func:`check_pursuers`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pe_game.grid import Grid
from pe_game.limits import check_memory
from pe_game.maps import GameMap
from pe_game.rules import MAX_EXACT_PURSUERS, Rules
from pe_game.solver import INF, Solution, evader_moves, pursuer_replies, solve

#: Bytes of one chunk's temporaries in :func:`escape_table_two` (a bound, not a tuning knob).
CHUNK_BYTES = 1 << 26
_NEVER = np.int64(np.iinfo(np.int64).max)


class PursuersError(ValueError):
    """A number of pursuers the exact solver does not handle; the message names ``pursuers``."""


def check_pursuers(value, exact: bool = True) -> int:
    """``value`` as an int: an integer >= 1, and at most :data:`MAX_EXACT_PURSUERS` when ``exact``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise PursuersError(f"pursuers {value!r}: must be an integer >= 1")
    if exact and value > MAX_EXACT_PURSUERS:
        raise PursuersError(
            f"pursuers {int(value)}: the exact solver handles at most {MAX_EXACT_PURSUERS} pursuers"
            f" ({int(value) + 1}-player tables of n^{int(value) + 1} states are not built)"
        )
    return int(value)


def seen_table(visible: np.ndarray) -> np.ndarray:
    """``(n, n, n)`` bool: ``seen[e, p0, p1]`` = pursuer ``p0`` or ``p1`` sees the evader at ``e``."""
    return visible[:, :, None] | visible[:, None, :]


def two_bytes(n: int) -> int:
    """Estimated peak bytes of :func:`escape_table_two` for ``n`` free cells: the int32 result
    (4 n^3), the done, lost and seen tables (n^3 each) and six chunks of temporaries, a chunk
    being at most :data:`CHUNK_BYTES` (measured peaks: 92 % of this, env1-env4 at res 1)."""
    block = min(CHUNK_BYTES, n * (n + 1) ** 2)
    return 7 * n**3 + 6 * block


def _lost(done: np.ndarray, rep: np.ndarray, out: np.ndarray) -> None:
    """``out[e, p0, p1]`` = every joint reply ``(q0, q1)`` of ``(p0, p1)`` has ``done[e, q0, q1]``.

    ``done`` is ``(n, n + 1, n + 1)`` with the sentinel index ``n`` (not a reply) done; the AND
    over the joint replies splits into one over ``p0``'s replies (axis 1) and one over ``p1``'s
    (axis 2), 2 x b gathers instead of b^2. Chunked over the evader's cell.
    """
    n, b = rep.shape
    step = max(1, CHUNK_BYTES // ((n + 1) * (n + 1)))
    for lo in range(0, n, step):
        block = done[lo : lo + step]
        half = np.take(block, rep[:, 0], axis=1)  # (c, n, n + 1): AND over p0's replies
        tmp = np.empty_like(half)
        for a in range(1, b):
            np.take(block, rep[:, a], axis=1, out=tmp)
            half &= tmp
        dst = out[lo : lo + step]
        np.take(half, rep[:, 0], axis=2, out=dst)  # AND over p1's replies
        part = np.empty_like(dst)
        for a in range(1, b):
            np.take(half, rep[:, a], axis=2, out=part)
            dst &= part


def escape_table_two(
    visible: np.ndarray, evader_next: np.ndarray, replies: np.ndarray
) -> tuple[np.ndarray, int]:
    """``E2`` by level sweeps of retrograde analysis; ``(int32 (n, n, n), levels)``, INF = infinite.

    Level ``k`` holds ``done = (E2 <= k)``. A pursuer-to-move node ``(e', p0, p1)`` is lost for
    the pursuers when every joint reply is done (:func:`_lost`); a seen, undecided state
    ``(e, p0, p1)`` gets ``E2 = k + 1`` when one evader move ``e'`` reaches a lost node (a gather
    of whole ``(p0, p1)`` planes per move). Each level costs about ``4 b + 2 m`` passes over
    ``n^3`` bytes (``b`` replies per pursuer, ``m`` evader moves); there are ``max finite E2 + 1``
    levels.

    Args:
        visible: ``(n, n)`` bool, ``visible[e, p]`` = a pursuer at ``p`` sees the evader at ``e``.
        evader_next: ``(n, m)`` evader successors, -1 = illegal (:func:`~pe_game.solver.evader_moves`).
        replies: ``(n, b)`` replies of either pursuer, -1 = not a reply
            (:func:`~pe_game.solver.pursuer_replies`).
    """
    n = len(visible)
    done = np.ones((n, n + 1, n + 1), dtype=bool)  # index n on axes 1, 2: "not a reply", done
    core = done[:, :n, :n]
    np.logical_not(seen_table(visible), out=core)
    E = np.where(core, np.int32(0), INF).astype(np.int32, copy=False)
    rep = np.where(replies >= 0, replies, n).astype(np.intp)
    moves = np.where(evader_next >= 0, evader_next, n).astype(np.intp)
    lost = np.zeros((n + 1, n, n), dtype=bool)  # row n: "not a move", never lost
    step = max(1, CHUNK_BYTES // (n * n))
    reach = np.empty((min(step, n), n, n), dtype=bool)
    tmp = np.empty_like(reach)
    k = 0
    while True:
        _lost(done, rep, lost[:n])
        k += 1
        count = 0
        for lo in range(0, n, step):
            hi = min(n, lo + step)
            r, t = reach[: hi - lo], tmp[: hi - lo]
            np.take(lost, moves[lo:hi, 0], axis=0, out=r)
            for a in range(1, moves.shape[1]):
                np.take(lost, moves[lo:hi, a], axis=0, out=t)
                r |= t
            r &= ~core[lo:hi]
            count += int(np.count_nonzero(r))
            E[lo:hi][r] = k
            core[lo:hi] |= r
        if count == 0:
            return E, k


def literal_escape_two(visible: np.ndarray, evader_next: np.ndarray, replies: np.ndarray) -> np.ndarray:
    """The recursion of ``E2`` in plain Python loops, level by level (tests only: ``O(n^3)`` per
    level times ``moves x replies^2``).

    ``E2 = INF`` everywhere, ``0`` where the evader is unseen; then for ``k = 1, 2, ...`` every
    entry whose ``min over e' of max over (p0', p1') of E2[e', p0', p1']`` equals ``k - 1`` and
    that is still infinite becomes ``k``; it stops at the first ``k`` that sets nothing.
    """
    n = len(visible)
    inf = int(INF)
    vis = visible.tolist()
    moves = [[int(m) for m in row if m >= 0] for row in evader_next]
    reps = [[int(m) for m in row if m >= 0] for row in replies]
    E = [[[0 if not (vis[e][p0] or vis[e][p1]) else inf for p1 in range(n)] for p0 in range(n)] for e in range(n)]
    for k in range(1, n**3 + 2):
        updates = []
        for e in range(n):
            for p0 in range(n):
                for p1 in range(n):
                    best = inf
                    for e2 in moves[e]:
                        plane = E[e2]
                        worst = max(plane[q0][q1] for q0 in reps[p0] for q1 in reps[p1])
                        best = min(best, worst)
                    if best == k - 1 and E[e][p0][p1] == inf:
                        updates.append((e, p0, p1))
        for e, p0, p1 in updates:
            E[e][p0][p1] = k
        if not updates:
            break
    return np.array(E, dtype=np.int32).reshape(n, n, n)


@dataclass
class TwoSolution:
    """A solved two-pursuer game: the single-pursuer solution it builds on and ``E2``."""

    single: Solution
    E: np.ndarray  # (n, n, n) int32, INF = infinite
    levels: int
    solve_seconds: float

    @property
    def grid(self) -> Grid:
        return self.single.grid

    @property
    def n(self) -> int:
        return self.single.n

    @property
    def visible(self) -> np.ndarray:
        """``(n, n)`` bool single-pursuer visibility (``visible[e, p]``)."""
        return self.single.visible

    @cached_property
    def evader_next(self) -> np.ndarray:
        return evader_moves(self.grid)

    @cached_property
    def replies(self) -> np.ndarray:
        return pursuer_replies(self.grid, self.single.pursuer_stay)

    @cached_property
    def reply_value(self) -> np.ndarray:
        """``(n, n, n)`` int32: ``max over joint replies (q0, q1) of E2[e', q0, q1]`` at the
        pursuers-to-move node ``(e', p0, p1)``; the same split max over each pursuer's replies
        as the solver's, chunked over ``e'``."""
        n = self.n
        rep = np.where(self.replies >= 0, self.replies, n).astype(np.intp)
        out = np.empty_like(self.E)
        step = max(1, CHUNK_BYTES // (4 * (n + 1) * (n + 1)))
        for lo in range(0, n, step):
            block = np.full((min(step, n - lo), n + 1, n + 1), -1, dtype=np.int32)
            block[:, :n, :n] = self.E[lo : lo + step]
            half = np.take(block, rep[:, 0], axis=1)
            for a in range(1, rep.shape[1]):
                np.maximum(half, np.take(block, rep[:, a], axis=1), out=half)
            dst = out[lo : lo + step]
            np.take(half, rep[:, 0], axis=2, out=dst)
            for a in range(1, rep.shape[1]):
                np.maximum(dst, np.take(half, rep[:, a], axis=2), out=dst)
        return out

    def seen(self, e: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Bool per game: either pursuer sees the evader."""
        return self.visible[e, p0] | self.visible[e, p1]

    def summary(self) -> dict:
        E = self.E
        finite = E[E != INF]
        return {
            "map": self.grid.map.name,
            "res": self.grid.res,
            "rule": self.single.rule,
            "pursuer_stay": self.single.pursuer_stay,
            **self.single.rules.variant(),
            "pursuers": 2,
            "free_cells": self.n,
            "states": int(E.size),
            "seen_states": int(np.count_nonzero(E)),
            "infinite_states": int(np.count_nonzero(E == INF)),
            "max_finite": int(finite.max()) if finite.size else 0,
            "levels": self.levels,
            "solve_seconds": round(self.solve_seconds, 4),
        }


def solve_two(
    game_map: GameMap | str | Grid,
    res: int = 1,
    rule: str = "thesis",
    pursuer_stay: bool = True,
    pursuers: int = 2,
    single: Solution | None = None,
    *,
    rules: Rules | None = None,
) -> TwoSolution:
    """Solve the two-pursuer game on a map: the single-pursuer solution (cached, for visibility),
    then ``E2``. ``pursuers`` must be 2 (:func:`check_pursuers` refuses more in one line);
    ``rules`` (a :class:`~pe_game.rules.Rules`, its ``pursuers`` 1 or 2) replaces ``rule`` /
    ``pursuer_stay`` and brings ``moves`` and ``range``, which ``E2`` follows through the single
    game's grid and visibility table; ``single`` reuses a solved single-pursuer game of the same
    map, resolution and rules (its own rules then hold)."""
    if check_pursuers(pursuers) != 2:
        raise PursuersError(f"pursuers {pursuers}: this solver is the two-pursuer game; use pe_game.solver")
    if rules is not None:
        check_pursuers(rules.pursuers)
    if single is None:
        if rules is not None:
            single = solve(game_map, res, rules=rules.table_rules)
        else:
            single = solve(game_map, res, rule=rule, pursuer_stay=pursuer_stay)
    grid = single.grid
    check_memory(
        two_bytes(grid.n),
        f"solving {grid.map.name} at res {grid.res} with 2 pursuers ({grid.n}^3 states)",
        "use a lower resolution or a smaller map",
    )
    t0 = time.perf_counter()
    E, levels = escape_table_two(single.visible, single.evader_next, single.replies)
    return TwoSolution(single, E, levels, time.perf_counter() - t0)


# -- deterministic motion policies --------------------------------------------------------------


def _dist2(grid: Grid, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = grid.cells[a] - grid.cells[b]
    return (d * d).sum(axis=-1)


def joint_values(sol: TwoSolution, e_next: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """``(N, b, b)`` int64: ``E2[e', q0, q1]`` per joint reply ``(a0, a1)``; -1 where not a reply."""
    r0, r1 = sol.replies[p0], sol.replies[p1]  # (N, b)
    ok = (r0 >= 0)[:, :, None] & (r1 >= 0)[:, None, :]
    vals = sol.E[e_next[:, None, None], np.maximum(r0, 0)[:, :, None], np.maximum(r1, 0)[:, None, :]]
    return np.where(ok, vals.astype(np.int64), -1)


def evader_dmp_two(sol: TwoSolution, e: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Evader DMP actions at ``(e, p0, p1)``.

    ``E2`` finite: the move ``e'`` minimising the pursuers' best joint reply ``max E2[e', q0,
    q1]``, ties to the lowest action. ``E2`` infinite: the move minimising ``E2[e', p0, p1]``
    (pursuers assumed to stay), ties to the largest squared distance from the nearer pursuer,
    then to the lowest action. Illegal moves never win.
    """
    e, p0, p1 = (np.asarray(x, dtype=np.int64) for x in (e, p0, p1))
    moves = sol.grid.evader_next[e]  # (N, m)
    legal = moves >= 0
    e2 = np.where(legal, moves, 0)
    worst = np.where(legal, sol.reply_value[e2, p0[:, None], p1[:, None]].astype(np.int64), _NEVER)
    finite_action = np.argmin(worst, axis=1)
    stay_vals = np.where(legal, sol.E[e2, p0[:, None], p1[:, None]].astype(np.int64), _NEVER)
    near = np.minimum(
        _dist2(sol.grid, e2, np.broadcast_to(p0[:, None], e2.shape)),
        _dist2(sol.grid, e2, np.broadcast_to(p1[:, None], e2.shape)),
    )
    best = stay_vals == stay_vals.min(axis=1, keepdims=True)
    infinite_action = np.argmax(np.where(best, near, -1), axis=1)
    return np.where(sol.E[e, p0, p1] == INF, infinite_action, finite_action).astype(np.int64)


def pursuers_dmp_two(
    sol: TwoSolution, e_next: np.ndarray, p0: np.ndarray, p1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Joint pursuer DMP actions ``(a0, a1)`` knowing the evader's new cells ``e_next``.

    Both stay when ``E2[e', p0, p1]`` is infinite and staying is a reply; otherwise the joint
    reply maximising ``E2[e', q0, q1]``, ties to the smallest sum of the two squared distances
    to ``e'``, then to the lowest ``a0 * b + a1``.
    """
    e_next, p0, p1 = (np.asarray(x, dtype=np.int64) for x in (e_next, p0, p1))
    vals = joint_values(sol, e_next, p0, p1)  # (N, b, b)
    N, b, _ = vals.shape
    r0, r1 = np.maximum(sol.replies[p0], 0), np.maximum(sol.replies[p1], 0)
    target = np.broadcast_to(e_next[:, None], r0.shape)
    dist = _dist2(sol.grid, r0, target)[:, :, None] + _dist2(sol.grid, r1, target)[:, None, :]
    flat_vals, flat_dist = vals.reshape(N, -1), dist.reshape(N, -1)
    best = flat_vals == flat_vals.max(axis=1, keepdims=True)
    joint = np.argmin(np.where(best, flat_dist, _NEVER), axis=1)
    stay_ok = (sol.replies[p0, 0] == p0) & (sol.replies[p1, 0] == p1)
    joint = np.where((sol.E[e_next, p0, p1] == INF) & stay_ok, 0, joint)
    return joint // b, joint % b


def play_two(
    sol: TwoSolution,
    e0: np.ndarray,
    p00: np.ndarray,
    p10: np.ndarray,
    horizon: int,
    evader=evader_dmp_two,
    pursuers=pursuers_dmp_two,
) -> np.ndarray:
    """Play games on cells; returns the escape length per game (0 if unseen at the start, -1 if
    sight is kept for ``horizon`` time steps). ``evader(sol, e, p0, p1)`` gives actions and
    ``pursuers(sol, e_next, p0, p1)`` gives ``(a0, a1)``; an illegal action leaves the mover in place."""
    e, p0, p1 = (np.array(x, dtype=np.int64, copy=True) for x in (e0, p00, p10))
    escape = np.where(sol.seen(e, p0, p1), -1, 0)
    grid = sol.grid
    for t in range(1, horizon + 1):
        idx = np.flatnonzero(escape == -1)
        if not len(idx):
            break
        a = evader(sol, e[idx], p0[idx], p1[idx])
        nxt = grid.evader_next[e[idx], a]
        e[idx] = np.where(nxt >= 0, nxt, e[idx])
        a0, a1 = pursuers(sol, e[idx], p0[idx], p1[idx])
        for p, act in ((p0, a0), (p1, a1)):
            nxt = grid.pursuer_next[p[idx], act]
            p[idx] = np.where(nxt >= 0, nxt, p[idx])
        escape[idx[~sol.seen(e[idx], p0[idx], p1[idx])]] = t
    return escape


# -- what the second pursuer adds ---------------------------------------------------------------


def added_region(sol: TwoSolution) -> dict:
    """How much of the infinite region the second pursuer adds to the single pursuer's.

    States: ``single`` = ``(e, p0, p1)`` where one of the two pursuers alone keeps sight forever
    (``E[e, p0]`` or ``E[e, p1]`` infinite); ``two`` = ``E2`` infinite (a superset); ``added`` =
    ``two`` minus ``single``. Shares are of all ``n^3`` states; ``added_of_lost`` is the share of
    the seen states that neither pursuer holds alone which the pair holds. Evader cells: the
    share of the seen placements (a pursuer cell; a pair of cells) that hold the evader's cell
    forever, averaged over the evader cells, and the cells held from every seen placement.
    """
    n = sol.n
    inf1 = sol.single.E == INF  # (e, p)
    single = inf1[:, :, None] | inf1[:, None, :]
    two = sol.E == INF
    added = two & ~single
    lost_alone = (sol.E > 0) & ~single
    seen1 = sol.visible.sum(axis=1)
    seen2 = (sol.E > 0).sum(axis=(1, 2))
    held1 = inf1.sum(axis=1) / np.maximum(seen1, 1)
    held2 = two.sum(axis=(1, 2)) / np.maximum(seen2, 1)
    states = n**3

    def share(x) -> float:
        return round(float(np.count_nonzero(x)) / states, 4)

    return {
        "free_cells": n,
        "states": states,
        "single_infinite_states": int(single.sum()),
        "two_infinite_states": int(two.sum()),
        "added_states": int(added.sum()),
        "single_infinite_share": share(single),
        "two_infinite_share": share(two),
        "added_share": share(added),
        "added_of_lost": round(float(added.sum()) / max(1, int(lost_alone.sum())), 4),
        "single_superset_ok": bool(not (single & ~two).any()),
        "cell_held_share_one": round(float(held1.mean()), 4),
        "cell_held_share_two": round(float(held2.mean()), 4),
        "cells_always_held_one": int((held1 == 1).sum()),
        "cells_always_held_two": int((held2 == 1).sum()),
    }
