"""``pe-game train distill MAP``: both players' networks trained on the exact solution of the game.

The algorithm and the files a run writes are described in :mod:`learners.distill`. Every setting
of :class:`~learners.distill.DistillConfig` is given with ``--set KEY=VALUE`` or a ``--preset``
of ``learners/presets/distill.toml``. A first Ctrl-C stops after the current epoch, which is
saved; ``--resume`` continues it. After training, the best pair is measured on the cell game and
on ``--test-games`` held-out shifted-lattice games (``summary.json``, key ``test``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from learners.config import add_config_arguments, add_run_arguments, config_from_args
from learners.distill import DistillConfig, pair_figures, train
from learners.distill.config import MAX_OFFSET_GAMES, DistillError
from learners.nets import NetPolicy
from pe_game.analysis.offsets import check_games
from pe_game.atomic import write_json_atomic
from pe_game.maps import load_map

PRESETS = Path(__file__).parents[1] / "presets" / "distill.toml"
#: The settings with a flag of their own; the rest through --set.
FLAGS = ("res", "epochs", "offset_games", "seed", "init")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("map", metavar="MAP", help="built-in map (env1..env4) or a map .toml path")
    add_config_arguments(parser, DistillConfig, flags=FLAGS, presets=PRESETS)
    parser.add_argument("--test-games", type=int, default=32, metavar="N",
                        help="held-out shifted-lattice games the best pair is measured on (default 32)")
    add_run_arguments(parser, "run folder (default runs/distill/MAP/resR)")


def run(args: argparse.Namespace) -> int:
    cfg = dataclasses.replace(config_from_args(DistillConfig, args), map=str(args.map)).validate()
    if not 1 <= args.test_games <= MAX_OFFSET_GAMES:
        raise DistillError(f"--test-games {args.test_games}: must be between 1 and {MAX_OFFSET_GAMES}")
    test_games = check_games(args.test_games)
    out = args.out or Path("runs") / "distill" / load_map(cfg.map).name / f"res{cfg.res}"
    res = train(cfg, out, resume=args.resume, overwrite=args.overwrite, progress=not args.no_progress)
    s = res.summary
    pols = {a: NetPolicy(net, a, f"distill-{a}") for a, net in res.nets.items()}
    s["test"] = pair_figures(res.solution, pols["evader"], pols["pursuer"], test_games, cfg.horizon)
    write_json_atomic(Path(out) / "summary.json", s)
    if args.json:
        print(json.dumps(s, indent=1))
        return 130 if res.interrupted else 0
    state = "interrupted (continue with --resume)" if res.interrupted else "done"
    c, o = s["test"]["centre"], s["test"]["offsets"]
    print(f"{s['map']} res {s['res']}: distillation {state} after {s['epochs']} epochs, {s['seconds']:.1f} s; "
          f"best epoch {s['best']['epoch']} (exact NashConv, time steps, H = {cfg.horizon}):")
    print(f"  cell game: NashConv {c['nash_conv']:.4f} (evader {c['evader_gap']:.4f}, pursuer {c['pursuer_gap']:.4f}), "
          f"pursuer holds {c['pursuer_held_share']:.1%} of the infinite-E states, {c['pursuer_leaks']} leaks")
    print(f"  {o['games']} held-out offset games: NashConv mean {o['nash_conv']:.4f} (sd {o['nash_conv_sd']:.4f}), "
          f"holds {o['held_share']:.1%} on average, >= 99 % in {o['held_enough_share']:.0%} of the games")
    print(f"  curve {Path(out) / 'curve.png'} (.csv); players {Path(out) / 'best'}/ "
          f"(policy kind: {{kind = \"{'generalist' if cfg.init else 'distill'}\", checkpoint = \"{Path(out) / 'best'}\"}})")
    return 130 if res.interrupted else 0
