"""``pe-game train selfplay MAP``: min-max self-play of both players from their SMPs.

The algorithm, the files a run writes and the seeding are described in :mod:`learners.selfplay`.
The initial networks default to the SMPs that ``pe-game train smp MAP --agent AGENT --res R``
writes (``runs/smp/MAP/resR/AGENT.safetensors``); ``--evader-init`` / ``--pursuer-init`` take
any player checkpoint of the same game (a file, or a folder holding ``AGENT.safetensors``, e.g. a
previous run's ``best/``). A progress bar shows the iteration, both exploitabilities and losses;
the run ends with a summary (SMP vs final vs best mean gap per player). Ctrl-C stops after the
last finished iteration, whose checkpoint is on disk; ``--resume`` continues it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from learners.selfplay import EXPLORE, LOSSES, SelfPlayConfig, train
from pe_game.maps import load_map


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = SelfPlayConfig()
    parser.add_argument("map", metavar="MAP", help="built-in map (env1..env4) or a map .toml path")
    parser.add_argument("--res", type=int, default=d.res, help=f"resolution (default {d.res})")
    parser.add_argument("--iterations", type=int, default=d.iterations,
                        help=f"total iterations; with --resume, the total to reach (default {d.iterations})")
    parser.add_argument("--episodes", type=int, default=d.episodes,
                        help=f"games per player per iteration (default {d.episodes})")
    parser.add_argument("--horizon", type=int, default=d.horizon,
                        help=f"H, time steps: episode cap and exploitability horizon (default {d.horizon})")
    parser.add_argument("--loss", default=d.loss, choices=sorted(LOSSES),
                        help="update rule: pairwise (default, regret-weighted better action) or pg (policy gradient)")
    parser.add_argument("--explore", default=d.explore, choices=sorted(EXPLORE),
                        help="where a game's exploring decision is taken: along the greedy game (path) or at its start")
    parser.add_argument("--anchor-evader", type=float, default=d.anchor_evader,
                        help=f"evader's trust-region weight (cross-entropy to the improved greedy table; default {d.anchor_evader})")
    parser.add_argument("--anchor-pursuer", type=float, default=d.anchor_pursuer,
                        help=f"pursuer's trust-region weight (default {d.anchor_pursuer})")
    parser.add_argument("--pursuer-focus", type=float, default=d.pursuer_focus,
                        help=f"share of the pursuer's games started where E is infinite (default {d.pursuer_focus})")
    parser.add_argument("--lr", type=float, default=d.lr, help=f"Adam learning rate (default {d.lr})")
    parser.add_argument("--lr-decay", type=int, default=d.lr_decay, metavar="TAU",
                        help=f"iteration k uses lr / (1 + (k - 1) / TAU); 0 = constant (default {d.lr_decay})")
    parser.add_argument("--optimizer", default=d.optimizer, choices=("adam", "sgd"), help=f"default {d.optimizer}")
    parser.add_argument("--epochs", type=int, default=d.epochs, help=f"passes over an iteration's decisions (default {d.epochs})")
    parser.add_argument("--minibatch", type=int, default=d.minibatch, help=f"decisions per Adam step (default {d.minibatch})")
    parser.add_argument("--seed", type=int, default=d.seed, help=f"seed of every random number (default {d.seed})")
    parser.add_argument("--rule", default=d.rule, choices=("thesis", "interior"), help="visibility rule (default thesis)")
    parser.add_argument("--no-pursuer-stay", action="store_true", help="solve without the pursuer's stay reply (SPEC 2)")
    parser.add_argument("--evader-init", type=Path, help="initial evader network (default runs/smp/MAP/resR/evader.safetensors)")
    parser.add_argument("--pursuer-init", type=Path, help="initial pursuer network (default runs/smp/MAP/resR/pursuer.safetensors)")
    parser.add_argument("--keep", type=int, default=d.keep, help=f"iteration checkpoints kept besides iteration 0; 0 = all (default {d.keep})")
    parser.add_argument("--threads", type=int, default=d.threads, help=f"torch CPU threads (default {d.threads})")
    parser.add_argument("--out", type=Path, help="run folder (default runs/selfplay/MAP/resR)")
    parser.add_argument("--resume", action="store_true", help="continue the run held by --out (same settings)")
    parser.add_argument("--overwrite", action="store_true", help="replace the run held by --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def config_from_args(args: argparse.Namespace) -> SelfPlayConfig:
    """The :class:`~learners.selfplay.SelfPlayConfig` of parsed arguments (validated)."""
    return SelfPlayConfig(
        map=str(args.map), res=args.res, rule=args.rule, pursuer_stay=not args.no_pursuer_stay,
        iterations=args.iterations, episodes=args.episodes, horizon=args.horizon, loss=args.loss, lr=args.lr,
        lr_decay=args.lr_decay, optimizer=args.optimizer, explore=args.explore, anchor_evader=args.anchor_evader, anchor_pursuer=args.anchor_pursuer,
        pursuer_focus=args.pursuer_focus,
        epochs=args.epochs, minibatch=args.minibatch, seed=args.seed, keep=args.keep, threads=args.threads,
        evader_init=None if args.evader_init is None else str(args.evader_init),
        pursuer_init=None if args.pursuer_init is None else str(args.pursuer_init),
    ).validate()


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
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
        print(f"  curve {out / 'curve.png'} (.csv, .json); players {out / 'final'}/ and {out / 'best'}/ "
              f"(policy kind: {{kind = \"selfplay\", checkpoint = \"{out / 'best'}\"}})")
    return 130 if res.interrupted else 0
