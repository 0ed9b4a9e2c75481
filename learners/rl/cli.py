"""``pe-game train rl MAP``: thesis Algorithms 3, 4, 5 (RMP, IRMP, MRMP) from the command line.

The options are generated from :class:`~learners.rl.config.RLConfig`: a handful of flags, any
field through ``--set KEY=VALUE``, and the presets of ``learners/presets/rl.toml`` through
``--preset NAME``. Hyperparameters left unset are the task file's (thesis Tables 5.1 / 5.5). A
run writes into ``--out`` (default ``runs/rl/MAP/LABEL-sSEED``, ``LABEL-m8-sSEED`` with
``--moves 8``), see :mod:`learners.rl.train`;
Ctrl-C stops after the current update and saves, ``--resume`` continues from there.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from learners.config import add_config_arguments, add_run_arguments, config_from_args
from learners.rl.config import RLConfig
from learners.rl.task import load_task, with_moves
from learners.rl.train import train

PRESETS = Path(__file__).resolve().parent.parent / "presets" / "rl.toml"
FLAGS = ("algo", "states", "hyper.episodes", "seed", "smp")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", metavar="MAP", help="RL task: env1, env3 (scenarios/rl/*.toml) or a task .toml path")
    parser.add_argument("--moves", type=int, default=None, metavar="4|8",
                        help="connectivity of both players: 4 or 8 (default: the task file's [rules], else 4); "
                        "with 8 the pursuer network has 9 outputs and irmp / mrmp need an 8-move SMP pursuer")
    add_config_arguments(parser, RLConfig, flags=FLAGS, presets=PRESETS)
    add_run_arguments(parser, "run folder (default runs/rl/MAP/LABEL-sSEED)")


def preset_config(name: str, **fields) -> RLConfig:
    """The configuration of preset ``name`` (``learners/presets/rl.toml``) with ``fields`` replaced."""
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, RLConfig, flags=(), presets=PRESETS)
    return replace(config_from_args(RLConfig, parser.parse_args(["--preset", name])), **fields)


def run(args: argparse.Namespace) -> int:
    task = load_task(args.task)
    if args.moves is not None:
        task = with_moves(task, args.moves)
    cfg = config_from_args(RLConfig, args)
    suffix = task.game.rules.table_rules.suffix()  # a variant's runs never share the default's folder
    out = args.out or Path("runs") / "rl" / task.name / f"{cfg.label}{suffix}-s{cfg.seed}"
    res = train(task, cfg, out, resume=args.resume, overwrite=args.overwrite, progress=not args.no_progress)
    summary = {"task": task.name, "label": cfg.label, "out": str(out), "best_test_reward": res.best_test,
               "best_update": res.best_update, "updates": len(res.curve), "training_seconds": round(res.seconds, 2),
               "interrupted": res.interrupted, "checkpoint": str(out / "best.safetensors")}
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        state = "interrupted (resume with --resume)" if res.interrupted else "done"
        print(f"{task.name} {cfg.label}: {state}; best greedy test reward {res.best_test:.2f} of {task.cap} "
              f"(update {res.best_update}); {res.seconds:.1f} s training; checkpoint {out / 'best.safetensors'}")
    return 130 if res.interrupted else 0
