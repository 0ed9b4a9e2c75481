"""Exact values from off-centre states: the shifted-lattice games of :mod:`pe_game.offset_game`."""

from __future__ import annotations

import numpy as np
import pytest

from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.scenario import load_scenario, parse_overrides
from pe_game.game import Game, play
from pe_game.offset_game import OffsetGames, exact_escape_lengths
from pe_game.policies import PolicyContext, PolicyError, make_policy
from pe_game.resources import scenarios_dir
from pe_game.solver import solve
from pe_game.states import cell_state_pool, perturb_states, sample_pool


def _perturbed(game: Game, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cells = sample_pool(game.grid, cell_state_pool(game), rng, count, False, "visible cell states")
    return perturb_states(game, rng, cells)


def test_zero_offset_is_the_cell_game():
    sol = solve("env1", 1)
    games = OffsetGames(sol)
    assert games.solution(np.zeros(2), np.zeros(2)) is sol
    shifted = games.solution(np.array([0.0, 1e-3]), np.zeros(2))
    assert shifted.E.shape == sol.E.shape and shifted is not sol


@pytest.mark.parametrize("name", ["env1", "env2"])
def test_exact_dmp_pair_realises_the_offset_value_in_continuous_play(name):
    """Theorem 1 off the centres: the offset-aware DMPs, played through the continuous game
    (float visibility, path-checked moves), escape after exactly the offset game's E."""
    game = Game(name, 1)
    states = _perturbed(game, 60, seed=3)
    ctx = {agent: PolicyContext(agent, game.map, 1) for agent in ("evader", "pursuer")}
    evader = make_policy({"kind": "dmp", "offsets": "exact"}, ctx["evader"])
    pursuer = make_policy({"kind": "dmp", "offsets": "exact"}, ctx["pursuer"])
    horizon = 200
    result = play(game, evader, pursuer, states[:, 0:2], states[:, 2:4], horizon)
    exact = exact_escape_lengths(game.solution, states[:, 0:2], states[:, 2:4])
    assert (result.illegal == 0).all()
    assert np.array_equal(result.escape, exact)
    # the perturbation changes the value of some states (otherwise this test would prove nothing)
    cell = game.escape_length(states[:, 0:2], states[:, 2:4])
    assert (cell != exact).any()


def test_exact_pair_beats_the_cell_dmps_on_the_generalization_scenario():
    """On env1 res 1 the cell DMPs disagree with the reference in 119 perturbed games (all Z);
    exact play leaves only the games whose value the perturbation really changed."""
    path = scenarios_dir() / "env1/res1/generalization.toml"
    cell = run_scenario(load_scenario(path, parse_overrides(["evader.kind=dmp", "pursuer.kind=dmp"])))
    exact = run_scenario(load_scenario(path, parse_overrides(
        ["evader.kind=dmp", "pursuer.kind=dmp", 'evader.offsets="exact"', 'pursuer.offsets="exact"'])))
    c_cell, c_exact = cell.confusion(), exact.confusion()
    assert c_cell["Y"] + c_cell["Z"] == 119
    game = Game("env1", 1)
    value = exact_escape_lengths(game.solution, exact.initial[:, 0:2], exact.initial[:, 2:4])
    changed = int(((value >= 0) != (exact.truth >= 0)).sum())
    assert c_exact["Y"] + c_exact["Z"] == changed < c_cell["Y"] + c_cell["Z"]


def test_exact_truth_scores_the_exact_pair_perfectly(tmp_path):
    """``[output] exact_truth``: against the exact value of each start the exact DMP pair has no
    off-diagonal games, while the cell reference counts every start the perturbation changed; at
    cell centres the two references agree."""
    from pe_game.analysis.report import write_scenario_report

    path = scenarios_dir() / "env1/res1/generalization.toml"
    exact_pair = ["evader.kind=dmp", "pursuer.kind=dmp", 'evader.offsets="exact"', 'pursuer.offsets="exact"']
    res = run_scenario(load_scenario(path, parse_overrides(exact_pair + ["output.exact_truth=true"])))
    c_exact, c_cell = res.confusion_exact(), res.confusion()
    assert c_exact["Y"] == c_exact["Z"] == 0
    changed = int(((res.exact_truth >= 0) != (res.truth >= 0)).sum())
    assert changed > 0 and c_cell["Y"] + c_cell["Z"] == changed
    summary = write_scenario_report(res, tmp_path, plots=False)
    assert summary["exact_truth"]["off_diagonal"] == 0
    assert summary["exact_truth"]["reference_disagreements"] == changed
    assert "Against the exact value of each start" in (tmp_path / "report.md").read_text()
    assert run_scenario(load_scenario(path, parse_overrides(exact_pair))).confusion_exact() is None

    centres = scenarios_dir() / "env1/res1/simultaneous.toml"
    dmp = ["evader.kind=dmp", "pursuer.kind=dmp", "output.exact_truth=true", "games=40"]
    res = run_scenario(load_scenario(centres, parse_overrides(dmp)))
    assert np.array_equal(res.exact_truth, res.truth)


def test_exact_truth_must_be_a_bool():
    from pe_game.analysis.scenario import ScenarioError

    path = scenarios_dir() / "env1/res1/generalization.toml"
    with pytest.raises(ScenarioError, match=r"output.exact_truth.*'yes'.*true or false"):
        load_scenario(path, parse_overrides(["output.exact_truth=yes"]))


def test_bad_offsets_option_is_named():
    ctx = PolicyContext("evader", Game("env1", 1).map, 1, source="s.toml")
    with pytest.raises(PolicyError, match=r"s.toml: dmp parameter 'offsets' = 'nearest'"):
        make_policy({"kind": "dmp", "offsets": "nearest"}, ctx)


def test_offset_dataset_adds_exactly_labelled_shifted_games():
    from learners.datasets import DatasetError, build_dataset, build_offset_dataset
    from pe_game.dmp import evader_dmp, pursuer_dmp

    sol = solve("env1", 1)
    for agent, rule in (("evader", evader_dmp), ("pursuer", pursuer_dmp)):
        base = build_dataset(sol, agent)
        ds = build_offset_dataset(sol, agent, 3, seed=5)
        assert ds.meta["offset_games"] == 3 and ds.meta["count"] == len(ds.labels) > 3 * len(base.labels)
        n = len(base.labels)
        assert np.array_equal(ds.features[:n], base.features) and np.array_equal(ds.labels[:n], base.labels)
        c = sol.grid.centres
        d = ds.features[n:].astype(np.float64) - np.concatenate([c[ds.e_cells[n:]], c[ds.p_cells[n:]]], axis=1)
        keys, inverse = np.unique(np.round(d, 3), axis=0, return_inverse=True)
        assert len(keys) == 3 and (np.abs(keys) < 0.5).all()
        games = OffsetGames(sol)
        for k in range(len(keys)):
            rows = n + np.flatnonzero(inverse.reshape(-1) == k)
            exact = ds.features[rows[0]].astype(np.float64) - np.concatenate(
                [c[ds.e_cells[rows[0]]], c[ds.p_cells[rows[0]]]])
            shifted = games.solution(exact[:2], exact[2:])
            assert np.array_equal(ds.labels[rows], rule(shifted, ds.e_cells[rows], ds.p_cells[rows]))
    with pytest.raises(DatasetError, match="offset games 0"):
        build_offset_dataset(sol, "evader", 0)
