"""``pe-game`` commands contributed by the learners: ``dataset``, ``reproduce``, ``sweep``, ``rl-eval`` and ``train {smp,rl,cppo,distill,minimax,generalist}``.

Each learner command module exposes ``add_arguments(parser)`` and ``run(args) -> int``; the
table below wires them into the CLI (``pe_game`` finds this module through the
``pe_game.commands`` entry point, so it never imports ``learners`` itself).
"""

from __future__ import annotations

import importlib

from pe_game.cli.base import add_parser, add_word_command, make_lazy

#: top-level commands: name -> (module, help, examples)
TOP_LEVEL: dict[str, tuple[str, str, str]] = {}
TOP_LEVEL["dataset"] = ("learners.dataset_cli", "build the SMP data sets of a map from its DMPs (thesis 4.2)", "  pe-game dataset env1                       runs/datasets/env1/res1/{evader,pursuer}.npz + labels.png\n  pe-game dataset env3 --res 2 --out data    data/env3/res2/...\n  pe-game dataset env1 --json                sizes and label counts as one JSON object\n  pe-game dataset env1 --slip 0.1            the slip game's sets, labelled by the slip DMPs: runs/datasets/env1/res1-s0.1/\n  pe-game dataset multimap runs/maps/s0      many maps, exact labels, sharded (see 'pe-game dataset multimap --help')\n")
TOP_LEVEL["reproduce"] = ("learners.reproduce.cli", "the thesis pipeline end to end, side by side with its numbers", "  pe-game reproduce --quick                  env1 end to end (the README's main job), runs/reproduce-quick/report/report.md\n  pe-game reproduce --full --jobs 2          every thesis map and resolution with thesis budgets\n  pe-game reproduce --quick --force smp      retrain the SMPs, reuse every other cached step\n  pe-game reproduce --full --maps env1,env3 --out runs/rep\n  pe-game reproduce --full --ray HEAD_IP:6379     every step a task on that Ray cluster\n")
TOP_LEVEL["rl-eval"] = ("learners.rl.evaluate", "the thesis' complementary evaluation of pursuer checkpoints against the loop evader (Figs. 5.14-5.30)", "  pe-game rl-eval env1 --policy SMP=runs/smp/env1/res1/pursuer.safetensors --policy RMP=runs/rl/env1/rmp-generalized-s0/best.safetensors\n  pe-game rl-eval env3 --policy best=runs/rl/env3/rmp-generalized+entropy+ppo+select200-s0/best.safetensors --positions continuous\n  pe-game rl-eval env1 --policy RMP=PATH --write-scenarios scenarios/rl/env1\n")
TOP_LEVEL["sweep"] = ("learners.sweep", "a grid of training runs (maps x resolutions x algorithms or presets x seeds), mean +- sd per cell", "  pe-game sweep examples/sweeps/smp-seeds.toml             runs/sweep/smp-seeds/report.md, report.json, runs.csv\n  pe-game sweep examples/sweeps/rl-algos.toml --jobs 2    two runs at a time in local processes\n  pe-game sweep examples/sweeps/rl-algos.toml --ray auto  each run a task on the Ray cluster running here\n")
#: words that start a command of their own after a top-level one: (command, word) -> (module, help, examples)
WORDS: dict[tuple[str, str], tuple[str, str, str]] = {}
WORDS[("dataset", "multimap")] = ("learners.multimap", "exact labels of both players on many maps, sharded and resumable", "  pe-game dataset multimap runs/maps/s0 --out runs/datasets/multimap/s0 --jobs 2\n")
#: ``train`` subcommands: name -> (module, help, examples)
TRAIN: dict[str, tuple[str, str, str]] = {}
TRAIN["smp"] = ("learners.smp_cli", "train a supervised motion policy (thesis chapter 4) on the DMP data set", "  pe-game train smp env1 --agent evader                  thesis set-up: runs/smp/env1/res1/evader.*\n  pe-game train smp env1 --agent both --fit all          every state, until all DMP decisions are reproduced\n  pe-game train smp env1 --agent both --preset deployment   fit all with a cosine learning rate\n  pe-game train smp env2 --agent pursuer --res 3 --set optimizer=adamw --set patience=none\n  pe-game train smp env1 --agent pursuer --offset-games 8 --set lr_schedule=cosine\n  pe-game train smp env1 --agent pursuer --data runs/datasets/env1/res1/pursuer.npz\n  pe-game train smp env1 --agent both --slip 0.1             the slip game: imitate the slip DMPs, runs/smp/env1/res1-s0.1/\n")
TRAIN["rl"] = ("learners.rl.cli", "pursuer deep RL against the loop evader (thesis Algorithms 3, 4, 5: RMP, IRMP, MRMP)", "  pe-game train rl env1 --algo rmp                       Algorithm 3, generalized states, thesis Table 5.1\n  pe-game train rl env1 --algo mrmp --states handpicked   Algorithm 5 from the hand-picked states\n  pe-game train rl env3 --algo irmp --smp runs/smp/env3/res1/pursuer.safetensors\n  pe-game train rl env1 --preset best                     our best variant (PPO + entropy, relative inputs)\n  pe-game train rl env1 --algo rmp --set 'variants=[\"entropy\"]' --set entropy_coef=0.05\n  pe-game train rl env1 --algo rmp --resume               continue an interrupted run (same options)\n")
TRAIN["cppo"] = ("learners.rl.continuous", "pursuer PPO with continuous actions (r, phi) against the loop evader, warm-started from the 8-connectivity DMP displacements", "  pe-game train cppo env1                                runs/rl/env1/cppo-s0: best.safetensors, curve, summary.json\n  pe-game train cppo env1 --updates 400 --seed 1\n  pe-game train cppo env1 --set warm_steps=0             no warm start\n")
TRAIN["distill"] = ("learners.distill.cli", "both players' networks trained on the exact solution (optimal action sets, shifted-lattice games), exact NashConv per epoch", "  pe-game train distill env1                             runs/distill/env1/res1: best/{evader,pursuer}.safetensors, curve\n  pe-game train distill env3 --res 2 --epochs 30\n  pe-game train distill env1 --set offset_games=64 --set growth=1   any setting by name (listed in --help)\n  pe-game train distill env1 --epochs 80 --resume        continue the run in runs/distill/env1/res1 up to 80 epochs\n  pe-game train distill env2 --preset env2               the set-up that meets every env2 res 1 target\n  pe-game train distill env1 --init runs/generalist/DATA-n100/best --offset-games 16 --epochs 4 --set steps=50 --set minibatch=128 --set lr=0.0003 --set dagger_games=0\n                                                         fine-tune the map-conditioned networks on env1 (best/ holds generalist checkpoints)\n")
TRAIN["minimax"] = ("learners.minimax.cli", "min-max RL of both players from play alone (fitted minimax value iteration), exact NashConv curve", "  pe-game train minimax env1                             runs/minimax/env1/res1/{best,final}/ + curve.png\n  pe-game train minimax env1 --preset quick              the short run of the reproduce pipeline\n  pe-game train minimax env3 --max-seconds 900           stop after 15 minutes of training\n  pe-game train minimax env1 --set gamma=0.95 --set nstep=4   any setting by name (listed in --help)\n  pe-game train minimax env1 --rounds 600 --resume       continue the run in runs/minimax/env1/res1\n")
TRAIN["generalist"] = ("learners.generalist.cli", "map-conditioned networks of both players for maps they never saw, trained on a multi-map data set", "  pe-game train generalist runs/datasets/multimap --val runs/maps/s2 --heldout runs/maps/s1   runs/generalist/multimap-nall\n  pe-game train generalist runs/datasets/multimap --val runs/maps/s2 --preset m100\n")


def _loader(module: str):
    def load(parser) -> None:
        mod = importlib.import_module(module)
        mod.add_arguments(parser)
        parser.set_defaults(func=mod.run)

    return load


def register(subparsers) -> None:
    """Add the learners' commands; each imports its module (torch) only when it is used."""
    for name, (module, help_text, examples) in TOP_LEVEL.items():
        parser = make_lazy(add_parser(subparsers, name, help_text, examples), _loader(module))
        for (command, word), (word_module, word_help, word_examples) in WORDS.items():
            if command == name:
                add_word_command(parser, word, word_help, word_examples, _loader(word_module))
    if not TRAIN:
        return
    train = subparsers.add_parser("train", help=f"train a policy ({', '.join(TRAIN)})", description="Train a policy.")
    train_sub = train.add_subparsers(dest="learner", metavar="LEARNER", required=True)
    for name, (module, help_text, examples) in TRAIN.items():
        make_lazy(add_parser(train_sub, name, help_text, examples), _loader(module))
