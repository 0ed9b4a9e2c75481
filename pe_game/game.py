"""The rules of the tracking game on arrays of games: one implementation for every batch size.

Positions are float64 ``(N, 2)`` arrays of ``(y, x)`` unit coordinates. One **time step**
(thesis 3.2) is two phases:

1. evader phase: the evader moves ``1 / r`` in one of four directions (eight with ``moves = 8``:
   a diagonal is ``1 / r`` along each axis; it must move), deciding on ``(e_t, p_t)``;
2. pursuer phase: the pursuer stays or moves, deciding on ``(e_{t+1}, p_t)``; then, if
   it does not see the evader, the evader has **escaped** (the game ends). The escape length is
   the number of time steps until escape (0 if not visible at the start).

A move is legal when the mover stays inside the map (closed rectangle) and its straight path does
not enter an obstacle's open interior. An illegal move leaves the mover in place and is flagged.

Speed: a position that sits on a subcell centre (within ``1e-9``) is recognised and the exact
precomputed tables are used (visibility table, move tables); other positions (e.g. after a
Gaussian perturbation) use the continuous geometric tests of :mod:`pe_game.visibility`, which
agree with the tables at centres. Positions reached by moves from a centre are put back exactly
on the next centre, so no rounding drift accumulates.

Action slip (``rules.slip = q > 0``, :mod:`pe_game.slip`): :meth:`Game.slip_actions` replaces
chosen actions by the actions carried out, drawing ``rng.random((2, N))`` per phase as the slip
module's draw order says; at ``q = 0`` it returns the chosen actions and draws nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pe_game.grid import n_actions
from pe_game.maps import GameMap
from pe_game.rules import Rules
from pe_game.slip import slipped_actions
from pe_game.solver import INF, Solution, resolve_rules, rules_grid, solve
from pe_game.visibility import ContinuousVisibility

#: Distance (unit coordinates) under which a point counts as sitting on a subcell centre.
SNAP_TOL = 1e-9
_DIAGONALS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])


class Game:
    """Static, precomputed tables of one game (map, resolution, rules) and its vectorised rules.

    ``rules`` (a :class:`~pe_game.rules.Rules`) replaces ``rule`` / ``pursuer_stay`` when given;
    a ``solution`` brings its own rules (``rules`` given with it is kept when its deterministic
    one-pursuer part, :attr:`~pe_game.rules.Rules.table_rules`, is the solution's: a slip game on
    a solved table). Nothing here holds per-game state; every method maps arrays to new arrays.
    """

    def __init__(
        self,
        game_map: GameMap | str,
        res: int = 1,
        rule: str = "thesis",
        pursuer_stay: bool = True,
        solution: Solution | None = None,
        *,
        rules: Rules | None = None,
    ):
        if solution is not None:
            rules = rules if rules is not None and rules.table_rules == solution.rules else solution.rules
            self.grid = solution.grid
        else:
            rules = resolve_rules(game_map, rules, rule, pursuer_stay)
            self.grid = rules_grid(game_map, res, rules)
        self.rules = rules
        self.map = self.grid.map
        self.res = self.grid.res
        self.rule = rules.rule
        self.pursuer_stay = rules.pursuer_stay
        self.n_actions = n_actions(rules.moves)
        self._solution = solution
        self.continuous = ContinuousVisibility(self.map, rules.rule, rules.sight_range)
        self.bounds = np.array([self.map.height, self.map.width], dtype=np.float64)
        self._blocked_cells = self.map.blocked_cells()

    @cached_property
    def solution(self) -> Solution:
        """The solved table (visibility and ``E``), computed or loaded from the cache once."""
        if self._solution is None:
            self._solution = solve(self.grid, rules=self.rules)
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

    def visible(
        self,
        p: np.ndarray,
        e: np.ndarray,
        cp: np.ndarray | None = None,
        ce: np.ndarray | None = None,
    ) -> np.ndarray:
        """True where the pursuer at ``p`` sees the evader at ``e`` (``(N, 2)`` arrays).

        ``cp``/``ce`` (optional) are ``snap(p)``/``snap(e)``, passed by callers that keep them.
        """
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        e = np.asarray(e, dtype=np.float64).reshape(-1, 2)
        cp = self.snap(p) if cp is None else np.asarray(cp)
        ce = self.snap(e) if ce is None else np.asarray(ce)
        if len(cp) == 1 and cp[0] >= 0 and ce[0] >= 0:  # one game on centres (the ParallelEnv)
            return self.visible_table[ce, cp]
        on_grid = (cp >= 0) & (ce >= 0)
        if on_grid.all():
            return self.visible_table[ce, cp]
        out = np.empty(len(p), dtype=bool)
        out[on_grid] = self.visible_table[ce[on_grid], cp[on_grid]]
        off = ~on_grid
        out[off] = self.continuous.visible(p[off], e[off])
        return out

    # -- moves -----------------------------------------------------------------------------

    def _targets(self, pos: np.ndarray, deltas: np.ndarray) -> np.ndarray:
        return pos[:, None, :] + deltas[None, :, :] / self.res

    def _move_tables(self, agent: str) -> tuple[np.ndarray, np.ndarray]:
        if agent == "evader":
            return self.grid.evader_deltas, self.grid.evader_next
        if agent == "pursuer":
            return self.grid.pursuer_deltas, self.grid.pursuer_next
        raise ValueError(f"agent {agent!r}: must be 'evader' or 'pursuer'")

    @cached_property
    def _legal_tables(self) -> dict[str, np.ndarray]:
        """Per free cell, ``(n, A)`` bool legal moves of each agent (``next >= 0``)."""
        return {"evader": self.grid.evader_next >= 0, "pursuer": self.grid.pursuer_next >= 0}

    def masks(self, pos: np.ndarray, agent: str, cells: np.ndarray | None = None) -> np.ndarray:
        """``(N, A)`` bool legal-move mask for ``agent`` (``A = self.n_actions[agent]``: evader 4,
        pursuer 5; 8 and 9 with ``moves = 8``).

        ``cells`` (optional) is ``snap(pos)``, passed by callers that keep it to save the work.
        """
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        deltas, _ = self._move_tables(agent)
        legal = self._legal_tables[agent]
        cells = self.snap(pos) if cells is None else np.asarray(cells)
        if len(cells) == 1 and cells[0] >= 0:  # one game on a centre (the ParallelEnv)
            return legal[cells]
        on = cells >= 0
        if on.all():
            return np.take(legal, cells, axis=0)
        out = np.empty((len(pos), len(deltas)), dtype=bool)
        out[on] = legal[cells[on]]
        off = np.flatnonzero(~on)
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
        new, _, illegal = self.advance(pos, self.snap(pos), actions, agent)
        return new, illegal

    def advance(
        self, pos: np.ndarray, cells: np.ndarray, actions: np.ndarray, agent: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`move` for callers that keep ``cells = snap(pos)`` alongside the positions.

        Returns ``(new positions, their cells (snap), illegal flags)``; the inputs are not
        modified. When every game sits on a centre this is table lookups only.
        """
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        cells = np.asarray(cells, dtype=np.int64).reshape(-1)
        actions = np.asarray(actions).reshape(-1)
        deltas, table = self._move_tables(agent)
        if len(cells) == 1 and cells[0] >= 0:  # one game on a centre (the ParallelEnv): scalars
            c, a0 = int(cells[0]), int(actions[0])
            nxt = int(table[c, a0]) if 0 <= a0 < len(deltas) else -1
            if nxt >= 0:
                return self.grid.centres[nxt : nxt + 1].copy(), np.array([nxt]), np.zeros(1, dtype=bool)
            return pos.copy(), cells.copy(), np.ones(1, dtype=bool)
        n_act = len(deltas)
        all_in_range = len(actions) == 0 or (actions.min() >= 0 and actions.max() < n_act)
        if all_in_range:
            in_range, a = True, actions.astype(np.int64, copy=False)
        else:
            in_range = (actions >= 0) & (actions < n_act)
            a = np.where(in_range, actions, 0).astype(np.int64)
        if cells.min(initial=0) >= 0:  # every game on a centre: table lookups only
            nxt = np.take(table.ravel(), cells * n_act + a)
            legal = (nxt >= 0) & in_range
            new_cells = np.where(legal, nxt, cells)
            new = np.where(legal[:, None], np.take(self.grid.centres, new_cells, axis=0), pos)
            return new, new_cells, ~legal
        legal = self.masks(pos, agent, cells)[np.arange(len(pos)), a] & in_range
        new = pos.copy()
        new_cells = cells.copy()
        on = legal & (cells >= 0)
        new_cells[on] = table[cells[on], a[on]]
        new[on] = self.grid.centres[new_cells[on]]
        off = legal & (cells < 0)
        new[off] = pos[off] + deltas[a[off]] / self.res
        new_cells[off] = self.snap(new[off])
        return new, new_cells, ~legal

    # -- action slip -----------------------------------------------------------------------

    @cached_property
    def _slip_tables(self) -> dict[str, np.ndarray]:
        """Per free cell, ``(n, A)`` bool: the move set a slip draws from (the solver's tables:
        a stuck evader stays, and the pursuer stays only where staying is a reply)."""
        sol = self.solution
        return {"evader": sol.evader_next >= 0, "pursuer": sol.replies >= 0}

    def slip_legal(self, pos: np.ndarray, cells: np.ndarray, agent: str) -> np.ndarray:
        """``(N, A)`` bool: the moves a slip of ``agent`` draws from at ``pos`` (``cells =
        snap(pos)``): the solver's move sets on centres, the legal moves elsewhere (without the
        stay where the pursuer may not stay and has another move)."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1)
        table = self._slip_tables[agent]
        if cells.min(initial=0) >= 0:
            return table[cells]
        legal = self.masks(pos, agent, cells)
        if agent == "pursuer" and not self.pursuer_stay:
            legal[legal[:, 1:].any(axis=1), 0] = False
        on = cells >= 0
        legal[on] = table[cells[on]]
        return legal

    def slip_actions(
        self, pos: np.ndarray, cells: np.ndarray, chosen: np.ndarray, agent: str, rng: np.random.Generator
    ) -> np.ndarray:
        """The actions carried out when ``chosen`` are chosen at ``pos`` (``cells = snap(pos)``):
        with ``rules.slip = q > 0``, ``u = rng.random((2, N))`` is drawn and an action slips where
        ``u[0] < q`` to the ``floor(u[1] * k)``-th of the ``k`` moves of :meth:`slip_legal`
        (:func:`pe_game.slip.slipped_actions`); at ``q = 0`` ``chosen`` itself, nothing drawn."""
        q = self.rules.slip
        if q == 0:
            return chosen
        u = rng.random((2, len(np.asarray(cells).reshape(-1))))
        if not (u[0] < q).any():  # no slip in this phase (most single-game steps): the chosen moves
            return chosen
        return slipped_actions(self.slip_legal(pos, cells, agent), np.asarray(chosen, dtype=np.int64), u, q)

    # -- ground truth ----------------------------------------------------------------------

    def escape_length(self, e: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``E`` of the cells containing the points (int64, -1 = infinite); see :meth:`~pe_game.grid.Grid.points_to_cells`."""
        ce = self.grid.points_to_cells(e)
        cp = self.grid.points_to_cells(p)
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
    progress: bool = False,
) -> BatchResult:
    """Play a batch of games between two policies (objects with ``reset`` and ``act``).

    Policies are always asked for the whole batch (so per-game state stays aligned); games that
    have ended ignore their actions and stay where they ended. ``progress`` shows a bar over
    time steps with the number of games still running.
    """
    from tqdm.auto import tqdm

    bar = tqdm(total=horizon, desc="games", unit="step", disable=not progress, leave=False)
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
        bar.update(1)
        bar.set_postfix(running=int(alive.sum()), refresh=False)
    bar.close()
    traj = np.stack(frames) if record else None
    return BatchResult(escape, traj, illegal)
