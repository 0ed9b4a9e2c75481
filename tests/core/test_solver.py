"""Escape table: fast retrograde sweeps equal the literal Algorithm 2; known values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pe_game import thesis
from pe_game.grid import Grid
from pe_game.solver import (
    INF,
    escape_table,
    evader_moves,
    literal_algorithm2,
    pursuer_replies,
    solve,
)
from pe_game.visibility import visibility_table
from tests.core.test_visibility import small_maps


def _both(grid: Grid, stay: bool, rule: str = "thesis"):
    vis = visibility_table(grid, rule).visible
    fast = escape_table(vis, grid, pursuer_replies(grid, stay))
    slow = literal_algorithm2(vis, evader_moves(grid), pursuer_replies(grid, stay))
    return fast, slow


@pytest.mark.parametrize("stay", [True, False])
@pytest.mark.parametrize("name", ["env1", "env2", "env4"])
def test_fast_equals_literal_on_thesis_maps(name, stay):
    fast, slow = _both(Grid(name, 1), stay)
    assert np.array_equal(fast, slow)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(game_map=small_maps(), stay=st.booleans(), rule=st.sampled_from(["thesis", "interior"]))
def test_fast_equals_literal_on_random_maps(game_map, stay, rule):
    fast, slow = _both(Grid(game_map, 1), stay, rule)
    assert np.array_equal(fast, slow)


@pytest.mark.parametrize("stay", [True, False])
def test_env3_infinite_states(stay):
    assert solve("env3", 1, pursuer_stay=stay).infinite_states == thesis.env3_res1_infinite_states(stay)


def test_table_satisfies_its_recursion():
    """E[e,p] = 0 unseen, else 1 + min_e' max_p' E[e',p'] (INF absorbing), everywhere."""
    sol = solve("env4", 2)
    E = sol.E.astype(np.int64)
    ev, rep = sol.evader_next, sol.replies
    n = sol.n
    e_idx, p_idx = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    best = np.full((n, n), np.iinfo(np.int64).max)
    for a in range(ev.shape[1]):
        e2 = ev[e_idx, a]
        worst = np.full((n, n), -1)
        for b in range(rep.shape[1]):
            p2 = rep[p_idx, b]
            ok = p2 >= 0
            worst = np.where(ok, np.maximum(worst, E[np.maximum(e2, 0), np.maximum(p2, 0)]), worst)
        best = np.where(e2 >= 0, np.minimum(best, worst), best)
    expected = np.where(sol.visible, np.where(best >= INF, INF, best + 1), 0)
    assert np.array_equal(E, expected)


def test_known_values_env1():
    sol = solve("env1", 1)
    g = sol.grid
    e, p = g.index[1, 1], g.index[0, 0]  # thesis s0: evader (1.5, 1.5), pursuer (0.5, 0.5)
    assert sol.E[e, p] == INF
    assert sol.E[e, e] == INF  # same cell: the pursuer shadows the evader
    far = g.index[4, 9]
    assert sol.E[far, e] == 0  # (4.5, 9.5) is hidden from (1.5, 1.5) behind the obstacle
    assert sol.max_finite == 9 and sol.infinite_states == 643


def test_summary_fields():
    s = solve("env1", 1).summary()
    for key in ("map", "res", "rule", "pursuer_stay", "free_cells", "visible_states", "pursuer_states",
                "infinite_states", "max_finite", "visibility_seconds", "solve_seconds"):
        assert key in s


def _pocket_map():
    """2 x 3 map whose cell (0, 0) is a pocket: its right and lower neighbours are obstacles, so
    the evader there has no legal move. The pursuer at (1, 1) sees it past the shared corner
    (1, 1) of the two obstacles; its only move (right, to (1, 2)) loses sight."""
    from pe_game.maps import parse_map

    return parse_map(
        {"name": "pocket", "height": 2, "width": 3,
         "obstacles": [[[0, 1], [0, 2], [1, 2], [1, 1]], [[1, 0], [1, 1], [2, 1], [2, 0]]]},
        "pocket.toml",
    )


@pytest.mark.parametrize("stay", [True, False])
def test_an_evader_without_a_legal_move_stays_and_the_solver_counts_its_step(stay):
    grid = Grid(_pocket_map(), 1)
    e, p = grid.index_of_cells(np.array([[0, 0], [1, 1]])).tolist()
    assert (grid.evader_next[e] < 0).all()  # the branch under test: a cell without evader moves
    fast, slow = _both(grid, stay)
    assert np.array_equal(fast, slow)
    # the stuck evader stays; a pursuer that may stay keeps sight forever, one that must move
    # loses it after one time step
    assert fast[e, p] == (INF if stay else 1)
