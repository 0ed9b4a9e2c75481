"""End to end: pe-game evaluate on built-in scenarios, one and several."""

from __future__ import annotations

import json

from pe_game.cli import main
from pe_game.resources import scenarios_dir


def test_evaluate_json(tmp_path, capsys):
    path = scenarios_dir() / "env1/res1/dmp.toml"
    assert main(["evaluate", str(path), "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "env1-res1-dmp" and out["games"] == 292
    assert set(out["confusion"]) == {"X", "Y", "Z", "W"} and "mean_escape" in out
    assert (tmp_path / "report.md").exists()


def test_evaluate_several_side_by_side(tmp_path, capsys):
    paths = [str(scenarios_dir() / f"env1/res1/{k}.toml") for k in ("evader", "pursuer", "simultaneous", "generalization")]
    argv = ["evaluate", *paths, "--out", str(tmp_path), "--set", "evader.kind=dmp", "--set", "pursuer.kind=dmp", "--no-plots"]
    assert main(argv) == 0
    text = (tmp_path / "comparison.md").read_text()
    for k in ("evader", "pursuer", "simultaneous", "generalization"):
        assert f"env1-res1-{k}" in text
    assert "118/22/0/152" in text  # thesis Table 4.7 beside ours
    assert "comparison of 4 scenarios" in capsys.readouterr().out


def test_evaluate_missing_file(capsys):
    assert main(["evaluate", "nowhere.toml"]) == 2
    assert "scenario file not found" in capsys.readouterr().err


def test_evaluate_replaces_its_own_report_but_never_a_folder_of_other_files(tmp_path, capsys):
    path = str(scenarios_dir() / "env1/res1/dmp.toml")
    out = tmp_path / "report"
    assert main(["evaluate", path, "--out", str(out), "--no-plots"]) == 0
    assert main(["evaluate", path, "--out", str(out), "--no-plots", "--set", "games=5"]) == 0
    assert json.loads((out / "report.json").read_text())["games"] == 5
    capsys.readouterr()
    (tmp_path / "mine.txt").write_text("a user's file")
    assert main(["evaluate", path, "--out", str(tmp_path), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "holds files pe-game did not write (mine.txt, report)" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt", "report"]
