"""DMPs: Theorem 1 (DMP vs DMP escapes after exactly E steps), tie-breaks, data-set rule."""

from __future__ import annotations

import numpy as np
import pytest

from pe_game.dmp import evader_dmp, play_discrete, pursuer_dmp
from pe_game.grid import PursuerAction
from pe_game.solver import INF, solve


@pytest.mark.parametrize("stay", [True, False])
@pytest.mark.parametrize(("name", "res"), [("env1", 1), ("env2", 1), ("env3", 1), ("env4", 1), ("env1", 2)])
def test_theorem_1(name, res, stay):
    sol = solve(name, res, pursuer_stay=stay)
    e, p = np.nonzero(sol.visible)
    escape = play_discrete(sol, e, p, horizon=sol.max_finite + 5)
    E = sol.E[e, p]
    assert np.array_equal(escape[E != INF], E[E != INF])
    assert (escape[E == INF] == -1).all()


def test_pursuer_dmp_literal_rule():
    """The data-set rule, checked one state at a time against a literal reading: stay if
    ``E[e', p] = inf``, else the member of the argmax set closest to ``e'``."""
    sol = solve("env3", 1)
    g = sol.grid
    rng = np.random.default_rng(0)
    states = np.argwhere(sol.pursuer_set)
    for e2, p in states[rng.choice(len(states), 300, replace=False)]:
        got = int(pursuer_dmp(sol, np.array([e2]), np.array([p]))[0])
        if sol.E[e2, p] == INF:
            assert got == PursuerAction.STAY
            continue
        options = [(a, q) for a, q in enumerate(g.pursuer_next[p]) if q >= 0]
        top = max(sol.E[e2, q] for _, q in options)
        best = [(a, q) for a, q in options if sol.E[e2, q] == top]
        d = [float(np.sum((g.centres[q] - g.centres[e2]) ** 2)) for _, q in best]
        assert got == best[int(np.argmin(d))][0]


def test_evader_dmp_literal_rule():
    sol = solve("env1", 2)
    g = sol.grid
    rng = np.random.default_rng(1)
    states = np.argwhere(sol.visible)
    for e, p in states[rng.choice(len(states), 300, replace=False)]:
        got = int(evader_dmp(sol, np.array([e]), np.array([p]))[0])
        moves = [(a, q) for a, q in enumerate(g.evader_next[e]) if q >= 0]
        if sol.E[e, p] == INF:
            low = min(sol.E[q, p] for _, q in moves)
            cand = [(a, q) for a, q in moves if sol.E[q, p] == low]
            d = [float(np.sum((g.centres[q] - g.centres[p]) ** 2)) for _, q in cand]
            assert got == cand[int(np.argmax(d))][0]
        else:
            vals = [max(sol.E[q, r] for r in g.pursuer_next[p] if r >= 0) for _, q in moves]
            assert got == moves[int(np.argmin(vals))][0]


def test_trajectory_recording_and_no_escape_horizon():
    sol = solve("env1", 1)
    g = sol.grid
    e0, p0 = np.array([g.index[1, 1]]), np.array([g.index[0, 0]])
    escape, traj = play_discrete(sol, e0, p0, horizon=40, record=True)
    assert escape.tolist() == [-1] and traj.shape == (41, 1, 2)
    assert sol.visible[traj[:, 0, 0], traj[:, 0, 1]].all()
