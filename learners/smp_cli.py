"""``pe-game train smp MAP --agent evader|pursuer|both --res R``: train supervised motion policies.

Defaults are the thesis set-up (section 4.3; see :mod:`learners.smp`): Adam, lr 1e-3, batch 256,
seeded 80/20 split, early stopping on validation accuracy. Writes, under ``OUT/{map}/res{r}/``
(default ``OUT = runs/smp``, where the built-in scenarios look), ``{agent}.safetensors`` and the
per-epoch metrics ``{agent}.{fit}.csv`` / ``.png`` (thesis Figs. 4.6, 4.7) / ``.json`` (summary).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from pe_game.cli.base import add_game_arguments

DEFAULT_OUT = Path("runs") / "smp"


def add_arguments(parser) -> None:
    from learners.smp import FITS, OPTIMIZERS, PRESETS, VARIANTS, TrainConfig

    d = TrainConfig()
    parser.add_argument(
        "map", metavar="MAP", help="built-in map name (see 'pe-game maps') or path to a map .toml"
    )
    parser.add_argument(
        "--agent", required=True, help="evader, pursuer, or both (one after the other)"
    )
    add_game_arguments(
        parser, "DMPs of the table without the pursuer's stay move (the released program)"
    )
    parser.add_argument(
        "--epochs", type=int, default=d.epochs, help=f"most epochs (default {d.epochs})"
    )
    parser.add_argument(
        "--patience",
        default=d.patience,
        help="stop after this many epochs without improvement; 0 = never; auto (default) = 100 epochs "
        "or 25000 gradient steps, whichever is shorter, at least 10 epochs",
    )
    parser.add_argument(
        "--offset-games",
        type=int,
        default=0,
        metavar="N",
        help="beyond the thesis: add N shifted-lattice data sets (random offsets, exact labels of the "
        "continuous game) to the cell set, for play off the cell centres (default 0 = thesis set)",
    )
    parser.add_argument(
        "--fit",
        choices=FITS,
        default=d.fit,
        help="train: 80/20 split, keep the best validation epoch (default); all: every state, until "
        "every DMP decision is reproduced (deployment)",
    )
    parser.add_argument(
        "--optimizer", choices=list(OPTIMIZERS), default=d.optimizer, help="default adam"
    )
    parser.add_argument(
        "--lr", type=float, default=None, help=f"learning rate (default {d.lr}; preset fast: 2e-3)"
    )
    parser.add_argument(
        "--batch-size",
        type=int,
        default=None,
        help=f"batch size (default {d.batch_size}; preset fast: 1024)",
    )
    parser.add_argument(
        "--preset",
        choices=list(PRESETS),
        default="thesis",
        help="training-loop preset: thesis (default) or fast",
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME",
        help="beyond-thesis option, repeatable or comma-separated: "
        + "; ".join(f"{k} = {v[0]}" for k, v in VARIANTS.items()),
    )
    parser.add_argument(
        "--max-minutes",
        type=float,
        help="wall-clock budget: stop (keeping the best epoch) before the next epoch would overrun it",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=d.seed,
        help=f"split, init and shuffling seed (default {d.seed})",
    )
    parser.add_argument(
        "--data",
        type=Path,
        help="train on a data-set file from 'pe-game dataset' (checked against MAP/res/rule)",
    )
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output root (default {DEFAULT_OUT})"
    )
    parser.add_argument(
        "--threads",
        type=int,
        help="torch CPU threads (default: torch's choice; 1 is fastest on a busy machine)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--json", action="store_true", help="print the summaries as one JSON object"
    )


class CLIError(ValueError):
    """A command-line value is invalid."""


def check_writable(folder: Path, option: str) -> None:
    """Create ``folder`` and probe it with a temporary file; a one-line error if impossible."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".probe.", dir=folder)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise CLIError(f"{option} {folder}: cannot write there ({exc.strerror or exc})") from None


def config_from_args(args):
    """The :class:`~learners.smp.TrainConfig` of the command line (validated)."""
    from learners.smp import PRESETS, TrainConfig

    preset = PRESETS[args.preset]
    variants = tuple(v.strip() for item in args.variant for v in item.split(",") if v.strip())
    patience = args.patience
    if patience != "auto":
        try:
            patience = int(patience)
        except (TypeError, ValueError):
            raise CLIError(f"--patience {args.patience!r}: an integer >= 0 or 'auto'") from None
        patience = None if patience == 0 else patience
    cfg = TrainConfig(
        epochs=args.epochs,
        patience=patience,
        optimizer=args.optimizer,
        lr=args.lr if args.lr is not None else preset.get("lr", TrainConfig.lr),
        batch_size=args.batch_size
        if args.batch_size is not None
        else preset.get("batch_size", TrainConfig.batch_size),
        fit=args.fit,
        seed=args.seed,
        variants=variants,
        max_seconds=None if args.max_minutes is None else 60 * args.max_minutes,
    )
    return cfg.validated()


def format_summary(s: dict) -> str:
    """One line per trained network."""
    line = (
        f"{s['map']} res {s['res']} {s['agent']} [{s['variant']}, {s['optimizer']}, batch {s['batch_size']}, "
        f"fit {s['fit']}]: {s['epochs_run']} epochs (kept {s['best_epoch']}, stop: {s['stop_reason']}), "
        f"{s['seconds']:.1f} s, train acc {100 * s['train_acc']:.2f}%"
    )
    if s["fit"] == "train":
        line += f", val acc {100 * s['val_acc']:.2f}%"
        if s.get("thesis"):
            line += f" (thesis {s['thesis']['val_acc']:.2f}%, {s['val_acc_minus_thesis_points']:+.2f} points)"
    return line


def run(args) -> int:
    import torch

    from learners.datasets import load_dataset, training_dataset
    from learners.nets import game_fields
    from learners.smp import train_smp, write_outputs
    from pe_game.grid import Grid, check_resolution
    from pe_game.solver import solve

    if args.agent not in ("evader", "pursuer", "both"):
        raise CLIError(f"--agent {args.agent!r}: must be evader, pursuer or both")
    agents = ("evader", "pursuer") if args.agent == "both" else (args.agent,)
    cfg = config_from_args(args)
    check_resolution(args.res)
    if args.threads is not None:
        if args.threads < 1:
            raise CLIError(f"--threads {args.threads}: must be >= 1")
        torch.set_num_threads(args.threads)
    if args.data is not None and len(agents) > 1:
        raise CLIError("--data holds one agent's set: give --agent evader or --agent pursuer")
    grid = Grid(args.map, args.res)
    datasets = {}
    for (
        agent
    ) in agents:  # load or build every set first: bad input fails before anything is written
        if args.data is not None:
            expect = game_fields(grid.map, grid.res, args.rule, args.pursuer_stay, agent)
            datasets[agent] = load_dataset(args.data, expect=expect)
        else:
            sol = solve(
                grid, rule=args.rule, pursuer_stay=args.pursuer_stay, progress=not args.quiet
            )
            datasets[agent] = training_dataset(sol, agent, args.offset_games)
    check_writable(args.out / grid.map.name / f"res{grid.res}", "--out")
    summaries = []
    for ds in datasets.values():
        result = train_smp(ds, cfg, progress=not args.quiet)
        paths = write_outputs(result, args.out)
        summaries.append(result.summary | {"files": {k: str(v) for k, v in paths.items()}})
        if not args.json:
            print(format_summary(result.summary))
            print(
                f"  wrote {paths['checkpoint']}, {paths['csv'].name}, {paths['png'].name}, {paths['summary'].name}"
            )
    if args.json:
        print(json.dumps({"runs": summaries}, default=float))
    return 0
