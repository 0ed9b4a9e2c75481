"""Train the two SMPs of a map (thesis chapter 4) and run the four thesis evaluation scenarios.

The training is the thesis set-up, the defaults of :class:`learners.smp.TrainConfig`: the thesis
network, Adam at 1e-3, batches of 256, an 80/20 split and the best validation epoch kept (at most
1000 epochs, early stopping as ``pe-game train smp``). On env1 at res 1 this gives the validation
accuracies of ``pe-game reproduce --quick`` (86.78 % and 95.44 %; thesis 85.89 % and 86.62 %).

    python examples/train_and_evaluate_smp.py                      # env1 res 1, thesis settings
    python examples/train_and_evaluate_smp.py --epochs 20 --out /tmp/smp
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from learners.datasets import build_dataset
from learners.smp import TrainConfig, train_smp, write_outputs
from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.scenario import load_scenario
from pe_game.resources import scenarios_dir
from pe_game.solver import solve


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", default="env1")
    parser.add_argument("--res", type=int, default=1)
    parser.add_argument("--epochs", type=int, help="at most this many epochs (default: the thesis set-up's)")
    parser.add_argument("--out", default="runs/smp", help="checkpoint root (the scenarios' default)")
    args = parser.parse_args(argv)

    torch.set_num_threads(1)  # small networks: one thread is fastest unless the machine is idle
    sol = solve(args.map, args.res)
    checkpoints = {}
    for agent in ("evader", "pursuer"):
        cfg = TrainConfig() if args.epochs is None else TrainConfig(epochs=args.epochs)
        result = train_smp(build_dataset(sol, agent), cfg)
        checkpoints[agent] = str(write_outputs(result, args.out)["checkpoint"].resolve())
        s = result.summary
        print(f"SMP {agent}: {s['epochs_run']} epochs in {s['seconds']:.1f} s, "
              f"validation accuracy {100 * s['val_acc']:.2f} % (thesis {s['thesis']['val_acc'] if s['thesis'] else '-'} %)")

    for kind in ("evader", "pursuer", "simultaneous", "generalization"):
        path = scenarios_dir() / args.map / f"res{args.res}" / f"{kind}.toml"
        plain = load_scenario(path)
        overrides = {f"{a}.checkpoint": checkpoints[a] for a in ("evader", "pursuer")
                     if getattr(plain, a)["kind"] == "smp"}
        result = run_scenario(load_scenario(path, overrides))
        thesis = plain.thesis.get("confusion")
        print(f"{kind:>15}: {result.confusion()}" + (f"   thesis X/Y/Z/W = {thesis}" if thesis else ""))
    print(f"checkpoints in {Path(args.out).resolve()}")


if __name__ == "__main__":
    main()
