"""The continuous PPO pursuer: warm-start targets, episodes equal to the env's, a tiny seeded PPO run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from learners.config import ConfigError
from learners.rl.continuous import (
    CPPOConfig,
    CPPOResult,
    GaussianHead,
    load_actor,
    play,
    save_actor,
    train,
    warm_targets,
)
from learners.rl.evaluate import loop_evader
from learners.rl.task import evaluation_states, load_task
from learners.runs import RunDirError, RunFolder
from pe_game.continuous import displacement_to_polar
from pe_game.envs.continuous import ContinuousTrackingEnv

TINY = CPPOConfig(updates=2, batch=4, epochs=1, minibatches=2, hidden=8, depth=1, warm_steps=3, eval_every=1,
                  select_states=4)


@pytest.fixture(scope="module")
def task():
    return load_task("env1")


class Chase(torch.nn.Module):
    """Straight at the evader's new position (capped at r_max by the action mapping)."""

    def forward(self, obs):
        return obs[:, :2] - obs[:, 2:], torch.ones(len(obs), 2)


def test_warm_targets_are_8_connectivity_displacements(task):
    x, y = warm_targets(task)
    assert x.shape == (len(y), 4) and y.shape[1] == 2
    rows = {tuple(r) for r in y.tolist()}
    assert rows == {(dy, dx) for dy in (-1.0, 0.0, 1.0) for dx in (-1.0, 0.0, 1.0)}


def test_episodes_match_the_env(task):
    states = evaluation_states(task, 6, 9, positions="continuous")  # one of them escapes early
    assert (play(task, Chase(), states, 1.0).score < task.cap).any()
    scores = play(task, Chase(), states, 1.0).score
    env = ContinuousTrackingEnv(task.game, horizon=task.cap)
    evader = loop_evader(task)
    deltas = task.game.grid.evader_deltas / task.res
    for s, want in zip(states, scores, strict=True):
        env.reset(options={"state": s.tolist()})
        evader.reset(1, 0)
        total = 0.0
        while env.agents:
            pos = env.positions[None]
            a = int(evader.act(pos.astype(np.float32), task.game.masks(pos[:, :2], "evader").astype(np.int8))[0])
            env.step({"evader_0": displacement_to_polar(deltas[a][None], 1.0)[0]})
            pos = env.positions
            _, r, *_ = env.step({"pursuer_0": displacement_to_polar((pos[:2] - pos[2:])[None], 1.0)[0]})
            total += r["pursuer_0"]
        assert total == want


def test_a_tiny_run_is_deterministic_per_seed(task, tmp_path):
    a, b = train(task, TINY), train(task, TINY)
    def strip(curve):  # JSON text: NaN (no test this update) compares equal
        return json.dumps([{k: v for k, v in r.items() if k != "seconds"} for r in curve])

    assert strip(a.curve) == strip(b.curve)
    assert len(a.curve) == 3 and all(torch.equal(a.actor.state_dict()[k], v) for k, v in b.actor.state_dict().items())
    other = train(task, CPPOConfig(**{**TINY.__dict__, "seed": 1}))
    assert not torch.equal(other.actor.log_std, a.actor.log_std) or strip(other.curve) != strip(a.curve)
    path = save_actor(tmp_path / "best.safetensors", a.actor, task, TINY, {})
    back, state = load_actor(path)
    obs = torch.as_tensor(evaluation_states(task, 3, 0, positions="continuous"), dtype=torch.float32)
    assert torch.equal(back(obs)[0], a.actor(obs)[0]) and state["kind"] == "cppo"
    assert json.loads(json.dumps(state))["task"] == "env1"


def test_bad_settings_are_one_line(task):
    with pytest.raises(ConfigError, match="batch") as info:
        train(task, CPPOConfig(batch=0))
    assert "\n" not in str(info.value)


def test_gaussian_head_scale():
    head = GaussianHead(torch.nn.Linear(4, 2), math.log(0.5))
    loc, scale = head(torch.zeros(3, 4))
    assert loc.shape == (3, 2) and torch.allclose(scale, torch.full((3, 2), 0.5))


def test_cli_runs_and_refuses_in_one_line(tmp_path, capsys):
    from pe_game.cli import main

    out = tmp_path / "run"
    args = ["train", "cppo", "env1", "--updates", "1", "--batch", "4", "--set", "warm_steps=2", "--set", "hidden=8",
            "--set", "depth=1", "--set", "select_states=4", "--no-progress", "--json", "--out", str(out)]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["evaluation_states"] == 160 and 0 <= summary["evaluation_mean"] <= 33
    assert {p.name for p in out.iterdir()} >= {"best.safetensors", "curve.csv", "summary.json"}
    assert load_actor(out / "best.safetensors")[1]["evaluation_mean"] == summary["evaluation_mean"]
    assert main(args) == 2  # the same run again: --resume or --overwrite
    err = capsys.readouterr().err.strip()
    assert "pass --resume to continue it or --overwrite" in err and "\n" not in err
    assert main([*args, "--resume"]) == 0  # the run is complete: its products are written again
    assert json.loads(capsys.readouterr().out)["evaluation_mean"] == summary["evaluation_mean"]
    assert main(["train", "cppo", "env1", "--out", str(tmp_path / "x"), "--set", "batch=0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "batch = 0" in err and "\n" not in err


def _run_state(folder: RunFolder) -> tuple[dict, str]:
    tensors, state = folder.load_state()
    curve = [{k: v for k, v in r.items() if k != "seconds"} for r in state["curve"]]
    return tensors, json.dumps([curve, state["best"], state["best_update"], state["rng"], state["opt"]])


def test_a_resumed_run_continues_exactly_as_an_uninterrupted_one(task, tmp_path):
    """Interrupted after one block of two updates, resumed with the global torch generator
    moved on: the same final weights (actor, critic, optimiser, best), curve and draws."""
    cfg = CPPOConfig(updates=5, batch=4, epochs=1, minibatches=2, hidden=8, depth=1, warm_steps=3, eval_every=2,
                     select_states=4)
    full, part = RunFolder(tmp_path / "full", "cppo"), RunFolder(tmp_path / "part", "cppo")
    for folder in (full, part):
        folder.claim({"task": "env1"}, resume=False, overwrite=False)
    a = train(task, cfg, folder=full)
    stopped = train(task, cfg, folder=part, stop_after=1)
    assert stopped.interrupted and stopped.curve[-1]["update"] == 2 and not a.interrupted
    torch.manual_seed(123)
    b: CPPOResult = train(task, cfg, folder=part, resume=True)
    assert [r["update"] for r in b.curve] == list(range(6)) and not b.interrupted
    (ta, ja), (tb, jb) = _run_state(full), _run_state(part)
    assert ja == jb and set(ta) == set(tb) and all(torch.equal(ta[k], tb[k]) for k in ta)
    assert all(torch.equal(v, b.actor.state_dict()[k]) for k, v in a.actor.state_dict().items())


def test_a_damaged_state_is_one_line(task, tmp_path):
    cfg = CPPOConfig(updates=2, batch=4, epochs=1, minibatches=1, hidden=8, depth=1, warm_steps=0, eval_every=1,
                     select_states=4)
    folder = RunFolder(tmp_path / "run", "cppo")
    folder.claim({"task": "env1"}, resume=False, overwrite=False)
    train(task, cfg, folder=folder, stop_after=1)
    tensors, state = folder.load_state()
    folder.save_state(tensors, {**state, "curve": state["curve"][1:]})
    with pytest.raises(RunDirError, match="curve") as info:
        train(task, cfg, folder=folder, resume=True)
    assert "\n" not in str(info.value)
