"""Pursuer deep RL against the loop evader: thesis Algorithms 3 (RMP), 4 (IRMP) and 5 (MRMP).

The game (thesis 5.2, SPEC 4). The evader walks a fixed closed loop of cells (one cell per time
step); the pursuer learns. Time step ``t = 1 .. cap``: the evader steps to the next loop cell
``e'``; the pursuer decides on its thesis input ``[e'_y, e'_x, p_y, p_x]`` and moves (or stays);
reward ``+1`` if it then sees the evader, else ``0`` and the episode ends; episodes also end after
``cap`` steps (33 on env1, 101 on env3). An episode's **time in view** ``R = sum of rewards`` is
the thesis' chapter-5 "escape length" (it reproduces the thesis' DMP test mean of 20 on env1:
an escape at step ``t`` scores ``t - 1``, a game kept in view to the cap scores ``cap``).

The algorithms (thesis 5.1), one training loop with three behaviour rules:

============  ================================================================================
``rmp``       Algorithm 3: random init; with probability ``eps`` a uniformly random **legal**
              action, else a sample of the training policy ``pi``.
``irmp``      Algorithm 4: as 3, ``pi`` initialised with the weights of the SMP pursuer.
``mrmp``      Algorithm 5: random init; with probability ``eps`` the frozen master's action (the
              SMP pursuer: argmax over its five outputs, as the ``smp`` policy kind plays it),
              else a sample of ``pi``. No importance correction.
============  ================================================================================

``eps = eps_min + (eps_max - eps_min) exp(-decay t)`` with ``t`` the 0-based episode index (each
episode of a batch has its own ``t``). Returns ``G_k = sum_{i>k} gamma^{i-k-1} r_i`` (Monte
Carlo, :func:`discounted_returns`), loss ``-sum_k log pi(a_k|s_k) G_k`` summed over an episode's
steps and averaged over the batch's episodes, one optimiser step per batch (Adam, learning rate
``alpha``; the thesis does not name its optimiser). After every update the greedy training
policy (argmax of the masked logits) plays the test states; a strictly better mean time in view
copies its weights into the returned policy.

Decisions where the thesis is silent (documented, tested):

* The policy is a :class:`~torchrl.modules.MaskedCategorical` over the legal pursuer moves (an
  illegal move would leave the pursuer in place, the same transition as ``stay``); a master
  action that is illegal is replaced by ``stay``.
* The best test reward starts at ``-inf`` (the thesis: 0), so the returned weights always carry a
  measured test reward; this differs from the thesis only if every evaluation scores 0, where
  the thesis would return an untrained random network.
* Batches of the hand-picked and generalized set-ups are random subsets of the training states
  (thesis 5.2.1: "choosing, randomly again, a subset"), drawn without replacement; a batch larger
  than the set is an error (``sampling="with"`` draws with replacement instead).
* Random numbers come from one seeded ``numpy`` generator (sampling, exploration) and a seeded
  torch fork (weight init), so a seed fixes the whole curve and a resumed run continues it
  exactly.

Variants beyond the thesis (off by default, combinable; :data:`VARIANTS`):

* ``iw``: importance-weighted off-policy transitions: each step's term is multiplied by the
  truncated ratio ``min(c, pi(a|s) / mu(a|s))`` (``c = iw_clip``), ``mu`` the behaviour
  probability (``eps / n_legal + (1 - eps) pi`` for 3/4, ``eps [a = master] + (1 - eps) pi`` for
  5);
* ``whiten``: returns normalised over the batch's steps (zero mean, unit deviation);
* ``baseline``: the batch's mean return at the same time index subtracted;
* ``entropy``: ``- entropy_coef * mean entropy`` added to the loss;
* ``ppo``: the update is torchrl's :class:`~torchrl.objectives.ClipPPOLoss` (clip
  ``clip_epsilon``, ``ppo_epochs`` passes over ``ppo_minibatches`` minibatches of the batch's
  steps, normalised advantages) with a value network (a :class:`ThesisMLP` with one output) and
  GAE(``gamma``, ``gae_lambda``); the behaviour probability ``mu`` is the "old" policy, so
  exploration and master transitions enter through the clipped ratio ``pi / mu``. Reaching the
  cap is a truncation (the value of the next state is bootstrapped), losing sight a termination.
  Combines with ``entropy``; excludes ``iw``, ``whiten`` and ``baseline``.

Other options beyond the thesis (:class:`Settings`): ``select_states`` extra random states that
join the test states in choosing the best weights (the thesis' 6 or 7 test states are a coarse,
early-saturating criterion), the network's input transform (``arch["inputs"]``), the size and
positions of the generalized set (task fields), ``master = "dmp"`` (the exact DMP as Algorithm
5's master), ``actions = "all"`` (Algorithm 3 line 11 read literally: exploration, policy and
greedy choice over all five moves, an illegal one staying put; measured worse than the legal
moves), ``exploit = "greedy"`` (line 13 read as the argmax of ``pi``, the thesis' "epsilon-greedy
as in Q-learning"; measured worse for RMP), and every hyperparameter (``eps_max = eps_min = 0`` trains on-policy).

:func:`loop_ceiling` is the exact ceiling: the best response to the loop, a dynamic programme
over (loop index, pursuer lattice point) with the cap as horizon; it is exact for any start
point (the pursuer moves on the lattice ``p0 + Z^2 / r``).
"""

from __future__ import annotations

import copy
import csv
import json
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.modules import MaskedCategorical, ProbabilisticActor
from torchrl.objectives.value.functional import reward2go

from learners.nets import ThesisMLP, build_model
from learners.rl_config import Hyperparameters, RLConfigError, RLTask, load_rl_config
from pe_game.atomic import atomic_file, save_figure_atomic, write_text_atomic
from pe_game.game import pursuer_observation
from pe_game.grid import N_PURSUER_ACTIONS, PURSUER_DELTAS
from pe_game.policies.base import PolicyContext, PolicyError

ALGORITHMS = {
    "rmp": "Algorithm 3: eps-greedy uniform legal exploration, random init (RMP)",
    "irmp": "Algorithm 4: as 3, initialised from the SMP pursuer (IRMP)",
    "mrmp": "Algorithm 5: eps-master (SMP pursuer) transitions, random init (MRMP)",
}
VARIANTS = {
    "iw": "importance-weighted off-policy transitions, ratio truncated at iw_clip",
    "whiten": "returns normalised over the batch (zero mean, unit deviation)",
    "baseline": "batch mean return per time index subtracted",
    "entropy": "entropy bonus entropy_coef * H(pi)",
    "ppo": "torchrl ClipPPOLoss + GAE with a value network in place of the REINFORCE update",
}
#: How Algorithms 3-5 take the training policy's action when not exploring (line 13, "choose an
#: action using pi_train"): ``sample`` draws it from ``pi`` (SPEC 4); ``greedy`` takes its argmax
#: over the legal moves, the thesis' "epsilon-greedy strategy as in Q-learning" (5.1) read
#: literally, with the argmax the thesis also uses for "a trajectory ~ pi_train" in its test part.
EXPLOIT_RULES = ("sample", "greedy")
#: Observation encoding and action encoding written into every checkpoint.
ENCODING = {
    "observation": "[e'_y, e'_x, p_y, p_x] float32 unit coordinates (evader already moved)",
    "actions": "pursuer: 0 stay, 1 right, 2 up, 3 left, 4 down",
    "greedy": "argmax of the logits over the legal moves (lowest index on ties)",
}
#: The greedy rule of a checkpoint trained with ``Settings.actions = "all"``.
GREEDY_ALL = "argmax of all five logits (lowest index on ties); an illegal move leaves the pursuer in place"
CHECKPOINT_KIND = "pe-game/rl-pursuer"
#: Seed offset of the extra selection states (``Settings.select_states``) from the evaluation seed.
SELECT_SEED_OFFSET = 7919


class RunDirError(ValueError):
    """A run directory cannot be used for this run (holds another run, nothing to resume, ...)."""


# -- schedule, returns, loss ---------------------------------------------------------------------


def epsilon(t: np.ndarray | int, hp: Hyperparameters) -> np.ndarray:
    """Thesis eq. (Fig. 5.1): ``eps_min + (eps_max - eps_min) exp(-decay t)``, ``t`` episodes."""
    t = np.asarray(t, dtype=np.float64)
    return hp.eps_min + (hp.eps_max - hp.eps_min) * np.exp(-hp.decay * t)


def discounted_returns(reward: torch.Tensor, gamma: float) -> torch.Tensor:
    """Monte-Carlo returns of padded episodes ``(N, T)``: ``G[n, k] = sum_{i>=k} gamma^(i-k) r[n, i]``.

    ``reward[n, k]`` is the reward after the ``k``-th decision (thesis ``r_{k+1}``), so this is
    the thesis' ``G_k = sum_{i=k+1}^H gamma^{i-k-1} r_i``. Padding after an episode's end must be
    zero. Computed with :func:`torchrl.objectives.value.functional.reward2go`.
    """
    if reward.ndim != 2:
        raise ValueError(f"reward must be (N, T), got shape {tuple(reward.shape)}")
    if reward.shape[1] == 0:
        return reward.clone()
    done = torch.zeros_like(reward, dtype=torch.bool)
    done[:, -1] = True
    return reward2go(reward, done, gamma, time_dim=-1)


def reinforce_loss(
    log_prob: torch.Tensor,
    returns: torch.Tensor,
    valid: torch.Tensor,
    weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """Thesis loss, batched: ``-(1/N) sum_n sum_k w[n,k] log pi(a|s)[n,k] G[n,k]`` over valid steps.

    All arguments are ``(N, T)``; ``weights`` (importance ratios, no gradient) default to 1.
    """
    w = valid.to(log_prob.dtype)
    if weights is not None:
        w = w * weights.detach()
    term = torch.where(valid, log_prob * returns.detach() * w, torch.zeros_like(log_prob))
    return -term.sum() / log_prob.shape[0]


def advantages(returns: torch.Tensor, valid: torch.Tensor, mode: str) -> torch.Tensor:
    """The weight of each ``log pi`` term: the return (thesis), whitened, or minus a baseline."""
    if mode == "return":
        return returns
    vf = valid.to(returns.dtype)
    if mode == "whiten":
        n = vf.sum().clamp(min=1)
        mean = (returns * vf).sum() / n
        std = (((returns - mean) ** 2) * vf).sum().div(n).sqrt()
        return (returns - mean) / (std + 1e-8)
    if mode == "baseline":
        count = vf.sum(0).clamp(min=1)
        base = (returns * vf).sum(0) / count
        return returns - base[None, :]
    raise ValueError(f"advantage mode {mode!r}: must be return, whiten or baseline")


# -- the policy network as a torchrl actor ------------------------------------------------------


def make_actor(net: torch.nn.Module) -> ProbabilisticActor:
    """``observation`` + ``action_mask`` -> MaskedCategorical over the pursuer moves."""
    module = TensorDictModule(net, in_keys=["observation"], out_keys=["logits"])
    return ProbabilisticActor(
        module,
        in_keys={"logits": "logits", "mask": "action_mask"},
        out_keys=["action"],
        distribution_class=MaskedCategorical,
        return_log_prob=False,
    )


def _dist(actor: ProbabilisticActor, obs: torch.Tensor, mask: torch.Tensor) -> MaskedCategorical:
    td = TensorDict(observation=obs, action_mask=mask, batch_size=[obs.shape[0]])
    return actor.get_dist(td)


def action_probs(actor: ProbabilisticActor, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``pi(.|s)`` as float64 ``(N, 5)``, zero on illegal moves (no gradient)."""
    with torch.no_grad():
        d = _dist(
            actor,
            torch.as_tensor(obs, dtype=torch.float32),
            torch.as_tensor(mask, dtype=torch.bool),
        )
        p = d.probs.double().numpy()
    return p / p.sum(axis=1, keepdims=True)


def greedy_actions(net: torch.nn.Module, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Argmax of the logits over the legal moves (lowest index on ties), int64 ``(N,)``."""
    with torch.no_grad():
        logits = net(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
    legal = np.asarray(mask) > 0
    legal = np.where(legal.any(axis=1, keepdims=True), legal, True)
    return np.argmax(np.where(legal, logits, -np.inf), axis=1).astype(np.int64)


class NetPolicy:
    """A pursuer network as a :class:`~pe_game.policies.Policy`: greedy actions.

    ``masked`` (default): argmax over the legal moves, the greedy action of the RL policies.
    ``masked=False``: argmax over all five outputs, as the thesis' SMP acts (an illegal move then
    leaves the pursuer in place; the ``smp`` policy kind's default).
    """

    agent = "pursuer"

    def __init__(self, net: torch.nn.Module, name: str = "net-pursuer", masked: bool = True):
        self.net = net.eval()
        self.name = name
        self.masked = masked

    def reset(self, n_games: int, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        if not self.masked:
            mask = np.ones_like(mask)
        return greedy_actions(self.net, obs, mask)


# -- batched episodes -----------------------------------------------------------------------------


class LoopEpisodes:
    """Batched chapter-5 episodes on :class:`pe_game.game.Game` (see the module docstring).

    ``start(states)`` places the games; then ``observe()`` -> ``(obs, mask)`` for the pursuer's
    decision (after the evader's step of this time step) and ``step(actions)`` -> rewards, until
    ``alive`` is all False. Games that have ended ignore actions and earn 0.
    """

    def __init__(self, task: RLTask, all_actions: bool = False):
        self.task = task
        self.all_actions = all_actions
        self.game = task.game
        self.cap = task.cap
        self.loop_centres = self.game.grid.centres[task.loop_cells]

    def start(self, states: np.ndarray) -> None:
        st = self.task.check_states(states, "start states")
        self.phase = self.task.loop_phase(st[:, :2])
        self.e = st[:, :2].copy()
        self.p = st[:, 2:].copy()
        self.alive = self.game.visible(self.p, self.e)
        self.t = 0
        self._advance_evader()

    def _advance_evader(self) -> None:
        nxt = (self.phase + 1) % len(self.loop_centres)
        self.e_next = np.where(self.alive[:, None], self.loop_centres[nxt], self.e)
        self.phase_next = np.where(self.alive, nxt, self.phase)

    @property
    def done(self) -> bool:
        return not self.alive.any() or self.t >= self.cap

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Pursuer input ``[e', p]`` float32 ``(N, 4)`` and legal-move mask bool ``(N, 5)``.

        Games that have ended get the mask "stay only" (their actions are ignored). With
        ``all_actions`` a live game offers all five moves (the thesis' literal action set); an
        illegal one still leaves the pursuer in place.
        """
        mask = np.zeros((len(self.p), N_PURSUER_ACTIONS), dtype=bool)
        mask[:, 0] = True
        live = np.flatnonzero(self.alive)
        if live.size:
            mask[live] = self.game.masks(self.p[live], "pursuer")
        self._mask = mask
        if self.all_actions:
            mask = mask.copy()
            mask[live] = True
        return pursuer_observation(self.e_next, self.p), mask

    def step(self, actions: np.ndarray) -> np.ndarray:
        """Apply the pursuer's actions; rewards float32 ``(N,)`` (1 = evader still in view).

        The move rule is :meth:`pe_game.game.Game.move` (an illegal move stays put; a point
        reaching a subcell centre is put exactly on it), with the mask of the last
        :meth:`observe` so legality is not computed twice.
        """
        a = np.asarray(actions, dtype=np.int64).reshape(-1)
        mask = (
            self._mask
            if getattr(self, "_mask", None) is not None
            else self.game.masks(self.p, "pursuer")
        )
        self._mask = None
        live = np.flatnonzero(self.alive)
        al = a[live]
        ok = (al >= 0) & (al < N_PURSUER_ACTIONS)
        ok[ok] = mask[live[ok], al[ok]]
        step = np.where(ok[:, None], PURSUER_DELTAS[np.where(ok, al, 0)] / self.game.res, 0.0)
        p_live = self.p[live] + step
        cells = self.game.snap(p_live)
        on = cells >= 0
        p_live[on] = self.game.grid.centres[cells[on]]
        self.p = self.p.copy()
        self.p[live] = p_live
        self.e, self.phase = self.e_next, self.phase_next
        seen = np.zeros(len(self.p), dtype=bool)
        if live.size:
            seen[live] = self.game.visible(p_live, self.e[live])
        self.alive = seen
        self.t += 1
        self._advance_evader()
        return seen.astype(np.float32)


@dataclass
class Rollout:
    """Padded batch of episodes, batch-first ``(N, T)``; ``valid`` marks decisions taken."""

    obs: torch.Tensor  # (N, T, 4) float32
    mask: torch.Tensor  # (N, T, 5) bool
    action: torch.Tensor  # (N, T) int64
    reward: torch.Tensor  # (N, T) float32
    valid: torch.Tensor  # (N, T) bool
    behaviour: torch.Tensor  # (N, T) float32, probability of the action under the behaviour rule
    other: torch.Tensor  # (N, T) bool, the action came from exploration / the master
    next_obs: torch.Tensor  # (N, T, 4) float32, the pursuer input of the following decision

    @property
    def in_view(self) -> np.ndarray:
        """Time in view per episode (sum of rewards), float64 ``(N,)``."""
        return self.reward.sum(1).double().numpy()


#: chooser(obs, mask) -> (actions int64 (N,), behaviour prob float (N,), other bool (N,))
Chooser = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def collect(
    env: LoopEpisodes, states: np.ndarray, choose: Chooser, record: bool = True
) -> Rollout | np.ndarray:
    """Play episodes from ``states``; a :class:`Rollout` (``record``) or the time in view ``(N,)``."""
    env.start(states)
    n = len(states)
    rows: list[tuple] = []
    total = np.zeros(n)
    while not env.done:
        alive = env.alive.copy()
        obs, mask = env.observe()
        a, mu, other = choose(obs, mask)
        r = env.step(a)
        total += r
        if record:
            rows.append((obs, mask, a, r, alive, mu, other, pursuer_observation(env.e_next, env.p)))
    if not record:
        return total
    if not rows:
        z = torch.zeros((n, 0))
        z4 = torch.zeros((n, 0, 4))
        return Rollout(
            z4,
            torch.zeros((n, 0, N_PURSUER_ACTIONS), dtype=torch.bool),
            z.long(),
            z.float(),
            z.bool(),
            z.float(),
            z.bool(),
            z4,
        )

    def stack(i, dtype):
        return torch.as_tensor(np.stack([row[i] for row in rows], axis=1)).to(dtype)

    return Rollout(
        obs=stack(0, torch.float32),
        mask=stack(1, torch.bool),
        action=stack(2, torch.int64),
        reward=stack(3, torch.float32),
        valid=stack(4, torch.bool),
        behaviour=stack(5, torch.float32),
        other=stack(6, torch.bool),
        next_obs=stack(7, torch.float32),
    )


def greedy_chooser(net: torch.nn.Module) -> Chooser:
    def choose(obs, mask):
        a = greedy_actions(net, obs, mask)
        one = np.ones(len(a))
        return a, one, np.zeros(len(a), dtype=bool)

    return choose


def evaluate_greedy(
    task: RLTask, net: torch.nn.Module, states: np.ndarray, all_actions: bool = False
) -> np.ndarray:
    """Time in view of the greedy network from each state, float64 ``(N,)`` (``all_actions``:
    argmax over all five outputs, see :class:`LoopEpisodes`)."""
    return collect(LoopEpisodes(task, all_actions), states, greedy_chooser(net), record=False)


def legal_stay(actions: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Actions with illegal ones replaced by ``stay`` (0), the transition an illegal move makes."""
    a = np.asarray(actions, dtype=np.int64).reshape(-1)
    ok = (a >= 0) & (a < mask.shape[1])
    ok[ok] = mask[np.flatnonzero(ok), a[ok]] > 0
    return np.where(ok, a, 0)


class Behaviour:
    """The behaviour rule of one batch: Algorithm 3/4 (uniform legal) or 5 (master) with ``eps``.

    Every call draws, in this order, ``u (N,)`` for sampling ``pi``, ``x (N,)`` for the ``eps``
    test and ``v (N, 5)`` for the uniform legal move, whatever the algorithm, so the random
    stream does not depend on it.
    """

    def __init__(
        self,
        algo: str,
        actor: ProbabilisticActor,
        eps: np.ndarray,
        rng: np.random.Generator,
        master=None,
        exploit: str = "sample",
    ):
        if algo not in ALGORITHMS:
            raise ValueError(f"algo {algo!r}: must be one of {', '.join(ALGORITHMS)}")
        if algo == "mrmp" and master is None:
            raise ValueError("Algorithm 5 (mrmp) needs a master policy")
        if exploit not in EXPLOIT_RULES:
            raise ValueError(f"exploit {exploit!r}: must be one of {', '.join(EXPLOIT_RULES)}")
        self.algo, self.actor, self.eps, self.rng, self.master, self.exploit = (
            algo,
            actor,
            np.asarray(eps, dtype=np.float64),
            rng,
            master,
            exploit,
        )

    def __call__(self, obs: np.ndarray, mask: np.ndarray):
        n = len(obs)
        probs = action_probs(self.actor, obs, mask)
        u = self.rng.random(n)
        x = self.rng.random(n)
        v = self.rng.random((n, mask.shape[1]))
        legal = mask > 0
        if self.exploit == "greedy":  # argmax over the legal moves (probs are 0 elsewhere)
            a_pi = np.argmax(np.where(legal, probs, -1.0), axis=1)
        else:
            cum = np.cumsum(probs, axis=1)
            a_pi = np.argmax(cum > (u * cum[:, -1])[:, None], axis=1)
        explore = x < self.eps
        if self.algo == "mrmp":
            alt = legal_stay(self.master.act(obs, mask.astype(np.int8)), mask)
        else:
            alt = np.argmax(np.where(legal, v, -1.0), axis=1)
        a = np.where(explore, alt, a_pi).astype(np.int64)
        pi_a = probs[np.arange(n), a] if self.exploit == "sample" else (a == a_pi).astype(np.float64)
        if self.algo == "mrmp":
            mu = self.eps * (a == alt) + (1 - self.eps) * pi_a
        else:
            mu = self.eps / legal.sum(axis=1) + (1 - self.eps) * pi_a
        return a, mu, explore


# -- exact ceiling ---------------------------------------------------------------------------------


def _lattice(task: RLTask, offset: np.ndarray):
    """Free points ``(k + offset) / r`` of the map and their pursuer successors ``(n, 5)``."""
    game, r = task.game, task.res
    h, w = game.map.height * r, game.map.width * r
    ky = np.arange(h + 1)
    kx = np.arange(w + 1)
    ky = ky[(ky + offset[0]) <= h]
    kx = kx[(kx + offset[1]) <= w]
    grid = np.stack(np.meshgrid(ky, kx, indexing="ij"), axis=-1).reshape(-1, 2)
    pts = (grid + offset) / r
    free = game.in_free_space(pts)
    grid, pts = grid[free], pts[free]
    index = np.full((h + 2, w + 2), -1, dtype=np.int64)
    index[grid[:, 0], grid[:, 1]] = np.arange(len(grid))
    tgt = grid[:, None, :] + PURSUER_DELTAS[None]
    inside = (tgt >= 0).all(-1) & (tgt[..., 0] <= h) & (tgt[..., 1] <= w)
    succ = np.full(inside.shape, -1, dtype=np.int64)
    succ[inside] = index[tgt[..., 0][inside], tgt[..., 1][inside]]
    legal = game.masks(pts, "pursuer")
    succ = np.where(legal & (succ >= 0), succ, -1)
    succ[:, 0] = np.arange(len(grid))
    return grid, pts, index, succ


def ceiling_tables(task: RLTask, offset=(0.5, 0.5), horizon: int | None = None):
    """Dynamic programme of the best response to the loop on one lattice.

    Returns ``(pts, index, succ, V)`` with ``V[h, i, q]`` = most time steps in view within ``h``
    steps, evader at loop index ``i``, pursuer at lattice point ``q`` (before the evader moves).
    ``offset = (0.5, 0.5)`` is the lattice of the cell centres.
    """
    horizon = task.cap if horizon is None else horizon
    offset = np.asarray(offset, dtype=np.float64)
    _, pts, index, succ = _lattice(task, offset)
    loop_c = task.game.grid.centres[task.loop_cells]
    n, L = len(pts), len(loop_c)
    vis = task.game.visible(
        np.repeat(pts[None], L, 0).reshape(-1, 2), np.repeat(loop_c, n, 0)
    ).reshape(L, n)
    V = np.zeros((horizon + 1, L, n), dtype=np.int64)
    safe = np.maximum(succ, 0)
    for hh in range(1, horizon + 1):
        gain = np.where(vis, 1 + V[hh - 1], 0)  # (L, n): value of being at q' with evader at i'
        gain_next = np.roll(gain, -1, axis=0)  # row i: evader moves to i + 1
        cand = np.where(succ[None] >= 0, gain_next[:, safe], -1)  # (L, n, 5)
        V[hh] = cand.max(axis=2)
    return pts, index, succ, V, vis


def loop_ceiling(task: RLTask, states: np.ndarray, horizon: int | None = None) -> np.ndarray:
    """Exact best-response time in view against the loop from each state, int64 ``(N,)``.

    The pursuer from ``p0`` moves on the lattice ``p0 + Z^2 / r``, so one dynamic programme per
    distinct lattice offset is exact for continuous starts too. States where the pursuer does
    not see the evader at the start score 0.
    """
    st = task.check_states(states, "states")
    horizon = task.cap if horizon is None else horizon
    r = task.res
    scaled = st[:, 2:] * r
    off = np.round(scaled - np.floor(scaled + 1e-9), 9)
    off = np.where(off >= 1, 0.0, off)
    k = np.rint(scaled - off).astype(np.int64)
    phase = task.loop_phase(st[:, :2])
    seen = task.game.visible(st[:, 2:], st[:, :2])
    out = np.zeros(len(st), dtype=np.int64)
    uniq, inv = np.unique(off, axis=0, return_inverse=True)
    for g, o in enumerate(uniq):
        sel = np.flatnonzero(inv.reshape(-1) == g)
        _, index, _, V, _ = ceiling_tables(task, o, horizon)
        q = index[k[sel, 0], k[sel, 1]]
        if (q < 0).any():
            raise RLConfigError(
                f"ceiling: pursuer start {st[sel[q < 0][0]].tolist()} is not a lattice point of the free space"
            )
        out[sel] = V[horizon, phase[sel], q]
    return np.where(seen, out, 0)


class CeilingPolicy:
    """The exact best response to the loop on cell states, as a :class:`Policy` (for checks).

    It counts its own time steps from ``reset``, so it must play a game from its first step with
    the horizon it was built for (``play(..., horizon=task.cap)``).
    """

    agent = "pursuer"
    name = "ceiling-pursuer"

    def __init__(self, task: RLTask, horizon: int | None = None):
        self.task = task
        self.horizon = task.cap if horizon is None else horizon
        _, self.index, self.succ, self.V, self.vis = ceiling_tables(task, (0.5, 0.5), self.horizon)
        self.t = 0

    def reset(self, n_games: int, seed: int | None = None) -> None:
        self.t = 0

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        rem = self.horizon - self.t  # decisions left including this one
        self.t += 1
        r = self.task.res
        ph = self.task.loop_phase(obs[:, :2].astype(np.float64))  # evader already at i + 1
        k = np.floor(obs[:, 2:].astype(np.float64) * r).astype(np.int64)
        q = self.index[k[:, 0], k[:, 1]]
        gain = np.where(self.vis, 1 + self.V[max(rem - 1, 0)], 0)  # (L, n)
        cand = np.where(self.succ[q] >= 0, gain[ph[:, None], np.maximum(self.succ[q], 0)], -1)
        return np.argmax(cand, axis=1).astype(np.int64)


# -- training --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Settings:
    """Everything that defines a training run (with the task); ``to_dict`` is its identity.

    Attributes:
        algo: ``rmp`` | ``irmp`` | ``mrmp``.
        states: training set-up ``fixed`` | ``handpicked`` | ``generalized``.
        hyper: thesis hyperparameters (Tables 5.1 / 5.5 by default).
        seed: seeds weight init, sampling and exploration.
        sampling: batch start states ``without`` (thesis) or ``with`` replacement.
        variants: subset of :data:`VARIANTS` (empty = the thesis algorithm).
        iw_clip: truncation of the importance ratio (variant ``iw``).
        entropy_coef: weight of the entropy bonus (variant ``entropy``).
        eval_every: updates between greedy test evaluations (thesis: 1).
        arch: architecture of a randomly initialised network (see :func:`learners.nets.build_model`);
            IRMP takes the SMP's.
        master: ``smp`` (thesis) or ``dmp`` (the exact DMP pursuer, beyond the thesis) for ``mrmp``.
        smp: path of the SMP pursuer checkpoint (``irmp`` and ``mrmp`` with master ``smp``).
        optimizer: ``adam`` or ``sgd`` (plain gradient ascent, thesis line 20).
        ppo_epochs, ppo_minibatches, gae_lambda, clip_epsilon: the ``ppo`` variant's settings.
        actions: ``legal`` (SPEC 4: exploration, policy and greedy choice over the legal moves)
            or ``all`` (the thesis' Algorithm 3 line 11 read literally: all five moves, an
            illegal one leaves the pursuer in place; its checkpoints then act unmasked).
        exploit: ``sample`` (SPEC 4) or ``greedy`` (:data:`EXPLOIT_RULES`): the training
            policy's action when the behaviour rule does not explore.
        select_states, select_positions: beyond the thesis, this many extra random states
            (drawn like the evaluation states, with the evaluation seed plus
            :data:`SELECT_SEED_OFFSET`) join the test states that select the best weights. An
            independent draw, not the evaluation set; on env1 cells the pool has only 64 states,
            so the same states recur there.
    """

    algo: str = "rmp"
    states: str = "generalized"
    hyper: Hyperparameters = field(default_factory=Hyperparameters)
    seed: int = 0
    sampling: str = "without"
    variants: tuple[str, ...] = ()
    iw_clip: float = 1.0
    entropy_coef: float = 0.01
    eval_every: int = 1
    arch: dict = field(
        default_factory=lambda: {
            "class": "ThesisMLP",
            "n_actions": N_PURSUER_ACTIONS,
            "hidden": 256,
            "depth": 4,
            "in_features": 4,
            "inputs": "raw",
        }
    )
    master: str = "smp"
    smp: str | None = None
    optimizer: str = "adam"
    ppo_epochs: int = 4
    ppo_minibatches: int = 4
    gae_lambda: float = 0.95
    clip_epsilon: float = 0.2
    select_states: int = 0
    select_positions: str = "cells"
    actions: str = "legal"
    exploit: str = "sample"

    def validate(self) -> Settings:
        if self.algo not in ALGORITHMS:
            raise RLConfigError(f"algo {self.algo!r}: must be one of {', '.join(ALGORITHMS)}")
        from learners.rl_config import STATE_KINDS

        if self.states not in STATE_KINDS:
            raise RLConfigError(f"states {self.states!r}: must be one of {', '.join(STATE_KINDS)}")
        if self.sampling not in ("with", "without"):
            raise RLConfigError(f"sampling {self.sampling!r}: must be 'with' or 'without'")
        bad = [v for v in self.variants if v not in VARIANTS]
        if bad:
            raise RLConfigError(f"variant {bad[0]!r}: known variants are {', '.join(VARIANTS)}")
        if "whiten" in self.variants and "baseline" in self.variants:
            raise RLConfigError("variants 'whiten' and 'baseline' exclude each other")
        if "ppo" in self.variants and {"iw", "whiten", "baseline"} & set(self.variants):
            raise RLConfigError(
                "variant 'ppo' has its own ratio and advantage normalisation: drop iw / whiten / baseline"
            )
        if (
            self.ppo_epochs < 1
            or self.ppo_minibatches < 1
            or not 0 <= self.gae_lambda <= 1
            or self.clip_epsilon <= 0
        ):
            raise RLConfigError(
                "ppo_epochs and ppo_minibatches must be >= 1, gae_lambda in [0, 1], clip_epsilon > 0"
            )
        if self.iw_clip <= 0 or self.entropy_coef < 0 or self.eval_every < 1:
            raise RLConfigError("iw_clip must be > 0, entropy_coef >= 0, eval_every >= 1")
        if self.select_states < 0 or self.select_positions not in ("cells", "continuous"):
            raise RLConfigError(
                "select_states must be >= 0 and select_positions 'cells' or 'continuous'"
            )
        if self.actions not in ("legal", "all"):
            raise RLConfigError(f"actions {self.actions!r}: must be 'legal' or 'all'")
        if self.exploit not in EXPLOIT_RULES:
            raise RLConfigError(f"exploit {self.exploit!r}: must be one of {', '.join(EXPLOIT_RULES)}")
        if self.exploit == "greedy" and "ppo" in self.variants:
            raise RLConfigError("exploit 'greedy' does not combine with variant 'ppo' (PPO samples its own policy)")
        if self.master not in ("smp", "dmp"):
            raise RLConfigError(f"master {self.master!r}: must be 'smp' or 'dmp'")
        if self.optimizer not in ("adam", "sgd"):
            raise RLConfigError(f"optimizer {self.optimizer!r}: must be 'adam' or 'sgd'")
        self.hyper.validate("hyperparameters")
        return self

    @property
    def needs_smp(self) -> bool:
        return self.algo == "irmp" or (self.algo == "mrmp" and self.master == "smp")

    @property
    def label(self) -> str:
        """``rmp-generalized`` plus ``+variant`` parts; the default run-folder name."""
        extra = "".join(f"+{v}" for v in sorted(self.variants))
        if self.algo == "mrmp" and self.master == "dmp":
            extra += "+dmpmaster"
        if self.select_states:
            extra += f"+select{self.select_states}"
        if self.actions == "all":
            extra += "+allactions"
        if self.exploit == "greedy":
            extra += "+greedyexploit"
        return f"{self.algo}-{self.states}{extra}"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hyper"] = self.hyper.to_dict()
        d["variants"] = sorted(self.variants)
        # the defaults: runs and checkpoints made before these options existed keep their identity
        if self.actions == "legal":
            del d["actions"]
        if self.exploit == "sample":
            del d["exploit"]
        return d


def settings_from_dict(d: dict) -> Settings:
    """Inverse of :meth:`Settings.to_dict` (e.g. a checkpoint's ``metadata["settings"]``)."""
    d = dict(d)
    d["hyper"] = Hyperparameters(**d["hyper"])
    d["variants"] = tuple(d.get("variants", ()))
    return Settings(**d)


#: Our best variant (from the RL sweep on env1 and env3; not the thesis' algorithm): Algorithm 3's
#: set-up (random init, generalized states) trained with torchrl's ClipPPOLoss plus an entropy
#: bonus, relative inputs, no epsilon exploration (PPO samples from its own policy), learning rate
#: 3e-4, batches of 64 episodes, 32000 episodes, and 200 extra random continuous states (never the
#: evaluation ones) joining the test states that select the best weights. The CLI's
#: ``--preset best`` applies the same values.
BEST_VARIANT: dict = {
    "algo": "rmp",
    "states": "generalized",
    "variants": ("entropy", "ppo"),
    "inputs": "relative",
    "hyper": {"episodes": 32000, "batch_size": 64, "alpha": 3e-4, "eps_max": 0.0, "eps_min": 0.0},
    "select_states": 200,
    "select_positions": "continuous",
}


def best_variant_settings(task: RLTask, seed: int = 0) -> Settings:
    """:data:`BEST_VARIANT` on ``task`` (other hyperparameters: the task's)."""
    b = BEST_VARIANT
    arch = Settings().arch | {"inputs": b["inputs"]}
    return Settings(
        algo=b["algo"],
        states=b["states"],
        hyper=replace(task.hyperparameters, **b["hyper"]),
        seed=seed,
        variants=tuple(b["variants"]),
        arch=arch,
        select_states=b["select_states"],
        select_positions=b["select_positions"],
    ).validate()


@dataclass
class TrainResult:
    """Outcome of :func:`train`. ``net`` holds the best weights (the RMP / IRMP / MRMP)."""

    net: torch.nn.Module
    best_test: float
    best_update: int
    curve: list[dict]
    seconds: float
    interrupted: bool = False
    out_dir: Path | None = None


CURVE_FIELDS = [
    "update",
    "episodes",
    "epsilon",
    "batch_reward",
    "batch_reward_ma10",
    "test_reward",
    "best_test_reward",
    "loss",
    "other_fraction",
    "seconds",
]


def game_expect(game_map, res: int, rule: str) -> dict:
    """Checkpoint fields that must match the game a pursuer plays (map geometry, res, rule)."""
    return {"map_digest": game_map.digest(), "res": int(res), "rule": rule, "agent": "pursuer"}


def load_smp(path: str | Path, task: RLTask) -> tuple[torch.nn.Module, dict]:
    """The SMP pursuer network of ``path``, checked against the task's map and resolution."""
    from learners.nets import load_checkpoint

    p = Path(path)
    if not p.exists():
        raise RLConfigError(
            f"SMP checkpoint {p} not found: train it with 'pe-game train smp {task.game.map.name} --agent pursuer "
            f"--res {task.res}' or pass --smp PATH"
        )
    net, meta = load_checkpoint(p, expect=game_expect(task.game.map, task.res, task.game.rule))
    return net, meta


def default_smp_path(task: RLTask) -> Path:
    """Where ``pe-game train smp`` writes the pursuer SMP of the task's map and resolution."""
    return Path("runs") / "smp" / task.game.map.name / f"res{task.res}" / "pursuer.safetensors"


def make_master(settings: Settings, task: RLTask, smp_net: torch.nn.Module | None):
    """Algorithm 5's master: the greedy SMP pursuer (thesis; argmax over all outputs, an illegal
    choice becomes ``stay``, the same transition) or the DMP pursuer (variant)."""
    if settings.master == "dmp":
        from pe_game.policies import make_policy

        return make_policy("dmp", PolicyContext("pursuer", task.game.map, task.res))
    return NetPolicy(smp_net, "SMP-pursuer", masked=False)


def _atomic_torch_save(path: Path, obj) -> None:
    with atomic_file(path, "wb") as fh:
        torch.save(obj, fh)


def checkpoint_metadata(task: RLTask, settings: Settings, net: ThesisMLP, extra: dict) -> dict:
    """Metadata of an RL pursuer checkpoint (map digest, res, agent, encoding, algo, hyper...)."""
    return {
        "kind": CHECKPOINT_KIND,
        "map": task.game.map.name,
        "map_digest": task.map_digest,
        "res": task.res,
        "rule": task.game.rule,
        "pursuer_stay": task.game.pursuer_stay,
        "agent": "pursuer",
        "rl_encoding": ENCODING if settings.actions == "legal" else ENCODING | {"greedy": GREEDY_ALL},
        "architecture": net.architecture(),
        "algo": settings.algo,
        "settings": settings.to_dict(),
        "task": {"name": task.name, "cap": task.cap, "loop": task.loop},
        **extra,
    }


def save_rl_checkpoint(path: Path, net: ThesisMLP, metadata: dict) -> None:
    """Write weights + metadata with :func:`learners.nets.save_checkpoint` (atomic rename)."""
    from learners.nets import save_checkpoint

    save_checkpoint(path, net, metadata)


def load_rl_checkpoint(
    path: str | Path, expect: dict | None = None
) -> tuple[torch.nn.Module, dict]:
    """An RL (or SMP) pursuer network and its metadata; ``expect`` entries must match."""
    from learners.nets import load_checkpoint

    return load_checkpoint(Path(path), expect=expect)


class _StopFlag:
    """First Ctrl-C: stop after the current update (state saved); second: abort at once."""

    def __init__(self):
        self.stop = False
        self._old = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.stop:
            raise KeyboardInterrupt
        self.stop = True
        print(
            "\ninterrupt: stopping after this update (Ctrl-C again to abort; the best checkpoint is kept)",
            flush=True,
        )

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def run_identity(task: RLTask, settings: Settings, smp_meta: dict | None) -> dict:
    """What makes two runs the same run (compared before writing into a run directory)."""
    return {
        "task": {
            "name": task.name,
            "map_digest": task.map_digest,
            "res": task.res,
            "cap": task.cap,
            "loop": task.loop,
            "s0": task.s0.tolist(),
            "test_states": task.test_states.tolist(),
            "handpicked_states": task.handpicked_states.tolist(),
            "generalized": [
                task.generalized_count,
                task.generalized_positions,
                task.generalized_seed,
            ],
        },
        "settings": settings.to_dict() | {"smp": None},
        "smp_sha256": None if smp_meta is None else smp_meta.get("sha256"),
    }


def _diff(a, b, prefix="") -> list[str]:
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [f"{prefix[:-1]} ({json.dumps(b)} there, {json.dumps(a)} here)"]


def prepare_run_dir(out: Path, identity: dict, resume: bool, overwrite: bool) -> bool:
    """Claim ``out`` for a run; returns True when a resumable state exists (and ``resume``)."""
    out.mkdir(parents=True, exist_ok=True)
    run_file = out / "run.json"
    if run_file.exists():
        try:
            held = json.loads(run_file.read_text())["identity"]
        except (json.JSONDecodeError, KeyError):
            raise RunDirError(
                f"{out}: run.json is not a pe-game RL run; choose another --out"
            ) from None
        if held != identity and not overwrite:
            diffs = _diff(identity, held)
            raise RunDirError(
                f"{out} already holds a different run (differs in: {'; '.join(diffs[:4])}); "
                "choose another --out, or pass --overwrite to replace it"
            )
        if held == identity and not resume and not overwrite:
            raise RunDirError(
                f"{out} already holds this run; pass --resume to continue it or --overwrite to restart it"
            )
        if overwrite:
            for name in ("resume.pt", "train.csv", "best.safetensors", "curve.png", "summary.json"):
                (out / name).unlink(missing_ok=True)
    elif resume:
        raise RunDirError(
            f"{out}: nothing to resume (no run.json); run without --resume to start it"
        )
    write_text_atomic(run_file, json.dumps({"identity": identity}, indent=1))
    return resume and (out / "resume.pt").exists()


def _write_csv(path: Path, rows: list[dict]) -> None:
    with atomic_file(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
        w.writeheader()
        for row in rows:
            w.writerow({k: row[k] for k in CURVE_FIELDS})


def curve_title(task: RLTask, settings: Settings) -> str:
    """``env1: Algorithm 3 (RMP), generalized states[, variants]`` for the training plot."""
    number = {"rmp": 3, "irmp": 4, "mrmp": 5}[settings.algo]
    extra = settings.label.split("+", 1)[1].replace("+", ", ") if "+" in settings.label else ""
    return (
        f"{task.name}: Algorithm {number} ({settings.algo.upper()}), {settings.states} states"
        + (f" + {extra}" if extra else "")
    )


def plot_curve(rows: list[dict], path: Path, title: str) -> None:
    """Thesis Figs. 5.3-5.13 style: batch reward (blue), its 10-update mean (black), test (orange)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["episodes"] for r in rows]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(
        ep, [r["batch_reward"] for r in rows], color="tab:blue", lw=0.8, label="batch mean reward"
    )
    ax.plot(
        ep,
        [r["batch_reward_ma10"] for r in rows],
        color="black",
        lw=1.2,
        label="10-update moving average",
    )
    ax.plot(
        ep, [r["test_reward"] for r in rows], color="tab:orange", lw=1.0, label="greedy test reward"
    )
    ax.set_xlabel("episode")
    ax.set_ylabel("reward (time steps in view)")
    ax.set_title(title)
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def _new_net(settings: Settings, task: RLTask, smp_net: torch.nn.Module | None) -> torch.nn.Module:
    if settings.algo == "irmp":
        net = copy.deepcopy(smp_net)
        net.train()
        return net
    arch = dict(settings.arch)
    if arch.get("inputs", "raw") != "raw" and "extent" not in arch:
        arch["extent"] = [float(task.game.map.height), float(task.game.map.width)]
    with torch.random.fork_rng():
        torch.manual_seed(settings.seed)
        return build_model(arch)


def _new_critic(settings: Settings, task: RLTask) -> torch.nn.Module:
    arch = dict(settings.arch, n_actions=1)
    if arch.get("inputs", "raw") != "raw" and "extent" not in arch:
        arch["extent"] = [float(task.game.map.height), float(task.game.map.width)]
    with torch.random.fork_rng():
        torch.manual_seed(settings.seed + 1)
        return build_model(arch)


def make_ppo_loss(actor: ProbabilisticActor, critic_net: torch.nn.Module, settings: Settings):
    """torchrl ClipPPOLoss over the actor and a ValueOperator around ``critic_net``."""
    from torchrl.modules import ValueOperator
    from torchrl.objectives import ClipPPOLoss

    critic = ValueOperator(critic_net, in_keys=["observation"], out_keys=["state_value"])
    coef = settings.entropy_coef if "entropy" in settings.variants else 0.0
    loss = ClipPPOLoss(
        actor_network=actor,
        critic_network=critic,
        clip_epsilon=settings.clip_epsilon,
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
    from torchrl.objectives.value.functional import generalized_advantage_estimate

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
        gamma,
        lmbda,
        val,
        nval,
        roll.reward[..., None],
        done[..., None],
        terminated[..., None],
        time_dim=-2,
    )


def ppo_update(
    loss_mod, opt, params, roll: Rollout, critic_net, settings: Settings, rng: np.random.Generator
) -> float:
    """``ppo_epochs`` passes of ClipPPOLoss over shuffled minibatches of the batch's steps."""
    adv, target = gae_targets(roll, critic_net, settings.hyper.gamma, settings.gae_lambda)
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
    for _ in range(settings.ppo_epochs):
        perm = torch.as_tensor(rng.permutation(td.batch_size[0]))
        for idx in perm.chunk(settings.ppo_minibatches):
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


def train(
    task: RLTask,
    settings: Settings,
    out_dir: str | Path | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    smp_net: torch.nn.Module | None = None,
    master=None,
    stop_after: int | None = None,
    save_every_s: float = 30.0,
) -> TrainResult:
    """Run Algorithm 3, 4 or 5 (``settings.algo``) on ``task``; see the module docstring.

    Args:
        out_dir: run directory (``run.json``, ``train.csv``, ``curve.png``, ``best.safetensors``,
            ``resume.pt``, ``summary.json``); None trains in memory only.
        resume / overwrite: continue the run held by ``out_dir`` / replace it.
        smp_net: the SMP pursuer network (else loaded from ``settings.smp`` when needed).
        master: a :class:`Policy` replacing Algorithm 5's master (tests).
        stop_after: behave as if interrupted after this many updates in this call (tests).
        save_every_s: seconds between resume-state saves (also saved at the end and on Ctrl-C).

    Returns the best network (by greedy test reward), its reward and update, the curve rows
    (:data:`CURVE_FIELDS`) and the training seconds (summed over resumed sessions).
    """
    settings.validate()
    hp = settings.hyper
    smp_meta = None
    if (
        settings.needs_smp
        and smp_net is None
        and not (settings.algo == "mrmp" and master is not None)
    ):
        if settings.smp is None:
            raise RLConfigError(f"{settings.algo} needs the SMP pursuer: pass --smp PATH")
        smp_net, smp_meta = load_smp(settings.smp, task)
    if settings.algo == "mrmp" and master is None:
        master = make_master(settings, task, smp_net)
    train_states = task.training_states(settings.states)
    test_states = task.test_states_for(settings.states)
    if settings.select_states:
        from learners.rl_config import evaluation_states

        extra = evaluation_states(
            task,
            n=settings.select_states,
            seed=SELECT_SEED_OFFSET + task.evaluation_seed,
            positions=settings.select_positions,
        )
        test_states = np.concatenate([test_states, extra])
    B = hp.batch_size
    if settings.states != "fixed" and settings.sampling == "without" and B > len(train_states):
        raise RLConfigError(
            f"batch_size {B} is larger than the {len(train_states)} {settings.states} training states, "
            "and batches are drawn without replacement: lower --batch-size or pass --sampling with"
        )
    n_updates = math.ceil(hp.episodes / B)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        net = _new_net(settings, task, smp_net)
        actor = make_actor(net)
        params = list(net.parameters())
        critic_net = loss_mod = None
        if "ppo" in settings.variants:
            critic_net = _new_critic(settings, task)
            loss_mod = make_ppo_loss(actor, critic_net, settings)
            params += list(critic_net.parameters())
        if settings.optimizer == "adam":
            opt = torch.optim.Adam(params, lr=hp.alpha)
        else:
            opt = torch.optim.SGD(params, lr=hp.alpha)
        rng = np.random.default_rng(settings.seed)
        all_actions = settings.actions == "all"
        env = LoopEpisodes(task, all_actions)
        best_state = copy.deepcopy(net.state_dict())
        best, best_update = -math.inf, -1
        rows: list[dict] = []
        start, elapsed = 0, 0.0
        out = Path(out_dir) if out_dir is not None else None
        if out is not None:
            identity = run_identity(task, settings, smp_meta)
            if prepare_run_dir(out, identity, resume, overwrite):
                state = torch.load(out / "resume.pt", weights_only=True)
                net.load_state_dict(state["net"])
                if critic_net is not None:
                    critic_net.load_state_dict(state["critic"])
                opt.load_state_dict(state["opt"])
                best_state = state["best_net"]
                best, best_update = float(state["best"]), int(state["best_update"])
                rows = [dict(r) for r in json.loads(state["rows"])]
                rng.bit_generator.state = json.loads(state["rng"])
                start, elapsed = int(state["update"]), float(state["elapsed"])
                _write_csv(out / "train.csv", rows)

        def save_state(upto: int) -> None:
            if out is None:
                return
            _atomic_torch_save(
                out / "resume.pt",
                {
                    "net": net.state_dict(),
                    "opt": opt.state_dict(),
                    "best_net": best_state,
                    "best": best,
                    "best_update": best_update,
                    "rows": json.dumps(rows),
                    "rng": json.dumps(rng.bit_generator.state),
                    "update": upto,
                    "elapsed": elapsed,
                    "critic": None if critic_net is None else critic_net.state_dict(),
                },
            )
            _write_csv(out / "train.csv", rows)

        def save_best() -> None:
            if out is None:
                return
            snap = copy.deepcopy(net)
            snap.load_state_dict(best_state)
            meta = checkpoint_metadata(
                task,
                settings,
                snap,
                {
                    "best_test_reward": best,
                    "best_update": best_update,
                    "episodes_seen": (best_update + 1) * B,
                    "smp": smp_meta,
                },
            )
            save_rl_checkpoint(out / "best.safetensors", snap, meta)

        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=hp.episodes,
                initial=min(start * B, hp.episodes),
                unit="ep",
                desc=f"{task.name} {settings.label}",
                dynamic_ncols=True,
            )
        interrupted = False
        t_session = time.perf_counter()
        last_save = t_session
        u = start
        with _StopFlag() as flag:
            for u in range(start, n_updates):
                t_upd = time.perf_counter()
                t0 = u * B
                nb = min(B, hp.episodes - t0)
                if settings.states == "fixed":
                    idx = np.zeros(nb, dtype=np.int64)
                else:
                    idx = rng.choice(
                        len(train_states), size=nb, replace=settings.sampling == "with"
                    )
                eps = epsilon(t0 + np.arange(nb), hp)
                net.train()
                roll = collect(
                    env, train_states[idx], Behaviour(settings.algo, actor, eps, rng, master, settings.exploit)
                )
                loss_value = 0.0
                if roll.valid.any() and loss_mod is not None:
                    loss_value = ppo_update(loss_mod, opt, params, roll, critic_net, settings, rng)
                elif roll.valid.any():
                    G = discounted_returns(roll.reward, hp.gamma)
                    A = advantages(
                        G,
                        roll.valid,
                        "whiten"
                        if "whiten" in settings.variants
                        else "baseline"
                        if "baseline" in settings.variants
                        else "return",
                    )
                    v = roll.valid
                    dist = _dist(actor, roll.obs[v], roll.mask[v])
                    lp = torch.zeros(roll.valid.shape)
                    lp = lp.masked_scatter(v, dist.log_prob(roll.action[v]))
                    weights = None
                    if "iw" in settings.variants:
                        with torch.no_grad():
                            ratio = torch.ones(roll.valid.shape)
                            ratio[v] = (lp[v].exp() / roll.behaviour[v].clamp(min=1e-12)).clamp(
                                max=settings.iw_clip
                            )
                        weights = ratio
                    loss = reinforce_loss(lp, A, v, weights)
                    if "entropy" in settings.variants:
                        loss = loss - settings.entropy_coef * dist.entropy().mean()
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    loss_value = float(loss.detach())
                batch_reward = float(roll.in_view.mean())
                test = math.nan
                if (u + 1) % settings.eval_every == 0 or u == n_updates - 1:
                    net.eval()
                    test = float(evaluate_greedy(task, net, test_states, all_actions).mean())
                    if test > best:
                        best, best_update = test, u
                        best_state = copy.deepcopy(net.state_dict())
                        save_best()
                elapsed += time.perf_counter() - t_upd
                recent = [r["batch_reward"] for r in rows[-9:]] + [batch_reward]
                rows.append(
                    {
                        "update": u,
                        "episodes": t0 + nb,
                        "epsilon": round(float(eps[-1]), 6),
                        "batch_reward": batch_reward,
                        "batch_reward_ma10": float(np.mean(recent)),
                        "test_reward": test,
                        "best_test_reward": best,
                        "loss": loss_value,
                        "other_fraction": float(roll.other[roll.valid].float().mean())
                        if roll.valid.any()
                        else 0.0,
                        "seconds": round(elapsed, 3),
                    }
                )
                if bar is not None:
                    bar.update(nb)
                    bar.set_postfix(
                        eps=f"{eps[-1]:.3f}",
                        batch=f"{batch_reward:.1f}",
                        test=f"{test:.1f}",
                        best=f"{best:.1f}",
                        refresh=False,
                    )
                done_here = u + 1 - start
                if flag.stop or (
                    stop_after is not None and done_here >= stop_after and u + 1 < n_updates
                ):
                    interrupted = True
                    break
                if out is not None and time.perf_counter() - last_save > save_every_s:
                    save_state(u + 1)
                    last_save = time.perf_counter()
        if bar is not None:
            bar.close()
        next_update = (u + 1) if rows and rows[-1]["update"] == u else start
        save_state(next_update)  # the training weights, before the best ones replace them
        net.load_state_dict(best_state)
        net.eval()
        if out is not None:
            if rows:
                plot_curve(rows, out / "curve.png", curve_title(task, settings))
            if not interrupted:
                summary = {
                    "task": task.name,
                    "label": settings.label,
                    "algo": settings.algo,
                    "states": settings.states,
                    "settings": settings.to_dict(),
                    "best_test_reward": best,
                    "best_update": best_update,
                    "updates": len(rows),
                    "episodes": rows[-1]["episodes"] if rows else 0,
                    "training_seconds": round(elapsed, 2),
                    "thesis_training_hours": task.thesis.get("training_hours", {})
                    .get(settings.states, {})
                    .get(settings.algo),
                    "torch_threads": 1,
                }
                write_text_atomic(out / "summary.json", json.dumps(summary, indent=1))
        return TrainResult(net, best, best_update, rows, elapsed, interrupted, out)
    finally:
        torch.set_num_threads(old_threads)


# -- policy kind and benchmark ---------------------------------------------------------------------


def make_rl_policy(params: dict, ctx: PolicyContext):
    """A trained RL pursuer (RMP / IRMP / MRMP); parameter ``checkpoint`` = path of its file."""
    extra = sorted(set(params) - {"checkpoint", "name"})
    if extra:
        raise PolicyError(
            f"{ctx.source}: policy kind 'rl' has no parameter {extra[0]!r} (allowed: checkpoint, name)"
        )
    if ctx.agent != "pursuer":
        raise PolicyError(
            f"{ctx.source}: policy kind 'rl' plays the pursuer only, not the {ctx.agent}"
        )
    if "checkpoint" not in params:
        raise PolicyError(f"{ctx.source}: policy kind 'rl' needs a 'checkpoint' path")
    path = ctx.resolve(params["checkpoint"])
    if not path.exists():
        raise PolicyError(
            f"{ctx.source}: field 'checkpoint' = {params['checkpoint']!r}: file {path} not found"
        )
    expect = game_expect(ctx.game_map, ctx.res, ctx.rule)
    try:
        net, meta = load_rl_checkpoint(path, expect=expect)
    except ValueError as exc:
        raise PolicyError(
            f"{ctx.source}: field 'checkpoint' = {params['checkpoint']!r}: {exc}"
        ) from None
    name = params.get("name") or f"{str(meta.get('algo', 'rl')).upper()}-pursuer"
    masked = meta.get("settings", {}).get("actions", "legal") == "legal"
    return NetPolicy(net, name, masked=masked)


def bench(args) -> dict:
    """``pe-game bench rl``: training time of Algorithms 3, 4, 5 with thesis hyperparameters.

    Full: env1 (12000 episodes, batch 12) and env3 (8000, batch 64), generalized states. Quick
    (``args.quick``): 120 env1 episodes per algorithm (a smoke test). Algorithms 4 and 5 use a freshly
    initialised network in place of the SMP when no SMP checkpoint exists (same cost). Times
    are wall seconds with one torch thread.
    """
    quick = bool(getattr(args, "quick", False))
    tasks = ["env1"] if quick else ["env1", "env3"]
    out: dict = {"quick": quick, "rows": [], "note": "wall seconds, one torch thread, shared CPU"}
    for name in tasks:
        task = load_rl_config(name)
        hp = task.hyperparameters
        if quick:
            hp = replace(hp, episodes=120)
        smp_path = default_smp_path(task)
        if smp_path.exists():
            smp_net, _ = load_smp(smp_path, task)
            smp_source = str(smp_path)
        else:
            with torch.random.fork_rng():
                torch.manual_seed(0)
                smp_net = ThesisMLP(N_PURSUER_ACTIONS)
            smp_source = "fresh ThesisMLP (no SMP checkpoint found)"
        for algo in ALGORITHMS:
            s = Settings(algo=algo, states="generalized", hyper=hp, seed=0)
            res = train(task, s, None, progress=False, smp_net=smp_net)
            thesis_h = task.thesis.get("training_hours", {}).get("generalized", {}).get(algo)
            out["rows"].append(
                {
                    "task": name,
                    "algo": algo,
                    "episodes": hp.episodes,
                    "batch_size": hp.batch_size,
                    "seconds": round(res.seconds, 2),
                    "episodes_per_s": round(hp.episodes / res.seconds, 1),
                    "best_test_reward": res.best_test,
                    "thesis_hours": thesis_h,
                    "speedup_vs_thesis": None
                    if thesis_h is None or quick
                    else round(thesis_h * 3600 / res.seconds, 1),
                    "smp": smp_source,
                }
            )
    return out
