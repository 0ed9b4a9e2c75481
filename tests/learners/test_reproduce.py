"""pe-game reproduce: a tiny-budget run end to end (every report section, figures that resolve, a
cached second run, a forced step), and the plan of the quick and full budgets."""

from __future__ import annotations

import dataclasses
import importlib
import json
import re

from learners.reproduce.budget import FULL, QUICK
from learners.reproduce.plan import checkpoint_steps, plan, reproduce
from learners.reproduce.report import SECTION_TITLES
from pe_game import thesis

TINY = dataclasses.replace(QUICK, smp_epochs=3, smp_patience=None, rl_episodes={"env1": 24},
                           smp_offset_pursuers={("env1", 1): (2, 2, "adam")}, rl_seeds=(0, 1),
                           distill_settings={"epochs": 1, "steps": 5, "hidden": 16, "offset_games": 1,
                                             "val_games": 1, "dagger_games": 0}, two_sided_games=2,
                           minimax_settings={"rounds": 2, "steps": 2, "hidden": 16, "games": 8, "measure_every": 1,
                                             "offset_games": 1, "offset_every": 1},
                           league_settings={"games": 12, "horizon": 40, "exploit.offsets": 1},
                           generalist={"sizes": [[5, 6]], "train": {"seed": 7, "count": 3}, "val": {"seed": 8, "count": 1},
                                       "heldout": {"seed": 9, "count": 1}, "offset_games": 1, "preset": None,
                                       "settings": {"epochs": 2, "steps": 3, "minibatch": 32, "channels": 1, "hidden": 8,
                                                    "raster_h": 15, "raster_w": 21, "eval_train_maps": 1}})


def _images(md: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)


def _numbers(report: dict) -> dict:
    """The report without what changes from run to run (date, step status, times)."""
    drop = {"seconds", "train_s", "train_s_mean", "time_label", "E_seconds", "E_label", "speedup", "step_seconds"}
    return {k: [{c: v for c, v in row.items() if c not in drop} for row in rows]
            for k, rows in report["sections"].items()}


def test_tiny_reproduce_end_to_end_then_cached(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    logs: list[str] = []
    report = reproduce(TINY, tmp_path / "rep", log=logs.append)
    sections = report["sections"]
    assert list(sections) == list(SECTION_TITLES)
    for key in SECTION_TITLES:
        assert sections[key], f"section {key} is empty"
    sizes = sections["datasets_and_E"][0]
    assert (sizes["evader_set"], sizes["pursuer_set"]) == thesis.dataset_sizes()[("env1", 1)] == (1209, 1425)
    assert sizes["evader_label"] == sizes["pursuer_label"] == "exact match" and sizes["free_cells"] == 45
    assert {r["scenario"] for r in sections["scenarios"]} == {"evader", "pursuer", "simultaneous", "generalization"}
    assert {r["policies"] for r in sections["scenarios"]} == {
        "thesis SMPs", "deployment SMPs (fit all, cosine)", "deployment evader + offset-trained pursuer"}
    for r in sections["scenarios"]:
        assert r["X"] + r["Y"] + r["Z"] + r["W"] == r["games"] == 292 and r["off_diagonal"] == r["Y"] + r["Z"]
        assert (r["exact_off_diagonal"] is not None) == (r["scenario"] == "generalization")
    general = [r for r in sections["scenarios"] if r["scenario"] == "generalization"]
    assert [r["optimal_pair_off_diagonal"] for r in general] == [57, None, None]  # the thesis SMPs' row only
    assert [r["policies"] for r in sections["exploitability"]] == ["DMP", "SMP", "random"]
    assert sections["exploitability"][0]["nash_conv"] == 0.0  # the DMPs are the exact equilibrium
    assert [r["algo"] for r in sections["rl"]] == ["RMP", "IRMP", "MRMP"]  # seed 0 only
    seeds = {r["algo"]: r for r in sections["rl_seeds"]}
    assert set(seeds) == {"RMP", "IRMP", "MRMP"}
    for r in sections["rl"]:
        s = seeds[r["algo"]]
        assert s["seeds"] == 2 and len(s["per_seed"]) == 2 and s["per_seed"][0] == r["mean"]
        assert s["min"] <= s["mean"] <= s["max"] and r["thesis_mean"] == thesis.rl("env1")["mean_escape"][r["algo"]]
    assert [(r["trainer"], r["map"], r["res"], r["test_games"]) for r in sections["two_sided"]] == [
        ("distill", "env1", 1, 2), ("distill + search 4", "env1", 1, 2), ("minimax", "env1", 1, 2),
        ("minimax + search 4", "env1", 1, 2)]
    for two in sections["two_sided"]:
        assert abs(two["smp_nash_conv"] - sections["exploitability"][1]["nash_conv"]) < 1e-4  # the same SMP pair
        assert set(two.get("figures", {"held_region", "curve"})) == {"held_region", "curve"}
    assert [(r["set"], r["maps"]) for r in sections["generalist"]] == [
        ("training maps", 1), ("held-out generated maps", 1), ("thesis maps", 4), ("training maps, search 4", 1),
        ("held-out generated maps, search 4", 1), ("thesis maps, search 4", 4)]
    assert sections["generalist"][0]["train_maps"] == 3
    by_map = {r["map"]: r for r in sections["generalist_maps"]}
    assert list(by_map) == ["env1", "env2", "env3", "env4"]
    assert abs(by_map["env1"]["smp_nash_conv"] - sections["exploitability"][1]["nash_conv"]) < 1e-4  # this run's SMPs
    assert by_map["env2"]["smp_nash_conv"] is None and by_map["env1"]["thesis_evader_acc"] == 85.89
    out = tmp_path / "rep"
    folder = out / "report"  # written whole, then renamed into place
    assert json.loads((folder / "report.json").read_text()) == report
    assert sorted(p.name for p in folder.iterdir()) == [".pe-game-report", "figures", "report.html", "report.json",
                                                        "report.md"]
    md = (folder / "report.md").read_text()
    for title in SECTION_TITLES.values():
        assert f"## {title}" in md
    assert "| env1 | 1 | 45 | 1209 | 1209 | exact match | 1425 | 1425 | exact match |" in md
    images = _images(md)
    assert len(images) >= 3 * 4 * 2  # every scenario's two figures, and the curves
    assert all(path.startswith("figures/") and (folder / path).is_file() for path in images), (
        "a figure link does not resolve inside the report folder")
    html = (folder / "report.html").read_text()
    assert html.count('src="data:image/png;base64,') == len(images)
    ran = [line for line in logs if line.endswith(": running")]
    # solve, 2 SMPs, 2 deployment SMPs, 1 offset-trained pursuer, 3 x scenarios, exploit,
    # 3 RL algorithms x 2 seeds, distill, minimax, the league, the generalist
    assert len(ran) == 20
    assert all(r["step_seconds"] >= 0 for r in json_results(out))
    # the thesis SMPs are published where the scenarios and train rl look
    smp = tmp_path / "runs" / "smp" / "env1" / "res1"
    for agent in ("evader", "pursuer"):
        ckpt = json.loads((out / "steps/smp/env1/res1" / agent / "result.json").read_text())["result"]["checkpoint"]
        assert (smp / f"{agent}.safetensors").read_bytes() == open(ckpt, "rb").read()
    assert ("SMPs: published runs/smp/env1/res1/evader.safetensors, runs/smp/env1/res1/pursuer.safetensors"
            in logs)

    logs.clear()
    again = reproduce(TINY, out, log=logs.append)
    assert not [line for line in logs if line.endswith(": running")]
    assert len([line for line in logs if "cached (skipped)" in line]) == len(ran)
    assert set(again["steps"].values()) == {"cached"} and again["sections"] == sections
    assert again["step_seconds"] == report["step_seconds"] > 0 and again["cached_steps"] == len(ran)
    assert f"the steps took {report['step_seconds']} s when they ran" in (folder / "report.md").read_text()

    logs.clear()
    forced = reproduce(TINY, out, force=("scenarios",), log=logs.append)
    assert [line for line in logs if line.endswith(": running")] == ["step scenarios/env1/res1: running"]
    assert _numbers(forced) == _numbers(report)  # the scenarios are deterministic


def json_results(out) -> list[dict]:
    return [json.loads(p.read_text())["result"] for p in (out / "steps").rglob("result.json")]


def test_steps_live_in_the_steps_module():
    steps = plan(FULL, None)
    steps += checkpoint_steps(_fake_results(steps), FULL, None)
    for s in steps:
        module, _, name = s.func.partition(":")
        assert module == "learners.reproduce.steps" and callable(getattr(importlib.import_module(module), name))
    assert {s.func.partition(":")[2] for s in steps} == {
        "step_solve", "step_smp", "step_scenarios", "step_exploit", "step_rl", "step_distill", "step_minimax"}


def _fake_results(steps) -> dict:
    cells = {("env1", 1): 45}
    return {s.name: {"checkpoint": f"/ck/{s.name}", "free_cells": cells.get((s.kwargs["map"], s.kwargs["res"]), 999)}
            for s in steps}


def test_checkpoint_steps_of_the_quick_plan():
    steps = plan(QUICK, None)
    later = {s.name: s for s in checkpoint_steps(_fake_results(steps), QUICK, None)}
    assert list(later) == ["scenarios/env1/res1", "scenarios-all/env1/res1", "scenarios-offsets/env1/res1",
                           "exploit/env1/res1", "rl/env1/rmp", "rl/env1/irmp", "rl/env1/mrmp", "distill/env1/res1",
                           "minimax/env1/res1"]
    assert later["scenarios/env1/res1"].kwargs == {
        "map": "env1", "res": 1, "evader_checkpoint": "/ck/smp/env1/res1/evader",
        "pursuer_checkpoint": "/ck/smp/env1/res1/pursuer", "optimal_pair": True, "exact_truth": True}
    assert later["scenarios-offsets/env1/res1"].kwargs["pursuer_checkpoint"] == "/ck/smp-offsets/env1/res1/pursuer"
    assert later["scenarios-offsets/env1/res1"].deps == ("smp-all/env1/res1/evader", "smp-offsets/env1/res1/pursuer")
    assert later["rl/env1/rmp"].kwargs == {"map": "env1", "algo": "rmp", "episodes": None,
                                           "smp_checkpoint": "/ck/smp/env1/res1/pursuer"}
    # a map with more free cells than optimal_pair_max_cells gets no exact references
    full = plan(FULL, ["env3"])
    big = {s.name: s for s in checkpoint_steps(_fake_results(full), FULL, ["env3"])}
    assert "exact_truth" not in big["scenarios/env3/res1"].kwargs and "optimal_pair" not in big["scenarios/env3/res1"].kwargs
    assert "exploit/env3/res2" not in big and "rl/env3/mrmp/s9" in big and "rl/env3/best" in big
    # --full distils each pair with the preset measured for it, the defaults elsewhere
    every = {s.name: s for s in checkpoint_steps(_fake_results(plan(FULL, None)), FULL, None)}
    assert every["distill/env1/res1"].kwargs["preset"] == "many-offsets"
    assert every["distill/env2/res1"].kwargs["preset"] == "env2" and every["distill/env4/res2"].kwargs["preset"] == "res2"
    assert every["distill/env3/res2"].kwargs["preset"] == "env3-res2"


def test_full_plan_budgets():
    steps = {s.name: s for s in plan(FULL, None)}
    # resolution 1 runs the whole step budget (the thesis' fixed epochs); above, early stopping
    assert steps["smp/env2/res1/pursuer"].kwargs["patience"] is None
    assert steps["smp/env2/res1/pursuer"].kwargs["max_steps"] == 15000
    assert steps["smp/env2/res2/pursuer"].kwargs["patience"] == "auto"
    assert steps["smp/env2/res1/pursuer"].kwargs["optimizer"] == "adamw"  # thesis Table 4.5
    # the quick plan keeps its early stopping, so its numbers stay those of earlier runs
    assert {s.name: s for s in plan(QUICK, None)}["smp/env1/res1/evader"].kwargs["patience"] == 100
