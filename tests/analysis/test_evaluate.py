"""Scenario runner: DMP vs DMP reproduces E, reports are deterministic, bad requests fail early."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.report import write_scenario_report
from pe_game.analysis.scenario import ScenarioError, load_scenario, parse_overrides, parse_scenario
from pe_game.policies import PolicyError
from pe_game.resources import scenarios_dir

DMP_BOTH = parse_overrides(["evader.kind=dmp", "pursuer.kind=dmp"])
CELL_SCENARIOS = sorted(
    p for p in scenarios_dir().rglob("*.toml")
    if p.parent.name in ("res1", "res2") and p.stem not in ("generalization", "league") and "maps" not in p.parts
)


@pytest.mark.parametrize("path", CELL_SCENARIOS, ids=lambda p: p.relative_to(scenarios_dir()).as_posix())
def test_dmp_vs_dmp_reproduces_E_on_builtin_scenarios(path):
    """On cell states (every built-in scenario but the perturbed ones) DMPs realise E exactly."""
    result = run_scenario(load_scenario(path, DMP_BOTH))
    c = result.confusion()
    assert c["Y"] == 0 and c["Z"] == 0
    finite = result.truth >= 0
    assert np.array_equal(result.escape[finite], result.truth[finite])
    assert (result.escape[~finite] == -1).all()


def test_four_thesis_scenarios_env1_res1_with_dmp_standing_in(tmp_path):
    for kind in ("evader", "pursuer", "simultaneous", "generalization"):
        scn = load_scenario(scenarios_dir() / f"env1/res1/{kind}.toml", DMP_BOTH)
        result = run_scenario(scn)
        assert result.games == 292
        summary = write_scenario_report(result, tmp_path / kind)
        assert summary["thesis"]["confusion"]["X"] > 0
        for name in ("report.json", "report.md", "confusion.png", "difference.png", "escape.png"):
            assert (tmp_path / kind / name).stat().st_size > 0


def test_same_seed_byte_identical_report(tmp_path):
    path = scenarios_dir() / "env1/res1/generalization.toml"
    for out in ("a", "b"):
        write_scenario_report(run_scenario(load_scenario(path, DMP_BOTH)), tmp_path / out, plots=False)
    assert (tmp_path / "a/report.json").read_bytes() == (tmp_path / "b/report.json").read_bytes()
    other = load_scenario(path, {**DMP_BOTH, "seed": 1})
    write_scenario_report(run_scenario(other), tmp_path / "c", plots=False)
    assert (tmp_path / "c/report.json").read_bytes() != (tmp_path / "a/report.json").read_bytes()


def test_random_pursuer_never_beats_E():
    scn = load_scenario(scenarios_dir() / "env3/res1/pursuer.toml",
                        parse_overrides(["evader.kind=dmp", "pursuer.kind=random", "games=2000", "initial.replace=true"]))
    result = run_scenario(scn)
    finite = result.truth >= 0
    assert (result.escape[finite] >= 0).all()
    assert (result.escape[finite] <= result.truth[finite]).all()
    assert (result.escape[finite] < result.truth[finite]).any()  # random play loses earlier somewhere


def _scn(**extra):
    data = {"map": "env1", "evader": {"kind": "dmp"}, "pursuer": {"kind": "dmp"}, **extra}
    return parse_scenario(data)


def test_unknown_kind_lists_known():
    with pytest.raises(PolicyError, match="known kinds: .*dmp.*loop.*random"):
        run_scenario(_scn(evader={"kind": "telepathic"}))


def test_policy_for_wrong_agent():
    with pytest.raises(PolicyError, match="evader only"):
        run_scenario(_scn(pursuer={"kind": "loop", "loop": [[0, 0], [0, 1]]}))


def test_impossible_distance():
    with pytest.raises(ScenarioError, match="distance 0.1"):
        run_scenario(_scn(initial={"mode": "distance", "distance": 0.1}, games=5))


def test_too_many_games_without_replacement():
    with pytest.raises(ScenarioError, match="only 1209 distinct"):
        run_scenario(_scn(games=5000, initial={"mode": "visible-cells", "replace": False}))


def test_list_states_and_count_mismatch():
    states = [[1.5, 1.5, 0.5, 0.5], [3.5, 7.5, 4.5, 9.5]]
    result = run_scenario(_scn(initial={"mode": "list", "states": states}))
    assert result.games == 2 and result.truth.tolist() == [-1, 9]  # E from the solved table
    assert np.array_equal(result.escape, result.truth)
    with pytest.raises(ScenarioError, match="holds 2 states"):
        run_scenario(_scn(games=3, initial={"mode": "list", "states": states}))
    with pytest.raises(ScenarioError, match="inside an obstacle"):
        run_scenario(_scn(initial={"mode": "list", "states": [[2.5, 3.5, 0.5, 0.5]]}))


def test_states_from_csv(tmp_path):
    (tmp_path / "s.csv").write_text("e_y,e_x,p_y,p_x\n1.5,1.5,0.5,0.5\n0.5,0.5,0.5,1.5\n")
    (tmp_path / "s.toml").write_text('map = "env1"\n[evader]\nkind="dmp"\n[pursuer]\nkind="dmp"\n'
                                     '[initial]\nmode = "file"\nfile = "s.csv"\n')
    assert run_scenario(load_scenario(tmp_path / "s.toml")).games == 2


def test_json_summary_shape(tmp_path):
    result = run_scenario(load_scenario(scenarios_dir() / "env1/res1/dmp.toml"))
    summary = write_scenario_report(result, tmp_path, plots=False)
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["confusion"] == summary["confusion"] and data["games"] == 292
    assert data["confusion"]["Y"] == data["confusion"]["Z"] == 0


@pytest.mark.parametrize("thesis", [None, [132, 8, 78, 74]])
def test_confusion_figure_labels_do_not_overlap(thesis):
    """Titles, axis labels and tick labels of the confusion plot keep clear of each other."""
    from itertools import combinations

    from pe_game.analysis.plots import confusion_figure, pyplot

    fig = confusion_figure({"X": 128, "Y": 5, "Z": 99, "W": 60}, "env1-res1-generalization: SMP-evader vs "
                           "SMP-pursuer (292 games)", thesis)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    texts = [fig._suptitle] + [
        t for ax in fig.axes
        for t in [ax.title, ax.xaxis.label, ax.yaxis.label, *ax.get_xticklabels(), *ax.get_yticklabels()]
        if t.get_text() and t.get_visible()
    ]
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in texts]
    overlaps = [(a, b) for (a, ba), (b, bb) in combinations(boxes, 2) if ba.overlaps(bb)]
    pyplot().close(fig)
    assert not overlaps
