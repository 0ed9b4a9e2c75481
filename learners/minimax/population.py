"""The checkpoint choice without the oracle: every measured round's players against each other.

Each measured round ``k`` adds its two greedy players to a population. ``M[i, j]`` is the mean
number of time steps (capped at ``H``) that pursuer ``j`` keeps evader ``i`` in sight, over all
visible cell states, played in the game's simulator (:class:`~learners.minimax.model.CellModel`:
moves and visibility only; no ``E``, best response or DMP). Round ``k``'s *population gap* is

    ``max_j M[k, j] - min_i M[i, k]``

what the population's best pursuer gains against evader ``k`` plus what its best evader gains
against pursuer ``k``: NashConv with best responses restricted to the population (it is >= 0,
since round ``k`` itself is in both maxima). ``best/`` is the round of least population gap over
the whole population (the earliest on ties); a later round's players can expose an earlier one,
so the choice is re-made at every measurement.

Both players are deterministic tables on the simulator's states, so ``M[i, j]`` is computed
exactly for all start states at once: one step of the pair maps each evader state to the next
one (or to escape), and the steps in sight follow by binary lifting of that map in ``log2 H``
gathers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from learners.minimax.model import CellModel, Greedy


def steps_in_sight(model: CellModel, evader: np.ndarray, pursuer: np.ndarray, horizon: int) -> np.ndarray:
    """``(N_e,)`` int64: from each visible cell state, the time steps (at most ``horizon``) the
    greedy pursuer table ``pursuer`` keeps the greedy evader table ``evader`` in sight (both
    ``(n, n)`` action indices, as :class:`~learners.minimax.model.Greedy` reads them)."""
    es = model.evader_states
    N = len(es)
    index = np.full((model.n, model.n), N, dtype=np.int64)
    index[es[:, 0], es[:, 1]] = np.arange(N)
    e = model.e_next[es[:, 0], evader[es[:, 0], es[:, 1]]]
    p = model.p_next[es[:, 1], pursuer[e, es[:, 1]]]
    jumps = [np.append(np.where(model.visible[e, p], index[e, p], N), N)]  # N: escaped (absorbing)
    while (1 << len(jumps)) <= horizon:
        jumps.append(jumps[-1][jumps[-1]])
    cur, steps = np.arange(N), np.zeros(N, dtype=np.int64)
    for k in range(len(jumps) - 1, -1, -1):  # the largest t <= H whose t-th state is not escaped
        nxt = jumps[k][cur]
        ok = (steps + (1 << k) <= horizon) & (nxt != N)
        cur, steps = np.where(ok, nxt, cur), steps + ok * (1 << k)
    return steps


def literal_steps_in_sight(model: CellModel, evader: np.ndarray, pursuer: np.ndarray, horizon: int) -> np.ndarray:
    """:func:`steps_in_sight` by playing each game move by move (the slow reference)."""
    out = []
    for e, p in model.evader_states.tolist():
        t = 0
        while t < horizon:
            e = int(model.e_next[e, evader[e, p]])
            p = int(model.p_next[p, pursuer[e, p]])
            if not model.visible[e, p]:
                break
            t += 1
        out.append(t)
    return np.array(out, dtype=np.int64)


@dataclass
class Population:
    """The measured rounds' players: ``rounds`` (round numbers), their greedy ``tables``
    (``(evader (n, n), pursuer (n, n))`` on ``model``), ``matrix`` ``M`` (module docstring)."""

    model: CellModel
    horizon: int
    rounds: list[int] = field(default_factory=list)
    tables: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    matrix: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def add(self, round_: int, greedy: Greedy) -> None:
        """Add round ``round_``'s players (read on :attr:`model`) and their row and column of ``M``."""
        self.rounds.append(round_)
        self.tables.append((greedy.evader, greedy.pursuer))
        R = len(self.rounds)
        m = np.zeros((R, R))
        m[: R - 1, : R - 1] = self.matrix
        for j in range(R):
            m[R - 1, j] = self._mean(R - 1, j)
            m[j, R - 1] = m[R - 1, j] if j == R - 1 else self._mean(j, R - 1)
        self.matrix = m

    def _mean(self, i: int, j: int) -> float:
        return float(steps_in_sight(self.model, self.tables[i][0], self.tables[j][1], self.horizon).mean())

    def gaps(self) -> np.ndarray:
        """``(R,)`` each round's population gap (time steps)."""
        return self.matrix.max(axis=1) - self.matrix.min(axis=0)

    def choice(self) -> int:
        """The index (into :attr:`rounds`) of the least population gap, the earliest on ties."""
        g = self.gaps()
        return int(np.flatnonzero(g <= g.min() + 1e-12)[0])
