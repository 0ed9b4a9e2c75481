"""Continuous actions: the polar box, and straight-line motion that stops at walls and the border."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pe_game.continuous import (
    ContinuousActionError,
    check_polar,
    default_r_max,
    displacement_to_polar,
    move_polar,
    polar_to_displacement,
)
from pe_game.game import Game

TOL = 1e-8  # the stated accuracy of the stop point (unit cells)


@pytest.fixture(scope="module")
def env1():
    return Game("env1", 1)  # 5 x 10, obstacle rows [2, 3) x cols [2, 7)


def _move(game, p, r, phi):
    return move_polar(game.continuous, game.bounds, np.array([p], dtype=float), [r], [phi])


def test_free_move_goes_the_whole_way(env1):
    new, short = _move(env1, (0.5, 0.5), 1.0, 0.0)
    assert new.tolist() == [[0.5, 1.5]] and not short[0]


@pytest.mark.parametrize(
    ("start", "r", "phi", "stop"),
    [
        ((1.5, 3.5), 1.0, 1.5 * math.pi, (2.0, 3.5)),  # down onto the obstacle's top edge
        ((3.5, 4.0), 2.0, 0.5 * math.pi, (3.0, 4.0)),  # up onto its bottom edge
        ((2.5, 0.5), 3.0, 0.0, (2.5, 2.0)),  # right onto its left edge
        ((0.5, 0.5), 3.0, math.pi, (0.5, 0.0)),  # left to the map border
        ((4.5, 9.5), 2.0, 1.5 * math.pi, (5.0, 9.5)),  # down to the map border
    ],
)
def test_motion_stops_at_the_boundary(env1, start, r, phi, stop):
    new, short = _move(env1, start, r, phi)
    assert short[0]
    assert np.abs(new[0] - stop).max() <= TOL
    # the stop point is on the clear side: the segment there is clear, a little further is not
    assert env1.continuous.path_clear(np.array([start]), new)[0]
    d = polar_to_displacement([r], [phi])[0]
    further = new[0] + 1e-6 * d / r
    assert not (env1.continuous.path_clear(np.array([start]), further[None])[0]
                and (further >= 0).all() and (further <= env1.bounds).all())


def test_diagonal_stops_at_the_corner_edge(env1):
    # from (1.5, 1.5) down-right at 45 degrees: enters the obstacle at its corner (2, 2)
    new, short = _move(env1, (1.5, 1.5), 1.0, 1.75 * math.pi)
    assert short[0] and np.abs(new[0] - (2.0, 2.0)).max() <= TOL


def test_sliding_along_an_edge_is_free(env1):
    new, short = _move(env1, (2.0, 3.0), 2.0, 0.0)  # along the obstacle's top edge
    assert not short[0] and np.allclose(new, [[2.0, 5.0]])


def test_axis_actions_are_the_discrete_moves(env1):
    centres = env1.grid.centres
    for k in range(4):
        new, short = move_polar(env1.continuous, env1.bounds, centres, np.ones(len(centres)), np.full(len(centres), k * math.pi / 2))
        disc, illegal = env1.move(centres, np.full(len(centres), k), "evader")
        ok = ~illegal
        assert np.allclose(new[ok], disc[ok], atol=1e-12) and not short[ok].any()


def test_displacement_round_trip_and_cap():
    d = np.array([[0.0, 0.5], [-0.3, 0.0], [0.0, -2.0], [1.0, 1.0], [0.0, 0.0]])
    polar = displacement_to_polar(d, 1.0)
    assert np.allclose(polar[:, 0], [0.5, 0.3, 1.0, 1.0, 0.0])
    assert ((polar[:, 1] >= 0) & (polar[:, 1] < 2 * math.pi)).all()
    back = polar_to_displacement(polar[:, 0], polar[:, 1])
    assert np.allclose(back[:2], d[:2]) and np.allclose(back[2], [0.0, -1.0])
    assert np.allclose(back[3], np.array([1.0, 1.0]) / math.sqrt(2))
    assert default_r_max(2) == 0.5


@pytest.mark.parametrize(
    ("value", "fragment"),
    [((-0.1, 0.0), "r = -0.1"), ((1.5, 0.0), "r = 1.5"), ((0.5, -0.01), "phi"), ((0.5, 7.0), "phi"),
     ((float("nan"), 0.0), "finite"), ((0.5,), "two"), ("ab", "two")],
)
def test_actions_outside_the_box_are_refused(value, fragment):
    with pytest.raises(ContinuousActionError, match=fragment) as info:
        check_polar(value, 1.0)
    assert "\n" not in str(info.value)


def test_box_edges_are_accepted():
    assert check_polar((1.0, 0.0), 1.0) == (1.0, 0.0)
    assert check_polar(np.array([0.0, 2 * math.pi], dtype=np.float32), 1.0)[0] == 0.0
