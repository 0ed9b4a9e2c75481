"""``pe-game sweep SWEEP.toml``: a grid of training runs on the pipeline, and its mean +- sd table.

A sweep file names a trainer of :data:`learners.reproduce.trainers.TRAINERS` and the values of
each grid axis::

    trainer = "smp"                  # smp, rl, distill or minimax
    maps = ["env1", "env2"]
    res = [1]                        # smp, distill, minimax (default [1])
    agents = ["evader", "pursuer"]   # smp only (default both)
    algos = ["rmp", "irmp"]          # rl only (default ["rmp"]; wins over a preset's algo)
    presets = ["thesis"]             # presets of learners/presets/TRAINER.toml (default: the
                                     # defaults, "thesis" for smp and rl, "defaults" for the others)
    seeds = [0, 1, 2]                # default [0]
    test_games = 32                  # distill, minimax: held-out offset games measured (default 32)
    [set]                            # settings of every run, as with --set (optional)
    epochs = 5

Every (map, resolution, agent or algorithm, preset, seed) is one step of a
:class:`learners.reproduce.pipeline.Pipeline` in ``OUT/steps/TRAINER/...``, made by the same
builder and step functions as ``pe-game reproduce``'s training runs
(:func:`learners.reproduce.trainers.training_step`) -- cached by digest, resumable, run inline, in
processes or on Ray. The report groups the runs by grid cell (every axis but the seed):
``report.md`` and ``report.json`` hold each metric's n, mean, sample standard deviation (0 for
one run), min and max per cell; ``runs.csv`` one row per run. The two-sided trainers' metrics
are the greedy pair's exact NashConv on the cell game and its mean over the held-out offset
games, the pursuer's held share of the infinite-``E`` states (cell game, mean over the offset
games), the share of offset games it holds >= 99 % in, and the training seconds.
"""

from __future__ import annotations

import csv
import io
import itertools
import statistics
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from learners.executors import add_executor_arguments, executor_from_args, run_failures
from learners.reproduce.trainers import TRAINERS, configure, training_step

#: The keys of every sweep file (each trainer adds its axes and options).
COMMON = ("trainer", "maps", "presets", "seeds", "set")


class SweepError(ValueError):
    """A sweep file is unreadable or has an unknown key, a wrong value or an empty grid axis."""


# -- the sweep file ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file: the trainer's name, each axis' values (file keys), the settings and
    the trainer's options (file keys -> value)."""

    path: Path
    trainer: str
    axes: dict
    settings: dict
    options: dict = field(default_factory=dict)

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


def _axes(path: Path, data: dict, name: str) -> dict:
    """Each grid axis' values: maps, the trainer's own axes, presets, seeds."""
    trainer = TRAINERS[name]
    if "maps" not in data:
        raise SweepError(f"{path}: maps is missing (e.g. maps = [\"env1\"])")
    axes = {"maps": _values(path, "maps", data["maps"], str)}
    for key, (_, default, allowed) in trainer.axes.items():
        axes[key] = _values(path, key, data.get(key, list(default)), type(default[0]))
        bad = [v for v in axes[key] if v not in allowed]
        if bad:
            raise SweepError(f"{path}: {key}: {bad[0]!r} is not one of {', '.join(map(str, allowed))}")
    axes["presets"] = _values(path, "presets", data.get("presets", [trainer.base]), str)
    axes["seeds"] = _values(path, "seeds", data.get("seeds", [0]), int)
    presets = trainer.preset_table()
    for preset in axes["presets"]:
        if preset not in presets:
            raise SweepError(f"{path}: presets: {preset!r} is not in {trainer.presets.name} "
                             f"(presets: {', '.join(sorted(presets))})")
    return axes


def _options(path: Path, data: dict, name: str) -> dict:
    options = {}
    for key, (_, default, least) in TRAINERS[name].options.items():
        value = data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise SweepError(f"{path}: {key} = {value!r}: expected an integer >= {least}")
        options[key] = value
    return options


def _check_maps(path: Path, name: str, maps: tuple[str, ...]) -> None:
    """Every map loads (an RL map is a task file: ``scenarios/rl``)."""
    for m in maps:
        try:
            if name == "rl":
                from learners.rl.task import load_task

                load_task(m)
            else:
                from pe_game.maps import load_map

                load_map(m)
        except ValueError as exc:
            raise SweepError(f"{path}: maps: {exc}") from None


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file: its keys, axes, options and maps, and every run's
    configuration (built and checked as its step will, so a bad key or value fails here, in one
    line naming the file and key, before anything runs)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(f"{path}: unreadable sweep file ({exc})") from None
    name = data.get("trainer")
    if name not in TRAINERS:
        raise SweepError(f"{path}: trainer = {name!r}: expected one of {', '.join(TRAINERS)}")
    trainer = TRAINERS[name]
    known = COMMON + tuple(trainer.axes) + tuple(trainer.options)
    for key in data:
        if key not in known:
            raise SweepError(f"{path}: unknown key {key!r} for trainer {name!r} (known: {', '.join(known)})")
    axes = _axes(path, data, name)
    settings = data.get("set", {})
    if not isinstance(settings, dict):
        raise SweepError(f"{path}: set = {settings!r}: expected a table ([set])")
    sweep = Sweep(path, name, axes, settings, _options(path, data, name))
    _check_maps(path, name, axes["maps"])
    _check_configs(sweep)
    return sweep


def _check_configs(sweep: Sweep) -> None:
    """Build each distinct run configuration (the grid values that are configuration fields
    applied last) and check it; a bad setting is one line naming the file."""
    trainer = TRAINERS[sweep.trainer]
    names = {f.name for f in fields(trainer.config_class())}
    seen = set()
    for step in sweep_steps(sweep):
        kw = step.kwargs
        given = tuple(sorted((k, v) for k, v in kw.items() if k in names))
        if (kw["preset"], given) in seen:
            continue
        seen.add((kw["preset"], given))
        cfg = configure(sweep.trainer, kw["preset"], sweep.settings, kw["preset_settings"], str(sweep.path))
        try:
            trainer.check(replace(cfg, **dict(given)))
        except ValueError as exc:
            raise SweepError(f"{sweep.path}: run {step.name}: {exc}") from None


# -- steps and report ----------------------------------------------------------------------------


def _label(sweep: Sweep, cell: dict) -> tuple[str, ...]:
    """The parts of a cell's step name (every axis but the seed)."""
    parts = []
    for key, value in cell.items():
        if key != "seeds":
            parts.append(f"res{value}" if key == "res" else str(value))
    return tuple(parts)


def sweep_steps(sweep: Sweep) -> list:
    """One pipeline step per grid point (:func:`learners.reproduce.trainers.training_step`), named
    ``TRAINER/MAP/.../PRESET/sSEED``; the preset's settings are in its keyword arguments, so
    editing a preset redoes the runs that use it."""
    trainer = TRAINERS[sweep.trainer]
    presets = trainer.preset_table()
    steps = []
    for cell in sweep.cells():
        kwargs = {"map": cell["maps"], "preset": cell["presets"], "seed": cell["seeds"], "settings": sweep.settings,
                  "preset_settings": presets[cell["presets"]]}
        kwargs |= {trainer.axes[key][0]: cell[key] for key in trainer.axes}
        kwargs |= {trainer.options[key][0]: value for key, value in sweep.options.items()}
        name = "/".join((sweep.trainer, *_label(sweep, cell), f"s{cell['seeds']}"))
        steps.append(training_step(sweep.trainer, name, kwargs))
    return steps


def _stats(values: list[float]) -> dict:
    n = len(values)
    sd = statistics.stdev(values) if n > 1 else 0.0
    return {"n": n, "mean": statistics.fmean(values), "sd": sd, "min": min(values), "max": max(values)}


def build_report(sweep: Sweep, results: dict) -> dict:
    """``{"trainer", "file", "grid", "settings", "options", "cells": [...], "runs": [...]}`` from the
    step results (each run's metrics: :attr:`learners.reproduce.trainers.Trainer.measure`)."""
    trainer = TRAINERS[sweep.trainer]
    metrics = trainer.metrics
    runs, cells = [], {}
    for step, cell in zip(sweep_steps(sweep), sweep.cells(), strict=True):
        measured = trainer.measure(results[step.name])
        row = {k: v for k, v in cell.items()} | {m: measured.get(m) for m in metrics}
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
            "settings": sweep.settings, "options": sweep.options, "cells": table, "runs": runs}


def _number(x: float) -> str:
    return f"{x:.4g}"


def render_markdown(report: dict) -> str:
    """The per-cell table: each metric as ``mean +- sd [min, max]`` over the seeds."""
    metrics = TRAINERS[report["trainer"]].metrics
    axes = [k for k in report["grid"] if k != "seeds"]
    lines = [f"# Sweep: {report['trainer']} ({report['file']})", "",
             f"{len(report['runs'])} runs; settings: {report['settings'] or 'none'}; "
             + "".join(f"{k} = {v}; " for k, v in report.get("options", {}).items()) +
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
    columns = list(report["grid"]) + list(TRAINERS[report["trainer"]].metrics)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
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
        steps = sweep_steps(sweep)
        pipe.check(steps)  # too few CPUs on a cluster: refused before the folder is written
        pipe.log(f"sweep {sweep.path}: {len(sweep.cells())} runs of {sweep.trainer}")
        results = pipe.run(steps)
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
