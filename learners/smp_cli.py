"""``pe-game train smp MAP --agent evader|pursuer|both --res R``: train supervised motion policies.

Defaults are the thesis set-up (section 4.3; see :mod:`learners.smp`): Adam, lr 1e-3, batch 256,
seeded 80/20 split, early stopping on validation accuracy. The options of the training loop are
the fields of :class:`learners.smp.TrainConfig`: ``--epochs``, ``--fit`` and ``--seed`` as flags,
every other one through ``--set KEY=VALUE``, and named sets of them through ``--preset``
(``learners/presets/smp.toml``). Writes, under ``OUT/{map}/res{r}/`` (default ``OUT =
runs/smp``, where the built-in scenarios look), ``{agent}.safetensors`` and the per-epoch metrics
``{agent}.{fit}.csv`` / ``.png`` (thesis Figs. 4.6, 4.7) / ``.json`` (summary). While a run
trains, ``{agent}.{fit}.state.safetensors`` holds its state (every 30 s and on Ctrl-C);
``--resume`` continues a killed or interrupted run exactly, and the file goes once the run ends.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

from learners.runs import SMP_ROOT, smp_checkpoint
from pe_game.cli.base import add_game_arguments, add_slip_arguments, rules_from_args, slip_from_args

DEFAULT_OUT = SMP_ROOT
PRESETS = Path(__file__).parent / "presets" / "smp.toml"
#: Bytes a data-set row costs while training: the row (4 float32, 3 int64) and its tensor copies.
ROW_BYTES = 120
#: The training options that get a flag of their own; the others are set with ``--set``.
FLAGS = ("epochs", "fit", "seed")
AGENT_CHOICES = ("evader", "pursuer", "both")


def add_arguments(parser) -> None:
    from learners.config import add_config_arguments
    from learners.smp import TrainConfig

    parser.add_argument(
        "map", metavar="MAP", help="built-in map name (see 'pe-game maps') or path to a map .toml"
    )
    parser.add_argument(
        "--agent", required=True, help="evader, pursuer, or both (one after the other)"
    )
    add_game_arguments(
        parser, "DMPs of the table without the pursuer's stay move (the released program)"
    )
    add_slip_arguments(parser, "SMPs imitating the slip DMPs, which act on the capped value V_H (written under res{r}-s{q})")
    parser.add_argument(
        "--pursuers", type=int, default=None, metavar="1|2",
        help="number of pursuers (default: the map's, else 1); 2: the two-pursuer game's SMPs, one "
        "network per player (evader, pursuer_0, pursuer_1; --agent pursuer trains both pursuers), "
        "written under res{r}-p2",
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
        default=1,
        help="torch CPU threads (default 1: these small networks gain little from more, and lose "
        "much when other work shares the cores; see docs/experiments.md)",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the summaries as one JSON object (no progress bar; the bar shows on a terminal)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run from its saved state (AGENT.FIT.state.safetensors, written "
        "every 30 s and on Ctrl-C) with the same settings; it ends as the uninterrupted run would",
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="start again, discarding an interrupted run's saved state"
    )
    add_config_arguments(parser, TrainConfig, flags=FLAGS, presets=PRESETS)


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


def format_summary(s: dict) -> str:
    """One line per trained network."""
    line = (
        f"{s['map']} res {s['res']} {s.get('player', s['agent'])} [{s['variant']}, {s['optimizer']}, batch {s['batch_size']}, "
        f"fit {s['fit']}]: {s['epochs_run']} epochs (kept {s['best_epoch']}, stop: {s['stop_reason']}), "
        f"{s['seconds']:.1f} s, train acc {100 * s['train_acc']:.2f}%"
    )
    if s["fit"] == "train":
        line += f", val acc {100 * s['val_acc']:.2f}%"
        if s.get("thesis"):
            line += f" (thesis {s['thesis']['val_acc']:.2f}%, {s['val_acc_minus_thesis_points']:+.2f} points)"
    return line


def _check_options(args) -> tuple[str, ...]:
    """The agents to train, after the checks that need no file (one-line :class:`CLIError`)."""
    from pe_game.grid import check_resolution

    if args.agent not in AGENT_CHOICES:
        raise CLIError(f"--agent {args.agent!r}: must be evader, pursuer or both")
    agents = ("evader", "pursuer") if args.agent == "both" else (args.agent,)
    check_resolution(args.res)
    if args.threads < 1:
        raise CLIError(f"--threads {args.threads}: must be >= 1")
    if args.offset_games < 0:
        raise CLIError(f"--offset-games {args.offset_games}: must be >= 0 (0 = the thesis' cell set)")
    if args.data is not None and len(agents) > 1:
        raise CLIError("--data holds one agent's set: give --agent evader or --agent pursuer")
    if args.data is not None and args.offset_games:
        raise CLIError("--offset-games builds the set from the game: it does not apply to --data")
    return agents


def state_path(out: Path, map_name: str, res: int, agent: str, fit: str, suffix: str = "") -> Path:
    """Where an unfinished run of one agent keeps its training state (``suffix``: the variant's
    folder suffix, :meth:`pe_game.rules.Rules.suffix`)."""
    path = smp_checkpoint(map_name, res, agent, out)
    return path.parent.with_name(path.parent.name + suffix) / f"{agent}.{fit}.state.safetensors"


def check_states(paths: list[Path], resume: bool, overwrite: bool) -> None:
    """``--resume`` needs every saved state; without it, a saved state needs ``--overwrite``."""
    if resume and overwrite:
        raise CLIError("--resume and --overwrite exclude each other")
    for path in paths:
        if resume and not path.exists():
            raise CLIError(f"{path}: nothing to resume (no interrupted run); run without --resume")
        if not resume and not overwrite and path.exists():
            raise CLIError(
                f"{path}: an interrupted run left its state here; pass --resume to continue it "
                "or --overwrite to start again"
            )


def two_pursuer_rules(args, rules):
    """``rules`` with ``--pursuers`` applied (at most 2, one line naming the option otherwise)."""
    from pe_game.rules import check_pursuers_value

    if getattr(args, "pursuers", None) is not None:
        rules = rules.with_(pursuers=check_pursuers_value(args.pursuers, "command line", "--pursuers", exact=True))
    return rules


def two_datasets(args, grid, rules, agents: tuple[str, ...], progress: bool) -> list:
    """The two-pursuer game's data sets of ``agents`` (``pursuer``: both pursuers' sets), built
    from ``E2`` (:func:`learners.datasets.build_two_dataset`)."""
    from learners.datasets import build_two_dataset
    from pe_game.two_pursuers import solve_two

    if args.data is not None:
        raise CLIError("--data: the two-pursuer game's sets are built from the game; leave --data out")
    if args.offset_games:
        raise CLIError("--offset-games: shifted-lattice sets are not built for the two-pursuer game")
    from pe_game.limits import check_memory

    players_count = sum(1 if a == "evader" else 2 for a in agents)
    check_memory(players_count * grid.n**3 * ROW_BYTES, f"{players_count} two-pursuer data sets ({grid.n}^3 states each)",
                 "use a lower resolution or a smaller map")
    two = solve_two(grid, rules=rules)
    players = [p for a in agents for p in (("evader",) if a == "evader" else ("pursuer_0", "pursuer_1"))]
    return [build_two_dataset(two, p) for p in players]


def run(args) -> int:
    import torch

    from learners.config import config_from_args
    from learners.datasets import load_dataset, training_dataset
    from learners.nets import game_fields
    from learners.smp import Saving, TrainConfig, train_smp, write_outputs
    from pe_game.grid import Grid
    from pe_game.limits import check_memory
    from pe_game.solver import solve

    agents = _check_options(args)
    cfg = config_from_args(TrainConfig, args).validated()
    torch.set_num_threads(args.threads)
    progress = not args.json and sys.stderr.isatty()
    from pe_game.maps import load_map

    game_map = load_map(args.map)
    rules, horizon = slip_from_args(args, two_pursuer_rules(args, rules_from_args(args, game_map)))
    if rules.pursuers != 2:
        rules = rules.require_table_game("SMPs", str(args.map), slip_ok=True)
    if rules.slip and args.offset_games:
        raise CLIError(f"--offset-games {args.offset_games}: shifted-lattice sets are not built for the slip game")
    grid = Grid(game_map, args.res, rules.moves)
    # every set is loaded or built first: bad input fails before anything is written
    if rules.pursuers == 2:
        datasets = two_datasets(args, grid, rules, agents, progress)
    elif args.data is not None:
        expect = game_fields(grid.map, grid.res, agent=agents[0], rules=rules)
        datasets = [load_dataset(args.data, expect=expect)]
    elif rules.slip:
        from learners.datasets import build_slip_datasets

        sets = build_slip_datasets(solve(grid, rules=rules.table_rules, progress=progress), rules.slip, horizon)
        datasets = [sets[agent] for agent in agents]
    else:
        sol = solve(grid, rules=rules, progress=progress)
        rows = (args.offset_games + 1) * int(sol.pursuer_set.sum())
        check_memory(rows * ROW_BYTES, f"--offset-games {args.offset_games} ({rows:,} training rows)",
                     "give fewer --offset-games")
        datasets = [training_dataset(sol, agent, args.offset_games) for agent in agents]
    check_writable(args.out / grid.map.name / f"res{grid.res}{rules.suffix()}", "--out")
    states = [state_path(args.out, grid.map.name, grid.res, ds.player, cfg.fit, rules.suffix()) for ds in datasets]
    check_states(states, args.resume, args.overwrite)
    summaries = []
    for ds, state in zip(datasets, states, strict=True):
        result = train_smp(ds, cfg, progress=progress, saving=Saving(state, resume=args.resume))
        paths = write_outputs(result, args.out)
        summaries.append(result.summary | {"files": {k: str(v) for k, v in paths.items()}})
        interrupted = result.summary["stop_reason"] == "interrupted"
        if not interrupted:
            state.unlink(missing_ok=True)
        if not args.json:
            print(format_summary(result.summary))
            print(
                f"  wrote {paths['checkpoint']}, {paths['csv'].name}, {paths['png'].name}, {paths['summary'].name}"
            )
            if interrupted:
                print(f"  interrupted: the state is in {state.name}; continue with --resume")
        if interrupted:
            break
    if args.json:
        print(json.dumps({"runs": summaries}, default=float))
    return 0
