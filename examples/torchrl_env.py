"""Use the game from torchrl: the PettingZoo env through PettingZooWrapper (one group per player),
and the batched env (N games stepped as arrays), both with a masked random policy.

    python examples/torchrl_env.py
    python examples/torchrl_env.py --games 4096 --steps 200
"""

from __future__ import annotations

import argparse
import time
import warnings

import torch
from tensordict.nn import TensorDictModule
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import check_env_specs
from torchrl.modules import MaskedCategorical

from pe_game.envs.batched import BatchedTrackingEnv
from pe_game.envs.parallel import TrackingEnv


class MaskedRandom(torch.nn.Module):
    """Uniform over the legal actions of both groups."""

    def forward(self, mask_e: torch.Tensor, mask_p: torch.Tensor):
        return tuple(MaskedCategorical(logits=torch.zeros(m.shape), mask=m).sample() for m in (mask_e, mask_p))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--games", type=int, default=256, help="batch size of the batched env")
    parser.add_argument("--steps", type=int, default=50, help="env steps (two per time step)")
    args = parser.parse_args(argv)
    torch.manual_seed(0)

    policy = TensorDictModule(
        MaskedRandom(),
        in_keys=[("evader", "action_mask"), ("pursuer", "action_mask")],
        out_keys=[("evader", "action"), ("pursuer", "action")],
    )

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = PettingZooWrapper(TrackingEnv(map="env1", horizon=20), use_mask=True)
    check_env_specs(env, seed=0)
    data = env.rollout(args.steps, policy)
    print(f"PettingZooWrapper: groups {sorted(env.group_map)}, rollout of {data.shape[0]} env steps, "
          f"pursuer reward {data['next', 'pursuer', 'reward'].sum().item():.0f}")

    batched = BatchedTrackingEnv("env3", res=1, num_envs=args.games, horizon=100, seed=0)
    check_env_specs(batched)
    t0 = time.perf_counter()
    data = batched.rollout(args.steps, policy, break_when_any_done=False)
    seconds = time.perf_counter() - t0
    print(f"BatchedTrackingEnv: {args.games} games x {args.steps} env steps in {seconds:.2f} s "
          f"({args.games * args.steps / 2 / seconds:,.0f} game time steps/s including the policy and torchrl overhead)")


if __name__ == "__main__":
    main()
