"""Both players' networks distilled from the exact solution of the game (beyond the thesis).

The game is solved exactly (:mod:`pe_game.solver`), so each side's optimal actions are known in
every state: a network that plays one of them everywhere realises ``E`` against every opponent,
i.e. its exact exploitability is 0. Distillation trains one :class:`~learners.nets.ThesisMLP` per
player on those targets, off the cell centres too, and keeps the epoch of lowest exact
exploitability.

* :mod:`~learners.distill.targets`: the optimal action sets; the loss ``-log P(optimal set)``
  accepts every optimal action; the data are the cell game's states plus ``offset_games``
  shifted-lattice games (:mod:`pe_game.offset_game`, seeded offsets, the exact solution of each
  gives the targets at the shifted positions).
* :mod:`~learners.distill.training`: an epoch is ``steps`` Adam steps per network on minibatches
  drawn with probability proportional to the states' weights, ``(1 + regret_weight * regret / H)``
  times a growth factor (cost-sensitive: ``regret`` is the H-step value the worst legal action
  loses, about ``H`` where one pursuer move could leak the infinite-``E`` region); then every state the network plays
  wrongly has its growth factor multiplied by ``growth`` (capped at ``max_weight``), and the wrongly
  played states of ``dagger_games`` fresh shifted-lattice games join the data (aggregation, as in
  DAgger: states the current networks get wrong, in games they were not trained on) with weight
  ``growth ** epoch``; then both networks are measured exactly (:mod:`~learners.distill.measure`)
  on the cell game and on ``val_games`` validation offset games, and ``best/`` keeps the epoch of
  the lowest score = centre NashConv + validation mean NashConv. The run stops at score 0.
* :mod:`~learners.distill.evaluate`: the report's figures on held-out offset games
  (:mod:`pe_game.analysis.offsets`, seed :data:`~learners.distill.evaluate.TEST_SEED`, a random
  stream training and validation do not use).

**Fine-tuning** (``init``): the two networks start from a generalist checkpoint folder
(:mod:`learners.generalist`: map-conditioned networks trained on many maps), bound to this map;
the loop is the same, and ``best/`` holds generalist checkpoints (policy kind ``generalist``).

**Files** (``out``, default ``runs/distill/MAP/resR``): ``run.json`` (identity: the settings),
``state.safetensors`` (both networks, both Adam states, the state weights and aggregated states,
the curve; written after every epoch), ``curve.csv`` / ``curve.png`` (exact NashConv against wall
time), ``best/evader.safetensors`` and ``best/pursuer.safetensors`` (the ``distill`` policy
kind), ``summary.json``.
"""

from learners.distill.config import DistillConfig, DistillError
from learners.distill.evaluate import TEST_SEED, pair_figures
from learners.distill.measure import mean_figures, measure
from learners.distill.targets import ShiftedGame, Targets, optimal_sets, set_loss, targets
from learners.distill.training import CHECKPOINT_KIND, CURVE_FIELDS, DistillResult, train

__all__ = [
    "CHECKPOINT_KIND",
    "CURVE_FIELDS",
    "TEST_SEED",
    "DistillConfig",
    "DistillError",
    "DistillResult",
    "ShiftedGame",
    "Targets",
    "mean_figures",
    "measure",
    "optimal_sets",
    "pair_figures",
    "set_loss",
    "targets",
    "train",
]
