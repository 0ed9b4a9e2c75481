"""The vectorised rules (pe_game.game): fast paths against slow twins, continuous moves, known games."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pe_game.game import Game, play
from pe_game.grid import EVADER_DELTAS, PURSUER_DELTAS
from pe_game.policies import PolicyContext, make_policy
from pe_game.states import perturb_states, visible_cell_states


@pytest.fixture(scope="module", params=["env1", "env3"])
def game(request) -> Game:
    return Game(request.param, 2 if request.param == "env1" else 1)


def mixed_positions(game: Game, n: int, seed: int) -> np.ndarray:
    """``(n, 2)`` points: half on centres, half perturbed off them (all in free space)."""
    rng = np.random.default_rng(seed)
    states = visible_cell_states(game, rng, n)
    off = perturb_states(game, rng, states)
    pts = np.where((np.arange(n) % 2 == 0)[:, None], states[:, 0:2], off[:, 0:2])
    return pts


@pytest.mark.parametrize("agent", ["evader", "pursuer"])
def test_advance_batch_equals_single_and_move(game, agent):
    """Batch N (vector path, mixed on/off grid), batch 1 (scalar path) and move() agree."""
    n_act = 4 if agent == "evader" else 5
    pos = mixed_positions(game, 400, 1)
    cells = game.snap(pos)
    actions = np.random.default_rng(2).integers(-1, n_act + 1, size=len(pos))  # some out of range
    new, new_cells, bad = game.advance(pos, cells, actions, agent)
    moved, illegal = game.move(pos, actions, agent)
    np.testing.assert_array_equal(new, moved)
    np.testing.assert_array_equal(bad, illegal)
    np.testing.assert_array_equal(new_cells, game.snap(new))
    for i in range(len(pos)):
        n1, c1, b1 = game.advance(pos[i : i + 1], cells[i : i + 1], actions[i : i + 1], agent)
        assert n1.tolist() == new[i : i + 1].tolist() and c1[0] == new_cells[i] and b1[0] == bad[i]
    on = cells >= 0
    np.testing.assert_array_equal(bad[~((actions >= 0) & (actions < n_act))], True)
    assert on.any() and (~on).any()
    mask = game.masks(pos, agent)
    rows = np.flatnonzero((actions >= 0) & (actions < n_act))
    np.testing.assert_array_equal(~bad[rows], mask[rows, actions[rows]])
    deltas = EVADER_DELTAS if agent == "evader" else PURSUER_DELTAS
    ok = rows[~bad[rows]]
    np.testing.assert_allclose(new[ok], pos[ok] + deltas[actions[ok]] / game.res, atol=1e-12)
    np.testing.assert_array_equal(new[bad], pos[bad])  # illegal moves stay put, bit for bit


@pytest.mark.parametrize("agent", ["evader", "pursuer"])
def test_masks_and_visible_with_given_cells(game, agent):
    pos = mixed_positions(game, 300, 3)
    other = mixed_positions(game, 300, 4)
    np.testing.assert_array_equal(game.masks(pos, agent, game.snap(pos)), game.masks(pos, agent))
    for i in range(0, 300, 7):
        np.testing.assert_array_equal(
            game.masks(pos[i : i + 1], agent), game.masks(pos, agent)[i : i + 1]
        )
    vis = game.visible(other, pos)
    np.testing.assert_array_equal(game.visible(other, pos, game.snap(other), game.snap(pos)), vis)
    single = [bool(game.visible(other[i : i + 1], pos[i : i + 1])[0]) for i in range(300)]
    np.testing.assert_array_equal(single, vis)
    on = (game.snap(pos) >= 0) & (game.snap(other) >= 0)
    np.testing.assert_array_equal(
        game.continuous.visible(other[on], pos[on]),
        game.visible_table[game.snap(pos[on]), game.snap(other[on])],
    )


def test_known_continuous_moves():
    g = Game("env1", 1)
    # from (1.9, 3.0) a step down ends inside the obstacle [2, 3] x [2, 7]: illegal
    new, bad = g.move(np.array([[1.9, 3.0]]), np.array([3]), "evader")
    assert bad[0] and new.tolist() == [[1.9, 3.0]]
    # sliding along the obstacle's top edge (y = 2) is legal: it never enters the interior
    new, bad = g.move(np.array([[2.0, 3.0]]), np.array([0]), "evader")
    assert not bad[0] and new.tolist() == [[2.0, 4.0]]
    # leaving the map is illegal, reaching its border is legal
    new, bad = g.move(np.array([[0.25, 3.0]]), np.array([1]), "evader")
    assert bad[0]
    new, bad = g.move(np.array([[1.0, 3.0]]), np.array([1]), "evader")
    assert not bad[0] and new.tolist() == [[0.0, 3.0]]
    # the pursuer's stay is always legal, also off the grid
    new, bad = g.move(np.array([[1.3, 8.7]]), np.array([0]), "pursuer")
    assert not bad[0] and new.tolist() == [[1.3, 8.7]]
    # a move from a centre lands exactly on the next centre (no drift)
    new, cells, bad = g.advance(
        np.array([[0.5, 0.5]]), g.snap(np.array([[0.5, 0.5]])), np.array([0]), "evader"
    )
    assert new.tolist() == [[0.5, 1.5]] and cells[0] == g.grid.index[0, 1]


@settings(max_examples=200, deadline=None)
@given(y=st.floats(0, 5, allow_nan=False), x=st.floats(0, 10, allow_nan=False), a=st.integers(0, 4))
def test_continuous_legality_matches_geometry(y, x, a):
    """A legal move ends in free space inside the map; an illegal one from a free point leaves it."""
    g = _ENV1
    p = np.array([[y, x]])
    if not g.in_free_space(p)[0]:
        return
    new, bad = g.move(p, np.array([a]), "pursuer")
    end = p + PURSUER_DELTAS[a]
    inside = (end >= 0).all() and end[0, 0] <= 5 and end[0, 1] <= 10
    if bad[0]:
        assert new.tolist() == p.tolist()
        assert not inside or not g.in_free_space(end)[0] or not g.continuous.path_clear(p, end)[0]
    else:
        assert inside and g.in_free_space(new)[0] and g.continuous.path_clear(p, new)[0]


_ENV1 = Game("env1", 1)


def test_play_dmp_matches_E(game):
    """Theorem 1 through game.play at batch N: DMP vs DMP escapes after exactly E[e0, p0]."""
    sol = game.solution
    states = visible_cell_states(game, 0, 300)
    ctx = dict(game_map=game.map, res=game.res, rule=game.rule)
    ev = make_policy("dmp", PolicyContext("evader", **ctx))
    pu = make_policy("dmp", PolicyContext("pursuer", **ctx))
    E = game.escape_length(states[:, 0:2], states[:, 2:4])
    horizon = sol.max_finite + 2
    result = play(game, ev, pu, states[:, 0:2], states[:, 2:4], horizon)
    # -1 (kept in sight to the horizon) where E = inf
    np.testing.assert_array_equal(result.escape, E)
    assert (E > 0).any() and (E < 0).any()
    assert (result.illegal == 0).all()


def test_game_spec_identity_names_the_map_by_its_geometry():
    from dataclasses import replace

    from pe_game.spec import GameSpec

    game = Game("env1", 2, "interior", False)
    spec = GameSpec(game.map, game.res, game.rule, game.pursuer_stay)
    assert spec.identity() == {"map": "env1", "map_digest": game.map.digest(), "res": 2,
                               "rule": "interior", "pursuer_stay": False}
    renamed = GameSpec(replace(game.map, name="copy"), 2, "interior", False).identity()
    assert renamed == spec.identity() | {"map": "copy"}  # a renamed copy of the map: the same game
    assert GameSpec(game.map, 2, "interior").identity() != spec.identity()  # the stay move differs
