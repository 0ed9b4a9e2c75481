"""SMP training saves its state and a killed run resumes exactly (weights, history, shuffles)."""

from __future__ import annotations

import pytest
import torch

from learners.datasets import build_dataset
from learners.runs import RunDirError, read_state_file, write_state_file
from learners.smp import Saving, TrainConfig, train_smp
from pe_game.cli import main
from pe_game.solver import solve


class Killed(Exception):
    """Stands for a SIGKILL after an epoch (the state saved at that epoch survives)."""


@pytest.fixture(scope="module")
def pursuer_set():
    return build_dataset(solve("env1", 1), "pursuer")


def _kill_after(epoch: int):
    def on_epoch(row):
        if row["epoch"] == epoch:
            raise Killed

    return on_epoch


def _strip(history):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in history]


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_a_killed_run_resumes_to_the_uninterrupted_result(pursuer_set, tmp_path, schedule):
    cfg = TrainConfig(epochs=6, patience=None, lr_schedule=schedule, batch_size=512)
    whole = train_smp(pursuer_set, cfg)
    state = tmp_path / "pursuer.train.state.safetensors"
    with pytest.raises(Killed):
        train_smp(pursuer_set, cfg, on_epoch=_kill_after(3), saving=Saving(state, every_s=0))
    _, saved = read_state_file(state)
    assert len(saved["history"]) == 2  # the kill came before epoch 3 was saved
    resumed = train_smp(pursuer_set, cfg, saving=Saving(state, resume=True, every_s=0))
    assert _strip(resumed.history) == _strip(whole.history)
    assert resumed.summary["best_epoch"] == whole.summary["best_epoch"]
    for (name, a), b in zip(whole.model.state_dict().items(), resumed.model.state_dict().values(), strict=True):
        assert torch.equal(a, b), name


def test_a_resume_with_other_settings_or_a_tampered_state_is_one_line(pursuer_set, tmp_path):
    cfg = TrainConfig(epochs=4, patience=None, batch_size=512)
    state = tmp_path / "s.safetensors"
    with pytest.raises(Killed):
        train_smp(pursuer_set, cfg, on_epoch=_kill_after(2), saving=Saving(state, every_s=0))
    with pytest.raises(RunDirError, match=r"differs \(in: config\.lr"):
        train_smp(pursuer_set, TrainConfig(epochs=4, patience=None, batch_size=512, lr=2e-3),
                  saving=Saving(state, resume=True))
    tensors, saved = read_state_file(state)
    write_state_file(state, tensors, saved | {"history": saved["history"] * 4})
    with pytest.raises(RunDirError, match="holds 4 epochs, the budget is 4"):
        train_smp(pursuer_set, cfg, saving=Saving(state, resume=True))
    write_state_file(state, {k: v for k, v in tensors.items() if k != "rng"}, saved)
    with pytest.raises(RunDirError, match="'rng' is missing"):
        train_smp(pursuer_set, cfg, saving=Saving(state, resume=True))


def test_the_cli_refuses_to_drop_or_invent_a_saved_state(tmp_path, capsys):
    base = ["train", "smp", "env1", "--agent", "pursuer", "--out", str(tmp_path), "--epochs", "2", "--json"]
    state = tmp_path / "env1" / "res1" / "pursuer.train.state.safetensors"
    assert main(base + ["--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err
    state.parent.mkdir(parents=True, exist_ok=True)
    state.write_bytes(b"left by a killed run")
    assert main(base) == 2
    assert "pass --resume to continue it or --overwrite" in capsys.readouterr().err
    assert main(base + ["--resume"]) == 2
    err = capsys.readouterr().err
    assert "unreadable training state" in err and len(err.strip().splitlines()) == 1
    assert main(base + ["--overwrite"]) == 0
    assert not state.exists() and (tmp_path / "env1" / "res1" / "pursuer.safetensors").exists()
