"""pe-game reproduce: a tiny-budget run end to end, every report section, cached second run."""

from __future__ import annotations

import dataclasses
import json

from learners.reproduce.budget import FULL, QUICK
from learners.reproduce.plan import plan, reproduce
from learners.reproduce.report import SECTION_TITLES, rl_seed_rows

TINY = dataclasses.replace(QUICK, smp_epochs=3, smp_patience=None, rl_episodes={"env1": 24},
                           selfplay_iterations=1, smp_offset_pursuers={("env1", 1): (2, 2, "adam")},
                           rl_seeds=(0, 1))


def test_tiny_reproduce_end_to_end_then_cached(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    logs: list[str] = []
    report = reproduce(TINY, tmp_path / "rep", log=logs.append)
    sections = report["sections"]
    for key in SECTION_TITLES:
        assert sections[key], f"section {key} is empty"
    sizes = sections["datasets_and_E"][0]
    assert sizes["evader_label"] == sizes["pursuer_label"] == "exact match"
    assert {r["scenario"] for r in sections["scenarios"]} == {"evader", "pursuer", "simultaneous", "generalization"}
    assert {r["policies"] for r in sections["scenarios"]} == {
        "thesis SMPs", "deployment SMPs (fit all, cosine)", "deployment evader + offset-trained pursuer"}
    general = [r for r in sections["scenarios"] if r["scenario"] == "generalization"]
    assert all(r["optimal_pair_off_diagonal"] == 57 for r in general if r["policies"] == "thesis SMPs")
    assert {r["algo"] for r in sections["rl"]} == {"RMP", "IRMP", "MRMP"}  # seed 0 only
    seeds = {r["algo"]: r for r in sections["rl_seeds"]}
    assert set(seeds) == {"RMP", "IRMP", "MRMP"}
    for r in sections["rl"]:
        s = seeds[r["algo"]]
        assert s["seeds"] == 2 and len(s["per_seed"]) == 2 and s["per_seed"][0] == r["mean"]
        assert s["min"] <= s["mean"] <= s["max"]
    md = (tmp_path / "rep/report.md").read_text()
    for title in SECTION_TITLES.values():
        assert title in md
    html = (tmp_path / "rep/report.html").read_text()
    assert "data:image/png;base64," in html
    assert json.loads((tmp_path / "rep/report.json").read_text())["budget"] == "quick"
    ran = [line for line in logs if line.endswith(": running")]
    # solve, 2 SMPs, 2 deployment SMPs, 1 offset-trained pursuer, 3 x scenarios, exploit,
    # 3 RL algorithms x 2 seeds, self-play
    assert len(ran) == 17

    logs.clear()
    reproduce(TINY, tmp_path / "rep", log=logs.append)
    assert not [line for line in logs if line.endswith(": running")]
    assert len([line for line in logs if "cached (skipped)" in line]) == len(ran)

    logs.clear()
    reproduce(TINY, tmp_path / "rep", force=("scenarios",), log=logs.append)
    assert [line for line in logs if line.endswith(": running")] == ["step scenarios/env1/res1: running"]


def test_full_plan_budgets():
    steps = {s.name: s for s in plan(FULL, None)}
    # resolution 1 runs the whole step budget (the thesis' fixed epochs); above, early stopping
    assert steps["smp/env2/res1/pursuer"].kwargs["patience"] is None
    assert steps["smp/env2/res1/pursuer"].kwargs["max_steps"] == 15000
    assert steps["smp/env2/res2/pursuer"].kwargs["patience"] == "auto"
    assert steps["smp/env2/res1/pursuer"].kwargs["optimizer"] == "adamw"  # thesis Table 4.5
    # the quick plan keeps its early stopping, so its numbers stay those of earlier runs
    assert {s.name: s for s in plan(QUICK, None)}["smp/env1/res1/evader"].kwargs["patience"] == 100


def test_rl_seed_rows():
    def run(seed, mean):
        return {"map": "env1", "algo": "rmp", "name": "RMP", "seed": seed, "means": {"RMP": mean},
                "thesis_means": {"RMP": 13.0}, "train_seconds": 10.0}

    rows = rl_seed_rows({("env1", "RMP"): [run(1, 14.0), run(0, 10.0), run(2, 12.0)]})
    assert rows == [{"map": "env1", "algo": "RMP", "seeds": 3, "per_seed": [10.0, 14.0, 12.0], "mean": 12.0,
                     "sd": 2.0, "min": 10.0, "max": 14.0, "train_s_mean": 10.0, "thesis_mean": 13.0,
                     "thesis_vs_seeds": "within range (1 of 3 seeds better)"}]
    assert rl_seed_rows({("env1", "RMP"): [run(0, 10.0)]}) == []  # one seed: the main table says it all
    assert rl_seed_rows({("env1", "RMP"): [run(0, 14.0), run(1, 13.0)]})[0]["thesis_vs_seeds"] == "seed mean better"
    assert rl_seed_rows({("env1", "RMP"): [run(0, 11.0), run(1, 12.0)]})[0]["thesis_vs_seeds"] == (
        "every seed worse")
