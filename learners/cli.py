"""``pe-game`` commands contributed by the learners: ``dataset`` and ``train {smp,rl,selfplay}``.

Each learner command module exposes ``add_arguments(parser)`` and ``run(args) -> int``; the
table below wires them into the CLI (``pe_game`` finds this module through the
``pe_game.commands`` entry point, so it never imports ``learners`` itself).
"""

from __future__ import annotations

import importlib

from pe_game.commands import add_parser

#: top-level commands: name -> (module, help, examples)
TOP_LEVEL: dict[str, tuple[str, str, str]] = {}
#: ``train`` subcommands: name -> (module, help, examples)
TRAIN: dict[str, tuple[str, str, str]] = {}


def register(subparsers) -> None:
    for name, (module, help_text, examples) in TOP_LEVEL.items():
        mod = importlib.import_module(module)
        parser = add_parser(subparsers, name, help_text, examples)
        mod.add_arguments(parser)
        parser.set_defaults(func=mod.run)
    if not TRAIN:
        return
    train = subparsers.add_parser("train", help="train a policy (smp, rl, selfplay)", description="Train a policy.")
    train_sub = train.add_subparsers(dest="learner", metavar="LEARNER")
    for name, (module, help_text, examples) in TRAIN.items():
        mod = importlib.import_module(module)
        parser = add_parser(train_sub, name, help_text, examples)
        mod.add_arguments(parser)
        parser.set_defaults(func=mod.run)
