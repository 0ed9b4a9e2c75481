"""``pe-game train minimax MAP``: min-max RL of both players from play alone.

The algorithm and the files a run writes are described in :mod:`learners.minimax`. Every setting
of :class:`~learners.minimax.MinimaxConfig` is given with ``--set KEY=VALUE`` or a ``--preset``
of ``learners/presets/minimax.toml``. A first Ctrl-C stops after the current round, which is
measured and saved; ``--resume`` continues it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from learners.config import add_config_arguments, add_run_arguments, config_from_args
from learners.minimax import MinimaxConfig, train
from pe_game.maps import load_map

PRESETS = Path(__file__).parents[1] / "presets" / "minimax.toml"
#: The settings with a flag of their own; the rest through --set.
FLAGS = ("res", "moves", "rounds", "max_seconds", "seed")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("map", metavar="MAP", help="built-in map (env1..env4) or a map .toml path")
    add_config_arguments(parser, MinimaxConfig, flags=FLAGS, presets=PRESETS)
    add_run_arguments(parser, "run folder (default runs/minimax/MAP/resR, resR-m8 with --moves 8)")


def run(args: argparse.Namespace) -> int:
    cfg = dataclasses.replace(config_from_args(MinimaxConfig, args), map=str(args.map)).validate()
    game_map = load_map(cfg.map)
    suffix = cfg.rules(game_map).suffix()  # a variant's run never shares the default game's folder
    out = args.out or Path("runs") / "minimax" / game_map.name / f"res{cfg.res}{suffix}"
    res = train(cfg, out, resume=args.resume, overwrite=args.overwrite, progress=not args.no_progress)
    s = res.summary
    if args.json:
        print(json.dumps(s, indent=1))
        return 130 if res.interrupted else 0
    state = "interrupted (continue with --resume)" if res.interrupted else "done"
    f, b = s["final"], s["best"]
    print(f"{s['map']} res {s['res']}: min-max RL {state} after {s['rounds']} rounds, {s['seconds']:.1f} s of training "
          f"({s['cpu_seconds']:.1f} s CPU); "
          f"exact NashConv over {s['visible_states']} visible cell states (time steps, H = {s['horizon']}):")
    print(f"  final (round {f['round']}): {f['nash_conv']:.4f} (evader {f['evader_mean_gap']:.4f}, "
          f"pursuer {f['pursuer_mean_gap']:.4f}), pursuer holds {f['held_share']:.1%} of the infinite-E states{_off(f, s)}")
    o = s["oracle_best"]
    print(f"  best  (round {b['round']}, chosen without the oracle: least population gap, {b['population_gap']:.4f}): "
          f"{b['nash_conv']:.4f}, holds {b['held_share']:.1%}{_off(b, s)}")
    print(f"  (the oracle's pick would be round {o['round']}: {o['nash_conv']:.4f})")
    print(f"  curve {out / 'curve.png'} (.csv); players {out / 'final'}/ and {out / 'best'}/ "
          f"(policy kind: {{kind = \"minimax\", checkpoint = \"{out / 'best'}\"}})")
    return 130 if res.interrupted else 0


def _off(figures: dict, s: dict) -> str:
    """The off-centre figures of a summary entry, as a clause (empty without offset games)."""
    if figures.get("offset_nash_conv") is None:
        return ""
    return (f"; off-centre ({s['offset_games']} shifted-lattice games): NashConv {figures['offset_nash_conv']:.4f}, "
            f"holds {figures['offset_held_share']:.1%}, {figures['offset_held_enough_share']:.0%} of games held >= 99 %")
