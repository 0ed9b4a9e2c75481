"""Complementary evaluation of the chapter-5 pursuers (thesis Figs. 5.14-5.20 and 5.25-5.30).

Every pursuer (SMP, RMP, IRMP, MRMP, any other checkpoint, the DMP pursuer and the exact
ceiling) plays the loop evader from the same random evaluation states (the task's
``[evaluation]`` table, see :func:`learners.rl.task.evaluation_states`), with the task's cap as
horizon, through :func:`pe_game.game.play` and :class:`pe_game.policies.builtin.LoopPolicy`. The
score of a game is its **time in view** (time steps the pursuer keeps sight, capped), the
thesis' chapter-5 "escape length": an escape at step ``t`` scores ``t - 1``, a game kept in view
to the cap scores the cap. The ceiling is :func:`learners.rl.ceiling.loop_ceiling`.

Two state sets: ``continuous`` (pursuer uniform in the disc around the evader, the thesis'
reading) and ``cells`` (pursuer on a free cell centre within the distance, where the DMP is
exact). Output per set: ``evaluation-SET.json`` (per policy mean, quartiles, histogram, the
thesis mean from :func:`pe_game.thesis.rl`), ``evaluation-SET.md``, and PNGs ``bars-SET.png``
(Figs. 5.15 / 5.25), ``box-SET.png`` (5.16 / 5.26), ``hist-SET.png`` (5.17 / 5.27) and
``hist-vs-mrmp-SET.png`` (5.18-5.20 / 5.28-5.30).

``pe-game rl-eval MAP --policy NAME=PATH ...`` runs it: a checkpoint whose metadata says
``kind = "smp"`` plays as the ``smp`` policy kind, any other as the ``rl`` kind.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from learners.rl.ceiling import loop_ceiling
from learners.rl.task import (
    MAX_STATES,
    RLConfigError,
    RLTask,
    evaluation_states,
    load_task,
    with_moves,
)
from pe_game import thesis
from pe_game.analysis.plots import pyplot, save_figure
from pe_game.atomic import write_text_atomic
from pe_game.game import play
from pe_game.policies import PolicyContext, make_policy


def policy_context(task: RLTask, agent: str, source: str) -> PolicyContext:
    """The context of a policy playing ``agent`` in the task's game (sharing its grid and table)."""
    g = task.game
    return PolicyContext(agent, g.map, g.res, g.rule, g.pursuer_stay, source=source, game=g)


def time_in_view(escape: np.ndarray, cap: int) -> np.ndarray:
    """Thesis chapter-5 score from :func:`pe_game.game.play` escape lengths (-1 = kept to the cap)."""
    esc = np.asarray(escape, dtype=np.int64)
    return np.where(esc < 0, cap, np.maximum(esc - 1, 0))


def loop_evader(task: RLTask):
    """The task's loop evader as a :class:`~pe_game.policies.Policy`."""
    return make_policy(
        {"kind": "loop", "loop": task.loop},
        policy_context(task, "evader", task.source),
    )


def play_pursuer(task: RLTask, pursuer, states: np.ndarray, seed: int = 0) -> np.ndarray:
    """Time in view of ``pursuer`` against the loop evader from each state, int64 ``(N,)``."""
    st = task.check_states(states, "evaluation states")
    res = play(task.game, loop_evader(task), pursuer, st[:, :2], st[:, 2:], task.cap, seed=seed)
    return time_in_view(res.escape, task.cap)


def pursuer_from_checkpoint(
    task: RLTask, path: str | Path, kind: str = "rl", name: str | None = None
):
    """A checkpointed pursuer through the policy registry (kind ``rl`` or ``smp``)."""
    spec = {"kind": kind, "checkpoint": str(path)}
    if name is not None and kind == "rl":
        spec["name"] = name
    return make_policy(spec, policy_context(task, "pursuer", str(path)))


def stats(values: np.ndarray, cap: int) -> dict:
    """Mean, spread, quartiles, count at the cap and the 0..cap histogram of one policy."""
    v = np.asarray(values, dtype=np.float64)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {
        "mean": round(float(v.mean()), 3),
        "std": round(float(v.std()), 3),
        "median": float(med),
        "q1": float(q1),
        "q3": float(q3),
        "min": float(v.min()),
        "max": float(v.max()),
        "at_cap": int((v >= cap).sum()),
        "games": len(v),
        "histogram": np.bincount(v.astype(np.int64), minlength=cap + 1).tolist(),
    }


def evaluate(
    task: RLTask,
    pursuers: dict,
    states: np.ndarray,
    with_dmp: bool = True,
    with_ceiling: bool = True,
) -> dict:
    """Scores per policy name (``{name: int64 (N,)}``), plus ``DMP`` and ``ceiling`` if asked."""
    out = {}
    for name, pol in pursuers.items():
        out[name] = play_pursuer(task, pol, states)
    if with_dmp:
        out["DMP"] = play_pursuer(
            task, make_policy("dmp", policy_context(task, "pursuer", task.source)), states
        )
    if with_ceiling:
        out["ceiling"] = loop_ceiling(task, states)
    return out


def report(task: RLTask, scores: dict, states: np.ndarray, positions: str) -> dict:
    """The JSON-able evaluation report of one state set."""
    variant = task.game.rules.variant()
    thesis_means = {} if variant else thesis.rl(task.name).get("mean_escape", {})  # the thesis plays 4 moves
    return {
        "task": task.name,
        "map": task.game.map.name,
        "map_digest": task.map_digest,
        "res": task.res,
        **variant,
        "cap": task.cap,
        "positions": positions,
        "states": len(states),
        "max_distance": task.evaluation_distance,
        "seed": task.evaluation_seed,
        "score": "time steps in view, capped (thesis chapter-5 escape length)",
        "policies": {
            name: stats(v, task.cap) | {"thesis_mean": thesis_means.get(name)}
            for name, v in scores.items()
        },
    }


def markdown(rep: dict) -> str:
    """A Markdown table of one report, ours beside the thesis' means."""
    cap = rep["cap"]
    lines = [
        f"# {rep['task']}: complementary evaluation ({rep['states']} {rep['positions']} states, distance <= "
        f"{rep['max_distance']}, cap {cap}{', moves ' + str(rep['moves']) if 'moves' in rep else ''})",
        "",
        "Score: time steps the pursuer keeps the loop evader in view (the thesis' chapter-5 escape length).",
        "",
        "| policy | mean | thesis mean | median | Q1 | Q3 | min | max | games at cap |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, s in rep["policies"].items():
        tm = "" if s.get("thesis_mean") is None else f"{s['thesis_mean']:.2f}"
        lines.append(
            f"| {name} | {s['mean']:.2f} | {tm} | {s['median']:.1f} | {s['q1']:.1f} | {s['q3']:.1f} | "
            f"{s['min']:.0f} | {s['max']:.0f} | {s['at_cap']} / {s['games']} |"
        )
    return "\n".join(lines) + "\n"


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    save_figure(fig, path)


def plots(rep: dict, scores: dict, out: Path, tag: str) -> list[Path]:
    """Bars (with the thesis means), box plots, histograms, and histograms against MRMP."""
    plt = pyplot()

    names = list(scores)
    cap = rep["cap"]
    written = []
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(names)), 4))
    x = np.arange(len(names))
    ours = [rep["policies"][n]["mean"] for n in names]
    thesis = [rep["policies"][n].get("thesis_mean") for n in names]
    ax.bar(x - 0.2, ours, 0.4, label="ours", color="tab:blue")
    ax.bar(x + 0.2, [t or 0 for t in thesis], 0.4, label="thesis", color="tab:gray")
    for i, (o, t) in enumerate(zip(ours, thesis, strict=True)):
        ax.text(i - 0.2, o, f"{o:.2f}", ha="center", va="bottom", fontsize=8)
        if t is not None:
            ax.text(i + 0.2, t, f"{t:.2f}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, names)
    ax.set_ylim(0, cap * 1.08)
    ax.set_ylabel("mean time in view")
    ax.set_title(f"{rep['task']}: mean escape length per policy ({rep['positions']} states)")
    ax.legend()
    written.append(out / f"bars-{tag}.png")
    _save(fig, written[-1])

    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(names)), 4))
    ax.boxplot([scores[n] for n in names], tick_labels=names)
    ax.set_ylabel("time in view")
    ax.set_title(f"{rep['task']}: escape lengths ({rep['positions']} states)")
    written.append(out / f"box-{tag}.png")
    _save(fig, written[-1])

    width = 1 if cap <= 40 else 4  # time steps per histogram bin
    bins = np.arange(0, cap + width + 1, width) - 0.5
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.hist([scores[n] for n in names], bins=bins, label=names)
    ax.set_xlabel("time in view")
    ax.set_ylabel("states")
    ax.legend()
    ax.set_title(f"{rep['task']}: histogram per policy ({rep['positions']} states)")
    written.append(out / f"hist-{tag}.png")
    _save(fig, written[-1])

    if "MRMP" in scores:
        others = [n for n in names if n != "MRMP"]
        cols = min(3, len(others))
        rows = -(-len(others) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 3.5 * rows), squeeze=False)
        for ax in axes.flat[len(others) :]:
            ax.set_visible(False)
        for ax, n in zip(axes.flat, others, strict=False):
            ax.hist([scores[n], scores["MRMP"]], bins=bins, label=[n, "MRMP"])
            ax.set_title(f"{n} and MRMP")
            ax.set_xlabel("time in view")
            ax.legend()
        written.append(out / f"hist-vs-mrmp-{tag}.png")
        _save(fig, written[-1])
    return written


def write_scenarios(
    task: RLTask, folder: Path, checkpoints: dict[str, tuple[str, str]], positions: str
) -> list[Path]:
    """Scenario files for the pe-game scenario runner: one per pursuer, states in a CSV file.

    ``checkpoints`` maps a policy name to ``(kind, path)``; the DMP pursuer is always added. The
    runner scores escape lengths (an escape at step ``t`` counts ``t``), one more than the time in
    view of this module for every game that escapes.
    """
    folder.mkdir(parents=True, exist_ok=True)
    states = evaluation_states(task, positions=positions)
    csv_path = folder / f"eval-{positions}.csv"
    write_text_atomic(
        csv_path,
        "e_y,e_x,p_y,p_x\n" + "".join(",".join(f"{v:.12g}" for v in row) + "\n" for row in states)
    )
    loop = json.dumps(task.loop)
    written = [csv_path]
    specs = dict(checkpoints) | {"DMP": ("dmp", "")}
    for name, (kind, path) in specs.items():
        rel = os.path.relpath(Path(path).resolve(), folder.resolve()) if path else ""
        pursuer = f'kind = "{kind}"' + (f'\ncheckpoint = "{rel}"' if path else "")
        text = (
            f"# {task.name}: {name} pursuer vs the loop evader, thesis complementary evaluation ({positions} states).\n"
            f"# Written by pe-game rl-eval --write-scenarios; the states are {csv_path.name}.\n"
            f'name = "{task.name}-rl-{name.lower()}-{positions}"\n'
            f'description = "{name} pursuer vs loop evader from {len(states)} states within distance {task.evaluation_distance}"\n'
            f'map = "{task.game.map.name}"\nres = {task.res}\nhorizon = {task.cap}\ngames = {len(states)}\nseed = 0\n\n'
            f"{_rules_table(task)}"
            f'[evader]\nkind = "loop"\nloop = {loop}\n\n[pursuer]\n{pursuer}\n\n'
            f'[initial]\nmode = "file"\nfile = "{csv_path.name}"\n'
        )
        p = folder / f"{name.lower()}-{positions}.toml"
        write_text_atomic(p, text)
        written.append(p)
    return written


def _rules_table(task: RLTask) -> str:
    """A scenario's ``[rules]`` table for a variant task (e.g. ``moves = 8``), empty by default."""
    variant = task.game.rules.variant()
    if not variant:
        return ""
    return "[rules]\n" + "".join(f"{k} = {v}\n" for k, v in variant.items()) + "\n"


def checkpoint_kind(path: str | Path) -> str:
    """The policy kind that plays a checkpoint: ``smp`` for an SMP's, else ``rl``."""
    from learners.nets import read_metadata

    return "smp" if read_metadata(path).get("kind") == "smp" else "rl"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", metavar="MAP", help="RL task: env1, env3 (scenarios/rl/*.toml) or a task .toml path")
    parser.add_argument("--policy", action="append", default=[], metavar="NAME=PATH", required=True,
                        help="a pursuer checkpoint to evaluate (repeatable), e.g. RMP=runs/rl/env1/rmp-generalized-s0/best.safetensors; "
                        "the names SMP, RMP, IRMP, MRMP get the thesis' means beside them")
    parser.add_argument("--positions", choices=("continuous", "cells", "both"), default="both",
                        help="evaluation state set (default both)")
    parser.add_argument("--states", type=int, help="number of evaluation states (default: the task's)")
    parser.add_argument("--moves", type=int, default=None, metavar="4|8",
                        help="connectivity of both players (default: the task's, else 4); 8-move checkpoints need 8")
    parser.add_argument("--out", type=Path, help="report folder (default runs/rl/MAP/eval)")
    parser.add_argument("--write-scenarios", type=Path, metavar="DIR",
                        help="also write scenario files (and the states CSV) for the pe-game scenario runner into DIR")


def run(args: argparse.Namespace) -> int:
    """``pe-game rl-eval``: write the reports, print the tables."""
    task = load_task(args.task)
    if getattr(args, "moves", None) is not None:
        task = with_moves(task, args.moves)
    if args.states is not None:
        if not 1 <= args.states <= MAX_STATES:
            raise RLConfigError(f"--states {args.states}: must be between 1 and {MAX_STATES}")
        task = replace(task, evaluation_count=args.states)
    ckpts: dict[str, tuple[str, str]] = {}
    for item in args.policy:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise RLConfigError(f"--policy {item!r}: expected NAME=PATH")
        if not Path(path).exists():
            raise RLConfigError(f"--policy {item!r}: file {path} not found")
        ckpts[name] = (checkpoint_kind(path), path)
    pursuers = {n: pursuer_from_checkpoint(task, p, kind, None if kind == "smp" else n) for n, (kind, p) in ckpts.items()}
    out = args.out or Path("runs") / "rl" / task.name / "eval"
    out.mkdir(parents=True, exist_ok=True)
    for positions in ("continuous", "cells") if args.positions == "both" else (args.positions,):
        states = evaluation_states(task, positions=positions)
        scores = evaluate(task, pursuers, states)
        rep = report(task, scores, states, positions)
        write_text_atomic(out / f"evaluation-{positions}.json", json.dumps(rep, indent=1))
        write_text_atomic(out / f"evaluation-{positions}.md", markdown(rep))
        plots(rep, scores, out, positions)
        print(markdown(rep))
        if args.write_scenarios:
            write_scenarios(task, args.write_scenarios, ckpts, positions)
    print(f"report in {out}")
    return 0
