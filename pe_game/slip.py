"""The slip game: the tracking game with random action slips, solved exactly.

**Rules.** One time step is the discrete game's (evader moves, then the pursuer, who sees the
evader's *actual* new cell, moves; the evader has escaped when the pursuer then does not see it),
except that each player's chosen move is carried out only with probability ``1 - q``: with
probability ``q`` (the *slip*) it is replaced by a move drawn uniformly from that player's own
move set at its cell, the chosen move included. So a chosen move is carried out with probability
``1 - q + q / k`` and each other move with ``q / k``, ``k`` the size of the move set. The move
sets are the rows of the tables the solver is given: the evader's moves (it must move; a cell
without any legal move stays, :func:`~pe_game.solver.evader_moves`) and the pursuer's replies
(:func:`~pe_game.solver.pursuer_replies`), so *staying is among the pursuer's random moves
exactly when staying is one of its replies* (the default rules). Nothing here depends on the
connectivity: 4- or 8-connected tables alike.

**Values.** Time is counted in time steps. :func:`expected_escape` gives ``V_H[e, p]``, the
minimax value of ``E[min(T, H)]`` (``T`` the escape time, ``H`` the horizon), by ``H`` exact
backward Bellman sweeps, each over all visible states at once (float64: exact up to rounding;
fewer sweeps when one returns its input exactly, a fixed point whose later sweeps are copies)::

    V_0 = 0,  W_h[e', p] = (1 - q) max_b V_h[e', p_b] + q mean_b V_h[e', p_b]
    V_{h+1}[e, p] = 0 if p does not see e, else 1 + (1 - q) min_a W_h[e_a, p] + q mean_a W_h[e_a, p]

(``min_a`` over the evader's moves ``e_a`` of ``e``, ``max_b`` over the pursuer's replies ``p_b``
of ``p``). The slip's mean does not depend on the chosen move, which is why the minimax over
chosen moves reduces to the min / max of the plain values. The game is turn-based with perfect
information, so pure (deterministic) strategies are optimal and the value exists.

:func:`never_escape` gives the value of the game "the evader never escapes" (the pursuer
maximises its probability, the evader minimises it) by value iteration from both sides: from
above, ``U_0 = 1`` on visible states (``U_h`` is the probability of not escaping within ``h``
steps); from below, ``L_0 = 1`` on the *safe set* (the largest set of visible states that every
joint move keeps inside: sight is kept there whatever happens). The iteration stops when (a)
``U`` reaches an exact fixed point (the greatest fixed point is the value), (b) ``q > 0`` and
``L`` is a fixed point (with ``q > 0`` every move has positive probability, so outside the safe
set each state reaches an escape with positive probability and the fixed point between the two
boundary sets is unique: ``L`` is the value, exactly), or (c) ``max(U - L) <= tol``. At ``q = 0``
(a) happens after ``max finite E + 1`` sweeps and the probability is 1 exactly where ``E`` is
infinite, 0 elsewhere. When every move can be undone (4- and 8-connected grids), a state outside
the safe set never reaches it, so at ``q > 0`` the probability is 0 or 1 -- 1 exactly on the safe
set -- and (b) stops after one sweep.

**Cost.** A sweep is one gather per move and per reply over the ``N`` visible states (and the
pursuer-to-move states they lead to), along contiguous index rows into scratch vectors, folded
by in-place ufuncs: ``O(H N (A + B))`` for the capped value, no temporary arrays.

**Players.** :func:`evader_dmp` and :func:`pursuer_dmp` act greedily on the values with ``k`` steps
left (``V_{k-1}``), ties broken as :mod:`pe_game.dmp` breaks them in the finite case: the evader
to the lowest action index, the pursuer to the reply closest to the evader (squared distance of
cell centres, exact), then the lowest action index. (The deterministic DMPs' rules for infinite
``E`` have no counterpart: capped values are finite.) :func:`simulate` plays batches of slip games
with a seeded :class:`numpy.random.Generator`.

**Random draws** (the order an environment must follow for the same seed to give the same game):
per time step, in the evader's phase ``u = rng.random((2, N))`` (row 0: slip if ``u < q``; row 1:
the random move, the ``floor(u * k)``-th legal move in action order), then in the pursuer's phase
another ``rng.random((2, N))`` the same way; drawn for every game of the batch, finished or not.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pe_game.limits import MAX_HORIZON, check_memory
from pe_game.solver import Solution

#: Default horizon ``H`` (time steps), the exploitability analysis' default.
DEFAULT_HORIZON = 100
#: Default tolerance of :func:`never_escape` (probability).
DEFAULT_TOL = 1e-9
#: Most value-iteration sweeps :func:`never_escape` makes before it reports no convergence.
MAX_SWEEPS = 1_000_000
#: The capped value's sweeps test for an exact fixed point every this many sweeps.
CHECK_EVERY = 16
_FAR = np.int64(np.iinfo(np.int64).max)


class SlipError(ValueError):
    """Bad input to the slip game; the message names the setting."""


def check_slip(q) -> float:
    """Validate a slip probability: a number in ``[0, 1)``."""
    ok = not isinstance(q, bool) and isinstance(q, int | float | np.integer | np.floating)
    if not ok or not 0 <= float(q) < 1:  # NaN fails the comparison
        raise SlipError(f"slip {q!r}: must be a probability in [0, 1)")
    return float(q)


def check_slip_horizon(horizon) -> int:
    """Validate a horizon: an integer number of time steps in ``[0, MAX_HORIZON]``."""
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer):
        raise SlipError(f"slip horizon {horizon!r}: must be an integer number of time steps")
    if not 0 <= int(horizon) <= MAX_HORIZON:
        raise SlipError(f"slip horizon {horizon}: must be between 0 and {MAX_HORIZON} time steps")
    return int(horizon)


def _legal_first(table: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``(fill, count)``: each row's legal entries first (in column order), padded with its first
    legal entry, and the number of legal entries per row."""
    legal = table >= 0
    count = legal.sum(axis=1)
    if (count == 0).any():
        raise SlipError(f"slip {what}: cell {int(np.argmin(count))} has no move (a table row of -1 only)")
    order = np.argsort(~legal, axis=1, kind="stable")
    ordered = np.take_along_axis(table, order, axis=1)
    fill = np.where(np.arange(table.shape[1]) < count[:, None], ordered, ordered[:, :1])
    return fill, count


def _filled(table: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``(fill, weight)``: ``-1`` entries replaced by the row's first legal entry, and ``1/k`` on
    the legal entries (0 elsewhere), ``k`` legal entries in the row."""
    legal = table >= 0
    count = legal.sum(axis=1)
    if (count == 0).any():
        raise SlipError(f"slip {what}: cell {int(np.argmin(count))} has no move (a table row of -1 only)")
    first = table[np.arange(len(table)), np.argmax(legal, axis=1)]
    fill = np.where(legal, table, first[:, None])
    return fill, legal / count[:, None]


@dataclass(frozen=True, eq=False)
class SlipGame:
    """The tables that define a slip game: ``visible[e, p]`` (bool ``(n, n)``), the evader's moves
    ``moves`` (``(n, A)``, -1 = not a move) and the pursuer's replies ``replies`` (``(n, B)``, by
    action, -1 = not a reply), the ``(n, 2)`` integer subcell coordinates ``cells`` (for the
    pursuer's tie-break) and the slip probability ``q``."""

    visible: np.ndarray
    moves: np.ndarray
    replies: np.ndarray
    cells: np.ndarray
    q: float

    def __post_init__(self):
        check_slip(self.q)
        n = len(self.visible)
        if self.visible.shape != (n, n) or len(self.moves) != n or len(self.replies) != n or len(self.cells) != n:
            raise SlipError(f"slip tables: visible {self.visible.shape}, moves {self.moves.shape}, "
                            f"replies {self.replies.shape}, cells {self.cells.shape} do not match")

    @classmethod
    def from_solution(cls, solution: Solution, q: float) -> SlipGame:
        """The slip game on a solved game's visibility, evader moves and pursuer replies."""
        return cls(solution.visible, solution.evader_next, solution.replies, solution.grid.cells, check_slip(q))

    @property
    def n(self) -> int:
        return len(self.visible)

    @cached_property
    def _replies(self) -> tuple[np.ndarray, np.ndarray]:
        return _filled(self.replies, "pursuer replies")

    @cached_property
    def sweep(self) -> Sweep:
        """The compressed tables of a Bellman sweep (built once)."""
        return Sweep.build(self)

    def bellman(self, V: np.ndarray, reward: float) -> np.ndarray:
        """One backward sweep on a full ``(n, n)`` table of values >= 0 (entries off the visible states
        count as 0): ``reward + (1 - q) min_a W[e_a, p] +
        q mean_a W[e_a, p]`` on visible states (``W[e', p] = (1 - q) max_b V[e', p_b] +
        q mean_b V[e', p_b]``), 0 elsewhere."""
        sw = self.sweep
        return sw.expand(sw.step(sw.compress(V), reward))


@dataclass(frozen=True, eq=False)
class Sweep:
    """A Bellman sweep on compressed value vectors (values are never negative).

    A value vector (length ``N + 2``) holds the ``N`` visible states in row-major ``(e, p)``
    order, then 0 for every state not visible (the game is over there) and 0 for "no reply".
    The *middle* states are the pursuer-to-move states ``(e_a, p)`` that an evader move from a
    visible state reaches. ``reply[b, j]`` is the value-vector index of middle state ``j``'s
    ``b``-th reply (padding: "no reply", whose 0 changes no maximum of values >= 0 and no sum).
    ``moved[a, i]`` is the position among the middle states of visible state ``i``'s ``a``-th
    legal move, legal moves first (padding: the first one again, which changes no minimum;
    ``move_keep`` is 1 less the number of padding entries, the first move's weight in the sum,
    so that the sum counts it once).
    ``reply_scale`` and ``move_scale`` are ``q / k``, ``k`` the number of legal entries.
    """

    q: float
    n: int
    index: np.ndarray  # (n, n) int64: value-vector index, N where not visible
    states: np.ndarray  # (N,) int64 flat e * n + p of the visible states
    moved: np.ndarray  # (A, N) int64
    move_keep: np.ndarray  # (N,) float64
    move_scale: np.ndarray  # (N,) float64
    reply: np.ndarray  # (B, M) int64
    reply_scale: np.ndarray  # (M,) float64

    @classmethod
    def build(cls, game: SlipGame) -> Sweep:
        n, q = game.n, game.q
        mfill, mcount = _legal_first(game.moves, "evader moves")
        rcount = _legal_first(game.replies, "pursuer replies")[1]
        states = np.flatnonzero(game.visible.ravel())
        size = len(states)
        cell_index = np.full(n * n, size, dtype=np.int64)
        cell_index[states] = np.arange(size)
        index = np.empty((n, n + 1), dtype=np.int64)  # column n: "no reply"
        index[:, :n] = cell_index.reshape(n, n)
        index[:, n] = size + 1
        e, p = np.divmod(states, n)
        target = np.take(np.ascontiguousarray(mfill.T) * n, e, axis=1)  # (A, N) flat (e_a, p)
        target += p
        mark = np.zeros(n * n, dtype=bool)
        mark[target] = True
        position = np.cumsum(mark) - 1
        middle = np.flatnonzero(mark)
        me, mp = np.divmod(middle, n)
        replies = np.ascontiguousarray(np.where(game.replies >= 0, game.replies, n).T)
        reply = np.take(replies, mp, axis=1)  # (B, M), row-major like every index table here
        reply += me * (n + 1)
        reply = np.take(index.ravel(), reply)
        return cls(q, n, cell_index.reshape(n, n), states, np.take(position, target),
                   1.0 - (game.moves.shape[1] - mcount[e]).astype(np.float64), q / mcount[e], reply, q / rcount[mp])

    @property
    def size(self) -> int:
        """``N``, the number of visible states."""
        return len(self.states)

    @property
    def length(self) -> int:
        """``N + 2``, the length of a value vector."""
        return len(self.states) + 2

    @cached_property
    def _buffers(self) -> tuple[np.ndarray, ...]:
        """Scratch vectors of :meth:`step`: a reply gather, the running max and sum over replies
        (``M`` each), a move gather and the running sum over moves (``N`` each)."""
        M, N = self.reply.shape[1], self.moved.shape[1]
        return np.empty(M), np.empty(M), np.empty(M), np.empty(N), np.empty(N)

    def step(self, V: np.ndarray, reward: float, out: np.ndarray | None = None) -> np.ndarray:
        """One backward sweep of a value vector into ``out`` (a new vector when ``None``; not
        ``V``): per reply and per move one gather along a contiguous index row into a scratch
        vector kept on the sweep (so a sweep is not reentrant), folded into running max / min
        and sum vectors by in-place ufuncs, in the order and with the rounding of the formula
        written row by row (no temporary arrays)."""
        G, W, total, X, moved_total = self._buffers
        one_q = 1.0 - self.q
        np.take(V, self.reply[0], out=W, mode="clip")  # W[j]: middle state j's best reply value
        np.copyto(total, W)
        for row in self.reply[1:]:
            np.take(V, row, out=G, mode="clip")
            np.maximum(W, G, out=W)
            np.add(total, G, out=total)
        np.multiply(W, one_q, out=W)
        np.multiply(total, self.reply_scale, out=total)
        np.add(W, total, out=W)
        if out is None:
            out = np.empty(self.length)
        body = out[: self.size]
        np.take(W, self.moved[0], out=body, mode="clip")
        np.multiply(body, self.move_keep, out=moved_total)  # the padding repeats move 0: count it once
        for row in self.moved[1:]:
            np.take(W, row, out=X, mode="clip")
            np.minimum(body, X, out=body)
            np.add(moved_total, X, out=moved_total)
        np.multiply(body, one_q, out=body)
        np.multiply(moved_total, self.move_scale, out=moved_total)
        np.add(body, moved_total, out=body)
        np.add(body, reward, out=body)
        out[self.size :] = 0.0
        return out

    def compress(self, V: np.ndarray) -> np.ndarray:
        """A full ``(n, n)`` table as a value vector (entries off the visible states dropped)."""
        return np.append(np.asarray(V, dtype=np.float64).ravel()[self.states], [0.0, 0.0])

    def expand(self, V: np.ndarray) -> np.ndarray:
        """A value vector (or a stack of them, ``(..., N + 2)``) as full ``(..., n, n)`` tables."""
        return V[..., self.index]


def slip_bytes(n: int, visible: int, moves: int, replies: int, vectors: int = 1) -> int:
    """Estimated peak bytes of the slip solver on ``n`` cells with ``visible`` visible states:
    the sweep's index and weight tables and gathers (about ``24 (A + B)`` bytes per visible
    state, the middle states counted as visible ones), the ``n x n`` index and two full tables,
    plus ``vectors`` kept value vectors."""
    return 24 * (moves + replies) * visible + 24 * n * n + 8 * visible * (vectors + 4)


def _check_size(game: SlipGame, vectors: int) -> None:
    visible = int(game.visible.sum())
    check_memory(
        slip_bytes(game.n, visible, game.moves.shape[1], game.replies.shape[1], vectors),
        f"the slip game on {game.n} cells" + (f" keeping {vectors} value tables" if vectors > 1 else ""),
        "use a lower resolution or a shorter horizon",
    )


def value_vectors(game: SlipGame, horizon: int = DEFAULT_HORIZON) -> np.ndarray:
    """``(horizon + 1, N + 2)`` value vectors ``V_0 .. V_H`` (``V_k``: ``k`` steps left) of the
    capped expected escape time; :meth:`Sweep.expand` turns them into full tables. Once a sweep
    returns its input exactly (``V_k = V_{k-1}``, found at the checks every :data:`CHECK_EVERY`
    sweeps) the later vectors are copies: the same numbers as sweeping on."""
    horizon = check_slip_horizon(horizon)
    _check_size(game, horizon + 1)
    sweep = game.sweep
    out = np.zeros((horizon + 1, sweep.length))
    for h in range(1, horizon + 1):
        sweep.step(out[h - 1], 1.0, out=out[h])
        if h % CHECK_EVERY == 0 and np.array_equal(out[h], out[h - 1]):
            out[h + 1 :] = out[h]
            break
    return out


def expected_escape(game: SlipGame, horizon: int = DEFAULT_HORIZON) -> np.ndarray:
    """Minimax expected escape time capped at ``horizon`` (time steps), float64 ``(n, n)``; 0 at
    states not visible. At ``q = 0`` it is ``min(E, H)`` exactly. Stops early at an exact fixed
    point, as :func:`value_vectors` does."""
    horizon = check_slip_horizon(horizon)
    _check_size(game, 2)
    sweep = game.sweep
    V, spare = np.zeros(sweep.length), np.empty(sweep.length)
    for h in range(1, horizon + 1):
        V, spare = sweep.step(V, 1.0, out=spare), V
        if h % CHECK_EVERY == 0 and np.array_equal(V, spare):
            break
    return sweep.expand(V)


def safe_set(game: SlipGame) -> tuple[np.ndarray, int]:
    """The largest set of visible states closed under every joint move (bool ``(n, n)``), and the
    number of boolean sweeps that found it."""
    sweep = game.sweep
    S = np.ones(sweep.length, dtype=bool)  # "no reply" stays True: it vetoes nothing
    S[sweep.size] = False
    sweeps = 0
    while True:
        sweeps += 1
        keep = S[sweep.reply[0]]  # keep[j]: every reply from middle state j stays in S
        for row in sweep.reply[1:]:
            keep &= S[row]
        new = S.copy()
        body = new[: sweep.size]
        body[:] = keep[sweep.moved[0]]
        for row in sweep.moved[1:]:
            body &= keep[row]
        if np.array_equal(new, S):
            return sweep.expand(S), sweeps
        S = new


@dataclass
class NeverEscape:
    """Result of :func:`never_escape`. ``prob`` (float64 ``(n, n)``) is the probability that the
    evader never escapes under optimal play, within ``gap`` of the value (0 when exact);
    ``lower`` / ``upper`` bound the value; ``sweeps`` Bellman sweeps of each sequence were made
    after ``safe_sweeps`` boolean sweeps for the safe set; ``method`` says which test stopped the
    iteration: ``"fixed point"``, ``"certificate"``, ``"tolerance"`` or ``"not converged"``."""

    prob: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    sweeps: int
    safe_sweeps: int
    gap: float
    method: str
    tol: float

    @property
    def converged(self) -> bool:
        return self.method != "not converged"

    def summary(self) -> dict:
        return {"sweeps": self.sweeps, "safe_sweeps": self.safe_sweeps, "gap": self.gap,
                "method": self.method, "tol": self.tol}


def never_escape(
    game: SlipGame, tol: float = DEFAULT_TOL, max_sweeps: int = MAX_SWEEPS, certificate: bool = True
) -> NeverEscape:
    """Probability of never escaping under optimal play, by value iteration from both sides.

    Stops at the first sweep where the upper sequence is an exact fixed point, the lower one is
    (``q > 0`` and ``certificate``: exact, see the module docstring), or the two are within
    ``tol`` everywhere; after ``max_sweeps`` sweeps the result says ``"not converged"``.
    ``certificate=False`` iterates on to the tolerance (to measure plain value iteration).
    """
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not 0 < tol < 1:
        raise SlipError(f"slip tolerance {tol!r}: must be a number in (0, 1)")
    if isinstance(max_sweeps, bool) or not isinstance(max_sweeps, int) or max_sweeps < 1:
        raise SlipError(f"slip max_sweeps {max_sweeps!r}: must be an integer >= 1")
    _check_size(game, 4)
    sweep = game.sweep
    safe, safe_sweeps = safe_set(game)
    upper = np.ones(sweep.length)
    upper[sweep.size :] = 0.0
    lower = sweep.compress(safe)
    track_lower = bool(safe.any())  # otherwise the lower sequence stays 0
    result, count = None, 0
    while result is None and count < max_sweeps:
        count += 1
        new_upper = sweep.step(upper, 0.0)
        new_lower = sweep.step(lower, 0.0) if track_lower else lower
        if np.array_equal(new_upper, upper):
            result = (new_upper, new_upper, "fixed point")
        elif certificate and game.q > 0 and np.array_equal(new_lower, lower):
            result = (new_lower, new_lower, "certificate")
        upper, lower = new_upper, new_lower
        if result is None and float((upper - lower).max()) <= tol:
            result = (upper, lower, "tolerance")
    if result is None:
        result = (upper, lower, "not converged")
    up, low, method = result
    gap = float((up - low).max())
    return NeverEscape(sweep.expand(up), sweep.expand(low), sweep.expand(up), count, safe_sweeps, gap, method, tol)


@dataclass
class SlipSolution:
    """A solved slip game: ``vectors[k]``, the value vector of ``V_k`` (``k`` steps left; see
    :class:`Sweep`), and the never-escape result; seconds of each part."""

    game: SlipGame
    horizon: int
    vectors: np.ndarray  # (H + 1, N + 2) float64
    hold: NeverEscape
    value_seconds: float
    hold_seconds: float

    def values(self, steps_left: int) -> np.ndarray:
        """``V_k``, the ``(n, n)`` capped expected escape time with ``k`` steps left."""
        return self.game.sweep.expand(self.vectors[steps_left])

    @property
    def value(self) -> np.ndarray:
        """``V_H``: the minimax expected escape time capped at the horizon, ``(n, n)``."""
        return self.values(self.horizon)

    def summary(self) -> dict:
        vis = self.game.visible
        value = self.value
        return {
            "slip": self.game.q, "horizon": self.horizon,
            "mean_value_visible": float(value[vis].mean()) if vis.any() else 0.0,
            "never_escape_states": int((self.hold.prob >= 1.0).sum()),
            "mean_never_escape_visible": float(self.hold.prob[vis].mean()) if vis.any() else 0.0,
            "value_seconds": round(self.value_seconds, 6), "hold_seconds": round(self.hold_seconds, 6),
            **{f"hold_{k}": v for k, v in self.hold.summary().items()},
        }


def solve_slip(solution: Solution, q: float, horizon: int = DEFAULT_HORIZON, tol: float = DEFAULT_TOL) -> SlipSolution:
    """The slip game on a solved game's tables: the value vectors and the never-escape probability."""
    game = SlipGame.from_solution(solution, q)
    t0 = time.perf_counter()
    vectors = value_vectors(game, horizon)
    t1 = time.perf_counter()
    hold = never_escape(game, tol)
    return SlipSolution(game, int(horizon), vectors, hold, t1 - t0, time.perf_counter() - t1)


# -- players and play ----------------------------------------------------------------------


def _vector_for(sol: SlipSolution, steps_left: int | None) -> np.ndarray:
    """The value vector of ``V_{k-1}`` for ``k`` steps left; ``None``: ``V_H`` (a stationary player)."""
    if steps_left is None:
        return sol.vectors[sol.horizon]
    if not 1 <= steps_left <= sol.horizon:
        raise SlipError(f"slip steps left {steps_left}: must be between 1 and the horizon {sol.horizon}")
    return sol.vectors[steps_left - 1]


def evader_dmp(sol: SlipSolution, e: np.ndarray, p: np.ndarray, steps_left: int | None = None) -> np.ndarray:
    """Evader actions (columns of the moves table) minimising ``W[e_a, p]`` of ``V_{k-1}``, ties to
    the lowest action index; ``e``, ``p`` arrays of cells."""
    e = np.asarray(e, dtype=np.int64)
    p = np.asarray(p, dtype=np.int64)
    V = _vector_for(sol, steps_left)
    game = sol.game
    fill, weight = game._replies
    moves = game.moves[e]  # (N, A)
    legal = moves >= 0
    G = V[game.sweep.index[np.where(legal, moves, 0)[:, :, None], fill[p][:, None, :]]]  # (N, A, B)
    W = (1.0 - game.q) * G.max(axis=2) + game.q * np.einsum("nab,nb->na", G, weight[p])
    return np.argmin(np.where(legal, W, np.inf), axis=1).astype(np.int64)


def pursuer_dmp(sol: SlipSolution, e_next: np.ndarray, p: np.ndarray, steps_left: int | None = None) -> np.ndarray:
    """Pursuer actions (columns of the replies table) maximising ``V_{k-1}[e', p_b]`` given the
    evader's new cells ``e_next``, ties to the reply closest to ``e'``, then the lowest index."""
    e_next = np.asarray(e_next, dtype=np.int64)
    p = np.asarray(p, dtype=np.int64)
    V = _vector_for(sol, steps_left)
    reps = sol.game.replies[p]  # (N, B)
    legal = reps >= 0
    r = np.where(legal, reps, 0)
    vals = np.where(legal, V[sol.game.sweep.index[e_next[:, None], r]], -np.inf)
    d = sol.game.cells[r] - sol.game.cells[e_next][:, None, :]
    dist = np.where(legal, (d * d).sum(axis=-1), _FAR)
    best = vals == vals.max(axis=1, keepdims=True)
    return np.argmin(np.where(best, dist, _FAR), axis=1).astype(np.int64)


def slipped_actions(legal: np.ndarray, chosen: np.ndarray, u: np.ndarray, q: float) -> np.ndarray:
    """The actions carried out: ``chosen`` where ``u[0] >= q``, else the ``floor(u[1] * k)``-th
    legal action (``legal`` bool ``(N, A)``, ``k`` legal actions; a row without any keeps its
    chosen action). ``u`` is ``(2, N)`` uniform ``[0, 1)`` draws."""
    legal = np.asarray(legal, dtype=bool)
    count = legal.sum(axis=1)
    pick = np.minimum((u[1] * count).astype(np.int64), np.maximum(count - 1, 0))
    column = np.argmax(np.cumsum(legal, axis=1) > pick[:, None], axis=1)
    return np.where((u[0] < q) & (count > 0), column, chosen).astype(np.int64)


def slipped_probs(probs: np.ndarray, legal: np.ndarray, q: float, cell_axis: int) -> np.ndarray:
    """The distribution of the actions carried out, for a policy table ``probs`` (``(A, ...)``,
    action first): ``(1 - q) probs + q / k`` on each of the ``k`` legal actions of the mover's
    cell. ``legal`` is ``(n, A)`` bool by cell; ``cell_axis`` is the axis of ``probs`` that holds
    the mover's cell (1 for an evader table ``[a, e, p]``, 2 for a pursuer table ``[b, e', p]``)."""
    q = check_slip(q)
    uniform = (legal / legal.sum(axis=1, keepdims=True)).T  # (A, n)
    shape = [1] * probs.ndim
    shape[0], shape[cell_axis] = uniform.shape
    return (1.0 - q) * probs + q * uniform.reshape(shape)


def simulate(
    sol: SlipSolution,
    e0: np.ndarray,
    p0: np.ndarray,
    rng: np.random.Generator,
    evader=evader_dmp,
    pursuer=pursuer_dmp,
    escaped: np.ndarray | None = None,
) -> np.ndarray:
    """Play a batch of slip games for the solution's horizon ``H``; int64 ``min(T, H)`` per game
    (0 where the start is not visible, ``H`` where sight was kept all ``H`` steps). ``escaped``
    (optional, bool, one per game) is set to whether each game ended by an escape (within ``H``).

    ``evader(sol, e, p, k)`` and ``pursuer(sol, e_next, p, k)`` return action columns of the move
    and reply tables for ``k`` steps left; draws follow the order of the module docstring.
    """
    game = sol.game
    e = np.array(e0, dtype=np.int64, copy=True)
    p = np.array(p0, dtype=np.int64, copy=True)
    H = sol.horizon
    out = np.where(game.visible[e, p], H, 0).astype(np.int64)
    live = np.flatnonzero(out > 0)
    for t in range(1, H + 1):
        k = H - t + 1
        u = rng.random((2, len(e)))[:, live]  # drawn for every game, used by those still running
        ei, pi = e[live], p[live]
        a = slipped_actions(game.moves[ei] >= 0, evader(sol, ei, pi, k), u, game.q)
        nxt = game.moves[ei, a]
        ei = np.where(nxt >= 0, nxt, ei)
        u = rng.random((2, len(e)))[:, live]
        b = slipped_actions(game.replies[pi] >= 0, pursuer(sol, ei, pi, k), u, game.q)
        nxt = game.replies[pi, b]
        pi = np.where(nxt >= 0, nxt, pi)
        e[live], p[live] = ei, pi
        lost = ~game.visible[ei, pi]
        out[live[lost]] = t
        live = live[~lost]
    if escaped is not None:
        escaped[:] = True
        escaped[live] = False
    return out


# -- literal reference ---------------------------------------------------------------------


def literal_values(
    visible: np.ndarray,
    moves: np.ndarray,
    replies: np.ndarray,
    q: float,
    steps: int,
    reward: float = 1.0,
    start: np.ndarray | None = None,
) -> np.ndarray:
    """The slip Bellman equation as written, in plain Python loops (tests and benchmarks only).

    ``steps`` sweeps from ``start`` (default 0): for each visible ``(e, p)``, the minimum over
    the evader's chosen move of the sum over its actual move (probability ``1 - q + q / k`` for
    the chosen one, ``q / k`` for each other) of the pursuer's maximum over its chosen reply of
    the sum over its actual reply of ``V[e', p']``; plus ``reward``.
    """
    n = len(visible)
    vis = visible.tolist()
    mv = [[int(m) for m in row if m >= 0] for row in moves]
    rp = [[int(m) for m in row if m >= 0] for row in replies]
    V = [[0.0] * n for _ in range(n)] if start is None else np.asarray(start, dtype=float).tolist()
    for _ in range(steps):
        W = [[0.0] * n for _ in range(n)]
        for e2 in range(n):  # the pursuer to move, evader at e2
            for p in range(n):
                W[e2][p] = max(_slipped_sum(rp[p], i, q, V[e2]) for i in range(len(rp[p])))
        WT = [list(col) for col in zip(*W, strict=True)]  # WT[p][e2] = W[e2][p]
        new = [[0.0] * n for _ in range(n)]
        for e in range(n):  # the evader to move
            for p in range(n):
                if vis[e][p]:
                    new[e][p] = reward + min(_slipped_sum(mv[e], i, q, WT[p]) for i in range(len(mv[e])))
        V = new
    return np.array(V, dtype=np.float64)


def _slipped_sum(targets: list[int], chosen: int, q: float, value: list[float]) -> float:
    """Expected ``value[target]`` when the ``chosen``-th target is chosen and slips with ``q``."""
    k = len(targets)
    total = 0.0
    for j, target in enumerate(targets):
        prob = (1.0 - q) * (1.0 if j == chosen else 0.0) + q / k
        total += prob * value[target]
    return total

