"""The settings of a generalist run: one frozen dataclass, checked field by field."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass

from learners.config import check_integer
from pe_game.analysis.exploit import DEFAULT_HORIZON
from pe_game.limits import MAX_HORIZON

MAX_EPOCHS = 10_000
MAX_STEPS = 1_000_000
#: Largest raster side (subcells); the planes of one row take 9 x H x W floats.
MAX_RASTER = 128


class GeneralistError(ValueError):
    """Bad generalist settings, data set or maps; the message says what to fix."""


@dataclass(frozen=True)
class GeneralistConfig:
    """Settings of a generalist run (the defaults are the reported ones).

    Attributes:
        data: folder of a multi-map data set (``pe-game dataset multimap``; the command's DATA argument).
        val: maps of the checkpoint selection: a folder of map files or comma-separated map specs (never trained on).
        heldout: maps of the held-out evaluation (folder or comma-separated specs; empty = none).
        train_maps: train on the first N maps of the data set (0 = all).
        raster_h: raster height in subcells (maps are placed at its top-left; a taller map is refused).
        raster_w: raster width in subcells.
        channels: convolution channels at full resolution (twice as many after pooling).
        hidden: width of the head's hidden layer.
        epochs: most epochs (each: steps Adam steps per network, then the exact NashConv on the val maps).
        steps: Adam steps per epoch and network.
        minibatch: rows per Adam step, drawn uniformly from the non-trivial decision states.
        bfloat16: the Adam steps' forward passes run under CPU bfloat16 autocast (1.6x faster per step on a CPU with bfloat16 units); the weights, the measurement, the selection and the published networks stay float32.
        lr: Adam learning rate at epoch 1; epoch k uses lr * (1 + cos(pi (k - 1) / epochs)) / 2.
        horizon: H in time steps of the exact exploitability.
        eval_train_maps: training maps measured in the final evaluation (the first N).
        seed: seed of every random number (epoch k draws from numpy default_rng([seed, k])).
        threads: torch CPU threads during the run.
    """

    data: str = "runs/datasets/multimap"
    val: str = ""
    heldout: str = ""
    train_maps: int = 0
    raster_h: int = 16
    raster_w: int = 24
    channels: int = 16
    hidden: int = 128
    epochs: int = 10
    steps: int = 100
    minibatch: int = 256
    bfloat16: bool = False
    lr: float = 2e-3
    horizon: int = DEFAULT_HORIZON
    eval_train_maps: int = 20
    seed: int = 0
    threads: int = 1

    def validate(self) -> GeneralistConfig:
        """Check every field; raises :class:`GeneralistError` naming the field and its value."""
        for name, low, high in (("train_maps", 0, None), ("raster_h", 3, MAX_RASTER), ("raster_w", 3, MAX_RASTER),
                                ("channels", 1, 256), ("hidden", 1, 4096), ("epochs", 1, MAX_EPOCHS),
                                ("steps", 1, MAX_STEPS), ("minibatch", 1, 1 << 14), ("horizon", 1, MAX_HORIZON),
                                ("eval_train_maps", 0, None), ("seed", 0, None), ("threads", 1, os.cpu_count() or 1)):
            check_integer(self, name, low, high, GeneralistError)
        if isinstance(self.lr, bool) or not isinstance(self.lr, int | float) or not math.isfinite(self.lr) or self.lr <= 0:
            raise GeneralistError(f"lr {self.lr!r}: must be a number > 0")
        if not isinstance(self.bfloat16, bool):
            raise GeneralistError(f"bfloat16 {self.bfloat16!r}: must be true or false")
        if not str(self.val).strip():
            raise GeneralistError("val: give the validation maps (--val FOLDER or comma-separated maps)")
        return self

    def learning_rate(self, k: int) -> float:
        """The learning rate of epoch ``k >= 1`` (cosine from ``lr`` towards 0 over ``epochs``)."""
        return self.lr * (1.0 + math.cos(math.pi * (k - 1) / self.epochs)) / 2.0

    @property
    def raster(self) -> tuple[int, int]:
        return (self.raster_h, self.raster_w)

    def identity(self) -> dict:
        """The settings that make a run what it is: all but ``threads`` (``bfloat16`` only when set)."""
        d = asdict(self)
        d.pop("threads")
        if not self.bfloat16:
            d.pop("bfloat16")
        return d
