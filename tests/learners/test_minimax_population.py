"""The oracle-free checkpoint choice of min-max RL (learners.minimax.population): the steps in
sight of two greedy tables against move-by-move play and against E for the DMP pair, and the
population gap's choice."""

from __future__ import annotations

import numpy as np
import pytest

from learners.minimax.model import CellModel, Greedy
from learners.minimax.population import Population, literal_steps_in_sight, steps_in_sight
from pe_game.dmp import evader_dmp, pursuer_dmp
from pe_game.maps import load_map
from pe_game.solver import solve


@pytest.fixture(scope="module")
def game():
    sol = solve(load_map("env1"), 1)
    return sol, CellModel.of(sol.grid, "thesis", True)


def dmp_tables(sol, model):
    n = sol.n
    ge, gp = np.zeros((n, n), np.int64), np.zeros((n, n), np.int64)
    es, ps = model.evader_states, model.pursuer_states
    ge[es[:, 0], es[:, 1]] = evader_dmp(sol, es[:, 0], es[:, 1])
    gp[ps[:, 0], ps[:, 1]] = pursuer_dmp(sol, ps[:, 0], ps[:, 1])
    return ge, gp


def random_tables(model, rng):
    """Uniform legal actions at every decision state."""
    n = model.n
    ge, gp = np.zeros((n, n), np.int64), np.zeros((n, n), np.int64)
    for states, nxt, table, who in ((model.evader_states, model.e_next, ge, 0), (model.pursuer_states, model.p_next, gp, 1)):
        legal = nxt[states[:, who]] >= 0
        table[states[:, 0], states[:, 1]] = (rng.random(legal.shape) * legal).argmax(axis=1)
    return ge, gp


def test_dmp_pair_keeps_sight_for_exactly_e_minus_one_steps(game):
    sol, model = game
    ge, gp = dmp_tables(sol, model)
    E = sol.E[model.evader_states[:, 0], model.evader_states[:, 1]].astype(np.int64)
    for horizon in (1, 7, 100):
        assert np.array_equal(steps_in_sight(model, ge, gp, horizon), np.minimum(E - 1, horizon))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_binary_lifting_equals_move_by_move_play(game, seed):
    sol, model = game
    rng = np.random.default_rng(seed)
    ge, gp = random_tables(model, rng)
    if seed == 2:
        ge = dmp_tables(sol, model)[0]
    for horizon in (1, 2, 13, 64, 100):
        assert np.array_equal(steps_in_sight(model, ge, gp, horizon), literal_steps_in_sight(model, ge, gp, horizon))


def test_population_gap_prefers_the_equilibrium_and_is_re_chosen(game):
    sol, model = game
    rng = np.random.default_rng(3)
    pop = Population(model, 100)
    ge, gp = dmp_tables(sol, model)
    weak = random_tables(model, rng)
    pop.add(0, Greedy(*weak, np.zeros_like(ge, dtype=float)))
    assert pop.choice() == 0 and pop.gaps()[0] == 0.0  # alone, a player is its own best response
    pop.add(1, Greedy(ge, gp, np.zeros_like(ge, dtype=float)))
    gaps = pop.gaps()
    assert (gaps >= 0).all() and pop.choice() == 1 and gaps[1] < gaps[0]
    # the matrix holds each pair's mean steps in sight
    assert pop.matrix[1, 1] == pytest.approx(steps_in_sight(model, ge, gp, 100).mean())
    assert pop.matrix[0, 1] == pytest.approx(steps_in_sight(model, weak[0], gp, 100).mean())
    # the DMP pair is an equilibrium: no population member gains against either of its players
    assert pop.matrix[1, 1] <= pop.matrix[0, 1] and pop.matrix[1, 1] >= pop.matrix[1, 0]
    assert gaps[1] == pytest.approx(0.0)
