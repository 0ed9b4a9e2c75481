"""``pe-game train rl`` and ``pe-game rl-eval``: flags, presets, --set, messages, reports."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from learners.rl.cli import FLAGS, add_arguments, preset_config
from learners.rl.config import HyperOverrides, RLConfig
from learners.rl.evaluate import play_pursuer, time_in_view
from learners.rl.task import evaluation_states, load_task
from pe_game.cli import main
from pe_game.policies import PolicyContext, make_policy


def test_presets_thesis_is_the_defaults_and_best_is_the_best_variant():
    assert preset_config("thesis") == RLConfig()
    # the best variant as the sweep chose it (PPO + entropy, relative inputs, 200 continuous
    # selection states, 32000 episodes in batches of 64, alpha 3e-4, no epsilon)
    assert preset_config("best", seed=3) == RLConfig(
        algo="rmp", states="generalized", seed=3, variants=("entropy", "ppo"), inputs="relative",
        select_states=200, select_positions="continuous",
        hyper=HyperOverrides(episodes=32000, batch_size=64, alpha=3e-4, eps_max=0.0, eps_min=0.0),
    )
    assert preset_config("best").label == "rmp-generalized+entropy+ppo+select200"


def test_train_rl_has_at_most_thirteen_flags():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    flags = {s for a in parser._actions for s in a.option_strings if s.startswith("--")} - {"--help"}
    assert len(flags) <= 13, sorted(flags)  # twelve, and the game's --moves
    assert {"--algo", "--states", "--episodes", "--seed", "--smp", "--set", "--preset", "--moves"} <= flags
    assert len(FLAGS) == 5


def test_cli_train_rl_runs_refuses_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "rl", "env1", "--algo", "rmp", "--episodes", "24", "--out", str(out), "--no-progress", "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["label"] == "rmp-generalized" and summary["updates"] == 2
    assert {"run.json", "curve.csv", "curve.png", "best.safetensors", "summary.json", "state.safetensors"} <= {
        p.name for p in out.iterdir()}
    assert main(argv + ["--set", "hyper.alpha=0.001"]) == 2
    err = capsys.readouterr().err
    assert "different run" in err and "alpha" in err
    assert main(argv + ["--resume"]) == 0
    assert main(["train", "rl", "env1", "--states", "handpicked", "--set", "hyper.batch_size=20", "--episodes", "40",
                 "--no-progress", "--out", str(tmp_path / "x")]) == 2
    assert "without replacement" in capsys.readouterr().err
    assert main(["train", "rl", "env1", "--set", "variants=['whiten']", "--no-progress", "--out", str(tmp_path / "y")]) == 2
    assert "'variants' = 'whiten'" in capsys.readouterr().err


def test_rl_eval_report_and_scenarios(tmp_path, capsys):
    env1 = load_task("env1")
    run = tmp_path / "run"
    assert main(["train", "rl", "env1", "--episodes", "24", "--out", str(run), "--no-progress"]) == 0
    ckpt = run / "best.safetensors"
    out = tmp_path / "eval"
    argv = ["rl-eval", "env1", "--policy", f"RMP={ckpt}", "--policy", f"other={ckpt}", "--states", "20",
            "--out", str(out), "--write-scenarios", str(tmp_path / "scn")]
    assert main(argv) == 0
    rep = json.loads((out / "evaluation-cells.json").read_text())
    assert set(rep["policies"]) == {"RMP", "other", "DMP", "ceiling"}
    assert rep["policies"]["RMP"] == rep["policies"]["other"] | {"thesis_mean": 13.51}  # thesis Fig. 5.15
    assert rep["policies"]["ceiling"]["mean"] == 33.0 and rep["policies"]["DMP"]["mean"] == 33.0
    assert sum(rep["policies"]["RMP"]["histogram"]) == 20
    for name in ("bars-cells.png", "box-cells.png", "hist-cells.png", "evaluation-continuous.md"):
        assert (out / name).stat().st_size > 100
    # the scenario files run through pe-game's scenario runner with the same games
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.analysis.scenario import load_scenario

    res = run_scenario(load_scenario(tmp_path / "scn" / "rmp-cells.toml"))
    states = evaluation_states(env1, n=20, positions="cells")
    assert np.allclose(res.initial, states)
    pol = make_policy({"kind": "rl", "checkpoint": str(ckpt)}, PolicyContext("pursuer", env1.game.map, 1))
    assert time_in_view(res.escape, env1.cap).tolist() == play_pursuer(env1, pol, states).tolist()
    capsys.readouterr()
    assert main(["rl-eval", "env1", "--policy", "RMP", "--out", str(out)]) == 2
    assert "expected NAME=PATH" in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--variant", "--master", "--sampling", "--eval-every", "--optimizer", "--exploit"])
def test_removed_options_are_gone(flag, capsys):
    with pytest.raises(SystemExit):
        main(["train", "rl", "env1", flag, "x"])
