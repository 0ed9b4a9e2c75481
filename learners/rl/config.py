"""The one configuration of a pursuer-RL run (thesis Algorithms 3-5 and the variants beyond).

:class:`RLConfig` is everything that defines a run besides its task file; ``pe-game train rl``
is generated from it (:mod:`learners.config`) and every default is written here once. The
hyperparameters default to the task file's (thesis Tables 5.1 / 5.5): a field of
:class:`HyperOverrides` left ``None`` keeps the task's value. Named sets of values are presets in
``learners/presets/rl.toml``: ``thesis`` (the defaults) and ``best`` (our best variant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from learners.nets import check_network_size
from learners.rl.episodes import ALGORITHMS
from learners.rl.task import (
    MAX_STATES,
    POSITION_KINDS,
    STATE_KINDS,
    Hyperparameters,
    RLConfigError,
    RLTask,
    validate_task,
)
from pe_game.grid import N_PURSUER_ACTIONS

#: Variants beyond the thesis, combinable (name -> what it does).
VARIANTS = {
    "entropy": "entropy bonus entropy_coef * H(pi) added to the objective",
    "ppo": "torchrl ClipPPOLoss + GAE with a value network in place of the REINFORCE update",
}
INPUTS = ("raw", "relative")


@dataclass(frozen=True)
class HyperOverrides:
    """Training hyperparameters; ``None`` keeps the task file's value (thesis Tables 5.1 / 5.5).

    Attributes:
        episodes: total training episodes T (None: the task file's).
        batch_size: episodes per update (None: the task file's).
        alpha: learning rate of Adam, the thesis naming no optimiser (None: the task file's).
        gamma: discount of the Monte-Carlo returns (None: the task file's).
        eps_max: exploration probability at episode 0 (None: the task file's).
        eps_min: exploration probability it decays to (None: the task file's).
        decay: exploration decay rate per episode, eps = eps_min + (eps_max - eps_min) exp(-decay t) (None: the task file's).
    """

    episodes: int | None = None
    batch_size: int | None = None
    alpha: float | None = None
    gamma: float | None = None
    eps_max: float | None = None
    eps_min: float | None = None
    decay: float | None = None


@dataclass(frozen=True)
class RLConfig:
    """Everything that defines a pursuer-RL run besides the task file.

    Attributes:
        algo: rmp (Algorithm 3), irmp (Algorithm 4: initialised from the SMP pursuer) or mrmp (Algorithm 5: the SMP pursuer as master).
        states: training start states: fixed (s0), handpicked (the task's set) or generalized (a seeded random set).
        seed: seeds the weight init, the batch sampling and the exploration.
        hyper: the training hyperparameters (None = the task file's).
        smp: SMP pursuer checkpoint for irmp / mrmp (None = runs/smp/MAP/resR/pursuer.safetensors).
        variants: variants beyond the thesis, any of entropy, ppo (empty = the thesis algorithm).
        entropy_coef: weight of the entropy bonus (variant entropy).
        ppo_epochs: passes over each batch (variant ppo).
        ppo_minibatches: minibatches per pass (variant ppo).
        gae_lambda: GAE lambda (variant ppo).
        clip_epsilon: ratio clip of ClipPPOLoss (variant ppo).
        select_states: extra random states (drawn like the evaluation states, another seed) that join the test states in selecting the best weights.
        select_positions: pursuer positions of the select_states, cells or continuous.
        hidden: hidden width of a randomly initialised network.
        depth: hidden layers of a randomly initialised network.
        inputs: input transform of a randomly initialised network, raw (the thesis) or relative.
        train_states: size of the generalized training set (None = the task file's).
        positions: pursuer starts of the generalized set, continuous or cells (None = the task file's).
        states_seed: seed of the generalized training set (None = the task file's).
    """

    algo: str = "rmp"
    states: str = "generalized"
    seed: int = 0
    hyper: HyperOverrides = field(default_factory=HyperOverrides)
    smp: str | None = None
    variants: tuple[str, ...] = ()
    entropy_coef: float = 0.01
    ppo_epochs: int = 4
    ppo_minibatches: int = 4
    gae_lambda: float = 0.95
    clip_epsilon: float = 0.2
    select_states: int = 0
    select_positions: str = "cells"
    hidden: int = 256
    depth: int = 4
    inputs: str = "raw"
    train_states: int | None = None
    positions: str | None = None
    states_seed: int | None = None

    @property
    def needs_smp(self) -> bool:
        return self.algo in ("irmp", "mrmp")

    @property
    def label(self) -> str:
        """``rmp-generalized`` plus ``+variant`` parts; the default run-folder name."""
        extra = "".join(f"+{v}" for v in sorted(self.variants))
        if self.select_states:
            extra += f"+select{self.select_states}"
        return f"{self.algo}-{self.states}{extra}"


def _one_of(name: str, value, allowed) -> None:
    if value not in allowed:
        raise RLConfigError(f"field {name!r} = {value!r}: must be one of {', '.join(map(str, allowed))}")


def validate_config(cfg: RLConfig) -> RLConfig:
    """Raise :class:`RLConfigError` (naming the field and value) for a value outside its domain."""
    _one_of("algo", cfg.algo, tuple(ALGORITHMS))
    _one_of("states", cfg.states, STATE_KINDS)
    for v in cfg.variants:
        _one_of("variants", v, tuple(VARIANTS))
    _one_of("select_positions", cfg.select_positions, POSITION_KINDS)
    _one_of("inputs", cfg.inputs, INPUTS)
    if cfg.positions is not None:
        _one_of("positions", cfg.positions, POSITION_KINDS)
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise RLConfigError(f"field {f.name!r} = {value!r}: must be a finite number")
    checks = [
        ("entropy_coef", cfg.entropy_coef >= 0, ">= 0"),
        ("ppo_epochs", cfg.ppo_epochs >= 1, ">= 1"),
        ("ppo_minibatches", cfg.ppo_minibatches >= 1, ">= 1"),
        ("gae_lambda", 0 <= cfg.gae_lambda <= 1, "in [0, 1]"),
        ("clip_epsilon", cfg.clip_epsilon > 0, "> 0"),
        ("select_states", 0 <= cfg.select_states <= MAX_STATES, f"between 0 and {MAX_STATES}"),
        ("train_states", cfg.train_states is None or 1 <= cfg.train_states <= MAX_STATES,
         f"none or between 1 and {MAX_STATES}"),
        ("states_seed", cfg.states_seed is None or cfg.states_seed >= 0, "none or >= 0"),
        ("seed", cfg.seed >= 0, ">= 0"),
        ("hidden", cfg.hidden >= 1, ">= 1"),
        ("depth", cfg.depth >= 1, ">= 1"),
    ]
    for name, ok, why in checks:
        if not ok:
            raise RLConfigError(f"field {name!r} = {getattr(cfg, name)!r}: must be {why}")
    check_network_size(6 if cfg.inputs == "relative" else 4, [cfg.hidden] * cfg.depth, N_PURSUER_ACTIONS,
                       f"a policy network of hidden = {cfg.hidden}, depth = {cfg.depth}",
                       "lower hidden or depth")
    return cfg


def task_for(cfg: RLConfig, task: RLTask) -> RLTask:
    """The task with the configuration's generalized-set overrides (validated)."""
    over = {"generalized_count": cfg.train_states, "generalized_positions": cfg.positions,
            "generalized_seed": cfg.states_seed}
    over = {k: v for k, v in over.items() if v is not None}
    return validate_task(replace(task, **over)) if over else task


def hyperparameters(cfg: RLConfig, task: RLTask) -> Hyperparameters:
    """The task's hyperparameters with the configuration's overrides (validated)."""
    over = {f.name: getattr(cfg.hyper, f.name) for f in fields(HyperOverrides)}
    over = {k: v for k, v in over.items() if v is not None}
    return replace(task.hyperparameters, **over).validate("configuration")


def resolved(cfg: RLConfig, task: RLTask) -> RLConfig:
    """The configuration with every hyperparameter filled in from the task (what a run records)."""
    hp = hyperparameters(cfg, task)
    return replace(cfg, hyper=HyperOverrides(**{f.name: getattr(hp, f.name) for f in fields(HyperOverrides)}))
