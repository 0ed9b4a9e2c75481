"""Nothing lost on a crash, nothing foreign or non-finite taken in: a resume keeps a better saved
best, tampered training states and non-finite weights or settings are refused in one line, a
diverging run stops with its best checkpoint kept, and an oversized network is refused up front."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import pytest
import torch
from safetensors.torch import save as st_save

import learners.rl.train as rl_train
from learners.nets import (
    CheckpointError,
    ThesisMLP,
    count_parameters,
    load_checkpoint,
    mlp_parameters,
    read_metadata,
    save_checkpoint,
    tensors_digest,
)
from learners.rl.config import HyperOverrides
from learners.rl.task import RLConfigError, load_task
from learners.rl.train import DivergedError, train
from learners.runs import STATE_FILE, RunDirError, RunFolder
from pe_game.cli import main
from pe_game.limits import SizeError
from tests.learners.rl_helpers import net, tiny

CFG = tiny(episodes=72, seed=5)  # 6 updates


@pytest.fixture(scope="module")
def env1():
    return load_task("env1")


@pytest.fixture(scope="module")
def runs(env1, tmp_path_factory):
    """An uninterrupted run and one stopped after 3 of its 6 updates."""
    root = tmp_path_factory.mktemp("runs")
    full = train(env1, CFG, root / "full", progress=False)
    train(env1, CFG, root / "part", progress=False, stop_after=3)
    return root, full


def _copy(runs, tmp_path):
    root, _ = runs
    shutil.copytree(root / "part", tmp_path / "part")
    return tmp_path / "part"


# -- a resume never replaces a better best with a worse one ----------------------------------------


def _plant_best(out, reward: float, seed: int = 7) -> bytes:
    """``best.safetensors`` of other weights and test reward ``reward``, as a run killed after writing
    a better best and before its next state would leave it."""
    meta = read_metadata(out / "best.safetensors")
    meta.update(best_test_reward=reward, best_update=4)
    save_checkpoint(out / "best.safetensors", net(seed), meta)
    return (out / "best.safetensors").read_bytes()


def test_resume_keeps_a_saved_best_better_than_the_state_s(env1, runs, tmp_path):
    out = _copy(runs, tmp_path)
    better = runs[1].best_test + 0.5  # more than this run ever reaches
    planted = _plant_best(out, better)
    resumed = train(env1, CFG, out, progress=False, resume=True)
    assert resumed.best_test == better and resumed.best_update == 4
    assert (out / "best.safetensors").read_bytes() == planted
    assert all(torch.equal(v, net(7).state_dict()[k]) for k, v in resumed.net.state_dict().items())
    assert [r["test_reward"] for r in resumed.curve] == [r["test_reward"] for r in runs[1].curve]


def test_resume_ignores_a_saved_best_worse_than_the_state_s(env1, runs, tmp_path):
    out = _copy(runs, tmp_path)
    _plant_best(out, -1.0)
    resumed = train(env1, CFG, out, progress=False, resume=True)
    assert resumed.best_test == runs[1].best_test and resumed.best_update == runs[1].best_update


# -- tampered or foreign training state ------------------------------------------------------------


def _tamper(out, change) -> None:
    folder = RunFolder(out, rl_train.CHECKPOINT_KIND)
    tensors, state = folder.load_state()
    change(tensors, state)
    folder.save_state(tensors, state)


def _set(key, value):
    return lambda tensors, state: state.__setitem__(key, value)


TAMPERED = {
    "update 1e9": (_set("update", 1e9), "field 'update' = 1000000000.0: expected int in \\[0, 6\\]"),
    "update past the end": (_set("update", 10**9), "field 'update' = 1000000000: expected int"),
    "missing key": (lambda t, s: s.pop("rng"), "field 'rng' is missing"),
    "rows not a list": (_set("rows", {"a": 1}), "field 'rows'"),
    "rows too few": (lambda t, s: s["rows"].pop(), "holds 2 rows, expected 3"),
    "best not a number": (_set("best", "high"), "field 'best'"),
    "wrong shape": (lambda t, s: t.__setitem__("net/body.0.weight", torch.zeros(3, 4)),
                    "tensor net/body.0.weight has shape \\[3, 4\\]"),
    "missing tensor": (lambda t, s: t.pop("best/body.2.bias"), "tensor best/body.2.bias is missing"),
    "foreign tensor": (lambda t, s: t.__setitem__("net/extra", torch.zeros(1)), "tensor net/extra is not part"),
    "non-finite weights": (lambda t, s: t["net/body.0.bias"].fill_(float("nan")), "NaN or infinite"),
    "optimiser moments of another shape": (lambda t, s: t.__setitem__("opt/0/exp_avg", torch.zeros(2, 2)),
                                           "optimiser state 'opt' does not fit"),
    "random state": (_set("rng", {"bit_generator": "MT19937"}), "random state unusable"),
}


@pytest.mark.parametrize("case", list(TAMPERED))
def test_a_tampered_rl_state_is_refused_in_one_line(env1, runs, tmp_path, case):
    out = _copy(runs, tmp_path)
    change, message = TAMPERED[case]
    _tamper(out, change)
    with pytest.raises(RunDirError, match=message) as err:
        train(env1, CFG, out, progress=False, resume=True)
    assert "\n" not in str(err.value) and STATE_FILE in str(err.value) and "--overwrite" in str(err.value)


# -- non-finite numbers ----------------------------------------------------------------------------


@pytest.mark.parametrize("value", [float("inf"), float("-inf"), float("nan")])
def test_settings_refuse_non_finite_numbers(value):
    from learners.config import ConfigError, with_settings
    from learners.distill import DistillConfig
    from learners.rl.config import RLConfig
    from learners.smp import TrainConfig

    for cfg, key in ((RLConfig(), "hyper.alpha"), (RLConfig(), "entropy_coef"), (TrainConfig(), "lr"),
                     (TrainConfig(), "max_seconds"), (DistillConfig(), "growth")):
        with pytest.raises(ConfigError, match=f"setting {key} = {value!r}: expected a finite number"):
            with_settings(cfg, {key: value}, "--set")


def _nan_net() -> ThesisMLP:
    m = net(0)
    with torch.no_grad():
        m.body[2].weight[0, 0] = float("inf")
    return m


def test_checkpoints_with_non_finite_weights_are_neither_written_nor_loaded(env1, tmp_path):
    meta = {"map": "env1", "map_digest": env1.map_digest, "res": 1, "rule": "thesis", "agent": "pursuer"}
    with pytest.raises(CheckpointError, match="tensor 'body.2.weight' holds NaN or infinite values; refused"):
        save_checkpoint(tmp_path / "a.safetensors", _nan_net(), meta)
    assert not (tmp_path / "a.safetensors").exists()
    path = save_checkpoint(tmp_path / "b.safetensors", net(0), meta)
    full = read_metadata(path)
    tensors = {k: v.contiguous() for k, v in _nan_net().state_dict().items()}
    full["sha256"] = tensors_digest(tensors)  # a consistent file, not a corrupted one
    path.write_bytes(st_save(tensors, metadata={"pe_game": json.dumps(full)}))
    with pytest.raises(CheckpointError, match="tensor 'body.2.weight' holds NaN or infinite values") as err:
        load_checkpoint(path)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("hyper,field", [({"alpha": float("inf")}, "alpha"), ({"gamma": float("nan")}, "gamma"),
                                         ({"decay": float("inf")}, "decay")])
def test_non_finite_hyperparameters_are_refused(env1, hyper, field):
    cfg = replace(CFG, hyper=replace(CFG.hyper, **hyper))
    with pytest.raises(RLConfigError, match=f"'{field}' = (inf|nan): must be a finite number"):
        train(env1, cfg, None, progress=False)


@pytest.mark.parametrize("name", ["entropy_coef", "clip_epsilon"])
def test_non_finite_settings_are_refused(env1, name):
    with pytest.raises(RLConfigError, match=f"'{name}' = inf: must be a finite number"):
        train(env1, replace(CFG, **{name: float("inf")}), None, progress=False)


@pytest.mark.parametrize("argv", [["train", "rl", "env1", "--set", "hyper.alpha=inf", "--no-progress"],
                                  ["train", "smp", "env1", "--agent", "evader", "--set", "lr=nan"],
                                  ["train", "distill", "env1", "--set", "lr=nan", "--no-progress"]])
def test_cli_refuses_non_finite_settings_in_one_line(argv, tmp_path, capsys):
    """Every float setting of the command line is read by :func:`learners.config.coerce`."""
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "= nan: expected a finite number" in err or "= inf: expected a finite number" in err
    assert "Traceback" not in err and err.count("\n") == 1


def test_a_diverging_run_stops_in_one_line_and_keeps_its_best(env1, runs, tmp_path, monkeypatch):
    real, calls = rl_train.update, []

    def diverge(learner, roll, hp, cfg, rng):
        calls.append(1)
        loss = real(learner, roll, hp, cfg, rng)
        if len(calls) < 3:
            return loss
        with torch.no_grad():
            learner.net.body[0].weight.fill_(float("nan"))
        return float("nan")

    monkeypatch.setattr(rl_train, "update", diverge)
    out = tmp_path / "run"
    with pytest.raises(DivergedError, match="update 2: loss nan became NaN or infinite; training stopped, "
                                            "the best weights \\(update [01],") as err:
        train(env1, CFG, out, progress=False)
    assert "\n" not in str(err.value) and "hyper.alpha" in str(err.value)
    best, meta = load_checkpoint(out / "best.safetensors")
    assert meta["best_update"] < 2 and all(torch.isfinite(v).all() for v in best.state_dict().values())


# -- network size ----------------------------------------------------------------------------------


def test_an_oversized_network_is_refused_before_anything_is_allocated(env1, monkeypatch, capsys):
    for inputs, hidden in (("raw", (32, 32, 32)), ("relative", (7, 3))):
        m = ThesisMLP(5, hidden, in_features=4, inputs=inputs)
        assert mlp_parameters(6 if inputs == "relative" else 4, hidden, 5) == count_parameters(m)
    monkeypatch.setenv("PE_GAME_MAX_MEMORY", "1G")
    with pytest.raises(SizeError, match="hidden = 100000, depth = 4 .*30,001,300,005 parameters.*more than "
                                        "the limit of 1.0 GiB.*lower hidden or depth"):
        train(env1, replace(CFG, hidden=100000), None, progress=False)
    with pytest.raises(SizeError, match="depth = 100000"):
        train(env1, replace(CFG, hidden=256, depth=100000), None, progress=False)
    assert main(["train", "rl", "env1", "--set", "hidden=100000", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "parameters" in err and "Traceback" not in err and err.count("\n") == 1
    assert train(env1, replace(CFG, hyper=HyperOverrides(episodes=12, batch_size=12)), None, progress=False).curve
