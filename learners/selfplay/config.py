"""The settings of a self-play run: one frozen dataclass, checked field by field."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pe_game.analysis.exploit import DEFAULT_HORIZON


class SelfPlayError(ValueError):
    """Bad self-play settings, initial networks or run folder; the message says what to fix."""


@dataclass(frozen=True)
class SelfPlayConfig:
    """Settings of a self-play run (the defaults are the reported ones).

    Attributes:
        map: built-in map name or map TOML path (the command's MAP argument).
        res: grid resolution of the solved game.
        rule: visibility rule of the solved game (thesis or interior).
        pursuer_stay: the solved game lets the pursuer stay in place.
        iterations: total iterations K (>= 1); a resumed run continues up to K.
        episodes: games per player per iteration (the env holds 2 x episodes games).
        horizon: H in time steps: the training games' cap and the exploitability horizon.
        lr: Adam learning rate of both players.
        lr_decay: tau in iterations: iteration k uses lr / (1 + (k - 1) / tau); 0 = constant.
        anchor_evader: weight of the evader's trust-region term (cross-entropy to its improved greedy table on uniformly drawn states); 0 = off.
        pursuer_focus: share of the pursuer's games started where E is infinite.
        epochs: passes over an iteration's decisions.
        minibatch: decisions per Adam step.
        seed: seed of every random number (iteration k draws from numpy default_rng([seed, k])).
        threads: torch CPU threads during the run (1 is fastest for these small batches).
        evader_init: initial evader network, a file or a folder holding evader.safetensors; None = runs/smp/MAP/resR/evader.safetensors.
        pursuer_init: initial pursuer network, a file or a folder holding pursuer.safetensors; None = runs/smp/MAP/resR/pursuer.safetensors.
    """

    map: str = "env1"
    res: int = 1
    rule: str = "thesis"
    pursuer_stay: bool = True
    iterations: int = 40
    episodes: int = 4096
    horizon: int = DEFAULT_HORIZON
    lr: float = 3e-4
    lr_decay: int = 20
    anchor_evader: float = 0.5
    pursuer_focus: float = 0.75
    epochs: int = 2
    minibatch: int = 512
    seed: int = 0
    threads: int = 1
    evader_init: str | None = None
    pursuer_init: str | None = None

    def validate(self) -> SelfPlayConfig:
        """Check every field; raises :class:`SelfPlayError` naming the field and its value."""
        for name in ("res", "iterations", "episodes", "horizon", "epochs", "minibatch", "threads"):
            _integer(self, name, 1, "")
        _integer(self, "seed", 0, "")
        _integer(self, "lr_decay", 0, " (iterations; 0 = constant)")
        v = self.anchor_evader
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v < 0:
            raise SelfPlayError(f"anchor_evader {v!r}: must be a number >= 0")
        v = self.pursuer_focus
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v <= 1:
            raise SelfPlayError(f"pursuer_focus {v!r}: must be a number in [0, 1]")
        if isinstance(self.lr, bool) or not isinstance(self.lr, int | float) or not np.isfinite(self.lr) or self.lr <= 0:
            raise SelfPlayError(f"lr {self.lr!r}: must be a positive number")
        return self

    def identity(self) -> dict:
        """The settings a resumed run must share: all but ``iterations`` and ``threads``."""
        d = asdict(self)
        for k in ("iterations", "threads"):
            d.pop(k)
        return d

    def learning_rate(self, k: int) -> float:
        """The learning rate of iteration ``k >= 1``: a function of ``k`` only, so that a resumed
        or extended run continues the same schedule."""
        return self.lr if self.lr_decay == 0 else self.lr / (1.0 + (k - 1) / self.lr_decay)


def _integer(cfg: SelfPlayConfig, name: str, low: int, note: str) -> None:
    v = getattr(cfg, name)
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
        raise SelfPlayError(f"{name} {v!r}: must be an integer >= {low}{note}")
