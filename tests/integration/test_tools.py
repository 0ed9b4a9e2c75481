"""The scripts under tools/: one-line failures, the report's rounding rule, scenario files as shipped, and the generalization pairs on a folder without checkpoints (DMP rows only)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from learners.reproduce.budget import QUICK
from learners.reproduce.report import build_report
from pe_game import thesis
from pe_game.resources import scenarios_dir

TOOLS = Path(__file__).resolve().parents[2] / "tools"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pair(centre: float, offsets: float) -> dict:
    return {"centre": {"nash_conv": centre, "pursuer_held_share": 1.0},
            "offsets": {"nash_conv": offsets, "nash_conv_sd": 0.25, "held_share": 0.9876, "held_enough_share": 0.5,
                        "leaks": 1.5}}


def _report(tmp_path: Path) -> Path:
    smp = {"map": "env1", "res": 1, "fit": "train", "offset_games": 0, "optimizer": "adam", "epochs_run": 180,
           "best_epoch": 80, "seconds": 4.5, "train_acc": 0.9328}
    scenario = {"confusion": {"X": 127, "Y": 6, "Z": 0, "W": 159}, "games": 292, "off_diagonal": 6,
                "thesis": {"confusion": {"X": 118, "Y": 22, "Z": 0, "W": 152}, "off_diagonal": 22}}
    results = {
        "solve/env1/res1": {"map": "env1", "res": 1, "free_cells": 45, "visible_states": 1209,
                            "pursuer_states": 1425, "visibility_seconds": 0.0125, "solve_seconds": 0.00625,
                            "infinite_states": 643, "max_finite": 9},
        "smp/env1/res1/evader": smp | {"agent": "evader", "val_acc": 0.8678},
        "smp/env1/res1/pursuer": smp | {"agent": "pursuer", "val_acc": 0.954375},  # 95.4375 %: 95.44
        "scenarios/env1/res1": {"map": "env1", "res": 1, "scenarios": {"evader": scenario}},
        "rl/env1/rmp": {"map": "env1", "algo": "rmp", "name": "RMP", "seed": 0, "episodes": 12000,
                        "train_seconds": 27.5, "cap": 33, "means": {"RMP": 5.675, "SMP": 4.925, "DMP": 6.5625,
                                                                    "ceiling": 32.29375}},
        "distill/env1/res1": {"map": "env1", "res": 1, "trainer": "distill", "seconds": 14.4, "test_games": 32,
                              "policy": _pair(0.0, 0.5), "smp": _pair(49.2266, 40.0)},
    }
    path = tmp_path / "report.json"
    path.write_text(json.dumps(build_report(QUICK, results, {}, 300.0)))
    return path


def test_readme_tables_prints_the_report_by_its_rounding_rule(tmp_path, capsys):
    _load("readme_tables").main(str(_report(tmp_path)))
    out = capsys.readouterr().out
    assert "| env1, 1 | 45 | 1209 / 1425 | equal | 0.019 | 0.17 | 9x |" in out
    assert "| env1, 1 | 86.78 | 85.89 | 95.44 | 86.62 | 4 / 4 | 99 / 136 |" in out  # 4.5 s: a tie, to even
    assert "| env1 | RMP | 5.67 of 33 | 13.51 | 28 | 9.21 | 4.92 | 6.56 | 32.29 |" in out
    assert "| distill | env1, 1 | 14 | 49.227 -> 0.000 | 40.00 ± 0.25 -> 0.50 ± 0.25 | 0.988 -> 0.988 | 0.50 -> 0.50 |" in out
    assert "| env1, 1 | 6 /  /  /  |" in out and "5 min end to end" in out


@pytest.mark.parametrize(("text", "message"), [
    (None, "no such report"),
    ("{not json", "not a readable JSON report"),
    ('{"budget": "quick", "sections": {}}', "not a pe-game reproduce report (missing date, machine, seconds, "
                                            "sections.datasets_and_E"),
])
def test_readme_tables_bad_report_is_one_line(tmp_path, text, message):
    path = tmp_path / "report.json"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match=r"report\.json: " + message.replace("(", r"\(").replace(".", r"\.")):
        _load("readme_tables").load(str(path))
    proc = subprocess.run([sys.executable, str(TOOLS / "readme_tables.py"), str(path)], capture_output=True, text=True)
    assert proc.returncode != 0 and proc.stdout == ""
    assert proc.stderr.startswith("readme_tables: ") and len(proc.stderr.strip().splitlines()) == 1


def test_make_scenarios_writes_the_shipped_scenario_files():
    tool = _load("make_scenarios")
    for name, res in thesis.dataset_sizes():
        for kind in tool.KINDS:
            path = scenarios_dir() / name / f"res{res}" / f"{kind}.toml"
            assert tool.scenario_text(name, res, kind) == path.read_text(), path


def test_make_scenarios_outside_the_repository_root(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert _load("make_scenarios").main() == 2
    assert "run from the repository root" in capsys.readouterr().err
    assert not (tmp_path / "scenarios").exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["env1", "x"], "resolution 'x': must be a positive integer"),
    (["env9", "1"], "no generalization scenario for env9 at res 1"),
    (["env1", "1", "/nonexistent/run"], "/nonexistent/run: no such reproduce folder"),
])
def test_generalization_pairs_bad_arguments_fail_in_one_line(capsys, argv, message):
    assert _load("generalization_pairs").main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_generalization_pairs_dmp_rows(tmp_path, capsys):
    tool = _load("generalization_pairs")
    assert tool.main(["env1", "1", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "(292 games)" in out and "thesis SMPs: 8 / 78 = 86; half: 43.0" in out
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in out.splitlines() if line.startswith("| ") and "DMP |" in line[:14]}
    # optimal play from the perturbed starts disagrees with the cell reference in 57 games, all Z
    assert rows["exact DMP"][1] == "0 / 57 = 57"
    assert rows["cell DMP"][0] == "0 / 119 = 119"
    assert set(rows) == {"cell DMP", "exact DMP"}  # no checkpoints in tmp_path: no SMP rows
    assert tool.main(["env1"]) == 2
