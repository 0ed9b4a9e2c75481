"""The settings of a distillation run: one frozen dataclass, checked field by field."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass

import numpy as np

from learners.config import check_integer
from learners.nets import INPUT_MODES, body_inputs, check_network_size
from pe_game.analysis.exploit import DEFAULT_HORIZON
from pe_game.limits import MAX_HORIZON

#: Most epochs, Adam steps per epoch, and shifted-lattice games (each is solved exactly) a run takes.
MAX_EPOCHS = 100_000
MAX_STEPS = 1_000_000
MAX_OFFSET_GAMES = 4096


class DistillError(ValueError):
    """Bad distillation settings, checkpoint or run folder; the message says what to fix."""


@dataclass(frozen=True)
class DistillConfig:
    """Settings of a distillation run (the defaults are the reported ones).

    Attributes:
        map: built-in map name or map TOML path (the command's MAP argument).
        res: grid resolution of the solved game.
        rule: visibility rule of the solved game (thesis or interior).
        pursuer_stay: the solved game lets the pursuer stay in place.
        epochs: most epochs (each: steps Adam steps per network, reweighting, aggregation, the exact measurement); the run stops earlier once the selection score is 0.
        offset_games: shifted-lattice games added to the cell game as training data (0 = cells only).
        val_games: shifted-lattice validation games of the checkpoint selection (disjoint draws from training and test).
        dagger_games: fresh shifted-lattice games drawn each epoch whose wrongly played states join the data (0 = off).
        growth: factor applied each epoch to the weight of every training state the networks play wrongly (1 = off).
        max_weight: cap on the growth factor of a state's weight (it starts at 1).
        regret_weight: a state's weight is (1 + regret_weight * regret / H) times its growth factor; regret = the H-step value its worst legal action loses (0 = uniform).
        offset_sd: sd of the offsets in subcells (normal, clipped inside the subcell); 0.25 = the generalization scenario's 1/(4r).
        hidden: width of the 4 hidden layers (thesis: 256).
        inputs: network input transform: raw (thesis), relative (scaled, plus e - p) or subcell (relative plus each coordinate's offset inside its subcell).
        lr: Adam learning rate of both networks at epoch 1; epoch k uses lr * (1 + cos(pi (k - 1) / epochs)) / 2.
        minibatch: states per Adam step, drawn with probability proportional to their weights.
        steps: Adam steps per epoch and network.
        horizon: H in time steps of the exact exploitability (H-step game).
        seed: seed of every random number (epoch k draws from numpy default_rng([seed, k])).
        threads: torch CPU threads during the run (1 is fastest for these small batches).
        init: a generalist checkpoint folder (its evader.safetensors and pursuer.safetensors, from pe-game train generalist) both networks start from: the map-conditioned networks are fine-tuned on this map and published as generalist checkpoints (hidden and inputs then do not apply; not with bfloat16); None = fresh ThesisMLPs.
        cell_weight: factor on the sampling weight of the cell game's states (the thesis game, whose NashConv target is the strictest); 1 = as any offset game's.
        screen_every: each epoch screens every screen_every-th training state of the cell and offset games for wrong play (in turn, so each once in screen_every epochs; 1 = all every epoch); the aggregated states are screened every epoch.
        bfloat16: the Adam steps and the screening of the training states for wrongly played ones (reweighting, aggregation) run the hidden layers under CPU bfloat16 autocast (ThesisMLP.forward_bfloat16: the first layer stays float32), 3-5x faster on CPUs with bfloat16 units; the weights, the measurement, the selection and the published players stay float32.
    """

    map: str = "env1"
    res: int = 1
    rule: str = "thesis"
    pursuer_stay: bool = True
    epochs: int = 15
    offset_games: int = 32
    val_games: int = 8
    dagger_games: int = 2
    growth: float = 2.0
    max_weight: float = 64.0
    regret_weight: float = 10.0
    offset_sd: float = 0.25
    hidden: int = 256
    inputs: str = "relative"
    lr: float = 1e-3
    minibatch: int = 512
    steps: int = 200
    horizon: int = DEFAULT_HORIZON
    seed: int = 0
    threads: int = 1
    bfloat16: bool = False
    screen_every: int = 1
    cell_weight: float = 1.0
    init: str | None = None

    def validate(self) -> DistillConfig:
        """Check every field; raises :class:`DistillError` naming the field and its value."""
        for name, high in (("res", 64), ("epochs", MAX_EPOCHS), ("val_games", MAX_OFFSET_GAMES),
                           ("hidden", None), ("minibatch", 1 << 20), ("steps", MAX_STEPS),
                           ("horizon", MAX_HORIZON), ("threads", os.cpu_count() or 1), ("screen_every", 1024)):
            check_integer(self, name, 1, high, DistillError)
        for name, high in (("offset_games", MAX_OFFSET_GAMES), ("dagger_games", MAX_OFFSET_GAMES), ("seed", None)):
            check_integer(self, name, 0, high, DistillError)
        check_network_size(body_inputs(4, self.inputs), [self.hidden] * 4, 5, f"hidden = {self.hidden}", "choose a smaller hidden")
        _number(self, "growth", 1.0, None)
        _number(self, "max_weight", 1.0, None)
        _number(self, "regret_weight", 0.0, None)
        _number(self, "cell_weight", 0.0, None, strict=True)
        _number(self, "lr", 0.0, None, strict=True)
        _number(self, "offset_sd", 0.0, 0.5, strict=True,
                note=" (subcells; an offset of half a subcell or more leaves the subcell)")
        if self.init is not None and (not isinstance(self.init, str) or not self.init.strip()):
            raise DistillError(f"init {self.init!r}: must be a generalist checkpoint folder")
        if self.init is not None and self.bfloat16:
            raise DistillError("bfloat16 true with init: the generalist networks train in float32; set bfloat16=false")
        if not isinstance(self.bfloat16, bool):
            raise DistillError(f"bfloat16 {self.bfloat16!r}: must be true or false")
        if self.inputs not in INPUT_MODES:
            raise DistillError(f"inputs {self.inputs!r}: must be one of {', '.join(INPUT_MODES)}")
        return self

    def learning_rate(self, k: int) -> float:
        """The learning rate of epoch ``k >= 1`` (cosine from ``lr`` towards 0 over ``epochs``)."""
        return self.lr * (1.0 + math.cos(math.pi * (k - 1) / self.epochs)) / 2.0

    def identity(self) -> dict:
        """The settings a resumed run must share: all but ``epochs`` and ``threads``
        (``bfloat16``, ``screen_every``, ``cell_weight`` and ``init`` only when not the default, so older runs keep their identity)."""
        d = asdict(self)
        defaults = tuple(k for k, v in (("bfloat16", False), ("screen_every", 1), ("cell_weight", 1.0), ("init", None)) if getattr(self, k) == v)
        for k in ("epochs", "threads") + defaults:
            d.pop(k)
        return d


def _number(cfg: DistillConfig, name: str, low: float, high: float | None, strict: bool = False,
            note: str = "") -> None:
    v = getattr(cfg, name)
    ok = not isinstance(v, bool) and isinstance(v, int | float) and np.isfinite(v)
    ok = ok and (v > low if strict else v >= low) and (high is None or v < high)
    if not ok:
        where = f"> {low}" if strict else f">= {low}"
        where += "" if high is None else f" and < {high}"
        raise DistillError(f"{name} {v!r}: must be a number {where}{note}")
