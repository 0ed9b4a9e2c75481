"""``pe-game train selfplay MAP``: min-max self-play of both players from their SMPs.

The algorithm and the files a run writes are described in :mod:`learners.selfplay`. The initial
networks default to the SMPs that ``pe-game train smp MAP --agent AGENT --res R`` writes
(``runs/smp/MAP/resR/AGENT.safetensors``); ``--evader-init`` / ``--pursuer-init`` take any player
checkpoint of the same game (a file, or a folder holding ``AGENT.safetensors``, e.g. a previous
run's ``best/``). Every other setting of :class:`~learners.selfplay.SelfPlayConfig` is given
with ``--set KEY=VALUE`` or a ``--preset`` of ``learners/presets/selfplay.toml``. A first
Ctrl-C stops after the current iteration, which is saved; ``--resume`` continues it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from learners.config import add_config_arguments, add_run_arguments, config_from_args
from learners.selfplay import SelfPlayConfig, train
from pe_game.maps import load_map

PRESETS = Path(__file__).parents[1] / "presets" / "selfplay.toml"
#: The settings with a flag of their own; the rest through --set.
FLAGS = ("res", "iterations", "episodes", "seed", "evader_init", "pursuer_init")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("map", metavar="MAP", help="built-in map (env1..env4) or a map .toml path")
    add_config_arguments(parser, SelfPlayConfig, flags=FLAGS, presets=PRESETS)
    add_run_arguments(parser, "run folder (default runs/selfplay/MAP/resR)")


def run(args: argparse.Namespace) -> int:
    cfg = dataclasses.replace(config_from_args(SelfPlayConfig, args), map=str(args.map)).validate()
    out = args.out or Path("runs") / "selfplay" / load_map(cfg.map).name / f"res{cfg.res}"
    res = train(cfg, out, resume=args.resume, overwrite=args.overwrite, progress=not args.no_progress)
    s = res.summary
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        state = "interrupted (continue with --resume)" if res.interrupted else "done"
        print(f"{s['map']} res {s['res']}: self-play {state} after {s['iterations']} iterations, "
              f"{s['seconds']:.1f} s; exploitability = mean gap over {s['visible_states']} visible states "
              f"(time steps, H = {s['horizon']}):")
        print(f"  {'player':<8} {'SMP':>9} {'final':>9} {'best':>9} {'(iter)':>7} {'exploitable SMP -> final':>26}")
        for agent, p in s["players"].items():
            print(f"  {agent:<8} {p['smp_mean_gap']:>9.4f} {p['final_mean_gap']:>9.4f} {p['best_mean_gap']:>9.4f} "
                  f"{p['best_iteration']:>7d} {p['smp_exploitable_share']:>12.1%} -> {p['final_exploitable_share']:<8.1%}")
        print(f"  curve {out / 'curve.png'} (.csv); players {out / 'final'}/ and {out / 'best'}/ "
              f"(policy kind: {{kind = \"selfplay\", checkpoint = \"{out / 'best'}\"}})")
    return 130 if res.interrupted else 0
