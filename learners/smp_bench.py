"""``pe-game bench smp``: SMP training time and accuracy beside thesis Table 4.5 / C.1.

The thesis set-up (Adam, lr 1e-3, batch 256, early stopping with patience "auto", at most 1000
epochs) trains both networks of every (map, res) for which the thesis reports a training row, and
of the largest thesis data set; each network gets a wall-clock budget (:data:`BUDGET_S`). The rows
give epochs, seconds, seconds until the thesis' validation accuracy was beaten, and accuracies
beside the thesis'.
"""

from __future__ import annotations

import os
import platform
import sys

import torch

from learners.smp import TrainConfig, train_smp

#: Wall-clock budget per network (seconds) by resolution: 2 minutes at res 1, else 10.
BUDGET_S = {1: 120.0, 2: 600.0, 3: 600.0}


def bench_sets() -> list[tuple[str, int]]:
    """The (map, res) with a thesis training row, in the table's order, then the largest thesis
    data set (by evader + pursuer states) when it has no row."""
    from pe_game import thesis

    sets = list(dict.fromkeys((m, r) for m, r, _ in thesis.smp_training()))
    sizes = thesis.dataset_sizes()
    largest = max(sizes, key=lambda k: sum(sizes[k]))
    return sets + ([largest] if largest not in sets else [])


def bench_one(map_name: str, res: int, agent: str, cfg: TrainConfig) -> dict:
    """Train one network with ``cfg`` and return a benchmark row."""
    from learners.datasets import build_dataset, check_agent
    from pe_game.solver import solve

    check_agent(agent)
    s = train_smp(build_dataset(solve(map_name, res), agent), cfg).summary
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
    """The benchmark (module docstring). ``--quick``: env1 res 1, 20 epochs (a smoke test, not a
    result). Uses torch's thread setting (set ``OMP_NUM_THREADS`` / ``torch.set_num_threads``)."""
    quick = bool(getattr(args, "quick", False))
    rows = []
    for m, r in [("env1", 1)] if quick else bench_sets():
        cfg = TrainConfig(epochs=20, patience=None) if quick else TrainConfig(max_seconds=BUDGET_S[r])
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
        "budget_seconds": {f"res{k}": v for k, v in BUDGET_S.items()},
        "torch_threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "rows": rows,
    }
