"""The reproduce report: one rounding rule for every printed number, the thesis' numbers from
pe_game.thesis, and the sections built from step results (no training: synthetic results)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from learners.reproduce.budget import QUICK
from learners.reproduce.report import (
    SECTION_COLUMNS,
    _cell,
    _half_target,
    build_report,
    fixed,
    label,
    percent,
    render_html,
    render_markdown,
    rl_seed_rows,
    rounded,
    significant,
)
from pe_game import thesis

# Means of k/160 whose printed value a person works out from the stored double's expansion:
#   5.675  = 5.67499999999999982236...  -> 5.67   (numpy.round: 5.68)
#   12.225 = 12.2249999999999996447...  -> 12.22  (the quick run's RMP mean, 1956/160)
#   4.925  = 4.92499999999999982236...  -> 4.92   (the quick run's SMP mean, 788/160)
#   0.025  = 0.02500000000000000138...  -> 0.03   (numpy.round: 0.02)
#   1.075  = 1.07499999999999995559...  -> 1.07   (numpy.round: 1.08)
#   0.125, 0.375 are exact in binary: true ties, to the even digit -> 0.12, 0.38
HAND = [(5.675, "5.67"), (12.225, "12.22"), (4.925, "4.92"), (0.025, "0.03"), (1.075, "1.07"),
        (0.125, "0.12"), (0.375, "0.38"), (13.51, "13.51"), (20.0, "20.00")]


@pytest.mark.parametrize(("x", "text"), HAND)
def test_rounding_rule_on_hand_computed_k_over_160_means(x, text):
    assert fixed(x, 2) == text
    assert rounded(x, 2) == float(text)
    assert rounded(np.float64(x), 2) == float(text)  # numpy scalars follow the same rule
    assert type(rounded(np.float64(x), 2)) is float
    assert _cell(rounded(x, 2)) == text.rstrip("0").rstrip(".")


def _exact_half_even(x: float, digits: int) -> str:
    """The stored double rounded to ``digits`` decimals with exact rational arithmetic."""
    q = Fraction(x) * 10**digits
    whole = q.numerator // q.denominator
    rest = q - whole
    if rest > Fraction(1, 2) or (rest == Fraction(1, 2) and whole % 2):
        whole += 1
    sign = "-" if whole < 0 else ""
    whole = abs(whole)
    return f"{sign}{whole // 10**digits}.{whole % 10**digits:0{digits}d}"


def test_rounding_rule_on_every_k_over_160_mean():
    disagree_with_numpy = 0
    for k in range(0, 33 * 160 + 1):
        x = k / 160
        expected = _exact_half_even(x, 2)
        assert fixed(x, 2) == expected, k
        assert rounded(x, 2) == float(expected), k
        disagree_with_numpy += float(expected) != float(np.round(x, 2))
    assert disagree_with_numpy > 100  # the case the rule exists for is common, not a corner


def test_percent_and_significant():
    assert percent(0.8678) == 86.78 and percent(1.0) == 100.0 and percent(None) is None
    assert significant(34136.2) == "3.414e+04" and significant(0.052109181141439205) == "0.05211"
    assert rounded(7, 2) == 7 and type(rounded(7, 2)) is int
    assert np.isnan(rounded(float("nan"), 2)) and rounded(None, 2) is None


def _rl(seed: int, algo: str, mean: float, **means) -> dict:
    return {"map": "env1", "algo": algo.lower(), "name": algo, "seed": seed, "label": algo.lower(),
            "episodes": 12000, "train_seconds": 27.7, "cap": 33, "curve_png": None,
            "means": {algo: mean, "SMP": 4.925, "DMP": 6.5625, "ceiling": 32.29375} | means}


def _pair(centre: float, offsets: float) -> dict:
    return {"centre": {"nash_conv": centre, "pursuer_held_share": 1.0},
            "offsets": {"nash_conv": offsets, "nash_conv_sd": 0.25, "held_share": 0.98765, "held_enough_share": 0.5,
                        "leaks": 1.234}}


def _results() -> dict:
    return {
        "solve/env1/res1": {"map": "env1", "res": 1, "free_cells": 45, "visible_states": 1209,
                            "pursuer_states": 1424, "visibility_seconds": 0.0125, "solve_seconds": 0.00625,
                            "infinite_states": 643, "max_finite": 9},
        "smp/env1/res1/evader": {"map": "env1", "res": 1, "agent": "evader", "fit": "train", "offset_games": 0,
                                 "optimizer": "adam", "epochs_run": 180, "best_epoch": 80, "seconds": 4.0,
                                 "train_acc": 0.9328, "val_acc": 0.8678},
        "rl/env1/rmp": _rl(0, "RMP", np.float64(5.675)),
        "rl/env1/rmp/s1": _rl(1, "RMP", 1.075),
        "rl/env1/irmp": _rl(0, "IRMP", 12.225),
        "distill/env1/res1": {"map": "env1", "res": 1, "trainer": "distill", "seconds": 14.4, "test_games": 32,
                              "policy": _pair(0.0, 0.51234), "smp": _pair(52.21257, 60.0),
                              "figures": {"held_region": "/nowhere/held_region.png"}},
    }


def test_report_prints_every_number_by_one_rule():
    report = build_report(QUICK, _results(), {}, 12.25)
    sec = report["sections"]
    rl = {r["algo"]: r for r in sec["rl"]}
    assert [r["algo"] for r in sec["rl"]] == ["RMP", "IRMP"]  # seed 1 only in the over-seeds table
    assert rl["RMP"]["mean"] == 5.67 and rl["IRMP"]["mean"] == 12.22
    assert rl["RMP"]["SMP"] == 4.92 and rl["RMP"]["DMP"] == 6.56 and rl["RMP"]["ceiling"] == 32.29
    (seeds,) = sec["rl_seeds"]
    assert seeds["per_seed"] == [5.67, 1.07] and seeds["per_seed"][0] == rl["RMP"]["mean"]
    assert seeds["mean"] == 3.38 and seeds["min"] == 1.07 and seeds["max"] == 5.67  # mean 3.375
    two = sec["two_sided"][0]
    assert (two["smp_nash_conv"], two["nash_conv"], two["offsets_nash_conv"]) == (52.2126, 0.0, 0.5123)
    assert (two["held_share"], two["leaks"], two["trainer"]) == (0.9877, 1.23, "distill")
    assert sec["smp"][0]["val_acc"] == 86.78 and sec["smp"][0]["train_acc"] == 93.28
    assert report["seconds"] == 12.2  # 12.25 is exact in binary: a tie, to even
    md = render_markdown(report)
    assert "| env1 | RMP | 12000 | 27.7 | 9.21 | better | 5.67 | 13.51 | worse | 4.92 | 6.56 | 32.29 | 33 |" in md
    assert "| env1 | RMP | 2 | 5.67/1.07 | 3.38 |" in md


def test_report_reads_the_thesis_numbers_from_pe_game_thesis(monkeypatch):
    report = build_report(QUICK, _results(), {}, 1.0)
    row = report["sections"]["datasets_and_E"][0]
    assert (row["thesis_evader_set"], row["thesis_pursuer_set"]) == thesis.dataset_sizes()[("env1", 1)]
    assert row["evader_label"] == "exact match" and row["pursuer_label"] == "worse"  # 1424 vs 1425
    assert row["thesis_E_seconds"] == thesis.e_table_seconds()[("env1", 1)]
    assert row["E_seconds"] == 0.0188 and row["speedup"] == 9.1  # 0.17 / 0.01875 = 9.0666...
    smp = report["sections"]["smp"][0]
    assert smp["thesis_val_acc"] == thesis.smp_training()[("env1", 1, "evader")]["val_acc"]
    assert report["sections"]["rl"][0]["thesis_mean"] == thesis.rl("env1")["mean_escape"]["RMP"]

    monkeypatch.setattr(thesis, "dataset_sizes", lambda: {("env1", 1): (1, 2)})
    monkeypatch.setattr(thesis, "rl", lambda task: {"mean_escape": {"RMP": 1.0}})
    report = build_report(QUICK, _results(), {}, 1.0)
    assert report["sections"]["datasets_and_E"][0]["thesis_pursuer_set"] == 2
    assert report["sections"]["rl"][0]["thesis_mean"] == 1.0
    assert report["sections"]["rl_seeds"][0]["thesis_vs_seeds"] == "seed mean better"


def test_rl_seed_rows():
    ref = thesis.rl("env1")["mean_escape"]["RMP"]  # 13.51

    def run(seed, mean):
        return {"map": "env1", "algo": "rmp", "name": "RMP", "seed": seed, "means": {"RMP": mean},
                "train_seconds": 10.0}

    rows = rl_seed_rows({("env1", "RMP"): [run(1, 14.0), run(0, 10.0), run(2, 12.0)]})
    assert rows == [{"map": "env1", "algo": "RMP", "seeds": 3, "per_seed": [10.0, 14.0, 12.0], "mean": 12.0,
                     "sd": 2.0, "min": 10.0, "max": 14.0, "train_s_mean": 10.0, "thesis_mean": ref,
                     "thesis_vs_seeds": "within range (1 of 3 seeds better)"}]
    assert rl_seed_rows({("env1", "RMP"): [run(0, 10.0)]}) == []  # one seed: the main table says it all
    assert rl_seed_rows({("env1", "RMP"): [run(0, 14.0), run(1, 13.6)]})[0]["thesis_vs_seeds"] == "seed mean better"
    assert rl_seed_rows({("env1", "RMP"): [run(0, 11.0), run(1, 12.0)]})[0]["thesis_vs_seeds"] == (
        "every seed worse")


def test_labels_and_half_target():
    assert label(5, 5) == "exact match" and label(6, 5) == "better" and label(4, 5) == "worse"
    assert label(4, 5, higher_is_better=False) == "better" and label(None, 5) == label(5, None) == "n/a"
    assert _half_target(43, 86) == "met" and _half_target(44, 86) == "missed" and _half_target(None, 86) is None
    assert _cell(None) == "" and _cell([118, 22, 0, 152]) == "118/22/0/152" and _cell(3) == "3"


def _with_exploit_and_scenarios() -> dict:
    results = _results()
    results["smp/env1/res1/pursuer"] = results["smp/env1/res1/evader"] | {"agent": "pursuer", "val_acc": 0.9544}
    results["exploit/env1/res1"] = {"map": "env1", "res": 1, "pairs": {
        "DMP": {"exploit/nash_conv": 0.0}, "SMP": {"exploit/nash_conv": 53.3125}}}
    confusion = {"X": 100, "Y": 2, "Z": 4, "W": 186}
    results["scenarios/env1/res1"] = {"map": "env1", "res": 1, "variant": "thesis SMPs", "scenarios": {
        kind: {"games": 292, "confusion": confusion, "off_diagonal": 6} for kind in ("pursuer", "evader")}}
    return results


def test_report_opens_with_a_summary_and_a_legend():
    report = build_report(QUICK, _with_exploit_and_scenarios(), {}, 1.0)
    summary = {r["what"]: (r["ours"], r["thesis"]) for r in report["summary"]}
    t = thesis.smp_training()
    assert summary["env1 res 1: SMP validation accuracy % (evader / pursuer)"] == (
        "86.78 / 95.44", f"{t[('env1', 1, 'evader')]['val_acc']} / {t[('env1', 1, 'pursuer')]['val_acc']}")
    assert summary["env1 res 1: Y+Z of the thesis SMPs (evader / pursuer; 292 games)"][0] == "6 / 6"
    assert summary["env1: pursuer RL mean time in view (RMP / IRMP; cap 33)"] == ("5.67 / 12.22", "13.51 / 13.53")
    key = "env1 res 1: NashConv of both players, SMP pair -> distill (cell game; mean over 32 held-out offset games)"
    assert summary[key] == ("52.21 -> 0; 60 -> 0.5123", "(not measured)")
    md = render_markdown(report)
    assert md.index("## Summary") < md.index("Terms:") < md.index("## Data-set sizes")
    assert "| env1 res 1: SMP validation accuracy % (evader / pursuer) | 86.78 / 95.44 |" in md
    for term in ("X / Y / Z / W", "half the thesis", "deployment", "offset-trained", "exact ceiling", "cap"):
        assert f"- **{term}**: " in md
    assert all(title for cols in SECTION_COLUMNS.values() for _, title in cols)  # every column has a header
    assert "| vs thesis |" in md and "| Y+Z vs thesis |" in md and "| mean vs thesis |" in md
    assert "<h2>Summary</h2>" in render_html(report)


def test_two_sided_section_is_a_list_of_rows_one_per_trainer(monkeypatch):
    """The SMP pair's NashConv is the exploitability table's (unmasked, as the scenarios play it); a
    second trainer's step under its own prefix gets its own row beside the first."""
    import learners.reproduce.report as report_module

    report = build_report(QUICK, _with_exploit_and_scenarios(), {}, 1.0)
    smp = next(r for r in report["sections"]["exploitability"] if r["policies"] == "SMP")
    md = render_markdown(report)
    assert smp["nash_conv"] == 53.3125 and "53.31" in md
    assert "| distill | env1 | 1 | 14.4 | 52.21 | 0 |" in md and "![held_region](/nowhere/held_region.png)" in md
    results = _with_exploit_and_scenarios()
    results["minimax/env1/res1"] = results["distill/env1/res1"] | {"trainer": "minimax", "policy": _pair(1.5, 2.5)}
    monkeypatch.setattr(report_module, "TWO_SIDED_STEPS", ("distill/", "minimax/"))
    rows = build_report(QUICK, results, {}, 1.0)["sections"]["two_sided"]
    assert [(r["trainer"], r["nash_conv"]) for r in rows] == [("distill", 0.0), ("minimax", 1.5)]
