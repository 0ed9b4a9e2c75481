"""The generalist step of pe-game reproduce: its plan under --quick and --full, its keywords bound
to the step function and the presets, and its report sections from synthetic results (the SMP
pair's NashConv read from this run's exploit step). The step itself runs in the tiny end-to-end
run of tests/learners/test_reproduce.py."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import pytest

from learners.config import load_presets
from learners.generalist import model as generalist_model
from learners.generalist.cli import PRESETS
from learners.generalist.model import GENERALIST_VERSION
from learners.reproduce import steps as step_functions
from learners.reproduce.budget import FULL, GENERALIST_SIZES, QUICK
from learners.reproduce.pipeline import Pipeline
from learners.reproduce.plan import (
    check_force,
    checkpoint_steps,
    generalist_steps,
    plan,
    planned_steps,
    step_names,
)
from learners.reproduce.report import (
    SECTION_COLUMNS,
    SECTION_TITLES,
    build_report,
    render_html,
    render_markdown,
)
from pe_game import thesis

SIZES = [list(s) for s in GENERALIST_SIZES]


def test_quick_and_full_plan_the_generalist_step():
    (quick,) = generalist_steps(QUICK)
    assert (quick.name, quick.func, quick.deps) == ("generalist", "learners.reproduce.steps:step_generalist", ())
    assert quick.kwargs == {"sizes": SIZES, "train": {"seed": 100, "count": 20}, "val": {"seed": 102, "count": 2},
                            "heldout": {"seed": 101, "count": 5}, "offset_games": 2, "preset": "quick",
                            "preset_settings": {"train_maps": 20, "epochs": 3, "steps": 60, "eval_train_maps": 3},
                            "network_version": GENERALIST_VERSION, "search": 4}
    (full,) = generalist_steps(FULL)
    assert full.kwargs == {"sizes": SIZES, "train": {"seed": 100, "count": 1000}, "val": {"seed": 102, "count": 6},
                           "heldout": {"seed": 101, "count": 20}, "offset_games": 2, "preset": "m1000",
                           "preset_settings": {"train_maps": 1000, "epochs": 8, "steps": 2400, "bfloat16": True},
                           "network_version": GENERALIST_VERSION, "search": 4}
    assert SIZES == [[5, 10], [8, 10], [8, 21], [10, 10], [10, 15], [15, 15]]
    # the lead's settings reach the step after the preset; none: no keyword (the digest stays)
    tuned = dataclasses.replace(FULL, generalist=FULL.generalist | {"settings": {"epochs": 12}})
    assert generalist_steps(tuned)[0].kwargs["settings"] == {"epochs": 12}
    assert generalist_steps(dataclasses.replace(QUICK, generalist=None)) == []
    for budget in (QUICK, FULL):
        assert "generalist" in [s.name for s in planned_steps(budget, ["env1"])]
        assert "generalist" in step_names(budget, None)
        check_force(("generalist",), budget, None)
        fn = getattr(step_functions, generalist_steps(budget)[0].func.partition(":")[2])
        inspect.signature(fn).bind(Path("."), **generalist_steps(budget)[0].kwargs)


def test_the_quick_generalist_digest_is_pinned_and_the_other_steps_keep_theirs(tmp_path, monkeypatch):
    # the quick step's digest (2026-12-15, with its preset's settings, the network's version 2 and search 4): a changed
    # keyword, preset or network re-runs cached runs
    assert Pipeline(tmp_path).digest(generalist_steps(QUICK)[0])[:16] == "90c7937ae78347af"
    monkeypatch.setattr(generalist_model, "GENERALIST_VERSION", "3")
    assert Pipeline(tmp_path).digest(generalist_steps(QUICK)[0])[:16] != "90c7937ae78347af"
    # planned beside plan() and checkpoint_steps(), whose digests test_sweep_trainers pins
    for budget in (QUICK, FULL):
        first = plan(budget, None)
        later = checkpoint_steps({s.name: {"checkpoint": "", "free_cells": 0} for s in first}, budget, None)
        assert "generalist" not in [s.name for s in first + later]


def test_the_presets_of_both_budgets_build_a_configuration(tmp_path):
    table = load_presets(PRESETS)
    assert table["quick"] == {"train_maps": 20, "epochs": 3, "steps": 60, "eval_train_maps": 3}
    cfg = step_functions._generalist_config(tmp_path / "d", tmp_path / "v", tmp_path / "h", "m100", {"epochs": 9})
    assert (cfg.train_maps, cfg.epochs, cfg.steps, cfg.val) == (100, 9, 300, str(tmp_path / "v"))
    with pytest.raises(ValueError, match=r"^generalist: preset 'm5000' is not in generalist.toml \(presets: "):
        step_functions._generalist_config(tmp_path, tmp_path, tmp_path, "m5000", None)
    with pytest.raises(ValueError, match=r"^generalist: settings: epoch = 3: no setting 'epoch'"):
        step_functions._generalist_config(tmp_path, tmp_path, tmp_path, None, {"epoch": 3})


def _set(maps: int, median: float, mean: float, ev: float, pu: float, held: float) -> dict:
    return {"maps": maps, "nash_conv_median": median, "nash_conv_mean": mean, "nash_conv_max": mean,
            "hold_mean": 0.9, "hold90_share": held, "evader_optimal": ev, "pursuer_optimal": pu,
            "evader_optimal_nontrivial": ev, "pursuer_optimal_nontrivial": pu}


def _thesis_map(name: str, nc: float) -> dict:
    return {"map": name, "free_cells": 45, "nash_conv": nc, "evader_gap": nc, "pursuer_gap": 0.0, "hold": 0.98605,
            "leaks": 0, "evader_optimal": 1.0, "pursuer_optimal": 0.997192, "evader_optimal_nontrivial": 1.0,
            "pursuer_optimal_nontrivial": 0.99}


GENERALIST = {
    "preset": "m100", "train_maps": 100, "horizon": 100, "seconds": 1073.2, "best": {"epoch": 7, "val_nash_conv": 8.05},
    "sets": [{"set": "training maps"} | _set(20, 8.1666, 8.68, 0.96384, 0.99401, 1.0),
             {"set": "held-out generated maps"} | _set(20, 8.16499, 9.0, 0.95625, 0.99325, 0.95),
             {"set": "thesis maps"} | _set(4, 7.06, 8.87, 0.9465, 0.9957, 1.0),
             {"set": "held-out generated maps, search 4"} | _set(20, 0.00012, 0.17, 0.999, 0.9999, 1.0)],
    "thesis_maps": [_thesis_map("env1", 0.71049), _thesis_map("env2", 3.823)],
    "search": 4, "thesis_maps_search": [_thesis_map("env1", 0.0)],
    "figures": {},
}


def test_the_generalist_sections_render_beside_the_thesis_and_this_runs_smp_pair():
    exploit = {"map": "env1", "res": 1, "pairs": {"SMP": {"exploit/nash_conv": 53.312456}, "DMP": {}}}
    report = build_report(QUICK, {"generalist": GENERALIST, "exploit/env1/res1": exploit}, {"generalist": "ran"}, 1.0)
    sets = report["sections"]["generalist"]
    assert [r["set"] for r in sets] == ["training maps", "held-out generated maps", "thesis maps",
                                        "held-out generated maps, search 4"]
    assert sets[1] == {"set": "held-out generated maps", "maps": 20, "nash_conv_median": 8.165, "nash_conv_mean": 9.0,
                       "evader_optimal": 95.62, "pursuer_optimal": 99.33, "hold90_share": 95.0}  # 95.625: a tie, to even
    assert (sets[0]["train_maps"], sets[0]["best_epoch"], sets[0]["seconds"]) == (100, 7, 1073.2)
    env1, env2 = report["sections"]["generalist_maps"]
    assert env1 == {"map": "env1", "free_cells": 45, "evader_optimal": 100.0, "thesis_evader_acc": 85.89,
                    "pursuer_optimal": 99.72, "thesis_pursuer_acc": 86.62, "nash_conv": 0.7105,
                    "smp_nash_conv": 53.3125, "hold": 98.61, "search_evader_optimal": 100.0,
                    "search_pursuer_optimal": 99.72, "search_nash_conv": 0.0, "search_hold": 98.61}
    assert env2["search_nash_conv"] is None and env2["smp_nash_conv"] is None and env2["thesis_pursuer_acc"] == thesis.smp_training()[("env2", 1, "pursuer")]["val_acc"]
    md = render_markdown(report)
    assert f"## {SECTION_TITLES['generalist']}" in md
    assert "| held-out generated maps | 20 | 8.165 | 9 | 95.62 | 99.33 | 95 |  |  |  |" in md
    assert "| env1 | 45 | 100 | 85.89 | 99.72 | 86.62 | 53.31 | 0.7105 | 98.61 | 100 | 99.72 | 0 | 98.61 |" in md
    assert "| env2 | 45 | 100 | 90.11 | 99.72 | 97.29 |  | 3.823 | 98.61 |  |  |  |  |" in md
    html = render_html(report)
    assert "<td class=''>53.31</td><td class=''>0.7105</td>" in html
    summary = {r["what"].split(":")[0]: r for r in report["summary"]}
    assert [r["ours"] for r in report["summary"] if r["what"].startswith("20 unseen")] == ["8.165; 95", "0.0001; 100"]
    assert "the map-conditioned pair with search 4" in [r for r in report["summary"] if r["what"].startswith("20 unseen")][1]["what"]
    assert summary["env1 res 1 (a map it never trained on)"]["ours"] == "100 / 99.72; 53.31 -> 0.7105 -> 0"
    assert summary["env1 res 1 (a map it never trained on)"]["thesis"] == "85.89 / 86.62"
    assert summary["env2 res 1 (a map it never trained on)"]["ours"] == "100 / 99.72; 3.823"
    assert [c for c, _ in SECTION_COLUMNS["generalist_maps"]][-7:-4] == ["smp_nash_conv", "nash_conv", "hold"]


def test_a_run_without_the_step_shows_the_sections_empty():
    report = build_report(QUICK, {}, {}, 1.0)
    assert report["sections"]["generalist"] == report["sections"]["generalist_maps"] == []
    assert "(no results in this run)" in render_markdown(report)


def test_the_thesis_accuracy_is_the_generalists_own_table():
    from learners.generalist.measure import THESIS_SMP_ACCURACY

    smp = thesis.smp_training()
    assert {m: tuple(smp[(m, 1, a)]["val_acc"] for a in ("evader", "pursuer")) for m in THESIS_SMP_ACCURACY} == (
        THESIS_SMP_ACCURACY)
