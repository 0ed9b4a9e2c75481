"""The ``ppo`` variant (beyond the thesis): torchrl's ClipPPOLoss with a value network and GAE.

In place of the REINFORCE update, ``ppo_epochs`` passes over ``ppo_minibatches`` shuffled
minibatches of the batch's steps minimise :class:`~torchrl.objectives.ClipPPOLoss` (ratio clip
``clip_epsilon``, normalised advantages, critic weight 0.5, gradient norm clipped at 1). The
critic is a :class:`~learners.nets.ThesisMLP` with one output; advantages are GAE(``gamma``,
``gae_lambda``). The behaviour probability ``mu`` of each action is the "old" policy, so
exploration and master transitions enter through the clipped ratio ``pi / mu``. Reaching the
cap is a truncation (the value of the next state is bootstrapped), losing sight a termination.
The ``entropy`` variant becomes the loss' entropy bonus.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value.functional import generalized_advantage_estimate

from learners.rl.config import RLConfig
from learners.rl.episodes import Rollout


def make_ppo_loss(actor: ProbabilisticActor, critic_net: torch.nn.Module, cfg: RLConfig) -> ClipPPOLoss:
    """torchrl ClipPPOLoss over the actor and a ValueOperator around ``critic_net``."""
    critic = ValueOperator(critic_net, in_keys=["observation"], out_keys=["state_value"])
    coef = cfg.entropy_coef if "entropy" in cfg.variants else 0.0
    loss = ClipPPOLoss(
        actor_network=actor,
        critic_network=critic,
        clip_epsilon=cfg.clip_epsilon,
        entropy_bonus=coef > 0,
        entropy_coeff=coef if coef > 0 else None,
        critic_coeff=0.5,
        loss_critic_type="l2",
        normalize_advantage=True,
        functional=False,
    )
    loss.set_keys(
        sample_log_prob="sample_log_prob",
        value="state_value",
        advantage="advantage",
        value_target="value_target",
        action="action",
    )
    return loss


def gae_targets(
    roll: Rollout, critic_net: torch.nn.Module, gamma: float, lmbda: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE advantages and value targets ``(N, T, 1)``: sight lost = terminal, the cap = truncation."""
    n, t = roll.valid.shape
    v = roll.valid
    with torch.no_grad():
        val = critic_net(roll.obs.reshape(-1, 4)).reshape(n, t, 1)
        nval = critic_net(roll.next_obs.reshape(-1, 4)).reshape(n, t, 1)
    lengths = v.sum(1)
    last = torch.zeros_like(v)
    has = lengths > 0
    last[torch.arange(n)[has], lengths[has] - 1] = True
    terminated = (v & (roll.reward == 0)) | ~v
    done = terminated | last
    return generalized_advantage_estimate(
        gamma, lmbda, val, nval, roll.reward[..., None], done[..., None], terminated[..., None], time_dim=-2
    )


def ppo_update(
    loss_mod: ClipPPOLoss,
    opt: torch.optim.Optimizer,
    params: list,
    roll: Rollout,
    critic_net: torch.nn.Module,
    cfg: RLConfig,
    gamma: float,
    rng: np.random.Generator,
) -> float:
    """``ppo_epochs`` passes of ClipPPOLoss over shuffled minibatches; the last minibatch's loss."""
    adv, target = gae_targets(roll, critic_net, gamma, cfg.gae_lambda)
    v = roll.valid
    td = TensorDict(
        observation=roll.obs[v],
        action_mask=roll.mask[v],
        action=roll.action[v],
        sample_log_prob=torch.log(roll.behaviour[v].clamp(min=1e-12)),
        advantage=adv[v],
        value_target=target[v],
        batch_size=[int(v.sum())],
    )
    total = 0.0
    for _ in range(cfg.ppo_epochs):
        perm = torch.as_tensor(rng.permutation(td.batch_size[0]))
        for idx in perm.chunk(cfg.ppo_minibatches):
            out = loss_mod(td[idx])
            loss = (
                out["loss_objective"]
                + out["loss_critic"]
                + (out["loss_entropy"] if "loss_entropy" in out.keys() else 0)
            )
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()
            total = float(loss.detach())
    return total
