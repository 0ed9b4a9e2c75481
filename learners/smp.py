"""Supervised motion policies (SMPs, thesis chapter 4): training and its outputs.

Training (thesis section 4.3, defaults = the thesis): the thesis network
``4 -> 256 x 4 (ReLU) -> 4 | 5`` on a DMP data set (:mod:`learners.datasets`), cross-entropy,
Adam, learning rate ``1e-3``, batch 256 (the last, smaller batch of an epoch included), a seeded
random 80/20 split (``ceil(0.2 N)`` validation states, which reproduces every train/validation
count of thesis Tables 4.4 / C.1). Every epoch reshuffles the training states.

Stopping and model selection:

* ``fit="train"`` (default): train on the 80 %, evaluate on the 20 % after every epoch; run
  ``epochs`` epochs at most, stop early after ``patience`` epochs without a better validation
  accuracy (default ``"auto"``: :func:`auto_patience`), and keep the weights of the best epoch
  (validation accuracy, ties to the lower validation loss). The thesis trained "until the
  accuracy settles"; this is that rule, explicit.
* ``fit="all"`` (deployment, after the set-up was chosen with ``train``): train on every state,
  measure the exact accuracy on all of them after every epoch, stop as soon as it reaches
  ``target_accuracy`` (default 1.0: every DMP decision reproduced) or after ``patience`` epochs
  without improvement, keep the best epoch's weights (all-state accuracy, ties to the lower loss).

Per epoch the history records the mean training loss and accuracy over the epoch's batches (as
Keras reports them, the thesis' Figs. 4.6 / 4.7) and the validation loss and accuracy (``fit_*``:
the all-state ones for ``fit="all"``); the summary also gives the exact training accuracy of the
kept weights. Beyond the thesis, ``lr_schedule="cosine"`` anneals the learning rate to 0 over the
epoch budget (the deployment SMPs use it).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from learners.datasets import Dataset
from learners.nets import (
    VARIANT_DEFAULTS,
    ThesisMLP,
    count_parameters,
    greedy_actions,
    save_checkpoint,
)
from learners.runs import (
    RunDirError,
    StopFlag,
    bad_state,
    identity_diff,
    load_module,
    load_optimizer,
    module_tensors,
    optimizer_state,
    read_state_file,
    smp_checkpoint,
    state_rows,
    state_value,
    write_csv,
    write_state_file,
)
from pe_game.atomic import write_text_atomic

#: Optimizers offered (thesis Table 4.5 / C.1 used all three), by name.
OPTIMIZERS: dict[str, Callable[..., torch.optim.Optimizer]] = {
    "adam": torch.optim.Adam,
    "adamw": torch.optim.AdamW,
    "adamax": torch.optim.Adamax,
}
FITS = ("train", "all")
LR_SCHEDULES = ("constant", "cosine")
HISTORY_FIELDS = ["epoch", "train_loss", "train_acc", "val_loss", "val_acc", "seconds"]


class TrainError(ValueError):
    """A training option is invalid; the message names the option and the value."""


@dataclass(frozen=True)
class TrainConfig:
    """Options of one SMP training run; every default is the thesis' (section 4.3).

    Attributes:
        epochs: most epochs to run (>= 1).
        patience: stop after this many epochs without a better selection metric; none = never;
            "auto" = 100 epochs or 25000 gradient steps, whichever is shorter, at least 10 epochs.
        optimizer: adam, adamw or adamax.
        lr: learning rate.
        batch_size: states per gradient step.
        val_fraction: share of states held out for validation (fit train), ceil-rounded.
        fit: train (80/20 split, keep the best validation epoch) or all (every state, until every
            DMP decision is reproduced: deployment).
        target_accuracy: fit all stops when the accuracy on all states reaches it.
        seed: seeds the split, the initial weights and the shuffling.
        lr_schedule: constant (thesis) or cosine (annealed to 0 over the epoch budget, per step).
        max_seconds: wall-clock budget; training stops after the epoch at which the next epoch
            would be expected to overrun it (none = no budget; results then depend on the machine).
        eval_batch: rows per forward pass when evaluating (a memory bound only).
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
    lr_schedule: str = "constant"
    max_seconds: float | None = None
    eval_batch: int = 1 << 16

    def validated(self) -> TrainConfig:
        """The config itself, after checking every option (raises :class:`TrainError`)."""
        for name, least in (("epochs", 1), ("batch_size", 1), ("eval_batch", 1), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise TrainError(f"{name} {value!r}: must be an integer >= {least}")
        if self.patience not in (None, "auto") and (
            isinstance(self.patience, bool) or not isinstance(self.patience, int) or self.patience < 1
        ):
            raise TrainError(f"patience {self.patience!r}: must be an integer >= 1, 'auto' or none")
        for name, allowed in (("optimizer", OPTIMIZERS), ("fit", FITS), ("lr_schedule", LR_SCHEDULES)):
            if getattr(self, name) not in allowed:
                raise TrainError(f"{name} {getattr(self, name)!r}: must be one of {', '.join(allowed)}")
        if not (_is_number(self.lr) and math.isfinite(self.lr) and self.lr > 0):
            raise TrainError(f"lr {self.lr!r}: must be a positive number")
        if not (_is_number(self.val_fraction) and 0 < self.val_fraction < 1):
            raise TrainError(f"val_fraction {self.val_fraction!r}: must be in (0, 1)")
        if not (_is_number(self.target_accuracy) and 0 < self.target_accuracy <= 1):
            raise TrainError(f"target_accuracy {self.target_accuracy!r}: must be in (0, 1]")
        if self.max_seconds is not None and not (_is_number(self.max_seconds) and self.max_seconds > 0):
            raise TrainError(f"max_seconds {self.max_seconds!r}: must be a positive number (or none)")
        return self

    @property
    def label(self) -> str:
        """``thesis``, or ``cosine`` for the annealed learning rate."""
        return "cosine" if self.lr_schedule == "cosine" else "thesis"

    def to_dict(self) -> dict:
        return asdict(self)


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


#: ``patience="auto"``: at most this many epochs, at most this many gradient steps, at least
#: this many epochs without improvement before stopping.
AUTO_PATIENCE = (100, 25_000, 10)


def auto_patience(steps_per_epoch: int) -> int:
    """Epochs of patience for ``patience="auto"`` (see :data:`AUTO_PATIENCE`)."""
    most, steps, least = AUTO_PATIENCE
    return max(least, min(most, math.ceil(steps / max(1, steps_per_epoch))))


def split_indices(n: int, val_fraction: float = 0.2, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Seeded random split of ``range(n)``: ``(train, val)`` index arrays, ``ceil(f n)`` in val."""
    n_val = math.ceil(val_fraction * n)
    perm = np.random.default_rng(seed).permutation(n)
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def build_network(ds: Dataset) -> ThesisMLP:
    """A fresh thesis network for a data set's agent and map extent (torch's global RNG)."""
    return ThesisMLP(ds.n_actions, extent=ds.meta["extent"], in_features=ds.features.shape[1])


@torch.no_grad()
def evaluate(model: nn.Module, x: torch.Tensor, y: torch.Tensor, batch: int = 1 << 16) -> tuple[float, float]:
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


@dataclass
class TrainResult:
    """Outcome of :func:`train_smp`: the kept model (eval mode), per-epoch history, summary."""

    model: ThesisMLP
    history: list[dict]
    summary: dict
    config: TrainConfig = field(repr=False, default_factory=TrainConfig)


@dataclass
class TrainSplit:
    """The training and validation states of a run (validation empty for ``fit="all"``)."""

    train: np.ndarray
    val: np.ndarray
    x_train: torch.Tensor
    y_train: torch.Tensor
    x_val: torch.Tensor
    y_val: torch.Tensor


def split_dataset(ds: Dataset, cfg: TrainConfig) -> TrainSplit:
    """The seeded 80/20 split (``fit="train"``) or every state for training (``fit="all"``)."""
    x_all = torch.from_numpy(np.ascontiguousarray(ds.features, dtype=np.float32))
    y_all = torch.from_numpy(np.ascontiguousarray(ds.labels, dtype=np.int64))
    if cfg.fit == "train":
        tr, va = split_indices(len(y_all), cfg.val_fraction, cfg.seed)
    else:
        tr, va = np.arange(len(y_all)), np.zeros(0, dtype=np.int64)
    if len(tr) == 0:
        raise TrainError(f"data set of {len(y_all)} states leaves no training state")
    return TrainSplit(tr, va, x_all[tr], y_all[tr], x_all[va], y_all[va])


def train_epoch(model, opt, schedule, x: torch.Tensor, y: torch.Tensor, batch_size: int, gen) -> dict:
    """One epoch over the reshuffled training states; the batches' mean loss and accuracy."""
    model.train()
    n = len(y)
    perm = torch.randperm(n, generator=gen)
    xs, ys = x[perm], y[perm]
    loss_sum = torch.zeros((), dtype=torch.float64)
    correct = torch.zeros((), dtype=torch.int64)
    for s in range(0, n, batch_size):
        xb, yb = xs[s : s + batch_size], ys[s : s + batch_size]
        logits = model(xb)
        loss = nn.functional.cross_entropy(logits, yb)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if schedule is not None:
            schedule.step()
        loss_sum += loss.detach().double() * len(yb)
        correct += (logits.detach().argmax(1) == yb).sum()
    return {"train_loss": float(loss_sum) / n, "train_acc": int(correct) / n}


def score_epoch(model, data: TrainSplit, cfg: TrainConfig, row: dict) -> tuple[float, float]:
    """Add the epoch's validation (or all-state) metrics to ``row``; the selection key
    ``(accuracy, -loss)``: validation for ``fit="train"``, every state for ``fit="all"``."""
    if cfg.fit == "train":
        row["val_loss"], row["val_acc"] = evaluate(model, data.x_val, data.y_val, cfg.eval_batch)
        return row["val_acc"], -row["val_loss"]
    row["val_loss"], row["val_acc"] = float("nan"), float("nan")
    row["fit_loss"], row["fit_acc"] = evaluate(model, data.x_train, data.y_train, cfg.eval_batch)
    return row["fit_acc"], -row["fit_loss"]


@dataclass
class _Best:
    """The best epoch so far: its selection key, weights and number; epochs since it."""

    key: tuple[float, float] | None = None
    state: dict | None = None
    epoch: int = 0
    since: int = 0

    def update(self, key: tuple[float, float], epoch: int, model: nn.Module) -> None:
        if self.key is None or key > self.key:
            self.key, self.epoch, self.since = key, epoch, 0
            self.state = copy.deepcopy(model.state_dict())
        else:
            self.since += 1


def diverged(epoch: int, best: _Best) -> str:
    """``"diverged"`` when epoch ``epoch``'s training loss is NaN or infinite: training stops and
    keeps the best earlier epoch; :class:`TrainError` when there is none."""
    if best.state is None:
        raise TrainError(f"epoch {epoch}: the training loss became NaN or infinite before any epoch was kept; lower lr")
    return "diverged"


def stop_reason(cfg: TrainConfig, best: _Best, key: tuple, patience: int | None, row: dict) -> str | None:
    """Why training stops after this epoch (``target_accuracy``, ``patience``, ``max_seconds``),
    or None to go on."""
    if cfg.fit == "all" and key[0] >= cfg.target_accuracy:
        return "target_accuracy"
    if patience is not None and best.since >= patience:
        return "patience"
    if cfg.max_seconds is not None and row["seconds"] * (row["epoch"] + 1) / row["epoch"] > cfg.max_seconds:
        return "max_seconds"
    return None


def _progress(enabled: bool, total: int, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, unit="epoch", leave=False, dynamic_ncols=True)


def _show(bar, row: dict, fit: str) -> None:
    shown = {"loss": f"{row['train_loss']:.4f}", "acc": f"{row['train_acc']:.4f}"}
    shown |= {"val_acc": f"{row['val_acc']:.4f}"} if fit == "train" else {"all_acc": f"{row['fit_acc']:.4f}"}
    bar.set_postfix(shown, refresh=False)
    bar.update(1)


@dataclass
class _Loop:
    """What changes from epoch to epoch: everything a resumed run needs to continue exactly."""

    model: ThesisMLP
    opt: torch.optim.Optimizer
    schedule: torch.optim.lr_scheduler.LRScheduler | None
    gen: torch.Generator
    history: list[dict] = field(default_factory=list)
    best: _Best = field(default_factory=_Best)
    elapsed: float = 0.0

    def snapshot(self, identity: Mapping) -> tuple[dict[str, torch.Tensor], dict]:
        tensors = module_tensors("model", self.model) | {"rng": self.gen.get_state()}
        opt_tensors, groups = optimizer_state("opt", self.opt)
        tensors |= opt_tensors
        if self.best.state is not None:
            tensors |= {f"best/{k}": v for k, v in self.best.state.items()}
        state = {
            "identity": dict(identity), "optimizer": groups, "history": self.history, "elapsed": self.elapsed,
            "schedule": None if self.schedule is None else self.schedule.state_dict(),
            "best": {"key": list(self.best.key or ()), "epoch": self.best.epoch, "since": self.best.since},
        }
        return tensors, state

    def restore(self, path: Path, tensors: Mapping[str, torch.Tensor], state: Mapping, identity: Mapping, cfg) -> None:
        diffs = identity_diff(dict(identity), state_value(path, state, "identity", dict))
        if diffs:
            raise RunDirError(f"{path}: the saved run differs (in: {'; '.join(diffs[:4])}); "
                              "resume with its settings, or pass --overwrite to start again")
        load_module(self.model, "model", tensors, path)
        load_optimizer(self.opt, "opt", tensors, state_value(path, state, "optimizer", dict), path)
        if "rng" not in tensors:
            raise bad_state(path, "tensor 'rng' is missing")
        try:
            self.gen.set_state(tensors["rng"])
            if self.schedule is not None:
                self.schedule.load_state_dict(state_value(path, state, "schedule", dict))
        except (RuntimeError, TypeError, ValueError, KeyError) as exc:
            raise bad_state(path, f"random or schedule state unusable ({str(exc)[:80]})") from None
        self.history = state_rows(path, state, "history", HISTORY_FIELDS)
        if len(self.history) >= cfg.epochs:
            raise bad_state(path, f"field 'history' holds {len(self.history)} epochs, the budget is {cfg.epochs}")
        self.elapsed = state_value(path, state, "elapsed", float, low=0)
        best = state_value(path, state, "best", dict)
        self.best.epoch = state_value(path, best, "epoch", int, 0, len(self.history), within="best.")
        self.best.since = state_value(path, best, "since", int, 0, len(self.history), within="best.")
        key = state_value(path, best, "key", list, within="best.")
        if self.best.epoch:
            if len(key) != 2 or not all(isinstance(k, float | int) and math.isfinite(k) for k in key):
                raise bad_state(path, "field 'best.key' is not two finite numbers")
            shadow = copy.deepcopy(self.model)
            load_module(shadow, "best", tensors, path)
            self.best.key, self.best.state = tuple(key), copy.deepcopy(shadow.state_dict())


@dataclass(frozen=True)
class Saving:
    """Where and how often :func:`train_smp` saves its state so that a killed run can resume.

    The state is written atomically every ``every_s`` seconds (after the epoch that passes it)
    and on Ctrl-C; with ``resume`` the run continues from ``path`` exactly (same weights, same
    history, same shuffles as an uninterrupted run). Removing the file once the outputs are
    written is the caller's task.
    """

    path: Path
    resume: bool = False
    every_s: float = 30.0


def data_identity(ds: Dataset, cfg: TrainConfig) -> dict:
    """What a saved SMP state belongs to: the options and the digest of the data set's rows."""
    h = hashlib.sha256()
    for array in (ds.features, ds.labels):
        h.update(np.ascontiguousarray(array).tobytes())
    return {"agent": ds.agent, "config": cfg.to_dict(), "data_sha256": h.hexdigest()}


def _start(ds: Dataset, cfg: TrainConfig, data: TrainSplit, saving: Saving | None) -> _Loop:
    """A fresh loop (seeded network, optimiser, schedule, shuffle generator), or the saved one."""
    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed)
        model = build_network(ds)
    opt = OPTIMIZERS[cfg.optimizer](model.parameters(), lr=cfg.lr)
    steps_per_epoch = math.ceil(len(data.train) / cfg.batch_size)
    schedule = None
    if cfg.lr_schedule == "cosine":
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs * steps_per_epoch)
    loop = _Loop(model, opt, schedule, torch.Generator().manual_seed(cfg.seed))
    if saving is not None and saving.resume:
        tensors, state = read_state_file(saving.path)
        loop.restore(saving.path, tensors, state, data_identity(ds, cfg), cfg)
    return loop


def train_smp(
    ds: Dataset,
    cfg: TrainConfig | None = None,
    progress: bool = False,
    on_epoch: Callable[[dict], None] | None = None,
    saving: Saving | None = None,
) -> TrainResult:
    """Train one SMP network on a data set (see the module docstring for the rules).

    ``on_epoch(row)`` is called with each epoch's history row. A first Ctrl-C stops training after
    the current epoch and returns the best weights so far (``stop_reason = "interrupted"``); a
    second one aborts. With ``saving`` the state is saved as :class:`Saving` says.
    Raises :class:`TrainError` on invalid options, :class:`~learners.runs.RunDirError` on a saved
    state that does not fit. Uses torch's current thread setting.
    """
    cfg = (cfg or TrainConfig()).validated()
    data = split_dataset(ds, cfg)
    loop = _start(ds, cfg, data, saving)
    identity = data_identity(ds, cfg)
    patience = auto_patience(math.ceil(len(data.train) / cfg.batch_size)) if cfg.patience == "auto" else cfg.patience
    reason = "epochs"
    bar = _progress(progress, cfg.epochs, f"{ds.meta['map']} res{ds.meta['res']} {ds.agent}")
    bar.update(len(loop.history))
    t0, last_save = time.perf_counter() - loop.elapsed, time.perf_counter()
    with StopFlag("epoch") as interrupt:
        for epoch in range(len(loop.history) + 1, cfg.epochs + 1):
            row = {"epoch": epoch} | train_epoch(
                loop.model, loop.opt, loop.schedule, data.x_train, data.y_train, cfg.batch_size, loop.gen
            )
            if not math.isfinite(row["train_loss"]):
                reason = diverged(epoch, loop.best)
                break
            key = score_epoch(loop.model, data, cfg, row)
            row["seconds"] = loop.elapsed = time.perf_counter() - t0
            loop.history.append(row)
            loop.best.update(key, epoch, loop.model)
            _show(bar, row, cfg.fit)
            if on_epoch is not None:
                on_epoch(row)
            stop = "interrupted" if interrupt.stop else stop_reason(cfg, loop.best, key, patience, row)
            if saving is not None and (stop == "interrupted" or time.perf_counter() - last_save >= saving.every_s):
                write_state_file(saving.path, *loop.snapshot(identity))
                last_save = time.perf_counter()
            if stop is not None:
                reason = stop
                break
    bar.close()

    model = loop.model
    model.load_state_dict(loop.best.state)
    model.eval()
    run = {"patience": patience, "best_epoch": loop.best.epoch, "stop_reason": reason, "seconds": loop.elapsed}
    return TrainResult(model, loop.history, summarize(ds, cfg, data, model, loop.history, run), cfg)


def summarize(ds: Dataset, cfg: TrainConfig, data: TrainSplit, model: nn.Module, history: list[dict], run: dict) -> dict:
    """The summary of a finished run: the game, the options, how it stopped, the kept weights'
    accuracies and the thesis' row (Table 4.5 / C.1) for a thesis game."""
    train_loss, train_acc = evaluate(model, data.x_train, data.y_train, cfg.eval_batch)
    val_loss, val_acc = evaluate(model, data.x_val, data.y_val, cfg.eval_batch)
    meta = ds.meta
    thesis = thesis_training(meta, ds.agent)
    seconds = run["seconds"]
    return {
        **{k: meta[k] for k in ("map", "map_digest", "res", "rule", "pursuer_stay")},
        **{k: meta[k] for k in (*VARIANT_DEFAULTS, "player") if k in meta},
        "agent": ds.agent,
        "fit": cfg.fit,
        "variant": cfg.label,
        "optimizer": cfg.optimizer,
        "lr": cfg.lr,
        "batch_size": cfg.batch_size,
        "seed": cfg.seed,
        "states": len(ds.labels),
        "offset_games": int(meta.get("offset_games", 0)),
        "train_states": int(len(data.train)),
        "val_states": int(len(data.val)),
        "parameters": count_parameters(model),
        "patience": run["patience"],
        "epochs_run": len(history),
        "best_epoch": run["best_epoch"],
        "stop_reason": run["stop_reason"],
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


def thesis_training(meta: Mapping, agent: str) -> dict | None:
    """Thesis Table 4.5 / C.1 row for a data set's game, if it is a thesis game (built-in map
    geometry, ``thesis`` visibility), else None."""
    from pe_game import thesis
    from pe_game.maps import builtin_map_names, load_map

    row = thesis.smp_training().get((meta.get("map"), meta.get("res"), agent))
    variant = any(k in meta for k in VARIANT_DEFAULTS)
    if row is None or variant or meta.get("rule") != "thesis" or meta["map"] not in builtin_map_names():
        return None
    return dict(row) if load_map(meta["map"]).digest() == meta.get("map_digest") else None


def _first_beating(history: Sequence[Mapping], thesis: Mapping | None) -> float | None:
    """Elapsed seconds at the end of the first epoch whose validation accuracy beat the thesis'."""
    if not thesis:
        return None
    for row in history:
        if 100 * row["val_acc"] > thesis["val_acc"]:
            return round(row["seconds"], 3)
    return None


# -- outputs ---------------------------------------------------------------------------------


def write_history(history: Sequence[Mapping], path: Path) -> Path:
    """The per-epoch history as CSV (columns :data:`HISTORY_FIELDS`, plus fit_* for fit=all;
    floats to 6 significant digits), written atomically."""
    fields = list(HISTORY_FIELDS) + [k for k in ("fit_loss", "fit_acc") if history and k in history[0]]
    write_csv(path, [{k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()} for r in history], fields)
    return path


def plot_curves(history: Sequence[Mapping], path: Path, title: str) -> Path:
    """Loss (thesis Fig. 4.6) and accuracy (Fig. 4.7) per epoch, training and validation, as PNG."""
    from pe_game.analysis.plots import pyplot, save_figure

    epochs = [r["epoch"] for r in history]
    fig, (ax_l, ax_a) = pyplot().subplots(1, 2, figsize=(10, 3.8))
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
    return save_figure(fig, path, dpi=120)


def checkpoint_metadata(result: TrainResult) -> dict:
    """Metadata stored with an SMP checkpoint (game identity + training summary)."""
    s = result.summary
    keys = ("map", "map_digest", "res", "rule", "pursuer_stay", "agent") + tuple(
        k for k in (*VARIANT_DEFAULTS, "player") if k in s
    )
    training = {k: v for k, v in s.items() if k not in keys and k != "thesis"}
    return {k: s[k] for k in keys} | {"kind": "smp", "training": training, "config": result.config.to_dict()}


def variant_checkpoint(game: Mapping, out_root: str | Path) -> Path:
    """:func:`learners.runs.smp_checkpoint` of a game's identity fields; a variant's folder
    carries :meth:`pe_game.rules.Rules.suffix` (``res1-m8``), the default game's is unchanged."""
    path = smp_checkpoint(game["map"], game["res"], game.get("player", game["agent"]), out_root)
    letters = {"moves": "m", "range": "R", "slip": "s", "pursuers": "p"}
    suffix = "".join(f"-{letters[k]}{game[k]}" for k in letters if k in game)
    return path.parent.with_name(path.parent.name + suffix) / path.name if suffix else path


def write_outputs(result: TrainResult, out_root: str | Path) -> dict[str, Path]:
    """Checkpoint, history CSV, curves PNG and summary JSON in the folder of :func:`learners.runs.smp_checkpoint`.

    Names: ``{agent}.safetensors`` (the policy the scenarios use: the latest run of either fit),
    ``{agent}.{fit}.csv``, ``{agent}.{fit}.png``, ``{agent}.{fit}.json`` (so a model-selection run
    and the deployment run keep separate metrics). Every file is written atomically.
    """
    s = result.summary
    checkpoint = variant_checkpoint(s, out_root)
    folder, stem = checkpoint.parent, f"{s.get('player', s['agent'])}.{s['fit']}"
    paths = {
        "checkpoint": checkpoint,
        "csv": folder / f"{stem}.csv",
        "png": folder / f"{stem}.png",
        "summary": folder / f"{stem}.json",
    }
    folder.mkdir(parents=True, exist_ok=True)
    save_checkpoint(paths["checkpoint"], result.model, checkpoint_metadata(result))
    write_history(result.history, paths["csv"])
    title = f"SMP {s['agent']}: {s['map']} res {s['res']} ({s['variant']}, {s['optimizer']}, fit {s['fit']})"
    plot_curves(result.history, paths["png"], title)
    summary = s | {"config": result.config.to_dict(), "files": {k: str(v) for k, v in paths.items()}}
    write_text_atomic(paths["summary"], json.dumps(summary, indent=2, default=float) + "\n")
    return paths


class TwoPursuerSMPs:
    """The two-pursuer game's SMPs as the players of
    :class:`~pe_game.envs.two_pursuers.TwoPursuerEnv`: one network per player (``evader``,
    ``pursuer_0``, ``pursuer_1``, each with the env's six-number observation as input), acting
    greedily (:func:`~learners.nets.greedy_actions`; over all outputs as the thesis' SMPs act,
    or over the legal moves with ``masked``). In the pursuer phase both pursuer networks act on
    the same observation: together they give the joint reply."""

    def __init__(self, nets: Mapping[str, nn.Module], masked: bool = False):
        from learners.datasets import TWO_PLAYERS

        missing = [p for p in TWO_PLAYERS if p not in nets]
        if missing:
            raise TrainError(f"two-pursuer SMPs: no network for {missing[0]!r}")
        self.nets = {p: nets[p].eval() for p in TWO_PLAYERS}
        self.masked = bool(masked)

    @classmethod
    def load(cls, folder: str | Path, expect: Mapping | None = None, masked: bool = False) -> TwoPursuerSMPs:
        """The three checkpoints ``{player}.safetensors`` of ``pe-game train smp --pursuers 2``
        in ``folder``; each must be a two-pursuer SMP of its player (and match ``expect``)."""
        from learners.datasets import TWO_PLAYERS
        from learners.nets import CheckpointError, load_checkpoint

        nets = {}
        for player in TWO_PLAYERS:
            path = Path(folder) / f"{player}.safetensors"
            net, meta = load_checkpoint(path, expect)
            if meta.get("pursuers") != 2 or meta.get("player") != player:
                raise CheckpointError(f"{path}: field 'player' = {meta.get('player')!r}: not the two-pursuer "
                                      f"game's {player} (pursuers = {meta.get('pursuers', 1)})")
            nets[player] = net
        return cls(nets, masked)

    def act(self, player: str, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """``(N,)`` int64 actions of ``player`` for ``(N, 6)`` observations and ``(N, A)`` masks."""
        return greedy_actions(self.nets[player], obs, mask, self.masked)

    def actions(self, observations: Mapping, phase: int) -> dict[str, int]:
        """The movers' actions for one :class:`TwoPursuerEnv` step (its observation dict and
        ``infos[agent]["phase"]``: 0 the evader moves, 1 the pursuers)."""
        movers = ("evader",) if phase == 0 else ("pursuer_0", "pursuer_1")
        return {
            p: int(self.act(p, observations[p]["observation"][None], observations[p]["action_mask"][None])[0])
            for p in movers
        }

