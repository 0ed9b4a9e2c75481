"""Supervised motion policies (SMPs, thesis chapter 4): training, the ``smp`` policy kind, benchmark.

Training (thesis section 4.3, defaults = the thesis): the :class:`~learners.nets.ThesisMLP`
``4 -> 256 x 4 (ReLU) -> 4 | 5`` on a DMP data set (:mod:`learners.datasets`), cross-entropy,
Adam, learning rate ``1e-3``, batch 256 (the last, smaller batch of an epoch included), a seeded
random 80/20 split (``ceil(0.2 N)`` validation states, which reproduces every train/validation
count of thesis Tables 4.4 / C.1). Every epoch reshuffles the training states.

Stopping and model selection:

* ``fit="train"`` (default): train on the 80 %, evaluate on the 20 % after every epoch; run
  ``epochs`` epochs at most, stop early after ``patience`` epochs without a better validation
  accuracy (default ``"auto"``: 100 epochs, or fewer on large sets so that the wait is at most
  25 000 gradient steps, and at least 10 epochs), and keep the weights of the best epoch (validation accuracy, ties to the lower
  validation loss). The thesis trained "until the accuracy settles"; this is that rule, explicit.
* ``fit="all"`` (deployment, after the architecture and options were chosen with ``train``):
  train on every state, measure the exact accuracy on all of them after every epoch, stop as
  soon as it reaches ``target_accuracy`` (default 1.0: every DMP decision reproduced) or after
  ``patience`` epochs without improvement, keep the best epoch's weights.

Per epoch the history records the mean training loss and accuracy over the epoch's batches (as
Keras reports them, the thesis' Figs. 4.6 / 4.7) and the validation loss and accuracy; the
summary also gives the exact training accuracy of the kept weights.

Variants beyond the thesis (named, never the default; combine several): see :data:`VARIANTS`.
The ``fast`` preset uses batch 1024 and learning rate 2e-3 (fewer, larger steps; same model).

Policy kind ``smp`` (entry point ``pe_game.policies``): ``{"kind": "smp", "checkpoint": PATH,
"mask_illegal": false, "name": "..."}``; the argmax of the network over all actions (faithful),
or over the legal ones with ``mask_illegal = true`` (a variant, to be reported separately). The
checkpoint must match the game's map digest, resolution, rule, agent (and ``pursuer_stay`` when
the checkpoint records it).
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from learners.datasets import Dataset, check_agent
from learners.nets import (
    ThesisMLP,
    count_parameters,
    load_checkpoint,
    read_metadata,
    save_checkpoint,
)
from pe_game.atomic import save_figure_atomic, write_text_atomic

#: Optimizers offered (thesis Table 4.5 / C.1 used all three), by CLI name.
OPTIMIZERS: dict[str, Callable[..., torch.optim.Optimizer]] = {
    "adam": torch.optim.Adam,
    "adamw": torch.optim.AdamW,
    "adamax": torch.optim.Adamax,
}
FITS = ("train", "all")
#: Named variants: name -> (description, changes to :class:`TrainConfig` / the model).
VARIANTS: dict[str, tuple[str, dict]] = {
    "normalized": ("inputs scaled to [-1, 1] by the map extent", {"inputs": "normalized"}),
    "relative": ("normalized inputs plus the evader-minus-pursuer offset", {"inputs": "relative"}),
    "lattice": ("normalized inputs plus each player's position inside its subcell (for off-centre play)",
                {"inputs": "lattice"}),
    "wide": ("hidden layers of 512 instead of 256", {"hidden": 512}),
    "deep": ("6 hidden layers instead of 4", {"depth": 6}),
    "class-weights": ("cross-entropy weighted by inverse label frequency", {"class_weights": True}),
    "label-smoothing": ("cross-entropy with label smoothing 0.1", {"label_smoothing": 0.1}),
    "cosine": ("learning rate annealed to 0 along a cosine over the epoch budget", {"lr_schedule": "cosine"}),
}
#: Presets of the training loop (not the model): name -> changes to :class:`TrainConfig`.
PRESETS: dict[str, dict] = {
    "thesis": {},
    "fast": {"batch_size": 1024, "lr": 2e-3},
}
HISTORY_FIELDS = ["epoch", "train_loss", "train_acc", "val_loss", "val_acc", "seconds"]

#: Thesis Table 4.5 / C.1 for the (map, res) whose rows are unambiguous (the appendix table prints
#: "Env1 res 3" twice and has no Env3 res 2 row; those are left out, as in the reference file):
#: (map, res, agent) -> epochs, optimizer, training seconds, train and validation accuracy (%).
THESIS_TRAINING: dict[tuple[str, int, str], dict] = {
    ("env1", 1, "evader"): {
        "epochs": 600,
        "optimizer": "adam",
        "seconds": 98.7,
        "train_acc": 96.38,
        "val_acc": 85.89,
    },
    ("env1", 1, "pursuer"): {
        "epochs": 700,
        "optimizer": "adam",
        "seconds": 136.2,
        "train_acc": 92.11,
        "val_acc": 86.62,
    },
    ("env1", 2, "evader"): {
        "epochs": 600,
        "optimizer": "adam",
        "seconds": 184.1,
        "train_acc": 96.88,
        "val_acc": 96.78,
    },
    ("env1", 2, "pursuer"): {
        "epochs": 700,
        "optimizer": "adam",
        "seconds": 278.1,
        "train_acc": 96.16,
        "val_acc": 94.7,
    },
    ("env2", 1, "evader"): {
        "epochs": 300,
        "optimizer": "adam",
        "seconds": 198.2,
        "train_acc": 91.33,
        "val_acc": 90.11,
    },
    ("env2", 1, "pursuer"): {
        "epochs": 1000,
        "optimizer": "adamw",
        "seconds": 786.1,
        "train_acc": 97.72,
        "val_acc": 97.29,
    },
    ("env2", 2, "evader"): {
        "epochs": 100,
        "optimizer": "adam",
        "seconds": 268.5,
        "train_acc": 92.08,
        "val_acc": 93.04,
    },
    ("env2", 2, "pursuer"): {
        "epochs": 200,
        "optimizer": "adamw",
        "seconds": 645.1,
        "train_acc": 96.35,
        "val_acc": 96.78,
    },
    ("env2", 3, "evader"): {
        "epochs": 300,
        "optimizer": "adam",
        "seconds": 126.6,
        "train_acc": 92.55,
        "val_acc": 89.67,
    },
    ("env2", 3, "pursuer"): {
        "epochs": 800,
        "optimizer": "adamw",
        "seconds": 367.4,
        "train_acc": 94.66,
        "val_acc": 91.51,
    },
    ("env3", 1, "evader"): {
        "epochs": 200,
        "optimizer": "adamw",
        "seconds": 926.5,
        "train_acc": 93.86,
        "val_acc": 94.41,
    },
    ("env3", 1, "pursuer"): {
        "epochs": 500,
        "optimizer": "adamw",
        "seconds": 2399.6,
        "train_acc": 92.95,
        "val_acc": 92.86,
    },
    ("env4", 1, "evader"): {
        "epochs": 2000,
        "optimizer": "adam",
        "seconds": 522.9,
        "train_acc": 90.62,
        "val_acc": 73.58,
    },
    ("env4", 1, "pursuer"): {
        "epochs": 1000,
        "optimizer": "adamax",
        "seconds": 260.4,
        "train_acc": 83.44,
        "val_acc": 74.03,
    },
    ("env4", 2, "evader"): {
        "epochs": 100,
        "optimizer": "adamw",
        "seconds": 666.3,
        "train_acc": 93.95,
        "val_acc": 88.08,
    },
    ("env4", 2, "pursuer"): {
        "epochs": 1000,
        "optimizer": "adamw",
        "seconds": 809.6,
        "train_acc": 92.3,
        "val_acc": 89.5,
    },
}


class TrainError(ValueError):
    """A training option is invalid; the message names the option and the value."""


@dataclass(frozen=True)
class TrainConfig:
    """Options of one SMP training run; every default is the thesis' (section 4.3).

    Attributes:
        epochs: most epochs to run (>= 1).
        patience: stop after this many epochs without a better selection metric; None = never;
            ``"auto"`` = :func:`auto_patience` of the steps per epoch.
        optimizer: ``adam`` | ``adamw`` | ``adamax``.
        lr: learning rate.
        batch_size: states per gradient step.
        val_fraction: share of states held out for validation (``fit="train"``), ``ceil``-rounded.
        fit: ``train`` (80/20 split, select on validation) or ``all`` (every state, see module doc).
        target_accuracy: ``fit="all"`` stops when the accuracy on all states reaches it.
        seed: seeds the split, the initial weights and the shuffling.
        variants: names of :data:`VARIANTS` applied on top of the thesis set-up.
        hidden, depth, inputs: the network (set by variants; defaults = thesis).
        class_weights, label_smoothing: the loss (set by variants; defaults = plain cross-entropy).
        lr_schedule: ``constant`` (thesis) or ``cosine`` (annealed to 0 over ``epochs``, per step).
        max_seconds: wall-clock budget; training stops after the epoch at which the next epoch
            would be expected to overrun it (None = no budget; results then depend on the machine).
        eval_batch: rows per forward pass when evaluating (memory bound only).
    """

    epochs: int = 1000
    patience: int | str | None = "auto"
    optimizer: str = "adam"
    lr: float = 1e-3
    batch_size: int = 256
    val_fraction: float = 0.2
    fit: str = "train"
    target_accuracy: float = 1.0
    seed: int = 0
    variants: tuple[str, ...] = ()
    hidden: int | tuple[int, ...] = 256
    depth: int = 4
    inputs: str = "raw"
    class_weights: bool = False
    label_smoothing: float = 0.0
    lr_schedule: str = "constant"
    max_seconds: float | None = None
    eval_batch: int = 1 << 16

    def validated(self) -> TrainConfig:
        """The config with variants applied, after checking every option (raises TrainError)."""
        if isinstance(self.epochs, bool) or not isinstance(self.epochs, int) or self.epochs < 1:
            raise TrainError(f"epochs {self.epochs!r}: must be an integer >= 1")
        if self.patience not in (None, "auto") and (
            isinstance(self.patience, bool)
            or not isinstance(self.patience, int)
            or self.patience < 1
        ):
            raise TrainError(f"patience {self.patience!r}: must be an integer >= 1, 'auto' or none")
        if self.optimizer not in OPTIMIZERS:
            raise TrainError(
                f"optimizer {self.optimizer!r}: must be one of {', '.join(OPTIMIZERS)}"
            )
        if not (isinstance(self.lr, int | float) and math.isfinite(self.lr) and self.lr > 0):
            raise TrainError(f"lr {self.lr!r}: must be a positive number")
        if (
            isinstance(self.batch_size, bool)
            or not isinstance(self.batch_size, int)
            or self.batch_size < 1
        ):
            raise TrainError(f"batch_size {self.batch_size!r}: must be an integer >= 1")
        if not 0 < self.val_fraction < 1:
            raise TrainError(f"val_fraction {self.val_fraction!r}: must be in (0, 1)")
        if self.fit not in FITS:
            raise TrainError(f"fit {self.fit!r}: must be one of {', '.join(FITS)}")
        if self.max_seconds is not None and not (
            isinstance(self.max_seconds, int | float) and self.max_seconds > 0
        ):
            raise TrainError(
                f"max_seconds {self.max_seconds!r}: must be a positive number (or none)"
            )
        if self.lr_schedule not in ("constant", "cosine"):
            raise TrainError(f"lr_schedule {self.lr_schedule!r}: must be 'constant' or 'cosine'")
        if not 0 < self.target_accuracy <= 1:
            raise TrainError(f"target_accuracy {self.target_accuracy!r}: must be in (0, 1]")
        changes: dict = {}
        for name in self.variants:
            if name not in VARIANTS:
                raise TrainError(f"variant {name!r}: known variants are {', '.join(VARIANTS)}")
            for key, value in VARIANTS[name][1].items():
                if key in changes and changes[key] != value:
                    raise TrainError(
                        f"variants {list(self.variants)}: {name!r} conflicts with another on {key!r}"
                    )
                changes[key] = value
        return replace(self, **changes, variants=tuple(dict.fromkeys(self.variants)))

    @property
    def label(self) -> str:
        """``thesis`` or the sorted variant names joined by ``+``."""
        return "+".join(sorted(self.variants)) or "thesis"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["variants"] = list(self.variants)
        d["hidden"] = self.hidden if isinstance(self.hidden, int) else list(self.hidden)
        return d


#: ``patience="auto"``: at most this many epochs, at most this many gradient steps, at least
#: this many epochs without improvement before stopping.
AUTO_PATIENCE = (100, 25_000, 10)


def auto_patience(steps_per_epoch: int) -> int:
    """Epochs of patience for ``patience="auto"`` (see :data:`AUTO_PATIENCE`)."""
    most, steps, least = AUTO_PATIENCE
    return max(least, min(most, math.ceil(steps / max(1, steps_per_epoch))))


def split_indices(
    n: int, val_fraction: float = 0.2, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Seeded random split of ``range(n)``: ``(train, val)`` index arrays, ``ceil(f n)`` in val."""
    n_val = math.ceil(val_fraction * n)
    perm = np.random.default_rng(seed).permutation(n)
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def build_network(ds: Dataset, cfg: TrainConfig) -> ThesisMLP:
    """The (fresh) network a config describes, for a data set's agent and map extent."""
    return ThesisMLP(
        ds.n_actions,
        hidden=cfg.hidden,
        depth=cfg.depth,
        inputs=cfg.inputs,
        extent=ds.meta["extent"],
    )


@torch.no_grad()
def evaluate(
    model: nn.Module, x: torch.Tensor, y: torch.Tensor, batch: int = 1 << 16
) -> tuple[float, float]:
    """Mean cross-entropy and accuracy of ``model`` (eval mode) on ``(x, y)``; NaN when empty."""
    if len(y) == 0:
        return float("nan"), float("nan")
    was_training = model.training
    model.eval()
    loss_sum, correct = 0.0, 0
    for s in range(0, len(y), batch):
        logits = model(x[s : s + batch])
        loss_sum += float(nn.functional.cross_entropy(logits, y[s : s + batch], reduction="sum"))
        correct += int((logits.argmax(1) == y[s : s + batch]).sum())
    model.train(was_training)
    return loss_sum / len(y), correct / len(y)


@torch.no_grad()
def predict(model: nn.Module, features: np.ndarray, batch: int = 1 << 16) -> np.ndarray:
    """Argmax actions ``(N,)`` int64 of ``model`` for float32 observations ``(N, 4)``."""
    model.eval()
    x = torch.as_tensor(np.asarray(features, dtype=np.float32))
    out = [model(x[s : s + batch]).argmax(1) for s in range(0, len(x), batch)]
    return (torch.cat(out) if out else torch.zeros(0, dtype=torch.int64)).numpy().astype(np.int64)


@dataclass
class TrainResult:
    """Outcome of :func:`train_smp`: the kept model (eval mode), per-epoch history, summary."""

    model: ThesisMLP
    history: list[dict]
    summary: dict
    config: TrainConfig = field(repr=False, default_factory=TrainConfig)


def _progress(enabled: bool, total: int, desc: str):
    from tqdm.auto import tqdm

    return tqdm(
        total=total, desc=desc, disable=not enabled, unit="epoch", leave=False, dynamic_ncols=True
    )


def train_smp(
    ds: Dataset,
    cfg: TrainConfig | None = None,
    progress: bool = False,
    on_epoch: Callable[[dict], None] | None = None,
) -> TrainResult:
    """Train one SMP network on a data set (see the module docstring for the rules).

    ``on_epoch(row)`` is called with each epoch's history row. Ctrl-C stops training after the
    current batch and returns the best weights so far (``stop_reason = "interrupted"``).
    Raises :class:`TrainError` on invalid options. Uses torch's current thread setting.
    """
    cfg = (cfg or TrainConfig()).validated()
    x_all = torch.from_numpy(np.ascontiguousarray(ds.features, dtype=np.float32))
    y_all = torch.from_numpy(np.ascontiguousarray(ds.labels, dtype=np.int64))
    if cfg.fit == "train":
        tr, va = split_indices(len(y_all), cfg.val_fraction, cfg.seed)
    else:
        tr, va = np.arange(len(y_all)), np.zeros(0, dtype=np.int64)
    if len(tr) == 0:
        raise TrainError(f"data set of {len(y_all)} states leaves no training state")
    x_tr, y_tr = x_all[tr], y_all[tr]
    x_va, y_va = x_all[va], y_all[va]

    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed)
        model = build_network(ds, cfg)
    weight = None
    if cfg.class_weights:
        counts = torch.bincount(y_tr, minlength=ds.n_actions).double()
        weight = torch.where(
            counts > 0, counts.sum() / (ds.n_actions * counts.clamp(min=1)), 0.0
        ).float()
    loss_fn = nn.CrossEntropyLoss(weight=weight, label_smoothing=cfg.label_smoothing)
    opt = OPTIMIZERS[cfg.optimizer](model.parameters(), lr=cfg.lr)
    schedule = None
    if cfg.lr_schedule == "cosine":
        total_steps = cfg.epochs * math.ceil(len(tr) / cfg.batch_size)
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=total_steps)
    gen = torch.Generator().manual_seed(cfg.seed)

    history: list[dict] = []
    best_key, best_state, best_epoch, since_best = None, None, 0, 0
    stop_reason = "epochs"
    n_tr, bs = len(y_tr), cfg.batch_size
    patience = auto_patience(math.ceil(n_tr / bs)) if cfg.patience == "auto" else cfg.patience
    bar = _progress(progress, cfg.epochs, f"{ds.meta['map']} res{ds.meta['res']} {ds.agent}")
    t0 = time.perf_counter()
    try:
        for epoch in range(1, cfg.epochs + 1):
            # -- one epoch over reshuffled training states ---------------------------------------
            model.train()
            perm = torch.randperm(n_tr, generator=gen)
            xs, ys = x_tr[perm], y_tr[perm]
            loss_sum = torch.zeros((), dtype=torch.float64)
            correct = torch.zeros((), dtype=torch.int64)
            for s in range(0, n_tr, bs):
                xb, yb = xs[s : s + bs], ys[s : s + bs]
                logits = model(xb)
                loss = loss_fn(logits, yb)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                if schedule is not None:
                    schedule.step()
                loss_sum += loss.detach().double() * len(yb)
                correct += (logits.detach().argmax(1) == yb).sum()
            row = {
                "epoch": epoch,
                "train_loss": float(loss_sum) / n_tr,
                "train_acc": int(correct) / n_tr,
            }

            # -- selection metric -----------------------------------------------------------------
            if cfg.fit == "train":
                row["val_loss"], row["val_acc"] = evaluate(model, x_va, y_va, cfg.eval_batch)
                key = (row["val_acc"], -row["val_loss"])
            else:
                row["val_loss"], row["val_acc"] = float("nan"), float("nan")
                full_loss, full_acc = evaluate(model, x_tr, y_tr, cfg.eval_batch)
                row["fit_loss"], row["fit_acc"] = full_loss, full_acc
                key = (full_acc, -full_loss)
            row["seconds"] = time.perf_counter() - t0
            history.append(row)
            if best_key is None or key > best_key:
                best_key, best_epoch, since_best = key, epoch, 0
                best_state = copy.deepcopy(model.state_dict())
            else:
                since_best += 1
            shown = {"loss": f"{row['train_loss']:.4f}", "acc": f"{row['train_acc']:.4f}"}
            shown |= (
                {"val_acc": f"{row['val_acc']:.4f}"}
                if cfg.fit == "train"
                else {"all_acc": f"{row['fit_acc']:.4f}"}
            )
            bar.set_postfix(shown, refresh=False)
            bar.update(1)
            if on_epoch is not None:
                on_epoch(row)
            if cfg.fit == "all" and key[0] >= cfg.target_accuracy:
                stop_reason = "target_accuracy"
                break
            if patience is not None and since_best >= patience:
                stop_reason = "patience"
                break
            if (
                cfg.max_seconds is not None
                and row["seconds"] * (epoch + 1) / epoch > cfg.max_seconds
            ):
                stop_reason = "max_seconds"
                break
    except KeyboardInterrupt:
        if best_state is None:
            raise
        stop_reason = "interrupted"
    bar.close()
    seconds = time.perf_counter() - t0

    model.load_state_dict(best_state)
    model.eval()
    train_loss, train_acc = evaluate(model, x_tr, y_tr, cfg.eval_batch)
    val_loss, val_acc = evaluate(model, x_va, y_va, cfg.eval_batch)
    meta = ds.meta
    thesis = thesis_training(meta, ds.agent)
    summary = {
        "map": meta["map"],
        "map_digest": meta["map_digest"],
        "res": meta["res"],
        "rule": meta["rule"],
        "pursuer_stay": meta["pursuer_stay"],
        "agent": ds.agent,
        "fit": cfg.fit,
        "variant": cfg.label,
        "optimizer": cfg.optimizer,
        "lr": cfg.lr,
        "batch_size": cfg.batch_size,
        "seed": cfg.seed,
        "states": len(y_all),
        "offset_games": int(meta.get("offset_games", 0)),
        "train_states": int(len(tr)),
        "val_states": int(len(va)),
        "parameters": count_parameters(model),
        "patience": patience,
        "epochs_run": len(history),
        "best_epoch": best_epoch,
        "stop_reason": stop_reason,
        "seconds": round(seconds, 3),
        "seconds_per_epoch": round(seconds / max(len(history), 1), 5),
        "threads": torch.get_num_threads(),
        "train_loss": train_loss,
        "train_acc": train_acc,
        "val_loss": val_loss,
        "val_acc": val_acc,
        "thesis": thesis,
        "seconds_to_beat_thesis": _first_beating(history, thesis) if cfg.fit == "train" else None,
        "val_acc_minus_thesis_points": None
        if thesis is None or cfg.fit != "train"
        else round(100 * val_acc - thesis["val_acc"], 3),
    }
    return TrainResult(model, history, summary, cfg)


def thesis_training(meta: Mapping, agent: str) -> dict | None:
    """Thesis Table 4.5 / C.1 row for a data set's game, if it is a thesis game (built-in map
    geometry, ``thesis`` visibility), else None."""
    from pe_game.maps import builtin_map_names, load_map

    row = THESIS_TRAINING.get((meta.get("map"), meta.get("res"), agent))
    if row is None or meta.get("rule") != "thesis" or meta["map"] not in builtin_map_names():
        return None
    return row if load_map(meta["map"]).digest() == meta.get("map_digest") else None


def _first_beating(history: Sequence[Mapping], thesis: Mapping | None) -> float | None:
    """Elapsed seconds at the end of the first epoch whose validation accuracy beat the thesis'."""
    if not thesis:
        return None
    for row in history:
        if 100 * row["val_acc"] > thesis["val_acc"]:
            return round(row["seconds"], 3)
    return None


# -- outputs ---------------------------------------------------------------------------------


def run_dir(out_root: str | Path, map_name: str, res: int) -> Path:
    """``OUT/{map}/res{r}``; the default ``OUT`` is ``runs/smp`` (relative to the working folder)."""
    return Path(out_root) / map_name / f"res{res}"


def checkpoint_path(out_root: str | Path, map_name: str, res: int, agent: str) -> Path:
    """``OUT/{map}/res{r}/{agent}.safetensors``: where the built-in scenarios look for SMPs."""
    return run_dir(out_root, map_name, res) / f"{agent}.safetensors"


def history_csv(history: Sequence[Mapping]) -> str:
    """The per-epoch history as CSV text (columns :data:`HISTORY_FIELDS`, plus fit_* for fit=all)."""
    fields = list(HISTORY_FIELDS) + [
        k for k in ("fit_loss", "fit_acc") if history and k in history[0]
    ]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in history:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def plot_curves(history: Sequence[Mapping], path: Path, title: str) -> Path:
    """Loss (thesis Fig. 4.6) and accuracy (Fig. 4.7) per epoch, training and validation, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [r["epoch"] for r in history]
    fig, (ax_l, ax_a) = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, key, name in ((ax_l, "loss", "loss (cross-entropy)"), (ax_a, "acc", "accuracy")):
        ax.plot(epochs, [r[f"train_{key}"] for r in history], label="train")
        val = [r[f"val_{key}"] for r in history]
        if not all(math.isnan(v) for v in val):
            ax.plot(epochs, val, label="validation")
        if history and f"fit_{key}" in history[0]:
            ax.plot(epochs, [r[f"fit_{key}"] for r in history], label="all states (eval)")
        ax.set_xlabel("epoch")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=120)
    plt.close(fig)
    return path


def checkpoint_metadata(result: TrainResult) -> dict:
    """Metadata stored with an SMP checkpoint (game identity + training summary)."""
    s = result.summary
    keys = ("map", "map_digest", "res", "rule", "pursuer_stay", "agent")
    training = {k: v for k, v in s.items() if k not in keys and k != "thesis"}
    return {k: s[k] for k in keys} | {
        "kind": "smp",
        "training": training,
        "config": result.config.to_dict(),
    }


def write_outputs(result: TrainResult, out_root: str | Path) -> dict[str, Path]:
    """Checkpoint, history CSV, curves PNG and summary JSON under :func:`run_dir`.

    Names: ``{agent}.safetensors`` (the policy the scenarios use: the latest run of either fit),
    ``{agent}.{fit}.csv``, ``{agent}.{fit}.png``, ``{agent}.{fit}.json`` (so a model-selection run
    and the deployment run keep separate metrics). Every file is written atomically.
    """
    s = result.summary
    folder = run_dir(out_root, s["map"], s["res"])
    stem = f"{s['agent']}.{s['fit']}"
    paths = {
        "checkpoint": checkpoint_path(out_root, s["map"], s["res"], s["agent"]),
        "csv": folder / f"{stem}.csv",
        "png": folder / f"{stem}.png",
        "summary": folder / f"{stem}.json",
    }
    folder.mkdir(parents=True, exist_ok=True)
    save_checkpoint(paths["checkpoint"], result.model, checkpoint_metadata(result))
    write_text_atomic(paths["csv"], history_csv(result.history))
    title = f"SMP {s['agent']}: {s['map']} res {s['res']} ({s['variant']}, {s['optimizer']}, fit {s['fit']})"
    plot_curves(result.history, paths["png"], title)
    summary = s | {
        "config": result.config.to_dict(),
        "files": {k: str(v) for k, v in paths.items()},
    }
    write_text_atomic(paths["summary"], json.dumps(summary, indent=2, default=float) + "\n")
    return paths


# -- the ``smp`` policy kind -----------------------------------------------------------------


class SMPPolicy:
    """A trained SMP network as a :class:`pe_game.policies.Policy`: greedy (argmax) actions.

    With ``mask_illegal`` the argmax is taken over the legal actions only (when a row has none,
    over all); without it (default, thesis) an illegal argmax is submitted and the game leaves
    the agent in place.
    """

    def __init__(
        self, model: nn.Module, agent: str, mask_illegal: bool = False, name: str | None = None
    ):
        self.model = model.eval()
        self.agent = agent
        self.mask_illegal = bool(mask_illegal)
        self.name = name or f"SMP-{agent}" + ("-masked" if mask_illegal else "")

    def reset(self, n_games: int, seed: int | None = None) -> None:
        pass

    @torch.no_grad()
    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        logits = self.model(torch.as_tensor(np.asarray(obs, dtype=np.float32)))
        if self.mask_illegal:
            legal = torch.as_tensor(np.asarray(mask) > 0)
            legal = torch.where(legal.any(dim=1, keepdim=True), legal, True)
            logits = logits.masked_fill(~legal, -torch.inf)
        return logits.argmax(dim=1).numpy().astype(np.int64)


def make_smp_policy(params: dict, ctx):
    """Supervised motion policy from a checkpoint: ``checkpoint`` (path), ``mask_illegal`` (bool)."""
    from pe_game.policies import PolicyError

    allowed = {"checkpoint", "mask_illegal", "name"}
    extra = sorted(set(params) - allowed)
    if extra:
        raise PolicyError(
            f"{ctx.source}: policy kind 'smp' has no parameter {extra[0]!r} (allowed: {', '.join(sorted(allowed))})"
        )
    if "checkpoint" not in params or not isinstance(params["checkpoint"], str | os.PathLike):
        raise PolicyError(
            f"{ctx.source}: policy kind 'smp' needs checkpoint = PATH (a .safetensors file)"
        )
    mask = params.get("mask_illegal", False)
    if not isinstance(mask, bool):
        raise PolicyError(f"{ctx.source}: field 'mask_illegal' = {mask!r}: must be true or false")
    path = ctx.resolve(params["checkpoint"])
    expect = {
        "map_digest": ctx.game_map.digest(),
        "res": int(ctx.res),
        "rule": ctx.rule,
        "agent": ctx.agent,
    }
    try:
        if not path.exists():
            raise PolicyError(
                f"{ctx.source}: field 'checkpoint' = {params['checkpoint']!r}: {path} not found; train it with "
                f"'pe-game train smp {ctx.game_map.name} --agent {ctx.agent} --res {ctx.res}'"
            )
        if "pursuer_stay" in read_metadata(path):
            expect["pursuer_stay"] = bool(ctx.pursuer_stay)
        model, _ = load_checkpoint(path, expect=expect)
    except PolicyError:
        raise
    except ValueError as exc:
        raise PolicyError(f"{ctx.source}: {exc}") from None
    return SMPPolicy(model, ctx.agent, mask, params.get("name"))


# -- benchmark -------------------------------------------------------------------------------

#: (map, res) of thesis Table 4.5 / C.1 with validation accuracies (the accuracy targets).
BENCH_SETS = [
    ("env1", 1),
    ("env1", 2),
    ("env2", 1),
    ("env2", 2),
    ("env2", 3),
    ("env3", 1),
    ("env4", 1),
    ("env4", 2),
]
#: The largest data sets (time target: under 10 minutes per network).
BENCH_LARGEST = [("env3", 2)]
#: Time budget per network in the benchmark (issue 5 targets): 2 minutes at res 1, else 10.
BENCH_BUDGET_S = {1: 120.0, 2: 600.0, 3: 600.0}


def bench_one(map_name: str, res: int, agent: str, cfg: TrainConfig) -> dict:
    """Train one network with ``cfg`` and return a benchmark row."""
    from learners.datasets import build_dataset
    from pe_game.solver import solve

    check_agent(agent)
    result = train_smp(build_dataset(solve(map_name, res), agent), cfg)
    s = result.summary
    thesis = s["thesis"] or {}
    return {
        "map": map_name,
        "res": res,
        "agent": agent,
        "variant": s["variant"],
        "optimizer": s["optimizer"],
        "batch": s["batch_size"],
        "train_states": s["train_states"],
        "epochs": s["epochs_run"],
        "best_epoch": s["best_epoch"],
        "stop": s["stop_reason"],
        "seconds": s["seconds"],
        "seconds_to_beat_thesis": s["seconds_to_beat_thesis"],
        "train_acc": round(100 * s["train_acc"], 2),
        "val_acc": round(100 * s["val_acc"], 2),
        "thesis_epochs": thesis.get("epochs"),
        "thesis_seconds": thesis.get("seconds"),
        "thesis_val_acc": thesis.get("val_acc"),
        "val_minus_thesis": s["val_acc_minus_thesis_points"],
    }


def bench(args) -> dict:
    """``pe-game bench smp``: the thesis set-up (Adam, lr 1e-3, batch 256, early stopping with
    patience "auto", at most 1000 epochs) on every (map, res) of thesis Table 4.5 / C.1 and on the
    largest set, each network within the issue's time budget (:data:`BENCH_BUDGET_S`); rows of
    epochs, seconds, seconds until the thesis' validation accuracy was beaten, accuracies beside
    the thesis'. ``--quick``: env1 res 1, 20 epochs (a smoke test, not a result). Uses torch's
    thread setting (set ``OMP_NUM_THREADS`` / ``torch.set_num_threads`` before)."""
    import platform

    quick = bool(getattr(args, "quick", False))
    sets = [("env1", 1)] if quick else BENCH_SETS + BENCH_LARGEST
    rows = []
    for m, r in sets:
        cfg = (
            TrainConfig(epochs=20, patience=None)
            if quick
            else TrainConfig(max_seconds=BENCH_BUDGET_S[r])
        )
        for agent in ("evader", "pursuer"):
            row = bench_one(m, r, agent, cfg)
            rows.append(row)
            print(
                f"bench smp: {m} res {r} {agent}: val {row['val_acc']:.2f}% (thesis {row['thesis_val_acc']}), "
                f"{row['epochs']} epochs, {row['seconds']:.1f} s",
                file=sys.stderr,
                flush=True,
            )
    return {
        "benchmark": "smp",
        "quick": quick,
        "config": TrainConfig().to_dict(),
        "budget_seconds": {f"res{k}": v for k, v in BENCH_BUDGET_S.items()},
        "torch_threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "rows": rows,
    }
