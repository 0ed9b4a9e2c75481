"""The update of one player from its explored decisions: regret-weighted classification.

Each decision compares two actions of the learner in one state, the greedy and the explored one;
the better one is the training target, weighted by the regret of the worse one: with the
advantage ``A`` in units of ``H`` (positive = the explored action is better for the learner),
the loss is ``-mean(|A| * log pi(a* | s))``, ``a*`` the explored action if ``A > 0`` else the
greedy one, ``pi`` torchrl's :class:`~torchrl.modules.MaskedCategorical` over the legal moves;
ties carry no weight. This is rollout-based, cost-sensitive classification policy iteration
(Lagoudakis & Parr 2003; Lazaric et al. 2016): an explored action that beats the greedy one is
pulled up, and where the greedy action wins it is consolidated with the weight of what losing
it would cost, so the decisions that matter most are held while others change.

The evader's steps also add a trust-region term: ``anchor_evader`` times the cross-entropy, on
as many uniformly drawn decision states, to the greedy table with this iteration's
improvements written in (:func:`improved_table`), so that the network does not drift where no
game looked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torchrl.modules import MaskedCategorical

from learners.selfplay.config import SelfPlayConfig
from learners.selfplay.episodes import Decisions
from pe_game.analysis.exploit import state_batch
from pe_game.solver import INF, Solution


def selfplay_loss(net: nn.Module, obs: torch.Tensor, mask: torch.Tensor, action: torch.Tensor,
                  greedy: torch.Tensor, adv: torch.Tensor) -> torch.Tensor:
    """The loss of one minibatch of explored decisions (module docstring).

    ``obs`` ``(B, 4)``, ``mask`` bool ``(B, A)``, ``action`` / ``greedy`` int64 ``(B,)`` (the
    explored and the greedy first action), ``adv`` float32 ``(B,)`` advantage of the explored
    action over the greedy one, in units of ``H`` (positive = better for the learner).
    """
    dist = MaskedCategorical(logits=net(obs), mask=mask)
    target = torch.where(adv > 0, action, greedy)
    return -(adv.abs() * dist.log_prob(target)).mean()


def improved_table(greedy: np.ndarray, dec: Decisions, adv: np.ndarray) -> np.ndarray:
    """The greedy table with every explored action that beat the greedy one written in (where a
    state has several, the one of the largest advantage); ``(n, n)`` int64."""
    table = greedy.copy()
    better = np.flatnonzero(adv > 0)
    better = better[np.argsort(adv[better], kind="stable")]  # largest advantage written last
    table[dec.cells[better, 0], dec.cells[better, 1]] = dec.action[better]
    return table


@dataclass
class AnchorStates:
    """The evader's decision states for the trust-region term: ``cells`` ``(K, 2)``, ``obs``
    float32 ``(K, 4)``, ``mask`` bool ``(K, 4)``: the visible states with finite ``E`` (all
    visible states where there is none)."""

    cells: np.ndarray
    obs: torch.Tensor
    mask: torch.Tensor

    @classmethod
    def of(cls, sol: Solution) -> AnchorStates:
        states, obs, mask = state_batch(sol, "evader")
        keep = sol.E[states[:, 0], states[:, 1]] != INF
        if keep.any():
            states, obs, mask = states[keep], obs[keep], mask[keep]
        return cls(states, torch.from_numpy(obs), torch.from_numpy(mask != 0))


def update(net: nn.Module, opt: torch.optim.Optimizer, dec: Decisions, agent: str, cfg: SelfPlayConfig,
           rng: np.random.Generator, greedy: np.ndarray | None = None, anchor: AnchorStates | None = None) -> float:
    """``cfg.epochs`` passes of Adam steps over shuffled minibatches; returns the mean loss.

    The evader's steps add the trust-region term (module docstring) when ``cfg.anchor_evader >
    0`` and ``greedy`` (the ``(n, n)`` greedy table the decisions were played with) and
    ``anchor`` are given.
    """
    adv_np = dec.advantages(agent, cfg.horizon)
    adv = torch.from_numpy(adv_np)
    obs, mask = torch.from_numpy(dec.obs), torch.from_numpy(dec.mask)
    action, first = torch.from_numpy(dec.action), torch.from_numpy(dec.greedy)
    weight = float(cfg.anchor_evader) if agent == "evader" else 0.0
    use_anchor = weight > 0 and greedy is not None and anchor is not None
    if use_anchor:
        target = improved_table(greedy, dec, adv_np)
        labels = torch.from_numpy(target[anchor.cells[:, 0], anchor.cells[:, 1]])
    losses = []
    net.train()
    for _ in range(cfg.epochs):
        order = torch.from_numpy(rng.permutation(len(adv)))
        for s in range(0, len(order), cfg.minibatch):
            b = order[s : s + cfg.minibatch]
            loss = selfplay_loss(net, obs[b], mask[b], action[b], first[b], adv[b])
            if use_anchor:
                k = torch.from_numpy(rng.integers(0, len(labels), size=len(b)))
                dist = MaskedCategorical(logits=net(anchor.obs[k]), mask=anchor.mask[k])
                loss = loss - weight * dist.log_prob(labels[k]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
    net.eval()
    return float(np.mean(losses)) if losses else 0.0
