"""Initial-state draws (pe_game.states): what is drawn, reproducibility, impossible requests."""

from __future__ import annotations

import numpy as np
import pytest

from pe_game.game import Game
from pe_game.states import (
    cell_state_pool,
    check_states,
    default_sd,
    distance_cell_states,
    draw_states,
    perturb_states,
    perturbed_cell_states,
    visible_cell_states,
)


@pytest.fixture(scope="module")
def env1() -> Game:
    return Game("env1", 1)


@pytest.fixture(scope="module")
def env1_r2() -> Game:
    return Game("env1", 2)


def cells_of(game: Game, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return game.snap(states[:, 0:2]), game.snap(states[:, 2:4])


def test_visible_cell_pool_is_every_visible_pair(env1):
    pool = cell_state_pool(env1)
    assert len(pool) == int(env1.visible_table.sum()) == 1209  # thesis evader data set, env1 res 1
    assert env1.visible_table[pool[:, 0], pool[:, 1]].all()
    assert len(np.unique(pool, axis=0)) == len(pool)


def test_visible_cell_states_are_visible_centres_and_reproducible(env1):
    a = visible_cell_states(env1, np.random.default_rng(5), 300)
    b = visible_cell_states(env1, np.random.default_rng(5), 300)
    assert a.shape == (300, 4) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)
    ce, cp = cells_of(env1, a)
    assert (ce >= 0).all() and (cp >= 0).all()
    np.testing.assert_array_equal(a[:, 0:2], env1.grid.centres[ce])  # exactly on centres
    assert env1.visible_table[ce, cp].all()
    c = visible_cell_states(env1, np.random.default_rng(6), 300)
    assert not np.array_equal(a, c)


def test_uniform_over_visible_states(env1):
    """Every visible state is equally likely: chi-square-free check on the pool index counts."""
    pool = cell_state_pool(env1)
    states = visible_cell_states(env1, 0, 120_000)
    ce, cp = cells_of(env1, states)
    index = {(int(e), int(p)): k for k, (e, p) in enumerate(pool)}
    counts = np.bincount(
        [index[(int(e), int(p))] for e, p in zip(ce, cp, strict=True)], minlength=len(pool)
    )
    expected = len(states) / len(pool)  # ~99
    assert counts.min() > 0.55 * expected and counts.max() < 1.5 * expected


def test_without_replacement_distinct_and_too_many(env1):
    states = visible_cell_states(env1, 1, 1209, replace=False)
    assert len(np.unique(states, axis=0)) == 1209
    with pytest.raises(ValueError, match=r"count 1210: env1 at res 1 has only 1209 distinct"):
        visible_cell_states(env1, 1, 1210, replace=False)
    assert visible_cell_states(env1, 1, 0).shape == (0, 4)
    with pytest.raises(ValueError, match="count -1"):
        visible_cell_states(env1, 1, -1)


def test_distance_states(env1_r2):
    game = env1_r2
    states = distance_cell_states(game, 3, 500, 1.0)
    d = np.linalg.norm(states[:, 0:2] - states[:, 2:4], axis=1)
    assert (d <= 1.0 + 1e-12).all()
    assert np.isclose(d, 1.0).any()  # the bound is inclusive (neighbours 2 subcells apart)
    ce, cp = cells_of(game, states)
    assert game.visible_table[ce, cp].all()
    zero = distance_cell_states(game, 3, 50, 0)
    np.testing.assert_array_equal(zero[:, 0:2], zero[:, 2:4])
    with pytest.raises(ValueError, match=r"count .*distinct visible cell states within distance 0"):
        distance_cell_states(game, 3, game.grid.n + 1, 0, replace=False)
    for bad in (-1, float("nan"), float("inf"), "1", True):
        with pytest.raises(ValueError, match="distance"):
            distance_cell_states(game, 3, 5, bad)


def test_perturbation_statistics_and_free_space(env1_r2):
    game = env1_r2
    base = visible_cell_states(game, 0, 4000)
    out = perturb_states(game, 1, base)
    assert default_sd(2) == 0.125
    assert game.in_free_space(out[:, 0:2]).all() and game.in_free_space(out[:, 2:4]).all()
    noise = out - base
    assert abs(noise.mean()) < 0.01
    assert 0.9 * 0.125 < noise.std() < 1.02 * 0.125  # redraws near walls trim the tails slightly
    np.testing.assert_array_equal(out, perturb_states(game, 1, base))
    big = perturb_states(game, 2, base[:300], sd=0.6)
    assert game.in_free_space(big[:, 0:2]).all() and game.in_free_space(big[:, 2:4]).all()
    seen = perturb_states(game, 2, base[:300], sd=0.6, require_visible=True)
    assert game.visible(seen[:, 2:4], seen[:, 0:2]).all()
    assert not game.visible(big[:, 2:4], big[:, 0:2]).all()  # so require_visible did something
    for bad in (-0.1, float("nan"), "x"):
        with pytest.raises(ValueError, match="sd"):
            perturb_states(game, 0, base[:3], sd=bad)


def test_perturbed_cell_states(env1):
    a = perturbed_cell_states(env1, 9, 100)
    b = perturbed_cell_states(env1, 9, 100)
    np.testing.assert_array_equal(a, b)
    assert (env1.snap(a[:, 0:2]) < 0).all()  # off the centres


def test_check_states_errors(env1):
    ok = check_states(env1, [0.5, 0.5, 0.5, 9.5])
    assert ok.shape == (1, 4)
    cases = [
        ([2.5, 3.5, 0.5, 0.5], r"evader position \[2.5, 3.5\] lies inside an obstacle of env1"),
        ([0.5, 0.5, 2.5, 4.0], r"pursuer position \[2.5, 4.0\] lies inside an obstacle"),
        (
            [0.5, 0.5, 5.5, 0.5],
            r"pursuer position \[5.5, 0.5\] lies outside the map \[0, 5\] x \[0, 10\]",
        ),
        ([-0.1, 0.5, 0.5, 0.5], "evader position .* outside the map"),
        ([float("nan"), 0.5, 0.5, 0.5], "evader position .* is not finite"),
        ([0.5, 0.5, 0.5, float("inf")], "pursuer position .* is not finite"),
        ([4.5, 4.5, 0.5, 4.5], "the pursuer does not see the evader"),
        ([0.5, 0.5, 0.5], "must be"),
        ("abcd", "must be numbers"),
        ([[0.5, 0.5, 0.5, 0.5], [0.5, 0.5]], "must be"),
    ]
    for state, message in cases:
        with pytest.raises(ValueError, match=message):
            check_states(env1, state)
    # points on an obstacle edge and on the map border are in the free space
    check_states(env1, [2.0, 4.0, 0.0, 10.0])
    assert check_states(env1, [4.5, 4.5, 0.5, 4.5], require_visible=False).shape == (1, 4)


def test_draw_states_options(env1):
    pools: dict = {}
    s = draw_states(env1, 0, 3, {"state": [0.5, 0.5, 0.5, 1.5]})
    np.testing.assert_array_equal(s, [[0.5, 0.5, 0.5, 1.5]] * 3)
    many = [[0.5, 0.5, 0.5, 1.5], [1.5, 1.5, 1.5, 2.5]]
    s = draw_states(env1, 0, 200, {"states": many})
    assert {tuple(r) for r in s.tolist()} == {tuple(r) for r in many}
    s = draw_states(env1, 0, 50, {"init": "distance", "distance": 1}, pools)
    assert (np.linalg.norm(s[:, :2] - s[:, 2:], axis=1) <= 1 + 1e-12).all()
    assert ("distance", 1.0) in pools  # the pool is cached for the next call
    s = draw_states(env1, 0, 50, {"init": "perturbed"}, pools)
    assert env1.visible(s[:, 2:4], s[:, 0:2]).all()
    np.testing.assert_array_equal(draw_states(env1, 4, 10), visible_cell_states(env1, 4, 10))
    for options, message in [
        ({"state": [0.5, 0.5, 0.5, 1.5], "init": "visible-cells"}, "only one of"),
        ({"init": "corners"}, "init 'corners': must be one of"),
        ({"init": "distance"}, "needs the option 'distance'"),
        ({"state": [[0.5, 0.5, 0.5, 1.5]] * 2}, "use 'states' for several"),
        ({"states": [[2.5, 3.5, 0.5, 0.5]]}, "states .* inside an obstacle"),
    ]:
        with pytest.raises(ValueError, match=message):
            draw_states(env1, 0, 1, options)
