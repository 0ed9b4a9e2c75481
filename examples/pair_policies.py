"""Pair two policies in Python, without a scenario file, and score them against the exact E.

    python examples/pair_policies.py            # DMP evader vs random pursuer on env1
    python examples/pair_policies.py --games 50 --map env3
"""

from __future__ import annotations

import argparse

import numpy as np

from pe_game.game import Game, play
from pe_game.policies import PolicyContext, make_policy
from pe_game.states import visible_cell_states


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", default="env1")
    parser.add_argument("--games", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    game = Game(args.map, res=1)
    evader = make_policy("dmp", PolicyContext("evader", game.map, 1))
    pursuer = make_policy({"kind": "random", "seed": args.seed}, PolicyContext("pursuer", game.map, 1))

    states = visible_cell_states(game, np.random.default_rng(args.seed), args.games, replace=False)
    result = play(game, evader, pursuer, states[:, :2], states[:, 2:], horizon=100, seed=args.seed)
    truth = game.escape_length(states[:, :2], states[:, 2:])  # E of the initial cells, -1 = infinite

    finite = truth >= 0
    print(f"{args.games} games on {args.map}: DMP evader vs random pursuer")
    print(f"  optimal pursuer (E finite):   mean E = {truth[finite].mean():.2f} over {finite.sum()} games")
    print(f"  random pursuer, same games:   mean escape = {result.escape[finite].mean():.2f}")
    print(f"  E infinite but random pursuer lost sight: {(~finite & (result.escape >= 0)).sum()} "
          f"of {(~finite).sum()} games")


if __name__ == "__main__":
    main()
