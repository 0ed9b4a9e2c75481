"""Run folders: claiming, resume state round trip, refusals in one line, curve files."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from learners.runs import (
    RunDirError,
    RunFolder,
    StopFlag,
    identity_diff,
    load_module,
    load_optimizer,
    module_tensors,
    optimizer_state,
    rng_state,
    set_rng_state,
)

IDENTITY = {"task": {"name": "env1", "cap": 33}, "seed": 0}


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_claim_new_same_other_resume_and_overwrite(tmp_path):
    run = RunFolder(tmp_path / "r", "pe-game/test")
    assert run.claim(IDENTITY, resume=False, overwrite=False) is False
    with pytest.raises(RunDirError) as err:
        run.claim(IDENTITY, resume=False, overwrite=False)
    assert "pass --resume" in _one_line(err)
    with pytest.raises(RunDirError) as err:  # same run, but nothing saved yet
        run.claim(IDENTITY, resume=True, overwrite=False)
    assert "no saved training state" in _one_line(err)
    run.save_state({"w": torch.ones(2)}, {"update": 3})
    assert run.claim(IDENTITY, resume=True, overwrite=False) is True
    other = IDENTITY | {"seed": 1}
    with pytest.raises(RunDirError) as err:
        run.claim(other, resume=True, overwrite=False)
    assert "seed (0 there, 1 here)" in _one_line(err)
    (run.path / "best.safetensors").write_bytes(b"x")
    assert run.claim(other, resume=False, overwrite=True) is False
    assert sorted(p.name for p in run.path.iterdir()) == ["run.json"]


def test_claim_refuses_foreign_folders_and_old_runs(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(RunDirError) as err:
        RunFolder(tmp_path, "k").claim(IDENTITY, resume=False, overwrite=False)
    assert "is not a run folder" in _one_line(err)
    assert (tmp_path / "notes.txt").read_text() == "mine"
    with pytest.raises(RunDirError) as err:
        RunFolder(tmp_path / "none", "k").claim(IDENTITY, resume=True, overwrite=False)
    assert "nothing to resume" in _one_line(err)
    old = tmp_path / "old"
    old.mkdir()
    (old / "run.json").write_text('{"identity": {}}')
    (old / "resume.pt").write_bytes(b"PK\x03\x04")
    with pytest.raises(RunDirError) as err:
        RunFolder(old, "k").claim({}, resume=True, overwrite=False)
    assert "older pe-game" in _one_line(err) and "resume.pt" in str(err.value)
    RunFolder(tmp_path / "a", "kind-a").claim({}, resume=False, overwrite=False)
    with pytest.raises(RunDirError) as err:
        RunFolder(tmp_path / "a", "kind-b").claim({}, resume=False, overwrite=False)
    assert "'kind-a' run" in _one_line(err)


def test_state_round_trip_restores_network_optimizer_and_rng(tmp_path):
    torch.manual_seed(0)
    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(3):
        opt.zero_grad()
        net(torch.randn(8, 3)).pow(2).sum().backward()
        opt.step()
    rng = np.random.default_rng(7)
    rng.random(5)
    opt_tensors, groups = optimizer_state("opt", opt)
    run = RunFolder(tmp_path, "k")
    run.save_state(module_tensors("net", net) | opt_tensors, {"groups": groups, "rng": rng_state(rng), "k": 3})
    tensors, state = run.load_state()
    net2 = torch.nn.Linear(3, 2)
    opt2 = torch.optim.Adam(net2.parameters(), lr=1.0)
    load_module(net2, "net", tensors)
    load_optimizer(opt2, "opt", tensors, state["groups"])
    rng2 = np.random.default_rng(0)
    set_rng_state(rng2, state["rng"])
    assert state["k"] == 3 and rng2.random() == rng.random()
    x = torch.randn(4, 3)
    for o, n in ((opt, net), (opt2, net2)):  # one more identical step from both
        o.zero_grad()
        n(x).pow(2).sum().backward()
        o.step()
    assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(), net2.state_dict().values(), strict=True))


@pytest.mark.parametrize("content", [b"", b"\x10\x00\x00\x00\x00\x00\x00\x00{not json", b"PK\x03\x04 pickle"])
def test_corrupt_state_is_one_line(tmp_path, content):
    run = RunFolder(tmp_path, "k")
    run.file("state.safetensors").write_bytes(content)
    with pytest.raises(RunDirError) as err:
        run.load_state()
    assert "unreadable training state" in _one_line(err)


def test_curve_csv_and_png(tmp_path):
    run = RunFolder(tmp_path, "k")
    rows = [{"update": u, "episodes": 10 * (u + 1), "reward": u * 0.5, "extra": "x"} for u in range(4)]
    csv_path, png = run.write_curve(rows, ["update", "episodes", "reward"], "t", {"mean reward": "reward"}, "episodes", "reward")
    with open(csv_path) as fh:
        got = list(csv.DictReader(fh))
    assert [r["reward"] for r in got] == ["0.0", "0.5", "1.0", "1.5"] and "extra" not in got[0]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert run.write_curve([], ["update"], "t", {}, "update", "r")[1] is None


def test_identity_diff_names_nested_leaves():
    assert identity_diff({"a": {"b": 1, "c": 2}}, {"a": {"b": 1, "c": 3}}) == ["a.c (3 there, 2 here)"]


def test_stop_flag_first_interrupt_sets_stop_second_aborts():
    import signal

    with StopFlag() as flag:
        handler = signal.getsignal(signal.SIGINT)
        handler(signal.SIGINT, None)
        assert flag.stop
        with pytest.raises(KeyboardInterrupt):
            handler(signal.SIGINT, None)
    assert signal.getsignal(signal.SIGINT) is not handler
