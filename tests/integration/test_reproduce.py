"""pe-game reproduce: a tiny-budget run end to end, every report section, cached second run."""

from __future__ import annotations

import dataclasses
import json

from learners.reproduce import QUICK, SECTION_TITLES, reproduce

TINY = dataclasses.replace(QUICK, smp_epochs=3, smp_patience=None, rl_episodes={"env1": 24},
                           selfplay_iterations=1, smp_offset_pursuers={("env1", 1): (2, 2, "adam")})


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
    assert {r["algo"] for r in sections["rl"]} == {"RMP", "IRMP", "MRMP"}
    md = (tmp_path / "rep/report.md").read_text()
    for title in SECTION_TITLES.values():
        assert title in md
    html = (tmp_path / "rep/report.html").read_text()
    assert "data:image/png;base64," in html
    assert json.loads((tmp_path / "rep/report.json").read_text())["budget"] == "quick"
    ran = [line for line in logs if line.endswith(": running")]
    # solve, 2 SMPs, 2 deployment SMPs, 1 offset-trained pursuer, 3 x scenarios, exploit,
    # 3 RL algorithms, self-play
    assert len(ran) == 14

    logs.clear()
    reproduce(TINY, tmp_path / "rep", log=logs.append)
    assert not [line for line in logs if line.endswith(": running")]
    assert len([line for line in logs if "cached (skipped)" in line]) == len(ran)

    logs.clear()
    reproduce(TINY, tmp_path / "rep", force=("scenarios",), log=logs.append)
    assert [line for line in logs if line.endswith(": running")] == ["step scenarios/env1/res1: running"]
