"""Shared helpers of the pursuer-RL tests."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from learners.nets import ThesisMLP
from learners.rl.config import HyperOverrides, RLConfig


def net(seed: int = 0, n_out: int = 5) -> ThesisMLP:
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        return ThesisMLP(n_out)


class StayPolicy:
    agent, name = "pursuer", "stay"

    def reset(self, n, seed=None):
        pass

    def act(self, obs, mask):
        return np.zeros(len(obs), dtype=np.int64)


def stay(obs, mask):
    """A chooser that always stays (behaviour probability 1)."""
    return np.zeros(len(obs), dtype=np.int64), np.ones(len(obs)), np.zeros(len(obs), bool)


def tiny(episodes: int = 36, batch: int = 12, **kw) -> RLConfig:
    """A short run's configuration (the task's other hyperparameters)."""
    cfg = RLConfig(**kw)
    return replace(cfg, hyper=replace(cfg.hyper if "hyper" in kw else HyperOverrides(), episodes=episodes,
                                      batch_size=batch))
