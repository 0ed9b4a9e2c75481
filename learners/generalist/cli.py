"""``pe-game train generalist DATA --val MAPS``: map-conditioned networks of both players, trained
on a multi-map data set, selected on validation maps, evaluated on three sets of maps.

Every setting of :class:`~learners.generalist.config.GeneralistConfig` is given with
``--set KEY=VALUE`` or a ``--preset`` of ``learners/presets/generalist.toml``. After training the
best pair is measured (:mod:`learners.generalist.measure`) on the first ``eval_train_maps``
training maps, on the ``heldout`` maps and on the four built-in thesis maps (never trained on or
selected on), and again with both players playing the search of depth ``--search`` (default 4,
:mod:`learners.search`); ``eval.json`` and ``eval.md`` in the run folder hold the figures.
``--evaluate`` measures a finished run's published pair again without training.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from learners.config import add_config_arguments, config_from_args
from learners.generalist.config import GeneralistConfig
from learners.generalist.measure import map_figures, markdown, set_figures
from learners.generalist.model import load_generalist
from learners.generalist.training import (
    RUN_KIND,
    GeneralistResult,
    bound,
    load_data,
    solved_maps,
    train,
)
from learners.runs import RunDirError, RunFolder, identity_diff
from learners.search import DEFAULT_SEARCH, SearchSettings, solution_players
from pe_game.atomic import write_json_atomic, write_text_atomic
from pe_game.policies.base import AGENTS
from pe_game.solver import solve

PRESETS = Path(__file__).parents[1] / "presets" / "generalist.toml"
FLAGS = ("val", "heldout", "train_maps", "epochs", "seed")
THESIS_MAPS = ("env1", "env2", "env3", "env4")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", metavar="DATA", help="folder of a multi-map data set (pe-game dataset multimap)")
    add_config_arguments(parser, GeneralistConfig, flags=FLAGS, presets=PRESETS)
    parser.add_argument("--no-thesis", action="store_true", help="skip the evaluation on the four thesis maps")
    parser.add_argument("--search", type=int, default=DEFAULT_SEARCH, metavar="D",
                        help=f"also evaluate both players playing the search of depth D (0: none; default {DEFAULT_SEARCH}; "
                             f"the policy kind's field 'search')")
    parser.add_argument("--out", type=Path, help="run folder (default runs/generalist/DATA-nTRAIN_MAPS)")
    parser.add_argument("--overwrite", action="store_true", help="replace the run held by --out")
    parser.add_argument("--evaluate", action="store_true",
                        help="measure the best pair of the finished run in --out again, without training (give the "
                             "run's settings; e.g. to add --search)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def evaluate(res, cfg: GeneralistConfig, thesis: bool, search: int = 0) -> dict:
    """The evaluation report of a trained pair (training, held-out and thesis maps); with ``search``
    > 0 each set also as ``"SET, search D"``, both players playing the search of that depth."""
    data, nets = res.data, res.nets
    train_sols = [solve(g.map, g.res, rule=data.game["rule"], pursuer_stay=data.game["pursuer_stay"])
                  for g in data.grids[: cfg.eval_train_maps]]
    sets = {"training maps": train_sols,
            "held-out generated maps": solved_maps(cfg.heldout, data.game, cfg.raster, "heldout", data.digests),
            "thesis maps": solved_maps(",".join(THESIS_MAPS), data.game, cfg.raster, "thesis maps", data.digests)
            if thesis else []}
    rows = {name: [map_figures(sol, bound(nets, sol), cfg.horizon) for sol in sols] for name, sols in sets.items()}
    if search:
        rows |= {f"{name}, search {search}": [map_figures(sol, solution_players(bound(nets, sol), sol, SearchSettings(search)), cfg.horizon)
                                                 for sol in sols]
                 for name, sols in sets.items()}
    return {"train_maps": len(data.grids), "horizon": cfg.horizon, "game": data.game, "best": res.best,
            "seconds": round(res.seconds, 2), "search": search, "sets": rows,
            "summary": {k: set_figures(v) for k, v in rows.items()}}


def write_evaluation(res, cfg: GeneralistConfig, out: Path, thesis: bool, search: int = 0) -> dict:
    """:func:`evaluate` with the run's settings and curve, written to ``out/eval.json`` and ``out/eval.md``."""
    report = evaluate(res, cfg, thesis, search) | {"settings": cfg.identity(), "curve": res.curve,
                                                   "interrupted": res.interrupted}
    write_json_atomic(Path(out) / "eval.json", report)
    write_text_atomic(Path(out) / "eval.md", markdown(report))
    return report


def finished_run(cfg: GeneralistConfig, out: Path) -> GeneralistResult:
    """The result of the finished run in ``out`` (its published ``best/`` pair, curve and training
    time), for an evaluation without training; the run must have ``cfg``'s settings."""
    folder = RunFolder(out, RUN_KIND)
    diffs = identity_diff({"settings": cfg.identity()}, folder.held_identity())
    if diffs:
        raise RunDirError(f"{out} holds a run of other settings (differs in: {'; '.join(diffs[:4])}); give its settings")
    nets, metas = {}, {}
    for a in AGENTS:
        nets[a], metas[a] = load_generalist(out / "best" / f"{a}.safetensors", {"agent": a})
    try:
        before = json.loads((out / "eval.json").read_text())
    except (OSError, ValueError):
        before = {}
    best = {"epoch": metas["evader"].get("epoch"), "val_nash_conv": metas["evader"].get("val_nash_conv")}
    return GeneralistResult(before.get("curve", []), before.get("best", best), nets, load_data(cfg), [],
                            float(before.get("seconds", 0.0)), out)


def run(args: argparse.Namespace) -> int:
    cfg = dataclasses.replace(config_from_args(GeneralistConfig, args), data=str(args.data)).validate()
    SearchSettings(args.search).check("--search")
    out = args.out or Path("runs") / "generalist" / f"{Path(cfg.data).name}-n{cfg.train_maps or 'all'}"
    res = finished_run(cfg, out) if args.evaluate else train(cfg, out, overwrite=args.overwrite,
                                                              progress=not args.no_progress)
    report = write_evaluation(res, cfg, out, not args.no_thesis, args.search)
    if args.json:
        print(json.dumps({k: report[k] for k in ("train_maps", "best", "seconds", "summary")}, indent=1))
        return 130 if res.interrupted else 0
    print(f"generalist: {report['train_maps']} training maps, best epoch {res.best['epoch']} (validation mean NashConv "
          f"{res.best['val_nash_conv']:.3f}), {res.seconds:.1f} s of training")
    for name, s in report["summary"].items():
        if s["maps"]:
            print(f"  {name} ({s['maps']}): median NashConv {s['nash_conv_median']:.3f}, optimal evader "
                  f"{s['evader_optimal']:.1%} / pursuer {s['pursuer_optimal']:.1%}, holds >= 90 % on {s['hold90_share']:.0%}")
    print(f"  {Path(out) / 'eval.md'} (.json); players {Path(out) / 'best'}/ "
          f"(policy kind: {{kind = \"generalist\", checkpoint = \"{Path(out) / 'best'}\"}})")
    return 130 if res.interrupted else 0
