"""Every example runs, with tiny budgets, and prints numbers that hold up."""

from __future__ import annotations

import ast
import re
import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
ARGS = {
    "pair_policies.py": ["--games", "40"],
    "custom_policy.py": [],
    "torchrl_env.py": ["--games", "32", "--steps", "10"],
    "train_and_evaluate_smp.py": ["--epochs", "2", "--out", "{tmp}"],
}


def test_every_example_is_listed():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(ARGS)


@pytest.mark.parametrize("name", sorted(ARGS))
def test_example_runs(name, tmp_path, monkeypatch, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in ARGS[name]]
    monkeypatch.setattr(sys, "argv", [name, *argv])
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    CHECKS[name](capsys.readouterr().out, tmp_path)


def _pair_policies(out: str, tmp) -> None:
    head, optimal, _, lost = out.strip().splitlines()
    assert head == "40 games on env1: DMP evader vs random pursuer"
    finite = int(re.search(r"over (\d+) games", optimal).group(1))
    kept, infinite = map(int, re.search(r"lost sight: (\d+) of (\d+) games", lost).groups())
    assert finite + infinite == 40 and 0 <= kept <= infinite
    # the optimal pursuer does at least as well as a random one on the finite-E games
    assert float(re.search(r"mean E = ([\d.]+)", optimal).group(1)) >= 1


def _custom_policy(out: str, tmp) -> None:
    confusion = ast.literal_eval(re.search(r"confusion (\{.*?\})", out).group(1))
    assert sum(confusion.values()) == 292  # eq. 4.1's sample size on env1
    gaps = ast.literal_eval(re.search(r"chaser: (\{.*\})", out).group(1))
    assert 0 < gaps["exploit/pursuer_mean_gap"] <= gaps["exploit/pursuer_max_gap"]
    assert 0 < gaps["exploit/pursuer_exploitable_share"] < 1


def _torchrl_env(out: str, tmp) -> None:
    assert "groups ['evader', 'pursuer'], rollout of 10 env steps" in out
    assert re.search(r"BatchedTrackingEnv: 32 games x 10 env steps", out)


def _train_and_evaluate_smp(out: str, tmp) -> None:
    from learners.nets import load_checkpoint

    for agent in ("evader", "pursuer"):
        _, meta = load_checkpoint(next(tmp.rglob(f"{agent}.safetensors")))
        assert meta["agent"] == agent and meta["map"] == "env1"
    confusions = [ast.literal_eval(c) for c in re.findall(r": (\{'X'.*?\})", out)]
    assert len(confusions) == 4 and all(sum(c.values()) == 292 for c in confusions), out
    accuracy = [float(a) for a in re.findall(r"validation accuracy ([\d.]+) %", out)]
    assert len(accuracy) == 2 and all(0 < a <= 100 for a in accuracy)


CHECKS = {
    "pair_policies.py": _pair_policies,
    "custom_policy.py": _custom_policy,
    "torchrl_env.py": _torchrl_env,
    "train_and_evaluate_smp.py": _train_and_evaluate_smp,
}


def test_the_smp_example_reproduces_the_thesis_setup_numbers(tmp_path, monkeypatch, capsys):
    """With its defaults (the thesis set-up) the example gives the quick reproduction's numbers."""
    monkeypatch.setattr(sys, "argv", ["train_and_evaluate_smp.py", "--out", str(tmp_path)])
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(EXAMPLES / "train_and_evaluate_smp.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert re.findall(r"validation accuracy ([\d.]+) %", out) == ["86.78", "95.44"]
    confusions = [ast.literal_eval(c) for c in re.findall(r": (\{'X'.*?\})", out)]
    assert [c["Y"] + c["Z"] for c in confusions] == [6, 110, 58, 104]
