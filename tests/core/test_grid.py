"""Grid: free subcells in row-major order, centres, move tables."""

from __future__ import annotations

import numpy as np
import pytest

from pe_game import thesis
from pe_game.grid import EVADER_DELTAS, PURSUER_DELTAS, Grid
from pe_game.maps import MapError


@pytest.mark.parametrize(("name", "res"), sorted(thesis.free_cells()))
def test_free_cells(name, res):
    assert Grid(name, res).n == thesis.free_cells()[(name, res)]


def test_row_major_order_and_centres():
    g = Grid("env1", 2)
    flat = g.cells[:, 0] * g.shape[1] + g.cells[:, 1]
    assert np.all(np.diff(flat) > 0)
    assert np.allclose(g.centres, (g.cells + 0.5) / 2)
    assert np.array_equal(g.index[g.cells[:, 0], g.cells[:, 1]], np.arange(g.n))
    assert np.array_equal(g.cell_of_point(g.centres), np.arange(g.n))


def test_moves_match_a_literal_neighbour_search():
    g = Grid("env4", 2)
    free = {tuple(c) for c in g.cells.tolist()}
    for i, (r, c) in enumerate(g.cells.tolist()):
        for a, (dy, dx) in enumerate(EVADER_DELTAS.tolist()):
            target = (r + dy, c + dx)
            expected = g.index[target] if target in free else -1
            assert g.evader_next[i, a] == expected
        assert g.pursuer_next[i, 0] == i
        for a, (dy, dx) in enumerate(PURSUER_DELTAS.tolist()[1:], start=1):
            target = (r + dy, c + dx)
            assert g.pursuer_next[i, a] == (g.index[target] if target in free else -1)


def test_moves_are_symmetric():
    g = Grid("env3", 1)
    for a, b in ((0, 2), (1, 3)):
        ok = g.evader_next[:, a] >= 0
        assert np.array_equal(g.evader_next[g.evader_next[ok, a], b], np.flatnonzero(ok))


def test_points_outside_are_minus_one():
    g = Grid("env1", 1)
    pts = np.array([[-0.1, 1.0], [2.5, 3.5], [np.nan, 1.0], [4.999, 9.999]])
    assert g.cell_of_point(pts).tolist() == [-1, -1, -1, g.index[4, 9]]


@pytest.mark.parametrize("res", [0, -1, 65, 1.5, True, "2"])
def test_bad_resolution(res):
    with pytest.raises(MapError, match="resolution"):
        Grid("env1", res)
