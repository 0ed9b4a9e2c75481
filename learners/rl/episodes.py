"""Chapter-5 episodes: the loop game batched, the behaviour rules of Algorithms 3-5, the loss.

The game (thesis 5.2). The evader walks a fixed closed loop of cells (one cell per time step);
the pursuer learns. Time step ``t = 1 .. cap``: the evader steps to the next loop cell ``e'``;
the pursuer decides on its thesis input ``[e'_y, e'_x, p_y, p_x]`` and moves (or stays); reward
``+1`` if it then sees the evader, else ``0`` and the episode ends; episodes also end after
``cap`` steps (33 on env1, 101 on env3). An episode's **time in view** ``R = sum of rewards`` is
the thesis' chapter-5 "escape length" (it reproduces the thesis' DMP test mean of 20 on env1: an
escape at step ``t`` scores ``t - 1``, a game kept in view to the cap scores ``cap``).

The pursuer has ``A = moves + 1`` actions (5, or 9 with ``moves = 8``: :mod:`pe_game.grid`), and
every mask, policy and rollout below is ``A`` wide. The policy is a
:class:`~torchrl.modules.MaskedCategorical` over the legal pursuer moves (an
illegal move would leave the pursuer in place, the same transition as ``stay``); exploration and
the greedy choice are over the legal moves too, and a master action that is illegal is replaced
by ``stay``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.modules import MaskedCategorical, ProbabilisticActor
from torchrl.objectives.value.functional import reward2go

from learners.nets import greedy_actions
from learners.rl.task import Hyperparameters, RLTask
from pe_game.game import pursuer_observation

#: The thesis algorithms (thesis 5.1): name -> how the behaviour rule explores.
ALGORITHMS = {
    "rmp": "Algorithm 3: eps-greedy uniform legal exploration, random init (RMP)",
    "irmp": "Algorithm 4: as 3, initialised from the SMP pursuer (IRMP)",
    "mrmp": "Algorithm 5: eps-master (SMP pursuer) transitions, random init (MRMP)",
}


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


def reinforce_loss(log_prob: torch.Tensor, returns: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Thesis loss, batched: ``-(1/N) sum_n sum_k log pi(a|s)[n,k] G[n,k]`` over valid steps.

    All arguments are ``(N, T)``; the returns carry no gradient.
    """
    w = valid.to(log_prob.dtype)
    term = torch.where(valid, log_prob * returns.detach() * w, torch.zeros_like(log_prob))
    return -term.sum() / log_prob.shape[0]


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


def policy_dist(actor: ProbabilisticActor, obs: torch.Tensor, mask: torch.Tensor) -> MaskedCategorical:
    """The actor's distribution over the moves of a batch of inputs and masks."""
    td = TensorDict(observation=obs, action_mask=mask, batch_size=[obs.shape[0]])
    return actor.get_dist(td)


def action_probs(actor: ProbabilisticActor, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``pi(.|s)`` as float64 ``(N, A)``, zero on illegal moves (no gradient)."""
    with torch.no_grad():
        d = policy_dist(
            actor,
            torch.as_tensor(obs, dtype=torch.float32),
            torch.as_tensor(mask, dtype=torch.bool),
        )
        p = d.probs.double().numpy()
    return p / p.sum(axis=1, keepdims=True)


# -- batched episodes -----------------------------------------------------------------------------


class LoopEpisodes:
    """Batched chapter-5 episodes on :class:`pe_game.game.Game` (see the module docstring).

    ``start(states)`` places the games; then ``observe()`` -> ``(obs, mask)`` for the pursuer's
    decision (after the evader's step of this time step) and ``step(actions)`` -> rewards, until
    ``done``. Games that have ended ignore actions and earn 0.
    """

    def __init__(self, task: RLTask):
        self.task = task
        self.game = task.game
        self.cap = task.cap
        self.loop_centres = self.game.grid.centres[task.loop_cells]
        self.deltas = self.game.grid.pursuer_deltas
        self.n_actions = len(self.deltas)

    def start(self, states: np.ndarray) -> None:
        st = self.task.check_states(states, "start states")
        self.phase = self.task.loop_phase(st[:, :2])
        self.e = st[:, :2].copy()
        self.p = st[:, 2:].copy()
        self.alive = self.game.visible(self.p, self.e)
        self.t = 0
        self._mask = None
        self._advance_evader()

    def _advance_evader(self) -> None:
        nxt = (self.phase + 1) % len(self.loop_centres)
        self.e_next = np.where(self.alive[:, None], self.loop_centres[nxt], self.e)
        self.phase_next = np.where(self.alive, nxt, self.phase)

    @property
    def done(self) -> bool:
        return not self.alive.any() or self.t >= self.cap

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Pursuer input ``[e', p]`` float32 ``(N, 4)`` and legal-move mask bool ``(N, A)``.

        Games that have ended get the mask "stay only" (their actions are ignored).
        """
        mask = np.zeros((len(self.p), self.n_actions), dtype=bool)
        mask[:, 0] = True
        live = np.flatnonzero(self.alive)
        if live.size:
            mask[live] = self.game.masks(self.p[live], "pursuer")
        self._mask = mask
        return pursuer_observation(self.e_next, self.p), mask

    def step(self, actions: np.ndarray) -> np.ndarray:
        """Apply the pursuer's actions; rewards float32 ``(N,)`` (1 = evader still in view).

        The move rule is :meth:`pe_game.game.Game.move` (an illegal move stays put; a point
        reaching a subcell centre is put exactly on it), with the mask of the last
        :meth:`observe` so legality is not computed twice.
        """
        a = np.asarray(actions, dtype=np.int64).reshape(-1)
        mask = self._mask if self._mask is not None else self.game.masks(self.p, "pursuer")
        self._mask = None
        live = np.flatnonzero(self.alive)
        al = a[live]
        ok = (al >= 0) & (al < self.n_actions)
        ok[ok] = mask[live[ok], al[ok]]
        step = np.where(ok[:, None], self.deltas[np.where(ok, al, 0)] / self.game.res, 0.0)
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
    mask: torch.Tensor  # (N, T, A) bool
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
_ROLLOUT_DTYPES = (torch.float32, torch.bool, torch.int64, torch.float32, torch.bool, torch.float32,
                   torch.bool, torch.float32)


def collect(env: LoopEpisodes, states: np.ndarray, choose: Chooser, record: bool = True) -> Rollout | np.ndarray:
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
        shapes = ((n, 0, 4), (n, 0, env.n_actions)) + ((n, 0),) * 5 + ((n, 0, 4),)
        return Rollout(*(torch.zeros(s, dtype=d) for s, d in zip(shapes, _ROLLOUT_DTYPES, strict=True)))
    return Rollout(
        *(torch.as_tensor(np.stack([row[i] for row in rows], axis=1)).to(d) for i, d in enumerate(_ROLLOUT_DTYPES))
    )


def greedy_chooser(net: torch.nn.Module) -> Chooser:
    """The greedy network as a chooser (behaviour probability 1, never "other")."""

    def choose(obs, mask):
        a = greedy_actions(net, obs, mask)
        return a, np.ones(len(a)), np.zeros(len(a), dtype=bool)

    return choose


def evaluate_greedy(task: RLTask, net: torch.nn.Module, states: np.ndarray) -> np.ndarray:
    """Time in view of the greedy network from each state, float64 ``(N,)``."""
    return collect(LoopEpisodes(task), states, greedy_chooser(net), record=False)


def legal_stay(actions: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Actions with illegal ones replaced by ``stay`` (0), the transition an illegal move makes."""
    a = np.asarray(actions, dtype=np.int64).reshape(-1)
    ok = (a >= 0) & (a < mask.shape[1])
    ok[ok] = mask[np.flatnonzero(ok), a[ok]] > 0
    return np.where(ok, a, 0)


class Behaviour:
    """The behaviour rule of one batch: Algorithm 3/4 (uniform legal) or 5 (master) with ``eps``.

    With probability ``eps`` the action is the uniformly random legal move (Algorithms 3, 4) or
    the master's (Algorithm 5), else a sample of the training policy ``pi``. Every call draws,
    in this order, ``u (N,)`` for sampling ``pi``, ``x (N,)`` for the ``eps`` test and
    ``v (N, A)`` for the uniform legal move, whatever the algorithm, so the random stream does
    not depend on it. The behaviour probability ``mu`` of the action is returned with it (the
    "old" policy of the PPO variant).
    """

    def __init__(self, algo: str, actor: ProbabilisticActor, eps: np.ndarray, rng: np.random.Generator, master=None):
        if algo not in ALGORITHMS:
            raise ValueError(f"algo {algo!r}: must be one of {', '.join(ALGORITHMS)}")
        if algo == "mrmp" and master is None:
            raise ValueError("Algorithm 5 (mrmp) needs a master policy")
        self.algo, self.actor, self.rng, self.master = algo, actor, rng, master
        self.eps = np.asarray(eps, dtype=np.float64)

    def __call__(self, obs: np.ndarray, mask: np.ndarray):
        n = len(obs)
        probs = action_probs(self.actor, obs, mask)
        u = self.rng.random(n)
        x = self.rng.random(n)
        v = self.rng.random((n, mask.shape[1]))
        legal = mask > 0
        cum = np.cumsum(probs, axis=1)
        a_pi = np.argmax(cum > (u * cum[:, -1])[:, None], axis=1)
        explore = x < self.eps
        if self.algo == "mrmp":
            alt = legal_stay(self.master.act(obs, mask.astype(np.int8)), mask)
        else:
            alt = np.argmax(np.where(legal, v, -1.0), axis=1)
        a = np.where(explore, alt, a_pi).astype(np.int64)
        pi_a = probs[np.arange(n), a]
        if self.algo == "mrmp":
            mu = self.eps * (a == alt) + (1 - self.eps) * pi_a
        else:
            mu = self.eps / legal.sum(axis=1) + (1 - self.eps) * pi_a
        return a, mu, explore
