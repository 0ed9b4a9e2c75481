"""SMP training, checkpoints of trained nets, the ``smp`` policy kind, CLI and benchmark.

Trainings here are small (env1 res 1). The ``--fit all`` pair is trained once per module with the
thesis settings (batch 256, Adam, lr 1e-3) and one torch thread.
"""

from __future__ import annotations

import json
import math
from argparse import Namespace

import numpy as np
import pytest
import torch

from learners.datasets import build_dataset, dataset_path, save_dataset
from learners.nets import game_fields, greedy_actions, load_checkpoint
from learners.smp import (
    TrainConfig,
    TrainError,
    auto_patience,
    split_indices,
    train_smp,
    write_outputs,
)
from learners.smp_bench import bench, bench_sets
from pe_game import thesis
from pe_game.cli import main
from pe_game.game import Game, play
from pe_game.maps import load_map
from pe_game.policies import PolicyContext, PolicyError, make_policy
from pe_game.solver import INF, solve

#: thesis Table 4.4 / C.1 validation counts (the table's typos left out: env1 res 2 evader's
#: training count "1585" and env2 res 3 pursuer's validation count "14417")
THESIS_VALIDATION = {
    ("env1", 1): (242, 285), ("env1", 2): (3847, 4211), ("env1", 3): (19448, 20700),
    ("env2", 1): (840, 949), ("env2", 2): (13496, 14417), ("env2", 3): (68537, None),
    ("env3", 1): (5439, 6206), ("env3", 2): (85962, 92961), ("env4", 1): (739, 1006),
    ("env4", 2): (11199, 13924),
}  # fmt: skip


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


@pytest.fixture(scope="module")
def env1():
    sol = solve("env1", 1)
    return sol, {agent: build_dataset(sol, agent) for agent in ("evader", "pursuer")}


@pytest.fixture(scope="module")
def fitted(env1, tmp_path_factory):
    """The deployment pair of env1 res 1 (``--fit all``, thesis settings), written to disk."""
    out = tmp_path_factory.mktemp("smp-fit-all")
    results = {}
    for agent, ds in env1[1].items():
        results[agent] = train_smp(ds, TrainConfig(fit="all", epochs=3000, patience=None))
        write_outputs(results[agent], out)
    return out, results


@pytest.mark.parametrize(("name", "res"), sorted(thesis.dataset_sizes()))
def test_split_reproduces_thesis_partition(name, res):
    for n, val in zip(thesis.dataset_sizes()[(name, res)], THESIS_VALIDATION[(name, res)], strict=True):
        tr, va = split_indices(n, 0.2, seed=3)
        assert len(tr) + len(va) == n and len(va) == math.ceil(0.2 * n)
        if val is not None:
            assert len(va) == val


def test_split_is_seeded_and_disjoint():
    a_tr, a_va = split_indices(1000, 0.2, seed=1)
    b_tr, b_va = split_indices(1000, 0.2, seed=1)
    c_tr, _ = split_indices(1000, 0.2, seed=2)
    assert (
        np.array_equal(a_tr, b_tr) and np.array_equal(a_va, b_va) and not np.array_equal(a_tr, c_tr)
    )
    assert np.array_equal(np.sort(np.concatenate([a_tr, a_va])), np.arange(1000))


def test_small_training_lowers_loss_and_reloads_identically(env1, tmp_path):
    ds = env1[1]["evader"]
    result = train_smp(ds, TrainConfig(epochs=12, patience=None))
    h = result.history
    assert len(h) == 12 and h[-1]["train_loss"] < 0.8 * h[0]["train_loss"]
    assert h[-1]["val_loss"] < h[0]["val_loss"] and result.summary["val_acc"] > 0.5
    s = result.summary
    assert (s["train_states"], s["val_states"]) == (967, 242)
    # the kept epoch is one of the best by validation accuracy (the selection rule itself is
    # tested on data built for it in test_smp_selection.py)
    assert s["val_acc"] == pytest.approx(max(r["val_acc"] for r in h))
    assert h[s["best_epoch"] - 1]["val_acc"] == pytest.approx(s["val_acc"])
    paths = write_outputs(result, tmp_path)
    assert paths["checkpoint"] == tmp_path / "env1" / "res1" / "evader.safetensors"
    model, meta = load_checkpoint(
        paths["checkpoint"], expect=game_fields("env1", 1, agent="evader")
    )
    assert np.array_equal(greedy_actions(model, ds.features, None, masked=False), greedy_actions(result.model, ds.features, None, masked=False))
    assert meta["kind"] == "smp" and meta["training"]["best_epoch"] == s["best_epoch"]
    rows = paths["csv"].read_text().splitlines()
    assert rows[0] == "epoch,train_loss,train_acc,val_loss,val_acc,seconds" and len(rows) == 13
    assert paths["png"].read_bytes()[:4] == b"\x89PNG"
    assert json.loads(paths["summary"].read_text())["val_acc"] == pytest.approx(s["val_acc"])
    with pytest.raises(ValueError, match="field 'res' = 1, expected 2"):
        load_checkpoint(paths["checkpoint"], expect=game_fields("env1", 2, agent="evader"))


def test_early_stopping_keeps_best_epoch(env1):
    result = train_smp(env1[1]["pursuer"], TrainConfig(epochs=400, patience=3, seed=5))
    s, h = result.summary, result.history
    assert s["stop_reason"] == "patience" and len(h) == s["best_epoch"] + 3 < 400


def test_auto_patience_scales_with_steps_per_epoch():
    assert auto_patience(4) == 100  # env1 res 1: 967 training states, batch 256
    assert auto_patience(math.ceil(274147 / 256)) == 24  # env2 res 3 evader: 1071 steps per epoch
    assert auto_patience(10**6) == 10
    assert (
        TrainConfig().patience == "auto"
        and TrainConfig(patience="auto").validated().patience == "auto"
    )


def test_fit_all_reproduces_every_dmp_decision(env1, fitted):
    """With --fit all on env1 res 1 the SMPs equal the DMPs on every training state."""
    out, results = fitted
    for agent, ds in env1[1].items():
        s = results[agent].summary
        assert (
            s["train_acc"] == 1.0 and s["stop_reason"] == "target_accuracy" and s["val_states"] == 0
        )
        model, _ = load_checkpoint(out / "env1" / "res1" / f"{agent}.safetensors")
        assert np.array_equal(greedy_actions(model, ds.features, None, masked=False), ds.labels)


def test_fit_all_scenarios_have_no_off_diagonal(env1, fitted):
    """Scenarios 1-3 from every visible cell state: escape lengths equal E exactly, so Y = Z = 0."""
    sol = env1[0]
    out = fitted[0]
    game = Game("env1", 1, solution=sol)
    players = {}
    for agent in ("evader", "pursuer"):
        ctx = PolicyContext(agent, sol.grid.map, 1)
        players[("smp", agent)] = make_policy(
            {"kind": "smp", "checkpoint": str(out / "env1" / "res1" / f"{agent}.safetensors")}, ctx
        )
        players[("dmp", agent)] = make_policy("dmp", ctx)
    e, p = np.nonzero(sol.visible)
    e0, p0 = sol.grid.centres[e], sol.grid.centres[p]
    truth = np.where(sol.E[e, p] == INF, -1, sol.E[e, p])
    horizon = sol.max_finite + 5
    for ev, pu in (("smp", "dmp"), ("dmp", "smp"), ("smp", "smp")):
        result = play(game, players[(ev, "evader")], players[(pu, "pursuer")], e0, p0, horizon)
        dmp_escape, smp_escape = truth >= 0, result.escape >= 0
        Y = int((dmp_escape & ~smp_escape).sum())
        Z = int((~dmp_escape & smp_escape).sum())
        assert (Y, Z) == (0, 0), (ev, pu)
        assert np.array_equal(result.escape, truth) and result.illegal[:, 0].sum() == 0
        # an SMP pursuer may submit an illegal move only where no move regains sight (outside
        # its data set): at the last step of a game that escapes anyway
        assert (result.illegal[:, 1] <= (result.escape > 0)).all()


def test_policy_kind_and_masking(fitted, env1):
    out = fitted[0]
    sol = env1[0]
    path = out / "env1" / "res1" / "pursuer.safetensors"
    ctx = PolicyContext("pursuer", sol.grid.map, 1, base_dir=out)
    faithful = make_policy({"kind": "smp", "checkpoint": "env1/res1/pursuer.safetensors"}, ctx)
    masked = make_policy({"kind": "smp", "checkpoint": str(path), "mask_illegal": True}, ctx)
    assert (faithful.name, masked.name, faithful.agent) == (
        "SMP-pursuer",
        "SMP-pursuer-masked",
        "pursuer",
    )
    rng = np.random.default_rng(0)
    obs = rng.uniform(0, 1, (500, 4)).astype(np.float32) * np.array(
        [5, 10, 5, 10], dtype=np.float32
    )
    mask = (rng.random((500, 5)) < 0.5).astype(np.int8)
    mask[0] = 0  # no legal action at all: falls back to the plain argmax
    a_f, a_m = faithful.act(obs, mask), masked.act(obs, mask)
    assert a_f.dtype == np.int64 and a_f.shape == (500,)
    rows = mask.any(axis=1)
    assert (mask[np.flatnonzero(rows), a_m[rows]] == 1).all() and a_m[0] == a_f[0]
    legal_argmax = mask[np.arange(500), a_f] == 1
    assert np.array_equal(a_m[legal_argmax], a_f[legal_argmax]) and (~legal_argmax).any()


@pytest.mark.parametrize(
    ("params", "ctx_kw", "message"),
    [
        ({"checkpoint": "P", "temperature": 1}, {}, "no parameter 'temperature'"),
        ({}, {}, "needs checkpoint"),
        ({"checkpoint": "P", "mask_illegal": "yes"}, {}, "'mask_illegal' = 'yes'"),
        (
            {"checkpoint": "missing.safetensors"},
            {},
            "train it with 'pe-game train smp env1 --agent pursuer --res 1'",
        ),
        ({"checkpoint": "P"}, {"res": 2}, "field 'res' = 1, expected 2"),
        ({"checkpoint": "P"}, {"rule": "interior"}, "field 'rule'"),
        ({"checkpoint": "P"}, {"pursuer_stay": False}, "field 'pursuer_stay'"),
    ],
)
def test_policy_kind_bad_specs(fitted, params, ctx_kw, message):
    out = fitted[0]
    path = str(out / "env1" / "res1" / "pursuer.safetensors")
    params = {k: (path if v == "P" else v) for k, v in params.items()}
    ctx = PolicyContext("pursuer", load_map("env1"), **({"res": 1} | ctx_kw), source="scn.toml")
    with pytest.raises(PolicyError, match=message):
        make_policy({"kind": "smp"} | params, ctx)


def test_policy_kind_refuses_the_other_agent(fitted):
    ctx = PolicyContext("evader", load_map("env1"), 1)
    with pytest.raises(PolicyError, match="field 'agent' = 'pursuer', expected 'evader'"):
        make_policy(
            {"kind": "smp", "checkpoint": str(fitted[0] / "env1" / "res1" / "pursuer.safetensors")},
            ctx,
        )


@pytest.mark.parametrize(
    ("cfg", "message"),
    [
        (TrainConfig(epochs=0), "epochs 0"),
        (TrainConfig(epochs=-3), "epochs -3"),
        (TrainConfig(optimizer="sgd"), "optimizer 'sgd'"),
        (TrainConfig(lr_schedule="linear"), "lr_schedule 'linear'"),
        (TrainConfig(seed=-1), "seed -1"),
        (TrainConfig(val_fraction=1.0), "val_fraction 1.0"),
        (TrainConfig(target_accuracy=0.0), "target_accuracy 0.0"),
        (TrainConfig(max_seconds=0), "max_seconds 0"),
        (TrainConfig(batch_size=0), "batch_size 0"),
        (TrainConfig(lr=0.0), "lr 0.0"),
        (TrainConfig(fit="some"), "fit 'some'"),
        (TrainConfig(patience=0), "patience 0"),
        (TrainConfig(patience="later"), "patience 'later'"),
    ],
)
def test_config_validation(cfg, message):
    with pytest.raises(TrainError, match=message):
        cfg.validated()


def test_cosine_schedule_anneals_the_learning_rate(env1, monkeypatch):
    """``lr_schedule="cosine"``: the rate falls along a cosine to 0 at the last step of the budget."""
    seen = []
    real_step = torch.optim.Adam.step

    def step(self, *args, **kwargs):
        seen.append(self.param_groups[0]["lr"])
        return real_step(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", step)
    ds = env1[1]["pursuer"]
    result = train_smp(ds, TrainConfig(epochs=3, patience=None, lr_schedule="cosine"))
    steps = 3 * math.ceil((len(ds.labels) - math.ceil(0.2 * len(ds.labels))) / 256)
    assert len(seen) == steps and seen[0] == pytest.approx(1e-3)
    expected = [0.5e-3 * (1 + math.cos(math.pi * k / steps)) for k in range(steps)]
    assert seen == pytest.approx(expected, rel=1e-6, abs=1e-12)
    assert result.summary["variant"] == "cosine"


@pytest.mark.parametrize("optimizer", ["adamw", "adamax"])
def test_other_optimizers(env1, optimizer):
    result = train_smp(env1[1]["evader"], TrainConfig(epochs=3, patience=None, optimizer=optimizer))
    assert (
        result.summary["optimizer"] == optimizer
        and result.history[-1]["train_loss"] < result.history[0]["train_loss"]
    )


def test_cli_train(tmp_path, capsys):
    argv = ["train", "smp", "env1", "--agent", "both", "--epochs", "3", "--out", str(tmp_path),
            "--json", "--threads", "1"]
    assert main(argv) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert [r["agent"] for r in runs] == ["evader", "pursuer"] and all(r["epochs_run"] == 3 for r in runs)
    folder = tmp_path / "env1" / "res1"
    names = {p.name for p in folder.iterdir()}
    assert {"evader.safetensors", "pursuer.safetensors", "evader.train.csv", "pursuer.train.png",
            "pursuer.train.json"} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    argv = ["train", "smp", "env1", "--agent", "pursuer", "--epochs", "2", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert "env1 res 1 pursuer [thesis, adam, batch 256, fit train]: 2 epochs" in capsys.readouterr().out


def test_cli_settings_preset_flags_and_set(tmp_path, capsys):
    """Defaults, then the preset, then the flags, then ``--set``: the summary and the
    checkpoint's config record the result."""
    argv = ["train", "smp", "env1", "--agent", "evader", "--out", str(tmp_path), "--json",
            "--preset", "deployment", "--epochs", "4", "--set", "epochs=2", "--set", "patience=none",
            "--set", "optimizer=adamw", "--set", "batch_size=512"]
    assert main(argv) == 0
    (run,) = json.loads(capsys.readouterr().out)["runs"]
    assert (run["fit"], run["variant"], run["optimizer"], run["batch_size"], run["epochs_run"]) == (
        "all", "cosine", "adamw", 512, 2)
    _, meta = load_checkpoint(tmp_path / "env1" / "res1" / "evader.safetensors")
    assert meta["config"] == TrainConfig(epochs=2, patience=None, optimizer="adamw", batch_size=512,
                                         fit="all", lr_schedule="cosine").to_dict()


def test_cli_help_lists_every_setting(capsys):
    with pytest.raises(SystemExit):
        main(["train", "smp", "--help"])
    out = capsys.readouterr().out
    for key in TrainConfig.__dataclass_fields__:
        assert f"  {key} = " in out
    assert "--preset {deployment,thesis}" in out


def test_cli_train_from_dataset_file(tmp_path, capsys, env1):
    path = save_dataset(dataset_path(tmp_path, "env1", 1, "evader"), env1[1]["evader"])
    argv = ["train", "smp", "env1", "--agent", "evader", "--epochs", "2", "--out", str(tmp_path / "o"),
            "--data", str(path)]
    assert main(argv) == 0
    capsys.readouterr()
    argv[argv.index("env1")] = "env2"
    assert main(argv) == 2
    assert "field 'map_digest'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--agent", "hunter"], "--agent 'hunter': must be evader, pursuer or both"),
        (["--agent", "evader", "--epochs", "0"], "epochs 0: must be an integer >= 1"),
        (["--agent", "evader", "--set", "variant=huge"], "no setting 'variant'"),
        (["--agent", "evader", "--set", "epochs=many"], "epochs = 'many': expected an integer"),
        (["--agent", "evader", "--set", "epochs"], "expected KEY=VALUE"),
        (["--agent", "evader", "--res", "0"], "resolution 0"),
        (["--agent", "evader", "--threads", "0"], "--threads 0"),
        (["--agent", "evader", "--set", "batch_size=-1"], "batch_size -1"),
        (["--agent", "evader", "--set", "patience=soon"], "patience 'soon'"),
        (["--agent", "evader", "--set", "patience=0"], "patience 0"),
        (["--agent", "evader", "--set", "max_seconds=-120"], "max_seconds -120"),
        (["--agent", "evader", "--set", "lr_schedule=linear"], "lr_schedule 'linear'"),
        (["--agent", "both", "--data", "x.npz"], "--data holds one agent's set"),
        (["--agent", "evader", "--data", "x.npz", "--offset-games", "2"], "does not apply to --data"),
    ],
)
def test_cli_train_bad_input(tmp_path, capsys, extra, message):
    assert main(["train", "smp", "env1", "--out", str(tmp_path)] + extra) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.rglob("*.safetensors"))


def test_cli_train_unwritable_out_and_foreign_data(tmp_path, capsys, env1):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["train", "smp", "env1", "--agent", "evader", "--out", str(blocker / "o")]) == 2
    assert "--out" in capsys.readouterr().err
    other = save_dataset(tmp_path / "res1.npz", env1[1]["evader"])
    base = ["train", "smp", "env1", "--agent", "evader", "--epochs", "1", "--out", str(tmp_path / "o")]
    assert main(base + ["--res", "2", "--data", str(other)]) == 2
    assert "field 'res' = 1, expected 2" in capsys.readouterr().err
    assert main(base + ["--agent", "pursuer", "--data", str(other)]) == 2
    assert "field 'agent' = 'evader', expected 'pursuer'" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_bytes(b"garbage")
    assert main(base + ["--data", str(tmp_path / "junk.npz")]) == 2
    assert "not a readable data-set file" in capsys.readouterr().err
    assert not any((tmp_path / "o").rglob("*.safetensors"))


def test_bench_quick():
    result = bench(Namespace(quick=True, json=True))
    rows = result["rows"]
    assert [(r["map"], r["res"], r["agent"]) for r in rows] == [
        ("env1", 1, "evader"),
        ("env1", 1, "pursuer"),
    ]
    for r in rows:
        assert (
            r["epochs"] == 20 and r["thesis_val_acc"] in (85.89, 86.62) and 0 < r["val_acc"] <= 100
        )
        assert r["val_minus_thesis"] == pytest.approx(r["val_acc"] - r["thesis_val_acc"], abs=0.01)


def test_bench_sets_are_the_thesis_rows_and_the_largest_set():
    rows = list(dict.fromkeys((m, r) for m, r, _ in thesis.smp_training()))
    assert bench_sets() == rows + [("env3", 2)]


def test_presets_are_settings_of_the_config():
    from learners.config import load_presets, with_settings
    from learners.smp_cli import PRESETS

    presets = load_presets(PRESETS)
    assert with_settings(TrainConfig(), presets["thesis"]) == TrainConfig()
    deployment = with_settings(TrainConfig(), presets["deployment"])
    assert deployment == TrainConfig(fit="all", lr_schedule="cosine")


def test_a_diverging_loss_stops_training_and_keeps_the_best_finite_epoch(env1, monkeypatch):
    import learners.smp as smp

    real, epochs = smp.train_epoch, []

    def diverge(model, *args):
        epochs.append(1)
        row = real(model, *args)
        if len(epochs) >= 3:
            with torch.no_grad():
                model.body[0].weight.fill_(float("nan"))
            row["train_loss"] = float("nan")
        return row

    monkeypatch.setattr(smp, "train_epoch", diverge)
    result = train_smp(env1[1]["pursuer"], TrainConfig(epochs=10, patience=None))
    assert result.summary["stop_reason"] == "diverged" and result.summary["best_epoch"] <= 2
    assert len(result.history) == 2 and all(torch.isfinite(v).all() for v in result.model.state_dict().values())
    epochs.clear()
    epochs += [1, 1]  # the first epoch already diverges
    with pytest.raises(TrainError, match="epoch 1: the training loss became NaN or infinite .*lower lr"):
        train_smp(env1[1]["pursuer"], TrainConfig(epochs=10, patience=None))
