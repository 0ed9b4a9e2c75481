"""SMP training on small hand-built data sets: epoch accuracy, best-epoch selection, stopping.

The sets are synthetic (random features, labels chosen so that the metrics under test diverge),
so each test pins one rule of :func:`learners.smp.train_smp` without a solver run.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.datasets import Dataset
from learners.smp import TrainConfig, evaluate, split_indices, train_smp


@pytest.fixture(autouse=True)
def _one_thread():
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def synthetic(features: np.ndarray, labels: np.ndarray, agent: str = "pursuer") -> Dataset:
    """A data set built by hand (no solver): the metadata a training run reads."""
    n = len(labels)
    meta = {"map": "synthetic", "map_digest": "-", "res": 1, "rule": "thesis", "pursuer_stay": True,
            "agent": agent, "extent": [1.0, 1.0]}
    cells = np.arange(n, dtype=np.int64)
    return Dataset(features.astype(np.float32), labels.astype(np.int64), cells, cells, meta)


def random_features(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0, 1, (n, 4)).astype(np.float32)


def test_epoch_accuracy_counts_every_batch():
    """Train accuracy of an epoch is over all its batches: with a learning rate too small to move
    the weights and labels equal to the initial network's argmax on the training states, every
    training state is correct (1.0), while the last batch alone holds 48 of 240 states. The
    validation labels are all wrong, so training and validation accuracy diverge (1.0 vs 0.0)."""
    x = random_features(300, seed=1)
    cfg = TrainConfig(epochs=1, patience=None, lr=1e-12, batch_size=64)
    probe = train_smp(synthetic(x, np.zeros(300)), cfg).model  # the initial weights (seed 0)
    with torch.no_grad():
        guess = probe(torch.from_numpy(x)).argmax(1).numpy()
    tr, va = split_indices(300, 0.2, seed=0)
    labels = guess.copy()
    labels[va] = (guess[va] + 1) % 5
    result = train_smp(synthetic(x, labels), cfg)
    row = result.history[0]
    assert len(tr) % 64 == 48  # 3 full batches and a last one of 48 states
    assert row["train_acc"] == 1.0 and result.summary["train_acc"] == 1.0
    assert row["val_acc"] == 0.0 and result.summary["val_acc"] == 0.0


def _memorize_conflict(n: int = 160):
    """Features duplicated between training and validation with different labels: the better the
    net fits its training labels, the worse it does on validation."""
    tr, va = split_indices(n, 0.2, seed=0)
    rng = np.random.default_rng(7)
    x = random_features(n, seed=2)
    labels = rng.integers(0, 5, n)
    twin = tr[: len(va)]  # each validation state copies a training state's features
    x[va] = x[twin]
    labels[va] = (labels[twin] + 1 + rng.integers(0, 4, len(va))) % 5
    return synthetic(x, labels), tr, va


def test_best_epoch_is_selected_on_validation_accuracy():
    """fit train keeps the epoch of best validation accuracy (ties to lower validation loss), not
    the epoch of best training accuracy; the kept weights give that epoch's validation numbers."""
    ds, tr, va = _memorize_conflict()
    result = train_smp(ds, TrainConfig(epochs=60, patience=None, lr=3e-3, batch_size=32))
    h, s = result.history, result.summary
    by_val = 1 + max(range(len(h)), key=lambda i: (h[i]["val_acc"], -h[i]["val_loss"]))
    by_train = 1 + max(range(len(h)), key=lambda i: (h[i]["train_acc"], -h[i]["train_loss"]))
    assert by_val != by_train and h[by_train - 1]["val_acc"] < h[by_val - 1]["val_acc"]  # they diverge
    assert s["best_epoch"] == by_val
    assert s["val_acc"] == h[by_val - 1]["val_acc"]
    assert s["val_loss"] == pytest.approx(h[by_val - 1]["val_loss"], rel=1e-5)
    x = torch.from_numpy(ds.features)
    y = torch.from_numpy(ds.labels)
    assert evaluate(result.model, x[va], y[va])[1] == s["val_acc"]


def test_fit_all_selects_on_all_state_accuracy():
    """fit all keeps the epoch whose weights are best on every state (measured after the epoch),
    not the epoch with the best running accuracy over its batches; a large learning rate on random
    labels makes the two disagree."""
    x = random_features(200, seed=3)
    labels = np.random.default_rng(4).integers(0, 5, 200)
    ds = synthetic(x, labels)
    result = train_smp(ds, TrainConfig(fit="all", epochs=40, patience=None, lr=3e-2, batch_size=16))
    h, s = result.history, result.summary
    by_all = 1 + max(range(len(h)), key=lambda i: (h[i]["fit_acc"], -h[i]["fit_loss"]))
    by_batches = 1 + max(range(len(h)), key=lambda i: (h[i]["train_acc"], -h[i]["train_loss"]))
    assert by_all != by_batches  # the data set makes the two rules disagree
    assert s["best_epoch"] == by_all and s["stop_reason"] == "epochs" and s["val_states"] == 0
    assert s["train_acc"] == h[by_all - 1]["fit_acc"]


def test_fit_all_stops_at_the_target_accuracy():
    x = random_features(120, seed=5)
    ds = synthetic(x, (x[:, 0] > 0.5).astype(np.int64), agent="evader")
    result = train_smp(ds, TrainConfig(fit="all", epochs=500, patience=None, lr=1e-2, target_accuracy=0.9))
    h, s = result.history, result.summary
    assert s["stop_reason"] == "target_accuracy" and len(h) < 500
    assert h[-1]["fit_acc"] >= 0.9 > max(r["fit_acc"] for r in h[:-1])
    assert s["best_epoch"] == len(h)


def test_first_ctrl_c_stops_after_the_epoch_and_keeps_the_best_weights():
    import signal

    x = random_features(100, seed=6)
    ds = synthetic(x, np.random.default_rng(8).integers(0, 5, 100))
    before = signal.getsignal(signal.SIGINT)  # the default handler, or SIG_IGN under nohup / a background job

    def interrupt_at_epoch_2(row):
        if row["epoch"] == 2:
            signal.raise_signal(signal.SIGINT)

    result = train_smp(ds, TrainConfig(epochs=50, patience=None), on_epoch=interrupt_at_epoch_2)
    h, s = result.history, result.summary
    assert s["stop_reason"] == "interrupted" and len(h) == 2
    assert s["val_acc"] == max(r["val_acc"] for r in h)
    assert signal.getsignal(signal.SIGINT) is before  # the handler it found is back
