"""``pe-game sweep SWEEP.toml``: a grid of training runs on the pipeline, and its mean +- sd table.

A sweep file names a trainer of :data:`TRAINERS` and the values of each grid axis::

    trainer = "smp"                  # smp or rl
    maps = ["env1", "env2"]
    res = [1]                        # smp only (default [1])
    agents = ["evader", "pursuer"]   # smp only (default both)
    algos = ["rmp", "irmp"]          # rl only (default ["rmp"]; wins over a preset's algo)
    presets = ["thesis"]             # presets of learners/presets/TRAINER.toml (default ["thesis"])
    seeds = [0, 1, 2]                # default [0]
    [set]                            # settings of every run, as with --set (optional)
    epochs = 5

Every (map, resolution, agent or algorithm, preset, seed) is one step of a
:class:`learners.reproduce.pipeline.Pipeline` in ``OUT/steps/TRAINER/...`` -- cached by digest,
resumable, run inline, in processes or on Ray like ``pe-game reproduce``. The report groups the
runs by grid cell (every axis but the seed): ``report.md`` and ``report.json`` hold each metric's
n, mean, sample standard deviation (0 for one run), min and max per cell; ``runs.csv`` one row
per run. A trainer is a table entry (:class:`Trainer`): its step function, extra axes, presets
file, configuration class and metrics, so other trainers join by adding an entry.
"""

from __future__ import annotations

import csv
import io
import itertools
import statistics
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

from learners.executors import add_executor_arguments, executor_from_args, run_failures

PRESETS = Path(__file__).resolve().parent / "presets"
HERE = "learners.sweep"


class SweepError(ValueError):
    """A sweep file is unreadable or has an unknown key, a wrong value or an empty grid axis."""


@dataclass(frozen=True)
class Trainer:
    """A trainer a sweep can run.

    Attributes:
        step: ``"module:function"`` called as ``function(out, map=..., preset=..., seed=...,
            settings=..., **axes)`` returning ``{metric: number}``.
        axes: the trainer's own grid axes -> (the step's keyword, the default values, the allowed
            values or None for any).
        presets: the presets file (``[NAME]`` tables of settings).
        config: ``"module:Class"`` of the configuration the settings apply to.
        metrics: the metrics of the report, in order.
    """

    step: str
    axes: dict
    presets: Path
    config: str
    metrics: tuple[str, ...]


TRAINERS: dict[str, Trainer] = {
    "smp": Trainer(f"{HERE}:sweep_smp", {"res": ("res", (1,), (1, 2, 3, 4)),
                                               "agents": ("agent", ("evader", "pursuer"), ("evader", "pursuer"))},
                   PRESETS / "smp.toml", "learners.smp:TrainConfig",
                   ("val_acc", "train_acc", "epochs_run", "seconds")),
    "rl": Trainer(f"{HERE}:sweep_rl", {"algos": ("algo", ("rmp",), ("rmp", "irmp", "mrmp"))}, PRESETS / "rl.toml",
                  "learners.rl.config:RLConfig", ("mean_time_in_view", "best_test_reward", "train_seconds")),
}
COMMON = ("trainer", "maps", "presets", "seeds", "set")


def _config(trainer: Trainer, preset: str, settings: dict, source: str, preset_settings: dict | None = None):
    """The trainer's configuration: defaults, then the preset (``preset_settings``, else read from
    the presets file), then ``settings``."""
    import importlib

    from learners.config import load_presets, with_settings

    module, _, name = trainer.config.partition(":")
    cls = getattr(importlib.import_module(module), name)
    if preset_settings is None:
        preset_settings = load_presets(trainer.presets)[preset]
    cfg = with_settings(cls(), preset_settings, f"{source}: preset {preset}:")
    return with_settings(cfg, settings, f"{source}: [set]")


def sweep_smp(out: Path, map: str, res: int, agent: str, preset: str, seed: int, settings: dict,
              preset_settings: dict | None = None) -> dict:
    """One SMP network (:func:`learners.smp.train_smp`) written under ``out``; its metrics."""
    import torch

    from learners.datasets import training_dataset
    from learners.smp import train_smp, write_outputs
    from pe_game.solver import solve

    torch.set_num_threads(1)
    cfg = replace(_config(TRAINERS["smp"], preset, settings, "sweep", preset_settings), seed=seed).validated()
    result = train_smp(training_dataset(solve(map, res), agent), cfg)
    write_outputs(result, out)
    s = result.summary
    return {"val_acc": s.get("val_acc"), "train_acc": s["train_acc"], "epochs_run": s["epochs_run"],
            "seconds": round(s["seconds"], 3)}


def sweep_rl(out: Path, map: str, algo: str, preset: str, seed: int, settings: dict,
             preset_settings: dict | None = None) -> dict:
    """One pursuer-RL run (:func:`learners.rl.train.train`) in ``out/run``, then its mean time in
    view from the continuous evaluation states (as ``pe-game rl-eval``); its metrics."""
    import torch

    from learners.rl.evaluate import evaluate, pursuer_from_checkpoint
    from learners.rl.task import evaluation_states, load_task
    from learners.rl.train import train

    torch.set_num_threads(1)
    cfg = replace(_config(TRAINERS["rl"], preset, settings, "sweep", preset_settings), algo=algo, seed=seed)
    task = load_task(map)
    result = train(task, cfg, out / "run", overwrite=True, progress=False)
    pursuer = pursuer_from_checkpoint(task, out / "run" / "best.safetensors", "rl", algo.upper())
    scores = evaluate(task, {"rl": pursuer}, evaluation_states(task, positions="continuous"))
    return {"mean_time_in_view": float(scores["rl"].mean()), "best_test_reward": float(result.best_test),
            "train_seconds": round(result.seconds, 3)}


# -- the sweep file ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file: the trainer's name, each axis' values (file keys), the settings."""

    path: Path
    trainer: str
    axes: dict
    settings: dict

    def cells(self) -> list[dict]:
        """Every grid point (file keys -> one value each), seeds last."""
        names = list(self.axes)
        return [dict(zip(names, values, strict=True)) for values in itertools.product(*self.axes.values())]


def _values(path: Path, key: str, value, kind: type) -> tuple:
    if not isinstance(value, list) or not value:
        raise SweepError(f"{path}: {key} = {value!r}: expected a non-empty list (the grid is empty)")
    for v in value:
        if not isinstance(v, kind) or isinstance(v, bool) or (kind is int and v < 0):
            raise SweepError(f"{path}: {key} = {value!r}: {v!r} is not a {'non-negative integer' if kind is int else 'string'}")
    if len(set(value)) != len(value):
        raise SweepError(f"{path}: {key} = {value!r}: a value is repeated")
    return tuple(value)


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file (every preset and setting is applied once, so a bad key fails
    here, in one line naming the file and key)."""
    from learners.config import load_presets

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(f"{path}: unreadable sweep file ({exc})") from None
    name = data.get("trainer")
    if name not in TRAINERS:
        raise SweepError(f"{path}: trainer = {name!r}: expected one of {', '.join(TRAINERS)}")
    trainer = TRAINERS[name]
    known = COMMON + tuple(trainer.axes)
    for key in data:
        if key not in known:
            raise SweepError(f"{path}: unknown key {key!r} for trainer {name!r} (known: {', '.join(known)})")
    if "maps" not in data:
        raise SweepError(f"{path}: maps is missing (e.g. maps = [\"env1\"])")
    axes = {"maps": _values(path, "maps", data["maps"], str)}
    for key, (_, default, allowed) in trainer.axes.items():
        axes[key] = _values(path, key, data.get(key, list(default)), type(default[0]))
        bad = [v for v in axes[key] if allowed is not None and v not in allowed]
        if bad:
            raise SweepError(f"{path}: {key}: {bad[0]!r} is not one of {', '.join(map(str, allowed))}")
    axes["presets"] = _values(path, "presets", data.get("presets", ["thesis"]), str)
    axes["seeds"] = _values(path, "seeds", data.get("seeds", [0]), int)
    settings = data.get("set", {})
    if not isinstance(settings, dict):
        raise SweepError(f"{path}: set = {settings!r}: expected a table ([set])")
    presets = load_presets(trainer.presets)
    for preset in axes["presets"]:
        if preset not in presets:
            raise SweepError(f"{path}: presets: {preset!r} is not in {trainer.presets.name} "
                             f"(presets: {', '.join(sorted(presets))})")
        _config(trainer, preset, settings, str(path))
    return Sweep(path, name, axes, settings)


# -- steps and report ----------------------------------------------------------------------------


def _label(sweep: Sweep, cell: dict) -> tuple[str, ...]:
    """The parts of a cell's step name (every axis but the seed)."""
    parts = []
    for key, value in cell.items():
        if key != "seeds":
            parts.append(f"res{value}" if key == "res" else str(value))
    return tuple(parts)


def sweep_steps(sweep: Sweep) -> list:
    """One pipeline step per grid point, named ``TRAINER/MAP/.../PRESET/sSEED``; the preset's
    settings are in its keyword arguments, so editing a preset redoes the runs that use it."""
    from learners.config import load_presets
    from learners.reproduce.pipeline import Step

    trainer = TRAINERS[sweep.trainer]
    presets = load_presets(trainer.presets)
    steps = []
    for cell in sweep.cells():
        kwargs = {"map": cell["maps"], "preset": cell["presets"], "seed": cell["seeds"], "settings": sweep.settings,
                  "preset_settings": presets[cell["presets"]]}
        kwargs |= {trainer.axes[key][0]: cell[key] for key in trainer.axes}
        name = "/".join((sweep.trainer, *_label(sweep, cell), f"s{cell['seeds']}"))
        steps.append(Step(name, trainer.step, kwargs))
    return steps


def _stats(values: list[float]) -> dict:
    n = len(values)
    sd = statistics.stdev(values) if n > 1 else 0.0
    return {"n": n, "mean": statistics.fmean(values), "sd": sd, "min": min(values), "max": max(values)}


def build_report(sweep: Sweep, results: dict) -> dict:
    """``{"trainer", "grid", "settings", "cells": [...], "runs": [...]}`` from the step results."""
    metrics = TRAINERS[sweep.trainer].metrics
    runs, cells = [], {}
    for step, cell in zip(sweep_steps(sweep), sweep.cells(), strict=True):
        row = {k: v for k, v in cell.items()} | {m: results[step.name].get(m) for m in metrics}
        runs.append(row)
        cells.setdefault(_label(sweep, cell), []).append(row)
    table = []
    for rows in cells.values():
        entry = {k: v for k, v in rows[0].items() if k in sweep.axes and k != "seeds"}
        entry["seeds"] = [r["seeds"] for r in rows]
        entry["metrics"] = {m: _stats([float(r[m]) for r in rows]) for m in metrics
                            if all(isinstance(r[m], int | float) for r in rows)}
        table.append(entry)
    return {"trainer": sweep.trainer, "file": str(sweep.path), "grid": {k: list(v) for k, v in sweep.axes.items()},
            "settings": sweep.settings, "cells": table, "runs": runs}


def _number(x: float) -> str:
    return f"{x:.4g}"


def render_markdown(report: dict) -> str:
    """The per-cell table: each metric as ``mean +- sd [min, max]`` over the seeds."""
    metrics = TRAINERS[report["trainer"]].metrics
    axes = [k for k in report["grid"] if k != "seeds"]
    lines = [f"# Sweep: {report['trainer']} ({report['file']})", "",
             f"{len(report['runs'])} runs; settings: {report['settings'] or 'none'}; "
             "each metric is mean +- sample sd [min, max] over the seeds.", "",
             "| " + " | ".join(axes + ["seeds"] + list(metrics)) + " |",
             "|" + "---|" * (len(axes) + 1 + len(metrics))]
    for cell in report["cells"]:
        shown = []
        for m in metrics:
            s = cell["metrics"].get(m)
            shown.append(f"{_number(s['mean'])} +- {_number(s['sd'])} [{_number(s['min'])}, {_number(s['max'])}]"
                         if s else "-")
        lines.append("| " + " | ".join([str(cell[a]) for a in axes] + [str(len(cell["seeds"]))] + shown) + " |")
    return "\n".join(lines) + "\n"


def render_csv(report: dict) -> str:
    """One row per run: the grid values and the metrics."""
    fields = list(report["grid"]) + list(TRAINERS[report["trainer"]].metrics)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows(report["runs"])
    return buf.getvalue()


def run_sweep(sweep: Sweep, out: Path, executor=1, force: tuple[str, ...] = (), log=print) -> dict:
    """Run (or take from the cache) every step, then write ``report.md``, ``report.json`` and
    ``runs.csv`` into ``out``."""
    from learners.reproduce.pipeline import Pipeline
    from pe_game.atomic import write_json_atomic, write_text_atomic

    pipe = Pipeline(out, force=force, jobs=executor, log=log)
    try:
        pipe.log(f"sweep {sweep.path}: {len(sweep.cells())} runs of {sweep.trainer}")
        results = pipe.run(sweep_steps(sweep))
        report = build_report(sweep, results)
        write_json_atomic(out / "report.json", report)
        write_text_atomic(out / "report.md", render_markdown(report))
        write_text_atomic(out / "runs.csv", render_csv(report))
        pipe.log(f"report: {out / 'report.md'}, report.json and runs.csv")
    finally:
        pipe.close()
    return report


# -- command line --------------------------------------------------------------------------------


def add_arguments(parser) -> None:
    parser.add_argument("sweep", metavar="SWEEP.toml", type=Path,
                        help="the sweep file: trainer, maps and the values of each axis, [set] settings "
                        "(examples/sweeps/*.toml; README, Running on a Ray cluster)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default runs/sweep/NAME of the file)")
    add_executor_arguments(parser)
    parser.add_argument("--force", metavar="STEP", action="append", default=[],
                        help="redo a run (or every run under a prefix, e.g. smp/env1); repeatable")


def run(args) -> int:
    sweep = load_sweep(args.sweep)
    names = [s.name for s in sweep_steps(sweep)]
    for f in args.force:
        if not any(n == f or n.startswith(f.rstrip("/") + "/") for n in names):
            raise SweepError(f"--force {f!r}: no run of {args.sweep} is named so or lies under it "
                             f"(runs are named like {names[0]})")
    executor = executor_from_args(args)
    out = args.out or Path("runs") / "sweep" / args.sweep.stem
    with run_failures():
        try:
            executor.start()  # a cluster that cannot be joined fails before anything is written
            report = run_sweep(sweep, out, executor, tuple(args.force))
        finally:
            executor.close()
    print(render_markdown(report), end="")
    return 0
