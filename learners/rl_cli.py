"""``pe-game train rl TASK --algo rmp|irmp|mrmp``: thesis Algorithms 3, 4, 5 from the command line.

Defaults are the thesis' (Tables 5.1 / 5.5, taken from the task file ``scenarios/rl/TASK.toml``);
every hyperparameter can be overridden. A run writes into ``--out`` (default
``runs/rl/TASK/LABEL-sSEED``): ``run.json`` (identity), ``train.csv`` (one row per update: batch
mean reward, its 10-update moving average, test reward, ...), ``curve.png`` (thesis Figs.
5.3-5.13), ``best.safetensors`` (best test weights + metadata, written atomically whenever the
test reward improves), ``resume.pt`` and ``summary.json`` (training time, best reward).
Ctrl-C stops after the current update and saves; ``--resume`` continues from there.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from learners.reinforce import (
    ALGORITHMS,
    BEST_VARIANT,
    VARIANTS,
    Settings,
    default_smp_path,
    train,
)
from learners.rl_config import POSITION_KINDS, STATE_KINDS, load_rl_config, validate_task


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "task", metavar="MAP", help="RL task: env1, env3 (scenarios/rl/*.toml) or a task .toml path"
    )
    parser.add_argument(
        "--algo",
        required=True,
        choices=sorted(ALGORITHMS),
        help="rmp = Alg. 3, irmp = Alg. 4, mrmp = Alg. 5",
    )
    parser.add_argument(
        "--states",
        default="generalized",
        choices=STATE_KINDS,
        help="training start states: fixed s0, the hand-picked set, or the generalized random set (default)",
    )
    parser.add_argument(
        "--episodes", type=int, help="total training episodes T (thesis: 12000 env1, 8000 env3)"
    )
    parser.add_argument(
        "--batch-size", type=int, help="episodes per update (thesis: 12 env1, 64 env3)"
    )
    parser.add_argument(
        "--alpha",
        "--lr",
        dest="alpha",
        type=float,
        help="learning rate (thesis: 5e-4 env1, 3e-3 env3)",
    )
    parser.add_argument("--gamma", type=float, help="discount (thesis: 0.99)")
    parser.add_argument("--eps-max", type=float, help="initial epsilon (thesis: 1)")
    parser.add_argument("--eps-min", type=float, help="final epsilon (thesis: 0.1)")
    parser.add_argument(
        "--decay", type=float, help="epsilon decay rate lambda per episode (thesis: 0.001)"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of weights, sampling and exploration (default 0)"
    )
    parser.add_argument(
        "--variant",
        default="",
        help=f"comma-separated variants beyond the thesis: {', '.join(VARIANTS)}",
    )
    parser.add_argument(
        "--iw-clip",
        type=float,
        default=1.0,
        help="truncation of the importance ratio (variant iw; default 1)",
    )
    parser.add_argument(
        "--entropy-coef",
        type=float,
        default=0.01,
        help="entropy bonus weight (variant entropy; default 0.01)",
    )
    parser.add_argument(
        "--ppo-epochs", type=int, default=4, help="variant ppo: passes over each batch (default 4)"
    )
    parser.add_argument(
        "--ppo-minibatches",
        type=int,
        default=4,
        help="variant ppo: minibatches per pass (default 4)",
    )
    parser.add_argument(
        "--gae-lambda", type=float, default=0.95, help="variant ppo: GAE lambda (default 0.95)"
    )
    parser.add_argument(
        "--clip-epsilon", type=float, default=0.2, help="variant ppo: ratio clip (default 0.2)"
    )
    parser.add_argument(
        "--select-states",
        type=int,
        default=0,
        help="beyond the thesis: extra random states (not the evaluation ones) that join the test states "
        "selecting the best weights (default 0)",
    )
    parser.add_argument(
        "--select-positions",
        default="cells",
        choices=("cells", "continuous"),
        help="pursuer positions of the --select-states (default cells)",
    )
    parser.add_argument(
        "--master",
        default="smp",
        choices=("smp", "dmp"),
        help="Algorithm 5's master: the SMP pursuer (thesis) or the exact DMP pursuer (variant)",
    )
    parser.add_argument(
        "--smp",
        type=Path,
        help="SMP pursuer checkpoint (default runs/smp/MAP/resR/pursuer.safetensors)",
    )
    parser.add_argument(
        "--sampling",
        default="without",
        choices=("without", "with"),
        help="draw each batch's start states without (thesis) or with replacement",
    )
    parser.add_argument(
        "--train-states",
        type=int,
        help="size of the generalized training set (thesis: 160 env1, 500 env3)",
    )
    parser.add_argument(
        "--positions",
        choices=POSITION_KINDS,
        help="generalized pursuer starts: continuous (default) or cell centres",
    )
    parser.add_argument(
        "--states-seed",
        type=int,
        help="seed of the generalized training set (default: the task's, 0)",
    )
    parser.add_argument(
        "--eval-every",
        type=int,
        default=1,
        help="updates between greedy test evaluations (thesis: 1)",
    )
    parser.add_argument(
        "--hidden",
        type=int,
        default=256,
        help="hidden width of a randomly initialised network (thesis 256)",
    )
    parser.add_argument(
        "--depth",
        type=int,
        default=4,
        help="hidden layers of a randomly initialised network (thesis 4)",
    )
    parser.add_argument(
        "--inputs",
        default="raw",
        choices=("raw", "normalized", "relative"),
        help="network input transform of a randomly initialised network (thesis: raw)",
    )
    parser.add_argument(
        "--optimizer", default="adam", choices=("adam", "sgd"), help="optimiser (default adam)"
    )
    parser.add_argument(
        "--actions",
        default="legal",
        choices=("legal", "all"),
        help="legal (default, SPEC 4): explore and act over the legal moves; all: the thesis' "
        "Algorithm 3 read literally, all five moves, an illegal one stays put",
    )
    parser.add_argument(
        "--exploit",
        default="sample",
        choices=("sample", "greedy"),
        help="the training policy's move when not exploring: sample (default, SPEC 4) draws it "
        "from pi; greedy takes its argmax (the thesis' 'epsilon-greedy as in Q-learning')",
    )
    parser.add_argument(
        "--preset",
        default="thesis",
        choices=("thesis", "best"),
        help="thesis (default): the thesis' algorithm and Table 5.1/5.5 values; best: our best "
        "variant (needs --algo rmp): ppo + entropy, relative inputs, no epsilon, alpha 3e-4, "
        "batch 64, 32000 episodes, --select-states 200 continuous; explicit options still win",
    )
    parser.add_argument("--out", type=Path, help="run directory (default runs/rl/MAP/LABEL-sSEED)")
    parser.add_argument("--resume", action="store_true", help="continue the run held by --out")
    parser.add_argument("--overwrite", action="store_true", help="replace the run held by --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def apply_preset(args: argparse.Namespace) -> argparse.Namespace:
    """``--preset best``: fill :data:`~learners.reinforce.BEST_VARIANT` into options left unset."""
    if getattr(args, "preset", "thesis") != "best":
        return args
    if args.algo != BEST_VARIANT["algo"]:
        raise SystemExit(f"--preset best is a variant of --algo {BEST_VARIANT['algo']}, not {args.algo}")
    args = argparse.Namespace(**vars(args))
    unset = {"variant": "", "inputs": "raw", "select_states": 0, "select_positions": "cells"}
    given = {
        "variant": ",".join(BEST_VARIANT["variants"]),
        "inputs": BEST_VARIANT["inputs"],
        "select_states": BEST_VARIANT["select_states"],
        "select_positions": BEST_VARIANT["select_positions"],
    }
    for key, default in unset.items():
        if getattr(args, key) == default:
            setattr(args, key, given[key])
    for key, value in BEST_VARIANT["hyper"].items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    return args


def settings_from_args(args: argparse.Namespace, task) -> tuple:
    """``(task, Settings)`` from parsed arguments (task overrides and ``--preset`` applied)."""
    args = apply_preset(args)
    overrides = {
        k: getattr(args, k)
        for k in ("episodes", "batch_size", "alpha", "gamma", "eps_max", "eps_min", "decay")
        if getattr(args, k) is not None
    }
    hp = replace(task.hyperparameters, **overrides).validate("command line")
    task_over = {}
    if args.train_states is not None:
        task_over["generalized_count"] = args.train_states
    if args.positions is not None:
        task_over["generalized_positions"] = args.positions
    if args.states_seed is not None:
        task_over["generalized_seed"] = args.states_seed
    if task_over:
        task = validate_task(replace(task, **task_over))
    variants = tuple(sorted(v.strip() for v in args.variant.split(",") if v.strip()))
    arch = {
        "class": "ThesisMLP",
        "n_actions": 5,
        "hidden": args.hidden,
        "depth": args.depth,
        "in_features": 4,
        "inputs": args.inputs,
    }
    needs_smp = args.algo == "irmp" or (args.algo == "mrmp" and args.master == "smp")
    smp = args.smp if args.smp is not None else (default_smp_path(task) if needs_smp else None)
    settings = Settings(
        algo=args.algo,
        states=args.states,
        hyper=hp,
        seed=args.seed,
        sampling=args.sampling,
        variants=variants,
        iw_clip=args.iw_clip,
        entropy_coef=args.entropy_coef,
        eval_every=args.eval_every,
        arch=arch,
        master=args.master,
        smp=None if smp is None else str(smp),
        optimizer=args.optimizer,
        ppo_epochs=args.ppo_epochs,
        ppo_minibatches=args.ppo_minibatches,
        gae_lambda=args.gae_lambda,
        clip_epsilon=args.clip_epsilon,
        select_states=args.select_states,
        select_positions=args.select_positions,
        actions=args.actions,
        exploit=args.exploit,
    ).validate()
    return task, settings


def run(args: argparse.Namespace) -> int:
    task = load_rl_config(args.task)
    task, settings = settings_from_args(args, task)
    out = args.out or Path("runs") / "rl" / task.name / f"{settings.label}-s{settings.seed}"
    res = train(
        task,
        settings,
        out,
        resume=args.resume,
        overwrite=args.overwrite,
        progress=not args.no_progress,
    )
    summary = {
        "task": task.name,
        "label": settings.label,
        "out": str(out),
        "best_test_reward": res.best_test,
        "best_update": res.best_update,
        "updates": len(res.curve),
        "training_seconds": round(res.seconds, 2),
        "interrupted": res.interrupted,
        "checkpoint": str(out / "best.safetensors"),
    }
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        state = "interrupted (resume with --resume)" if res.interrupted else "done"
        print(
            f"{task.name} {settings.label}: {state}; best greedy test reward {res.best_test:.2f} of {task.cap} "
            f"(update {res.best_update}); {res.seconds:.1f} s training; checkpoint {out / 'best.safetensors'}"
        )
    return 130 if res.interrupted else 0
