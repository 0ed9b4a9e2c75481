"""``pe-game sweep``: the sweep file's checks, the grid's steps, the per-cell statistics."""

from __future__ import annotations

import json

import pytest

from learners.reproduce.trainers import TRAINERS
from learners.sweep import (
    SweepError,
    build_report,
    load_sweep,
    render_csv,
    render_markdown,
    run_sweep,
    sweep_steps,
)
from pe_game.cli import main


def _file(tmp_path, text: str):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, message", [
    ('trainer = "smp"\nmaps = ["env1"]\nalgos = ["rmp"]\n', r"unknown key 'algos' for trainer 'smp' \(known: "),
    ('trainer = "smp"\nmaps = []\n', r"maps = \[\]: expected a non-empty list \(the grid is empty\)"),
    ('trainer = "rl"\nmaps = ["env1"]\nseeds = []\n', r"seeds = \[\]: expected a non-empty list"),
    ('trainer = "rl"\nmaps = ["env1"]\nalgos = ["ppo"]\n', r"algos: 'ppo' is not one of rmp, irmp, mrmp"),
    ('trainer = "tune"\nmaps = ["env1"]\n', r"trainer = 'tune': expected one of smp, rl"),
    ('trainer = "smp"\nmaps = ["env1"]\n[set]\nepoch = 3\n', r"\[set\] epoch = 3: no setting 'epoch'"),
    ('trainer = "smp"\nmaps = ["env1"]\npresets = ["fast"]\n', r"presets: 'fast' is not in smp.toml"),
    ('trainer = "smp"\nmaps = ["env1"]\nseeds = [0, 0]\n', r"seeds = \[0, 0\]: a value is repeated"),
    ('trainer = "smp"\nmaps = ["env9"]\n', r"maps: unknown map 'env9': built-in maps are env1, "),
    ('trainer = "rl"\nmaps = ["env2"]\n', r"maps: .*env2"),
    ('trainer = "distill"\nmaps = ["env1"]\nagents = ["evader"]\n', r"unknown key 'agents' for trainer 'distill'"),
    ('trainer = "distill"\nmaps = ["env1"]\npresets = ["thesis"]\n',
     r"presets: 'thesis' is not in distill.toml \(presets: defaults, env2, env3, env3-res2, many-offsets, quick, res2\)"),
    ('trainer = "minimax"\nmaps = ["env1"]\ntest_games = 0\n', r"test_games = 0: expected an integer >= 1"),
    ('trainer = "distill"\nmaps = ["env1"]\nres = [2]\n[set]\nepochs = 0\n',
     r"run distill/env1/res2/defaults/s0: epochs 0: must be an integer in \[1, 100000\]"),
    ('trainer = "minimax"\nmaps = ["env1"]\npresets = ["quick"]\n[set]\nlr = -1.0\n',
     r"run minimax/env1/res1/quick/s0: lr -1.0: must be a positive number"),
    ('trainer = "rl"\nmaps = ["env1"]\n[set]\nhidden = 0\n', r"run rl/env1/rmp/thesis/s0: field 'hidden' = 0"),
])
def test_a_bad_sweep_file_is_one_line_naming_the_key(tmp_path, capsys, text, message):
    path = _file(tmp_path, text)
    with pytest.raises(SweepError if "setting" not in message else ValueError, match=message):
        load_sweep(path)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pe-game: error: {path}") and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_the_grid_is_one_step_per_point_with_the_settings():
    sweep = load_sweep_text('trainer = "rl"\nmaps = ["env1", "env3"]\nalgos = ["rmp", "mrmp"]\nseeds = [0, 4]\n'
                            '[set]\n"hyper.episodes" = 64\n')
    steps = sweep_steps(sweep)
    assert len(steps) == 8 and steps[0].name == "rl/env1/rmp/thesis/s0" and steps[-1].name == "rl/env3/mrmp/thesis/s4"
    assert steps[-1].kwargs == {"map": "env3", "algo": "mrmp", "preset": "thesis", "seed": 4,
                                "settings": {"hyper.episodes": 64}, "preset_settings": {}}


def load_sweep_text(text: str):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        return load_sweep(_file(Path(tmp), text))


def test_the_report_has_mean_sd_min_max_per_cell(tmp_path):
    sweep = load_sweep(_file(tmp_path, 'trainer = "smp"\nmaps = ["env1"]\nagents = ["evader", "pursuer"]\nseeds = [0, 1, 2]\n'))
    values = iter([0.5, 0.7, 0.9, 0.2, 0.2, 0.2])
    results = {s.name: {"val_acc": next(values), "train_acc": 1.0, "epochs_run": 3, "seconds": 1.0}
               for s in sweep_steps(sweep)}
    report = build_report(sweep, results)
    evader, pursuer = report["cells"]
    assert evader["agents"] == "evader" and evader["seeds"] == [0, 1, 2]
    assert evader["metrics"]["val_acc"] == pytest.approx({"n": 3, "mean": 0.7, "sd": 0.2, "min": 0.5, "max": 0.9})
    assert pursuer["metrics"]["val_acc"]["sd"] == 0.0
    md = render_markdown(report)
    assert "| env1 | 1 | evader | thesis | 3 | 0.7 +- 0.2 [0.5, 0.9] | 1 +- 0 [1, 1] |" in md
    rows = render_csv(report).splitlines()
    assert rows[0] == "maps,res,agents,presets,seeds,val_acc,train_acc,epochs_run,seconds" and len(rows) == 7
    json.dumps(report)


def test_a_tiny_sweep_runs_and_comes_from_the_cache_again(tmp_path, capsys):
    path = _file(tmp_path, 'trainer = "smp"\nmaps = ["env1"]\nagents = ["evader"]\nseeds = [0, 1]\n[set]\nepochs = 1\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    first = json.loads((out / "report.json").read_text())
    assert first["cells"][0]["metrics"]["epochs_run"]["mean"] == 1 and (out / "runs.csv").exists()
    assert (out / "steps/smp/env1/res1/evader/thesis/s1/env1/res1/evader.safetensors").exists()
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    assert capsys.readouterr().out.count("cached (skipped)") == 2
    assert json.loads((out / "report.json").read_text()) == first
    assert main(["sweep", str(path), "--out", str(out), "--force", "smp/env2"]) == 2
    assert "--force 'smp/env2': no run of" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--force", "smp/env1/res1/evader/thesis/s1"]) == 0
    assert capsys.readouterr().out.count("cached (skipped)") == 1


TINY_TWO_SIDED = {
    "distill": "epochs = 1\nsteps = 5\nhidden = 16\noffset_games = 1\nval_games = 1\ndagger_games = 0\n",
    "minimax": "rounds = 2\nsteps = 2\nhidden = 16\ngames = 8\nmeasure_every = 1\noffset_games = 1\noffset_every = 1\n",
}


@pytest.mark.parametrize("trainer, seeds", [("distill", [1]), ("minimax", [3])])
def test_a_tiny_two_sided_sweep_reports_exact_nash_conv_and_held_share(tmp_path, trainer, seeds):
    path = _file(tmp_path, f'trainer = "{trainer}"\nmaps = ["env1"]\nseeds = {seeds}\ntest_games = 2\n'
                           f"[set]\n{TINY_TWO_SIDED[trainer]}")
    sweep = load_sweep(path)
    out = tmp_path / "out"
    report = run_sweep(sweep, out, log=lambda _: None)
    (cell,) = report["cells"]
    assert (cell["maps"], cell["res"], cell["presets"], cell["seeds"]) == ("env1", 1, "defaults", seeds)
    assert list(cell["metrics"]) == list(TRAINERS[trainer].metrics)
    for run in report["runs"]:
        step = out / "steps" / trainer / "env1/res1/defaults" / f"s{run['seeds']}"
        result = json.loads((step / "result.json").read_text())["result"]
        assert result["smp"] is None and result["policy"]["offsets"]["games"] == 2 and result["test_games"] == 2
        assert run["nash_conv"] == result["policy"]["centre"]["nash_conv"] > 0  # a tiny run is far from optimal
        assert 0 <= run["held_share"] <= 1 and 0 <= run["offset_held_share"] <= 1
        assert (step / "held_region.png").is_file() and (step / "run/curve.csv").is_file()
    assert "| env1 | 1 | defaults | " in render_markdown(report) and "test_games = 2; " in render_markdown(report)
