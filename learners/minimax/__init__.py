"""Min-max RL of both players from play alone: fitted minimax value iteration on ThesisMLPs.

**Method.** The game is zero-sum, turn-based and of perfect information: the evader moves, then
the pursuer moves having seen that move. Its min-max value therefore satisfies a Bellman equation
over *pure* actions (no inner LP), and both players can learn it from their own play. Each
player's network is a :class:`~learners.nets.ThesisMLP` of action values (the pursuer's outputs
as they are, the evader's negated, so that the greedy ``NetPolicy`` plays both); targets are the
minimax Bellman targets of :mod:`learners.minimax.model`, with the game's simulator (moves and
visibility of the cell centres) as a one-step model: the pursuer's reply to every evader move is
enumerated, so the evader's target is the worst case over replies, not the pursuer network's
guess of it. Values are ``1 - gamma^T`` of the escape length ``T`` (a discount): increasing in
``T``, so the same min-max play as ``T``, bounded where sight is kept forever, and a contraction,
so the errors of the fitted networks do not pile up through the bootstrap. Why this method: the
same algorithm with undiscounted capped targets ``min(T, H)`` and with the evader's target read
off the pursuer network stayed above NashConv 45 on env1 (the errors of a max over noisy outputs
compound over ``H`` backups); and the exact-oracle methods (self-play against best responses)
are what this trainer must do without.

One round ``k`` (:mod:`~learners.minimax.training`):

1. both networks are read greedily on all decision states (:class:`~learners.minimax.model.Greedy`);
2. ``games`` self-play games from uniform visible cell states, each move exploring with
   probability ``explore``, add the decision states they visit to the training set;
3. the targets of every state are built from the networks' values (``nstep`` greedy self-play
   steps, then the evader network's value);
4. each network takes ``steps`` Adam steps of squared error on minibatches of visited states.

With ``train_offsets = K`` the same happens in ``K`` shifted-lattice games as well (the players
start off their subcell centres by fixed offsets and stay on those lattices; visibility by the
continuous line-of-sight test), all of them feeding the same two networks.

**Connectivity.** ``moves = 8`` (``--moves 8``, or the map file's ``[rules]``) plays the
8-connected game: the networks have 8 / 9 outputs and the replies are enumerated from the grid's
8-move tables; shifted-lattice games are exact for 4 moves only, so ``train_offsets`` must be 0
and the off-centre measurement is skipped.

**Choosing the checkpoint** (without the oracle, :mod:`~learners.minimax.population`): every
``measure_every`` rounds both greedy players join a population; each pair of the population plays
every visible cell state in the simulator, and ``best/`` keeps the round of least *population
gap* (NashConv with best responses restricted to the population). ``final/`` is the last round.

**Measuring** (outside the learning signal and the choice): at the same rounds the exact oracle
(:mod:`pe_game.analysis.exploit`) gives the exact H-step NashConv of the greedy networks on the
cell states; it is the curve, and the summary names the round the oracle would have picked
(``oracle_best``) beside the chosen one. No ``E``, best response or DMP enters the targets, the
games, the updates or the choice.

**Files** (``out``, default ``runs/minimax/MAP/resR``): ``run.json`` (identity: the settings),
``state.safetensors`` (both networks, every measured round's networks, the population's matrix,
both Adam states, the visited states, curve; written at every measured round), ``curve.csv`` / ``curve.png`` (exact NashConv and each
player's mean gap against training seconds), ``final/`` and ``best/`` (``evader.safetensors``,
``pursuer.safetensors`` for the ``minimax`` policy kind), ``summary.json``.
"""

from learners.minimax.config import MinimaxConfig, MinimaxError
from learners.minimax.folder import CHECKPOINT_KIND
from learners.minimax.measure import centre_exploitability, greedy_policy_table
from learners.minimax.model import CellModel, Greedy, play, rollout_values, targets
from learners.minimax.training import CURVE_FIELDS, MinimaxResult, train

__all__ = [
    "CHECKPOINT_KIND",
    "CURVE_FIELDS",
    "CellModel",
    "Greedy",
    "MinimaxConfig",
    "MinimaxError",
    "MinimaxResult",
    "centre_exploitability",
    "greedy_policy_table",
    "play",
    "rollout_values",
    "targets",
    "train",
]
