"""Scenarios of the game variants: slip (mean escape time against the slip value, seeded; any
discrete kinds, chosen then slipped) and two pursuers (DMP vs joint DMP, truth E2 of the start
triple); what they do not play is one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pe_game.analysis.evaluate import run_scenario, run_slip_policies
from pe_game.analysis.report import scenario_markdown, scenario_summary
from pe_game.analysis.scenario import ScenarioError, load_scenario, parse_overrides
from pe_game.solver import INF
from pe_game.two_pursuers import solve_two

VARIANTS = Path(__file__).resolve().parents[2] / "scenarios" / "variants"


def _load(name: str, *sets: str):
    return load_scenario(VARIANTS / name, parse_overrides(list(sets)))


def test_slip_scenario_reports_the_mean_beside_the_value_seeded():
    scn = _load("slip.toml", "games=120", "horizon=60")
    a, b = run_scenario(scn), run_scenario(scn)
    v = a.variant
    assert v["slip"] == 0.1 and v["horizon"] == 60 and v["within_tolerance"]
    assert v["tolerance"] == pytest.approx(4 * v["standard_error"], abs=1e-5) and v["standard_error"] > 0
    assert v["never_escape_escaped"] == 0
    assert np.array_equal(a.escape, b.escape)  # same seed, same games
    other = run_scenario(_load("slip.toml", "games=120", "horizon=60", "seed=1"))
    assert not np.array_equal(a.escape, other.escape)
    summary = scenario_summary(a)
    assert summary["variant"]["mean_value"] == v["mean_value"] and summary["definition"]["slip"] == 0.1
    assert "tolerance 4 standard errors" in scenario_markdown(summary)


def test_slip_zero_is_the_deterministic_scenario():
    scn = _load("slip.toml", "games=100", "rules.slip=0.0")
    result = run_scenario(scn)
    assert result.variant is None and result.evader_name != "slip DMP"
    c = result.confusion()
    assert c["Y"] == 0 and c["Z"] == 0 and "slip" not in scn.describe()


def test_slip_scenario_plays_any_discrete_pair_seeded():
    scn = _load("slip.toml", "evader.kind=random", "games=60", "horizon=40")
    a, b = run_scenario(scn), run_scenario(scn)
    assert (a.evader_name, a.pursuer_name) == ("random-evader", "slip-DMP-pursuer")
    assert np.array_equal(a.escape, b.escape) and a.variant["exact_truth"] is False
    assert a.variant["mean_escape"] == pytest.approx(float(a.capped_escape().mean()))
    other = run_scenario(_load("slip.toml", "evader.kind=random", "games=60", "horizon=40", "seed=1"))
    assert not np.array_equal(a.escape, other.escape)
    assert "no exact claim" in scenario_markdown(scenario_summary(a))


def test_slip_zero_is_the_deterministic_scenario_game_for_game():
    sets = ["evader.kind=random", "pursuer.kind=random", "games=80", "horizon=60"]
    plain = _load("slip.toml", *sets, "rules.slip=0.0")
    assert plain.rules.is_default and "slip" not in plain.describe()
    slipped = run_slip_policies(plain)  # the slip runner, at q = 0
    assert np.array_equal(slipped.escape, run_scenario(plain).escape)
    assert not np.array_equal(run_scenario(_load("slip.toml", *sets)).escape, slipped.escape)


def test_slip_dmp_players_reproduce_the_slip_simulator():
    # through the policy protocol (told the steps left), with the simulator's generator: its games
    scn = _load("slip.toml", "games=120", "horizon=30")
    played = run_slip_policies(scn, np.random.default_rng(scn.seed))
    assert played.evader_name == "slip-DMP-evader"
    assert np.array_equal(played.escape, run_scenario(scn).escape)


def test_two_pursuer_scenario_realises_E2_exactly():
    scn = _load("two-pursuers.toml", "games=200")
    result = run_scenario(scn)
    c = result.confusion()
    assert c["Y"] == 0 and c["Z"] == 0 and c["X"] > 0 and c["W"] > 0
    assert result.initial.shape == (200, 6) and result.origin.shape == (200, 3)
    sol = solve_two("env1", 1)
    e, p0, p1 = result.origin.T
    E2 = sol.E[e, p0, p1]
    assert np.array_equal(result.truth, np.where(E2 == INF, -1, E2))
    finite = result.truth >= 0
    assert np.array_equal(result.escape[finite], result.truth[finite])
    assert len({tuple(r) for r in result.origin}) == 200 and (E2 > 0).all()  # distinct seen triples
    assert result.variant["exact_games"] == result.variant["finite_games"] == int(finite.sum())
    assert scenario_summary(result)["definition"]["pursuers"] == 2


@pytest.mark.parametrize(
    "name,sets,match",
    [
        ("slip.toml", ["evader.offsets=exact"], r"key 'evader.offsets' = 'exact': a scenario with slip = 0.1 plays "
                                                r"its dmp sides as the slip DMPs"),
        ("slip.toml", ["pursuer.kind=towards"], r"key 'pursuer.kind' = 'towards': a continuous-action kind plays only"),
        ("two-pursuers.toml", ["pursuer.kind=random"], r"key 'pursuer.kind' = 'random': a scenario with pursuers = 2"),
        ("two-pursuers.toml", ["rules.pursuers=3"], r"key 'rules.pursuers' = 3: a scenario scores against the exact"),
        ("two-pursuers.toml", ["initial.mode=perturbed"], r"key 'initial.mode' = 'perturbed': .*\(visible-cells\)"),
        ("slip.toml", ["initial.mode=perturbed"], r"key 'initial.mode' = 'perturbed'"),
        ("slip.toml", ["output.exact_truth=true"], r"key 'output.exact_truth' = True: not recorded"),
        ("slip.toml", ["rules.slip=1.5"], r"key 'rules.slip' = 1.5: a slip is a probability"),
        ("slip.toml", ["rules.pursuers=2"], r"a slip is supported with one pursuer only"),
        ("two-pursuers.toml", ["games=100000"], r"key 'games' = 100000: only \d+ distinct seen cell triples"),
    ],
)
def test_what_variant_scenarios_do_not_play_is_one_line(name, sets, match):
    with pytest.raises(ScenarioError, match=match) as info:
        run_scenario(_load(name, *sets))
    assert "\n" not in str(info.value)


def test_variant_scenarios_are_not_replayed(capsys):
    from pe_game.cli import main

    for name, key in (("slip.toml", "rules.slip"), ("two-pursuers.toml", "rules.pursuers")):
        assert main(["watch", str(VARIANTS / name), "--game", "0", "--save", "/nonexistent/x.gif"]) == 2
        err = capsys.readouterr().err
        assert f"key '{key}'" in err and "not recorded" in err and err.count("\n") == 1, err
