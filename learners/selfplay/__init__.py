"""Min-max self-play of both players, initialised from the SMPs (thesis 6.2).

The game is zero-sum and of perfect information, so each player wants a policy that is good
against *every* opponent: one that minimises its exploitability

    evader:  min_pi_e  max_pi_p  J(pi_e, pi_p)      pursuer:  max_pi_p  min_pi_e  J(pi_e, pi_p)

with ``J`` the mean escape length (time steps, H-step game, uniform visible start states). The
inner ``max`` / ``min`` is solved exactly by the best-response oracle of
:mod:`pe_game.analysis.exploit`; the outer one is learned: each player's network is improved
from games played against the exact best response to itself (exploitability descent, Lockhart
et al. 2019, done as sampled strategy iteration, Hoffman & Karp 1966). Against the best
response to its current policy, a player that switches in some states to actions of higher
value becomes no more exploitable. The two networks never play each other during training:
each one's opponent is the worst case for it, since an evader trained against the SMP pursuer
learns that pursuer's mistakes, moves an optimal pursuer punishes.

One iteration ``k`` (both players at once), by module:

1. :mod:`~learners.selfplay.oracle`: both networks are read greedily (argmax of the logits over
   the legal moves, lowest index on ties, as the ``selfplay`` policy kind acts) on all their
   decision states; the exact oracle gives each side's exploitability (the curve's point
   ``k - 1``) and each side's best response.
2. :mod:`~learners.selfplay.episodes`: ``2 x episodes`` games in one batched torchrl env, each
   with one exploring first decision of its learner and the exact advantage of that decision
   over the greedy one.
3. :mod:`~learners.selfplay.update`: a regret-weighted classification step (Adam) towards the
   better action of each (greedy, explored) pair, learning rate ``lr / (1 + (k - 1) / lr_decay)``.
4. :mod:`~learners.selfplay.training`: measure the new networks (step 1 of the next iteration),
   save the training state, publish ``final/`` and each player's least exploitable iteration in
   ``best/`` (the players never meet during training, so the two choices are independent).

**Files** (``out``, default ``runs/selfplay/MAP/resR``): ``run.json`` (identity: settings and the
initial networks' digests), ``state.safetensors`` (both networks, both Adam states, curve),
``curve.csv`` / ``curve.png``, ``final/`` and ``best/`` (``evader.safetensors`` and
``pursuer.safetensors`` for the ``selfplay`` policy kind), ``summary.json``.
"""

from learners.selfplay.config import SelfPlayConfig, SelfPlayError
from learners.selfplay.episodes import Decisions, collect, make_env
from learners.selfplay.folder import CHECKPOINT_KIND, initial_networks
from learners.selfplay.oracle import Tables, measure, unmasked_exploitability
from learners.selfplay.training import CURVE_FIELDS, SelfPlayResult, train
from learners.selfplay.update import AnchorStates, improved_table, selfplay_loss

__all__ = [
    "CHECKPOINT_KIND",
    "CURVE_FIELDS",
    "AnchorStates",
    "Decisions",
    "SelfPlayConfig",
    "SelfPlayError",
    "SelfPlayResult",
    "Tables",
    "collect",
    "improved_table",
    "initial_networks",
    "make_env",
    "measure",
    "selfplay_loss",
    "train",
    "unmasked_exploitability",
]
