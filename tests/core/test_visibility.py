"""Visibility: exact thesis data-set sizes, a shapely reference, continuous == exact at centres."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, reject, settings
from hypothesis import strategies as st

from pe_game import thesis
from pe_game.grid import Grid
from pe_game.maps import MapError, load_map, parse_map
from pe_game.solver import solve
from pe_game.visibility import RULES, ContinuousVisibility, check_rule, visibility_table


@pytest.mark.parametrize(("name", "res"), sorted(thesis.dataset_sizes()))
def test_dataset_sizes_equal_the_thesis(name, res):
    sol = solve(name, res)
    assert (sol.visible_states, sol.pursuer_states) == thesis.dataset_sizes()[(name, res)]


@pytest.mark.parametrize("name", sorted(thesis.interior_dataset_sizes_res1()))
def test_interior_rule_sizes(name):
    sol = solve(name, 1, rule="interior")
    assert (sol.visible_states, sol.pursuer_states) == thesis.interior_dataset_sizes_res1()[name]


@pytest.mark.parametrize("rule", RULES)
def test_table_is_symmetric_with_true_diagonal(rule):
    v = visibility_table(Grid("env4", 2), rule).visible
    assert np.array_equal(v, v.T) and v.diagonal().all()


def _shapely_blocked(p, q, polygons, rule) -> bool:
    """Reference: GEOS on exact integer coordinates, one segment at a time."""
    seg = shapely.LineString([p[::-1], q[::-1]])
    for poly in polygons:
        ring = [(x, y) for y, x in poly]
        if rule == "interior":
            if seg.relate_pattern(shapely.Polygon(ring), "T********"):
                return True
            continue
        inter = seg.intersection(shapely.LinearRing(ring))
        parts = list(getattr(inter, "geoms", [inter])) if not inter.is_empty else []
        # connected pieces: union-find over parts that touch
        parent = list(range(len(parts)))

        def find(i, parent=parent):
            while parent[i] != i:
                i = parent[i]
            return i

        for i in range(len(parts)):
            for j in range(i + 1, len(parts)):
                if parts[i].intersects(parts[j]):
                    parent[find(i)] = find(j)
        if len({find(i) for i in range(len(parts))}) >= 2:
            return True
    return False


def _reference_table(grid: Grid, rule: str) -> np.ndarray:
    scale = 2 * grid.res
    polys = [[(y * scale, x * scale) for y, x in poly] for poly in grid.map.obstacles]
    pts = grid.scaled_centres.tolist()
    n = grid.n
    out = np.ones((n, n), dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            out[i, j] = out[j, i] = not _shapely_blocked(pts[i], pts[j], polys, rule)
    return out


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize(("name", "res"), [("env1", 1), ("env4", 1), ("env3", 1)])
def test_exact_table_equals_shapely_reference(name, res, rule):
    grid = Grid(name, res)
    assert np.array_equal(visibility_table(grid, rule).visible, _reference_table(grid, rule))


@st.composite
def small_maps(draw):
    """Random small rectilinear maps: rectangles and L-shapes (non-convex, with reflex corners)."""
    h = draw(st.integers(3, 6))
    w = draw(st.integers(3, 7))
    polys = []
    for _ in range(draw(st.integers(1, 3))):
        y0 = draw(st.integers(0, h - 1))
        x0 = draw(st.integers(0, w - 1))
        y1 = draw(st.integers(y0 + 1, h))
        x1 = draw(st.integers(x0 + 1, w))
        if draw(st.booleans()) and y1 - y0 >= 2 and x1 - x0 >= 2:
            ym = draw(st.integers(y0 + 1, y1 - 1))
            xm = draw(st.integers(x0 + 1, x1 - 1))
            polys.append([[y0, x0], [y0, x1], [ym, x1], [ym, xm], [y1, xm], [y1, x0]])
        else:
            polys.append([[y0, x0], [y0, x1], [y1, x1], [y1, x0]])
    for obstacles in (polys, polys[:1]):  # overlapping polygons: fall back to the first alone
        try:
            return parse_map({"height": h, "width": w, "obstacles": obstacles}, source="hypothesis")
        except MapError:
            pass
    reject()  # the first polygon alone covers every cell


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(game_map=small_maps(), res=st.integers(1, 2), rule=st.sampled_from(RULES))
def test_random_maps_equal_shapely_reference(game_map, res, rule):
    grid = Grid(game_map, res)
    assert np.array_equal(visibility_table(grid, rule).visible, _reference_table(grid, rule))


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("name", ["env1", "env2", "env3", "env4"])
@pytest.mark.parametrize("res", [1, 2])
def test_continuous_agrees_with_table_at_every_centre_pair(name, res, rule):
    grid = Grid(name, res)
    table = visibility_table(grid, rule).visible
    cv = ContinuousVisibility(grid.map, rule)
    iu, ju = np.triu_indices(grid.n, k=1)
    cont = cv.visible(grid.centres[ju], grid.centres[iu])
    assert np.array_equal(cont, table[iu, ju])


def test_corner_grazing_and_edge_running():
    m = load_map("env1")  # obstacle rows 2..3, cols 2..7
    cv = ContinuousVisibility(m, "thesis")
    # through the corner (2, 2) and on into the obstacle: blocked; grazing (2, 2) only: visible
    assert cv.visible(np.array([[1.0, 1.0]]), np.array([[3.0, 3.0]])).tolist() == [False]
    assert cv.visible(np.array([[1.0, 1.0]]), np.array([[2.0, 2.0]])).tolist() == [True]
    assert cv.visible(np.array([[1.5, 2.5]]), np.array([[2.5, 1.5]])).tolist() == [True]
    # a segment running along the top edge is one piece: visible under both rules
    for rule in RULES:
        cv = ContinuousVisibility(m, rule)
        assert cv.visible(np.array([[2.0, 0.5]]), np.array([[2.0, 9.5]])).tolist() == [True]
    # crossing the obstacle is blocked
    assert not ContinuousVisibility(m, "interior").visible(np.array([[1.5, 4.5]]), np.array([[3.5, 4.5]]))[0]


def test_unknown_rule():
    with pytest.raises(MapError, match="visibility rule 'fuzzy'"):
        check_rule("fuzzy")
