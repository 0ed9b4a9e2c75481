"""Min-max self-play for both players, initialised from the SMPs (thesis 6.2, SPEC section 5).

The thesis proposes to "train both agents ... a min-max RL approach ... the trained networks of
chapter 4 as initializers". The game is zero-sum and of perfect information; each player wants a
policy that is good against *every* opponent, i.e. one that minimises its exploitability

    evader:  min_pi_e  max_pi_p  J(pi_e, pi_p)      pursuer:  max_pi_p  min_pi_e  J(pi_e, pi_p)

with ``J`` the mean escape length (time steps, H-step game, uniform visible start states). Here
the inner ``max`` / ``min`` is solved *exactly* by the oracle of :mod:`pe_game.analysis.exploit` (the best
response, a retrograde analysis of the solved game), and the outer one is learned by RL: each
player's network is improved from episodes played in the batched torchrl environment against
the exact best response to itself. This is *exploitability descent* (Lockhart et al., IJCAI
2019) done as sampled *strategy iteration* (Hoffman & Karp, 1966): against the best response to
its current policy, a player that switches in some states to actions of higher value becomes no
more exploitable. Plain self-play (each network trained against the other network) optimises
against a non-worst-case opponent: an evader that learns to walk into the SMP pursuer's mistakes
plays moves an optimal pursuer punishes, so its exploitability can grow; with an exact oracle at
hand there is no reason to accept that. (The two networks therefore never play each other during
training; each one's opponent is the worst case for it.)

**One iteration** ``k = 1, 2, ...`` (both players at once, one group each in one env):

1. *Tables.* Both networks are read greedily (argmax of the logits over the legal moves, lowest
   index on ties; this is how the ``selfplay`` policy kind acts) on all their decision states,
   and :func:`pe_game.analysis.exploit.exploitability` gives, exactly, each side's exploitability (the
   curve's point ``k - 1``) and each side's best response: the pursuer ``BR_p`` to the evader,
   the evader ``BR_e`` to the pursuer.
2. *Episodes* (:func:`collect`, ``2 * episodes`` games in one
   :class:`~pe_game.envs.batched.BatchedTrackingEnv`, group ``evader`` and group ``pursuer``):

   * block A, the evader learns: start ``s0 = (e, p)`` uniform over the visible states with
     finite ``E`` (where ``E`` is infinite the evader's gap is 0 whatever it does); the greedy
     evader network plays ``BR_p``;
   * block B, the pursuer learns: ``s0`` drawn where ``E`` is infinite with probability
     ``pursuer_focus`` (there lies nearly all of an SMP pursuer's gap: one leak anywhere in the
     region where sight can be kept forever lets the best-responding evader out of all of it),
     else uniform over the visible states; the evader's first move is uniform over its legal
     moves (so that all pursuer decision states ``(e', p)`` occur); then ``BR_e`` plays the
     greedy pursuer network.

   In each game the learner takes **one** exploring decision, at time ``t*`` (``explore =
   "start"``, the default: ``t* = 0``, exploring starts; ``"path"``: drawn along the greedy
   game, see :func:`collect`): an action uniform over its legal non-greedy moves; every other
   decision of both sides is deterministic. (With ``"path"`` on env1 fewer games found a
   better action, ~2 % against ~10 %, and the pursuer stayed near its SMP after 30 iterations.) Return ``G`` = time steps from ``t*`` until the
   escape, capped by the env at ``H``. Baseline ``b`` = the return of the greedy action in the
   same state, read exactly off the oracle's values (evader: ``W(s)``, the pursuer's
   best-response value against the greedy evader; pursuer at ``(e', p)``: ``1 + V(e', p_g)``,
   ``V`` the evader's best-response value against the greedy pursuer, ``p_g`` the greedy move;
   both capped like ``G``). So ``G - b`` is the exact advantage ``Q(s, a) - Q(s, greedy)`` of
   the explored action (a tested identity: greedy decisions give ``G == b`` in every game).
3. *Update* (``loss = "pairwise"``, the default). Each game compares two actions of the learner
   in one state, the greedy and the explored one; the better one is the training target,
   weighted by the regret of the worse one: with ``A = (b - G) / H`` (evader: shorter is better)
   or ``(G - b) / H`` (pursuer), the loss is ``-mean(|A| * log pi(a* | s))``, ``a*`` the
   explored action if ``A > 0`` else the greedy one, ``pi`` torchrl's
   :class:`~torchrl.modules.MaskedCategorical` over the legal moves. Ties (``A = 0``) carry no
   weight. This is rollout-based, cost-sensitive classification policy iteration (Lagoudakis &
   Parr 2003; Lazaric et al. 2016): an explored action that beats the greedy one is pulled up,
   and where the greedy action wins it is *consolidated* with the weight of what losing it would
   cost, so the decisions that matter most (a pursuer move that keeps sight forever, regret up
   to ``H``) are held while others change. Adam, ``epochs`` passes over shuffled minibatches,
   learning rate ``lr / (1 + (k - 1) / lr_decay)``: with a constant rate the env3 pursuer's
   holding region closed (gap ~0.5) several times and was reopened by the network's drift; with
   the decay (``lr_decay = 20``) it closed at iteration 28 and stayed closed.
   *Trust region* (``anchor_evader`` / ``anchor_pursuer``): each step also adds that weight
   times the cross-entropy, on as many uniformly drawn decision states, to the greedy table with
   this iteration's improvements written in (:func:`improved_table`), so that a network does not
   drift where no game looked. It steadies the evader (whose errors are few and isolated); for
   the pursuer, whose holding region needs many coordinated changes, it slowed progress in our
   env3 runs and is off by default. ``loss = "pg"``: the policy gradient with the same exact
   advantages, ``-mean(w * A * log pi(a | s))``, ``w = 1`` for ``A > 0`` (the log-likelihood,
   which does not saturate on an improbable better action) and ``w = pi(a | s)`` (detached) for
   ``A < 0``; on env1 it fixed the evader within a few iterations but left the pursuer near its
   SMP's exploitability after 25, since its updates touch only the states whose greedy action is
   wrong and the network drifts elsewhere.
4. *Measure and checkpoint* the new networks (step 1 of the next iteration is the measurement).

The iteration-0 point is the SMP pair as loaded. Each player's least exploitable iteration is
kept in ``best/`` (the players never meet during training, so the two choices are independent).

**Files** (``out``, default ``runs/selfplay/MAP/resR``): ``run.json`` (identity: settings and the
initial networks' digests), ``curve.csv`` / ``curve.json`` / ``curve.png`` (exploitability of
both players per iteration against training time), ``checkpoints/iter_NNNNN/`` (``evader`` and
``pursuer`` ``.safetensors`` via :mod:`learners.nets`, ``optimizer.safetensors`` with both
Adam states, ``state.json``: iteration, seconds, curve, best), ``latest.json``, ``final/`` and
``best/`` (player checkpoints for the ``selfplay`` policy kind), ``summary.json``. Every file is
written to a temporary name and renamed; a checkpoint folder is renamed into place whole, then
``latest.json`` points at it. Only iteration 0 and the last ``keep`` checkpoints are kept.

**Seeds.** Iteration ``k`` draws all its random numbers from ``numpy.random.default_rng([seed,
k])`` (torch is seeded from it too), so the same seed gives the same curve, and a run resumed
from its checkpoint at iteration ``k`` (weights, Adam states, curve) continues exactly as an
uninterrupted one; the wall-clock ``seconds`` column is the only thing that differs.
"""

from __future__ import annotations

import copy
import csv
import json
import os
import shutil
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file as st_load_file
from safetensors.torch import save_file as st_save_file
from tensordict import TensorDict
from torch import nn
from torchrl.modules import MaskedCategorical

from pe_game.analysis.exploit import (
    DEFAULT_HORIZON,
    Exploitability,
    PolicyTable,
    exploitability,
    state_batch,
)
from pe_game.atomic import atomic_file, write_json_atomic, write_text_atomic
from pe_game.game import Game
from pe_game.maps import load_map
from pe_game.policies.base import AGENTS, N_ACTIONS, PolicyContext, PolicyError
from pe_game.solver import INF, Solution, solve

#: ``kind`` field of self-play checkpoints (metadata).
CHECKPOINT_KIND = "pe-game/selfplay"
#: Bump when the run-folder layout changes (a resume across versions is refused).
RUN_VERSION = "1"
#: Observation / action / acting conventions stored in each checkpoint.
ENCODING_NOTE = {
    "evader_observation": "[e_y, e_x, p_y, p_x] float32 unit coordinates",
    "pursuer_observation": "[e'_y, e'_x, p_y, p_x] float32 unit coordinates (evader already moved)",
    "greedy": "argmax of the logits over the legal moves (lowest index on ties)",
}
CURVE_FIELDS = [
    "iteration", "seconds",
    "evader_mean_gap", "pursuer_mean_gap", "nash_conv",
    "evader_exploitable_share", "pursuer_exploitable_share",
    "evader_max_gap", "pursuer_max_gap",
    "evader_loss", "pursuer_loss",
    "evader_improving_share", "pursuer_improving_share",
    "evader_changed_states", "pursuer_changed_states",
]


class SelfPlayError(ValueError):
    """Bad self-play settings, initial networks or run folder; the message says what to fix."""


# -- settings ------------------------------------------------------------------------------------


@dataclass
class SelfPlayConfig:
    """Settings of a self-play run (all documented; the defaults are the ones reported).

    Attributes:
        map: built-in map name or map TOML path; ``res``: resolution; ``rule``: visibility rule;
            ``pursuer_stay``: solver option (SPEC 2).
        iterations: total iterations ``K`` (>= 1); a resumed run continues up to ``K``.
        episodes: games per player per iteration (the env holds ``2 * episodes`` games).
        horizon: ``H`` in time steps: the training episodes' cap and the exploitability horizon.
        loss: update rule, ``"pairwise"`` (default) or ``"pg"`` (:data:`LOSSES`).
        lr: Adam learning rate (both players); ``lr_decay`` ``tau`` (iterations, 0 = constant):
            iteration ``k`` uses ``lr / (1 + (k - 1) / tau)`` (a function of ``k`` only, so a
            resumed or extended run continues the same schedule).
        optimizer: ``"adam"`` (default) or ``"sgd"`` (momentum 0.9).
        explore: where a game's exploring decision is taken, ``"path"`` or ``"start"``
            (:data:`EXPLORE`).
        anchor: weight of the trust-region term (cross-entropy to the improved greedy table on
            uniformly drawn decision states); 0 = off.
        epochs: passes over an iteration's decisions; ``minibatch``: decisions per Adam step.
        seed: seed of every random number (see the module docstring).
        keep: iteration checkpoints kept besides iteration 0 (0 = keep all).
        threads: torch CPU threads during the run (1 is fastest for these small batches).
        evader_init / pursuer_init: initial network checkpoints (default: the SMPs at
            ``runs/smp/MAP/resR/AGENT.safetensors``).
    """

    map: str = "env1"
    res: int = 1
    rule: str = "thesis"
    pursuer_stay: bool = True
    iterations: int = 40
    episodes: int = 4096
    horizon: int = DEFAULT_HORIZON
    loss: str = "pairwise"
    lr: float = 3e-4
    lr_decay: int = 20
    optimizer: str = "adam"
    anchor_evader: float = 0.5
    anchor_pursuer: float = 0.0
    pursuer_focus: float = 0.75
    explore: str = "start"
    epochs: int = 2
    minibatch: int = 512
    seed: int = 0
    keep: int = 3
    threads: int = 1
    evader_init: str | None = None
    pursuer_init: str | None = None

    def validate(self) -> SelfPlayConfig:
        """Check every field; raises :class:`SelfPlayError` naming the field."""
        for name in ("res", "iterations", "episodes", "horizon", "epochs", "minibatch", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise SelfPlayError(f"{name} {v!r}: must be an integer >= 1")
        if isinstance(self.keep, bool) or not isinstance(self.keep, int) or self.keep < 0:
            raise SelfPlayError(f"keep {self.keep!r}: must be an integer >= 0 (0 = keep every checkpoint)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SelfPlayError(f"seed {self.seed!r}: must be an integer >= 0")
        if self.explore not in EXPLORE:
            raise SelfPlayError(f"explore {self.explore!r}: one of {', '.join(EXPLORE)}")
        if self.optimizer not in OPTIMIZERS:
            raise SelfPlayError(f"optimizer {self.optimizer!r}: one of {', '.join(OPTIMIZERS)}")
        if self.loss not in LOSSES:
            raise SelfPlayError(f"loss {self.loss!r}: one of {', '.join(LOSSES)}")
        if isinstance(self.lr_decay, bool) or not isinstance(self.lr_decay, int) or self.lr_decay < 0:
            raise SelfPlayError(f"lr_decay {self.lr_decay!r}: must be an integer >= 0 (iterations; 0 = constant)")
        for name in ("anchor_evader", "anchor_pursuer"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v < 0:
                raise SelfPlayError(f"{name} {v!r}: must be a number >= 0")
        if isinstance(self.pursuer_focus, bool) or not isinstance(self.pursuer_focus, int | float) \
                or not 0 <= self.pursuer_focus <= 1:
            raise SelfPlayError(f"pursuer_focus {self.pursuer_focus!r}: must be a number in [0, 1]")
        if not isinstance(self.lr, int | float) or not np.isfinite(self.lr) or self.lr <= 0:
            raise SelfPlayError(f"lr {self.lr!r}: must be a positive number")
        return self

    def identity(self) -> dict:
        """The settings a resumed run must share (everything but ``iterations``, ``keep``, ``threads``)."""
        d = asdict(self)
        for k in ("iterations", "keep", "threads"):
            d.pop(k)
        return d


def config_from_dict(d: dict) -> SelfPlayConfig:
    """A config from :func:`dataclasses.asdict` output (unknown keys are an error)."""
    names = {f.name for f in fields(SelfPlayConfig)}
    extra = sorted(set(d) - names)
    if extra:
        raise SelfPlayError(f"unknown self-play setting {extra[0]!r}")
    return SelfPlayConfig(**d)


# -- networks as policies --------------------------------------------------------------------------


def greedy_actions(net: nn.Module, obs: np.ndarray, mask: np.ndarray, batch: int = 65536) -> np.ndarray:
    """``(N,)`` int64 argmax of ``net``'s logits over the legal actions (``mask`` nonzero).

    Ties go to the lowest index; a row without any legal action takes the argmax of all logits.
    """
    out = np.empty(len(obs), dtype=np.int64)
    with torch.no_grad():
        for s in range(0, len(obs), batch):
            logits = net(torch.as_tensor(np.asarray(obs[s : s + batch], dtype=np.float32)))
            legal = torch.as_tensor(np.asarray(mask[s : s + batch]) != 0)
            legal = torch.where(legal.any(dim=1, keepdim=True), legal, torch.ones_like(legal))
            out[s : s + batch] = logits.masked_fill(~legal, -torch.inf).argmax(dim=1).numpy()
    return out


class SelfPlayPolicy:
    """A network player (self-play or SMP checkpoint) acting greedily over its legal moves.

    Memoryless and deterministic: ``act`` = :func:`greedy_actions` on the thesis input of its
    agent (see :mod:`pe_game.policies.base`), so exact analyses read it as a one-hot table.
    """

    def __init__(self, net: nn.Module, agent: str, name: str | None = None):
        if agent not in AGENTS:
            raise PolicyError(f"agent {agent!r}: must be one of {', '.join(AGENTS)}")
        n_out = getattr(net, "n_actions", None)
        if n_out is not None and n_out != N_ACTIONS[agent]:
            raise PolicyError(f"a network with {n_out} outputs cannot play the {agent} ({N_ACTIONS[agent]} actions)")
        self.net = net.eval()
        self.agent = agent
        self.name = name or f"selfplay-{agent}"

    def reset(self, n_games: int, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return greedy_actions(self.net, obs, mask)


def _checkpoint_file(path: Path, agent: str) -> Path:
    """A player file: ``path`` itself, or ``path/AGENT.safetensors`` for a folder."""
    return path / f"{agent}.safetensors" if path.is_dir() else path


def make_selfplay_policy(params: dict, ctx: PolicyContext) -> SelfPlayPolicy:
    """A self-play checkpoint (greedy); ``checkpoint`` = a player ``.safetensors`` file or a
    folder holding ``evader.safetensors`` / ``pursuer.safetensors`` (e.g. a run's ``best/``),
    optional ``name``."""
    from learners.nets import game_fields, load_checkpoint

    extra = sorted(set(params) - {"checkpoint", "name"})
    if extra:
        raise PolicyError(f"{ctx.source}: policy kind 'selfplay' has no parameter {extra[0]!r} (allowed: checkpoint, name)")
    if "checkpoint" not in params:
        raise PolicyError(f"{ctx.source}: policy kind 'selfplay' needs a 'checkpoint' path (a file or a run's best/ folder)")
    path = _checkpoint_file(ctx.resolve(params["checkpoint"]), ctx.agent)
    if not path.exists():
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {params['checkpoint']!r}: {path} not found")
    expect = game_fields(ctx.game_map, ctx.res, ctx.rule, ctx.pursuer_stay, ctx.agent)
    try:
        net, meta = load_checkpoint(path, expect=expect)
    except ValueError as exc:
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {params['checkpoint']!r}: {exc}") from None
    it = meta.get("iteration")
    name = params.get("name") or (f"SP{it}-{ctx.agent}" if it is not None else f"selfplay-{ctx.agent}")
    return SelfPlayPolicy(net, ctx.agent, name)


@dataclass
class Tables:
    """Both networks read greedily on all decision states, and the exact oracle on them.

    ``greedy_e[e, p]`` evader actions on the visible states, ``greedy_p[e', p]`` pursuer actions
    on the pursuer states (0 elsewhere); ``br_p`` / ``br_e`` the best responses' actions (0 where
    they have no decision); ``W`` / ``V`` the exact (untruncated, ``inf``) best-response values
    against the greedy evader / pursuer, ``(n, n)`` time steps, 0 at invisible states.
    """

    greedy_e: np.ndarray
    greedy_p: np.ndarray
    br_p: np.ndarray
    br_e: np.ndarray
    W: np.ndarray
    V: np.ndarray
    result: Exploitability


def greedy_table(sol: Solution, net: nn.Module, agent: str, name: str) -> tuple[np.ndarray, PolicyTable]:
    """``net`` read greedily on ``agent``'s decision states: ``((n, n) int64 actions, PolicyTable)``."""
    states, obs, mask = state_batch(sol, agent)
    a = greedy_actions(net, obs, mask)
    actions = np.zeros((sol.n, sol.n), dtype=np.int64)
    actions[states[:, 0], states[:, 1]] = a
    probs = np.zeros((N_ACTIONS[agent], sol.n, sol.n), dtype=np.float64)
    probs[a, states[:, 0], states[:, 1]] = 1.0
    return actions, PolicyTable.from_probs(sol, agent, probs, name)


def unmasked_exploitability(sol: Solution, evader: nn.Module, pursuer: nn.Module, horizon: int) -> Exploitability:
    """Exploitability of two networks acting by the argmax over *all* actions (an illegal argmax
    leaves the mover in place), as the ``smp`` policy kind acts by default (thesis)."""
    tabs = {}
    for agent, net in (("evader", evader), ("pursuer", pursuer)):
        states, obs, mask = state_batch(sol, agent)
        a = greedy_actions(net, obs, np.ones_like(mask))
        probs = np.zeros((N_ACTIONS[agent], sol.n, sol.n), dtype=np.float64)
        probs[a, states[:, 0], states[:, 1]] = 1.0
        tabs[agent] = PolicyTable.from_probs(sol, agent, probs, f"{agent}-unmasked")
    return exploitability(sol, evader=tabs["evader"], pursuer=tabs["pursuer"], horizon=horizon, method="exact")


def measure(sol: Solution, evader: nn.Module, pursuer: nn.Module, horizon: int) -> Tables:
    """Read both networks and run the exact oracle (:func:`pe_game.analysis.exploit.exploitability`)."""
    greedy_e, tab_e = greedy_table(sol, evader, "evader", "selfplay-evader")
    greedy_p, tab_p = greedy_table(sol, pursuer, "pursuer", "selfplay-pursuer")
    res = exploitability(sol, evader=tab_e, pursuer=tab_p, horizon=horizon, method="exact")
    return Tables(
        greedy_e=greedy_e,
        greedy_p=greedy_p,
        br_p=np.maximum(res.evader.response, 0).astype(np.int64),
        br_e=np.maximum(res.pursuer.response, 0).astype(np.int64),
        W=res.evader.exact,
        V=res.pursuer.exact,
        result=res,
    )


# -- episodes --------------------------------------------------------------------------------------


@dataclass
class Decisions:
    """One player's explored decisions of an iteration: ``obs`` float32 ``(N, 4)``, ``mask``
    bool ``(N, A)``, ``action`` int64 ``(N,)``, ``ret`` / ``base`` float64 ``(N,)`` escape
    lengths (time steps) of the explored and of the greedy first action, ``greedy`` int64,
    ``cells`` int64 ``(N, 2)`` the decision state ``(e, p)`` (``(e', p)`` for the pursuer)."""

    obs: np.ndarray
    mask: np.ndarray
    action: np.ndarray
    greedy: np.ndarray
    ret: np.ndarray
    base: np.ndarray
    cells: np.ndarray

    def advantages(self, agent: str, horizon: int) -> np.ndarray:
        """``(N,)`` float32 advantage in units of ``H``: positive = better for ``agent``."""
        diff = (self.ret - self.base) / horizon
        return (-diff if agent == "evader" else diff).astype(np.float32)


def _cells(grid, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell numbers of the two points of centre observations ``(N, 4)`` (-1 off the grid)."""
    sub = np.floor(np.asarray(obs, dtype=np.float64) * grid.res).astype(np.int64)
    return grid.index[sub[:, 0], sub[:, 1]], grid.index[sub[:, 2], sub[:, 3]]


def _uniform_choice(rng: np.random.Generator, allowed: np.ndarray) -> np.ndarray:
    """Per row, a uniformly random column among the True ones of ``allowed`` (``(N, A)``)."""
    u = rng.random(allowed.shape)
    return np.argmax(np.where(allowed, u, -1.0), axis=1).astype(np.int64)


def _explore(rng: np.random.Generator, mask: np.ndarray, greedy: np.ndarray) -> np.ndarray:
    """Uniform over the legal non-greedy actions; the greedy one where it is the only legal one."""
    others = mask & (np.arange(mask.shape[1])[None, :] != greedy[:, None])
    pick = _uniform_choice(rng, others)
    return np.where(others.any(axis=1), pick, greedy)


def make_env(game: Game, episodes: int, horizon: int):
    """The batched torchrl env of a run: ``2 * episodes`` games (block A, then block B)."""
    from pe_game.envs.batched import BatchedTrackingEnv

    return BatchedTrackingEnv(game, num_envs=2 * episodes, horizon=horizon)


#: Where a game's one exploring decision is taken (``SelfPlayConfig.explore``).
EXPLORE = {
    "path": "at a time step drawn along the greedy game (pursuer: half of the games at its last step)",
    "start": "at the learner's first decision (exploring starts)",
}


def collect(
    env, sol: Solution, tables: Tables, rng: np.random.Generator, explore: bool = True, where: str = "path",
    focus: float = 0.0,
) -> dict[str, Decisions]:
    """Play one iteration's games (module docstring, step 2); returns both players' decisions.

    Each game has one decision time ``t*`` of its learner (time steps from the start): ``where =
    "start"``: ``t* = 0``; ``"path"``: evader ``t*`` uniform in ``[0, D)``, pursuer ``t* = D - 1``
    (the step where the greedy pursuer loses sight, if it does) in half of the games and uniform
    in ``[0, D)`` in the others, ``D`` the greedy game's length, known exactly from the oracle.
    ``explore=False`` plays the greedy action at ``t*`` too (then ``ret == base`` exactly, the
    identity the tests check). ``env`` is a :class:`~pe_game.envs.batched.BatchedTrackingEnv` of
    ``2 N`` games over ``sol``'s game, driven with ``step_and_maybe_reset``; games that end are
    reset by torchrl and ignored from then on.
    """
    if where not in EXPLORE:
        raise SelfPlayError(f"explore {where!r}: one of {', '.join(EXPLORE)}")
    grid = sol.grid
    n, B = sol.n, env.num_envs
    N = B // 2
    H = env.horizon
    finite = np.flatnonzero((sol.visible & (sol.E != INF)).ravel())
    visible = np.flatnonzero(sol.visible.ravel())
    if finite.size == 0:  # every visible state has infinite E: block A plays uniform visible states
        finite = visible
    infinite = np.flatnonzero((sol.visible & (sol.E == INF)).ravel())
    start_b = rng.choice(visible, N)
    if focus > 0 and infinite.size:
        start_b = np.where(rng.random(N) < focus, rng.choice(infinite, N), start_b)
    start = np.concatenate([rng.choice(finite, N), start_b])
    e0, p0 = np.divmod(start, n)
    S = np.concatenate([grid.centres[e0], grid.centres[p0]], axis=1)
    # block A: the evader's decision time; block B: drawn once the evader's first move is known
    t_star = np.zeros(B, dtype=np.int64)
    if where == "path":
        D = np.minimum(tables.W[e0[:N], p0[:N]], H).astype(np.int64)
        t_star[:N] = np.floor(rng.random(N) * D).astype(np.int64)
    env.set_seed(int(rng.integers(2**31)))
    td = env.reset(TensorDict({"init_state": torch.from_numpy(S)}, batch_size=[B]), set_state=True)
    pursuer_learns = np.arange(B) >= N
    steps = np.zeros(B, dtype=np.int64)
    active = np.ones(B, dtype=bool)
    rec = {
        "evader": {"obs": np.zeros((N, 4), np.float32), "mask": np.zeros((N, 4), bool),
                   "action": np.zeros(N, np.int64), "greedy": np.zeros(N, np.int64), "cells": np.zeros((N, 2), np.int64)},
        "pursuer": {"obs": np.zeros((N, 4), np.float32), "mask": np.zeros((N, 5), bool),
                    "action": np.zeros(N, np.int64), "greedy": np.zeros(N, np.int64), "cells": np.zeros((N, 2), np.int64)},
    }
    for k in range(2 * H):
        t = k // 2
        group = "evader" if k % 2 == 0 else "pursuer"
        idle = "pursuer" if group == "evader" else "evader"
        obs = td[group, "observation"][:, 0].numpy()
        mask = td[group, "action_mask"][:, 0].numpy().astype(bool)
        i, j = _cells(grid, obs)
        if group == "evader":
            a = np.where(pursuer_learns, tables.br_e[i, j], tables.greedy_e[i, j])
            if k == 0:  # block B: the evader's first move is uniform (pursuer decision states (e', p))
                a[N:] = _uniform_choice(rng, mask[N:])
            block = slice(0, N)
        else:
            a = np.where(pursuer_learns, tables.greedy_p[i, j], tables.br_p[i, j])
            if k == 1 and where == "path":
                g = a[N:]
                p_g = grid.pursuer_next[j[N:], g]
                D = np.minimum(1.0 + tables.V[i[N:], np.where(p_g >= 0, p_g, j[N:])], H).astype(np.int64)
                last = rng.random(N) < 0.5
                t_star[N:] = np.where(last, D - 1, np.floor(rng.random(N) * D).astype(np.int64))
            block = slice(N, B)
        now = np.flatnonzero(active[block] & (t_star[block] == t))
        if now.size:
            g_idx = now + block.start
            greedy = a[g_idx].copy()
            if explore:
                a[g_idx] = _explore(rng, mask[g_idx], greedy)
            r = rec[group]
            r["obs"][now], r["mask"][now], r["action"][now], r["greedy"][now] = obs[g_idx], mask[g_idx], a[g_idx], greedy
            r["cells"][now] = np.stack([i[g_idx], j[g_idx]], axis=1)
        td[group, "action"] = torch.from_numpy(a)[:, None]
        td[idle, "action"] = torch.zeros(B, 1, dtype=torch.int64)
        out, td = env.step_and_maybe_reset(td)
        if group == "pursuer":
            steps += active
            active &= ~out["next", "done"][:, 0].numpy()
            if not active.any():
                break
    left = (H - t_star).astype(np.float64)  # time steps the env allows after the decision time
    ret = np.minimum(steps - t_star, left).astype(np.float64)
    r = rec["evader"]
    e, p = r["cells"][:, 0], r["cells"][:, 1]
    dec_e = Decisions(r["obs"], r["mask"], r["action"], r["greedy"], ret[:N], np.minimum(tables.W[e, p], left[:N]), r["cells"])
    r = rec["pursuer"]
    e_next, p = r["cells"][:, 0], r["cells"][:, 1]
    p_g = grid.pursuer_next[p, r["greedy"]]
    p_g = np.where(p_g >= 0, p_g, p)
    base = np.minimum(1.0 + tables.V[e_next, p_g], left[N:])
    dec_p = Decisions(r["obs"], r["mask"], r["action"], r["greedy"], ret[N:], base, r["cells"])
    return {"evader": dec_e, "pursuer": dec_p}


# -- loss and update -------------------------------------------------------------------------------


#: Update rules (``SelfPlayConfig.loss``); see the module docstring, step 3.
LOSSES = {
    "pairwise": "regret-weighted log-likelihood of the better action of each (greedy, explored) pair",
    "pg": "policy gradient with the exact advantage: -w A log pi(a0|s0), w = 1 (A > 0) or pi(a0|s0) (A < 0)",
}


def selfplay_loss(net: nn.Module, obs: torch.Tensor, mask: torch.Tensor, action: torch.Tensor,
                  greedy: torch.Tensor, adv: torch.Tensor, rule: str = "pairwise") -> torch.Tensor:
    """The loss of one minibatch of explored decisions (module docstring, step 3).

    ``obs`` ``(B, 4)``, ``mask`` bool ``(B, A)``, ``action`` / ``greedy`` int64 ``(B,)`` (the
    explored and the greedy first action), ``adv`` float32 ``(B,)`` advantage of the explored
    action over the greedy one, in units of ``H`` (positive = better for the learner). ``pi`` is
    :class:`~torchrl.modules.MaskedCategorical` over the legal moves.
    """
    dist = MaskedCategorical(logits=net(obs), mask=mask)
    if rule == "pairwise":
        target = torch.where(adv > 0, action, greedy)
        return -(adv.abs() * dist.log_prob(target)).mean()
    if rule == "pg":
        logp = dist.log_prob(action)
        w = torch.where(adv > 0, torch.ones_like(logp), logp.detach().exp())
        return -(w * adv * logp).mean()
    raise SelfPlayError(f"loss {rule!r}: one of {', '.join(LOSSES)}")


def improved_table(greedy: np.ndarray, dec: Decisions, adv: np.ndarray) -> np.ndarray:
    """The greedy table with every explored action that beat the greedy one written in (where a
    state has several, the one of the largest advantage); ``(n, n)`` int64."""
    table = greedy.copy()
    better = np.flatnonzero(adv > 0)
    better = better[np.argsort(adv[better], kind="stable")]  # largest advantage written last
    table[dec.cells[better, 0], dec.cells[better, 1]] = dec.action[better]
    return table


@dataclass
class AnchorStates:
    """A player's decision states for the trust-region term: ``cells`` ``(K, 2)``, ``obs``
    float32 ``(K, 4)``, ``mask`` bool ``(K, A)`` (evader: visible states with finite ``E``;
    pursuer: :attr:`~pe_game.solver.Solution.pursuer_set`)."""

    cells: np.ndarray
    obs: torch.Tensor
    mask: torch.Tensor

    @classmethod
    def of(cls, sol: Solution, agent: str) -> AnchorStates:
        states, obs, mask = state_batch(sol, agent)
        if agent == "evader":
            keep = sol.E[states[:, 0], states[:, 1]] != INF
            if keep.any():
                states, obs, mask = states[keep], obs[keep], mask[keep]
        return cls(states, torch.from_numpy(obs), torch.from_numpy(mask != 0))


def update(net: nn.Module, opt: torch.optim.Optimizer, dec: Decisions, agent: str, cfg: SelfPlayConfig,
           rng: np.random.Generator, greedy: np.ndarray | None = None, anchor: AnchorStates | None = None) -> float:
    """``cfg.epochs`` passes of Adam steps over shuffled minibatches; returns the mean loss.

    With ``cfg.anchor_AGENT > 0`` (and ``greedy``, the ``(n, n)`` greedy table the decisions were
    played with, and ``anchor``), each step adds that weight times the cross-entropy, on a
    minibatch of uniformly drawn decision states, to :func:`improved_table` (module docstring).
    """
    adv_np = dec.advantages(agent, cfg.horizon)
    adv = torch.from_numpy(adv_np)
    obs = torch.from_numpy(dec.obs)
    mask = torch.from_numpy(dec.mask)
    action = torch.from_numpy(dec.action)
    first = torch.from_numpy(dec.greedy)
    weight = float(getattr(cfg, f"anchor_{agent}"))
    use_anchor = weight > 0 and greedy is not None and anchor is not None
    if use_anchor:
        target = improved_table(greedy, dec, adv_np)
        labels = torch.from_numpy(target[anchor.cells[:, 0], anchor.cells[:, 1]])
    losses = []
    net.train()
    for _ in range(cfg.epochs):
        order = torch.from_numpy(rng.permutation(len(adv)))
        for s in range(0, len(order), cfg.minibatch):
            b = order[s : s + cfg.minibatch]
            loss = selfplay_loss(net, obs[b], mask[b], action[b], first[b], adv[b], cfg.loss)
            if use_anchor:
                k = torch.from_numpy(rng.integers(0, len(labels), size=len(b)))
                dist = MaskedCategorical(logits=net(anchor.obs[k]), mask=anchor.mask[k])
                loss = loss - weight * dist.log_prob(labels[k]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
    net.eval()
    return float(np.mean(losses)) if losses else 0.0


# -- initial networks ------------------------------------------------------------------------------


def default_smp_path(map_name: str, res: int, agent: str) -> Path:
    """Where ``pe-game train smp`` writes an SMP: ``runs/smp/MAP/resR/AGENT.safetensors``."""
    return Path("runs") / "smp" / map_name / f"res{res}" / f"{agent}.safetensors"


def load_player(path: str | Path, cfg: SelfPlayConfig, agent: str) -> tuple[nn.Module, dict]:
    """A player network checked against the run's game (map digest, res, rule, stay, agent)."""
    from learners.nets import game_fields, load_checkpoint

    p = _checkpoint_file(Path(path), agent)
    if not p.exists():
        raise SelfPlayError(
            f"{agent} initial network {p} not found: train the SMP with 'pe-game train smp {load_map(cfg.map).name} "
            f"--agent {agent} --res {cfg.res}' or pass --{agent}-init PATH"
        )
    expect = game_fields(cfg.map, cfg.res, cfg.rule, cfg.pursuer_stay, agent)
    try:
        return load_checkpoint(p, expect=expect)
    except ValueError as exc:
        raise SelfPlayError(f"{agent} initial network: {exc}") from None


def initial_networks(cfg: SelfPlayConfig) -> dict[str, tuple[nn.Module, str, dict]]:
    """``agent -> (network, source path, metadata)`` from ``cfg.*_init`` or the default SMP paths."""
    out = {}
    for agent in AGENTS:
        given = getattr(cfg, f"{agent}_init")
        path = Path(given) if given else default_smp_path(load_map(cfg.map).name, cfg.res, agent)
        net, meta = load_player(path, cfg, agent)
        out[agent] = (net, str(_checkpoint_file(path, agent)), meta)
    return out


# -- run folder ------------------------------------------------------------------------------------


@dataclass
class SelfPlayResult:
    """What :func:`train` returns: the curve (one dict per iteration, :data:`CURVE_FIELDS`), the
    best iteration per player, the networks, the run folder, and ``baseline``: the initial
    networks' mean gaps when they act by the argmax over all actions (the ``smp`` kind's default;
    iteration 0 of the curve takes the argmax over the legal actions, as self-play acts)."""

    curve: list[dict]
    nets: dict[str, nn.Module]
    best: dict[str, dict]
    seconds: float
    out_dir: Path | None
    interrupted: bool = False
    baseline: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)


def _player_metadata(cfg: SelfPlayConfig, sol: Solution, agent: str, iteration: int, row: dict, init: dict) -> dict:
    return {
        "kind": CHECKPOINT_KIND,
        "map": sol.grid.map.name,
        "map_digest": sol.grid.map.digest(),
        "res": sol.grid.res,
        "rule": sol.rule,
        "pursuer_stay": sol.pursuer_stay,
        "agent": agent,
        "iteration": iteration,
        "mean_gap": row[f"{agent}_mean_gap"],
        "horizon": cfg.horizon,
        "acting": ENCODING_NOTE,
        "init": init,
        "settings": cfg.identity(),
    }


def _optimizer_tensors(opts: dict[str, torch.optim.Optimizer]) -> tuple[dict[str, torch.Tensor], dict]:
    """Adam states as flat tensors plus a JSON-able description (param groups)."""
    tensors, groups = {}, {}
    for agent, opt in opts.items():
        sd = opt.state_dict()
        for idx, st in sd["state"].items():
            for key, val in st.items():
                t = val if torch.is_tensor(val) else torch.tensor(val)
                tensors[f"{agent}/{idx}/{key}"] = t.detach().cpu().contiguous()
        groups[agent] = sd["param_groups"]
    return tensors, groups


def _load_optimizer(opt: torch.optim.Optimizer, agent: str, tensors: dict, groups: dict) -> None:
    state: dict = {}
    prefix = f"{agent}/"
    for name, t in tensors.items():
        if name.startswith(prefix):
            _, idx, key = name.split("/")
            state.setdefault(int(idx), {})[key] = t.clone()
    opt.load_state_dict({"state": state, "param_groups": groups[agent]})


def _iter_dir(out: Path, k: int) -> Path:
    return out / "checkpoints" / f"iter_{k:05d}"


def save_iteration(out: Path, cfg: SelfPlayConfig, sol: Solution, k: int, nets: dict, opts: dict,
                   curve: list[dict], best: dict, baseline: dict, seconds: float, init: dict) -> Path:
    """Write checkpoint ``k`` (both players, both Adam states, state.json) atomically, point
    ``latest.json`` at it, refresh ``final/`` and prune old checkpoints; returns its folder."""
    from learners.nets import save_checkpoint

    final = _iter_dir(out, k)
    tmp = final.with_name(f".tmp-{final.name}-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for agent in AGENTS:
        save_checkpoint(tmp / f"{agent}.safetensors", nets[agent], _player_metadata(cfg, sol, agent, k, curve[-1], init[agent]))
    tensors, groups = _optimizer_tensors(opts)
    st_save_file(tensors, str(tmp / "optimizer.safetensors"), metadata={"param_groups": json.dumps(groups)})
    write_json_atomic(tmp / "state.json", {
        "version": RUN_VERSION, "iteration": k, "seconds": seconds, "curve": curve, "best": best, "baseline": baseline,
        "rng": f"iteration i draws from numpy.random.default_rng([{cfg.seed}, i])",
    })
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    write_json_atomic(out / "latest.json", {"iteration": k, "checkpoint": str(final.relative_to(out))})
    _publish(final, out / "final")
    for b_agent, info in best.items():
        if info["iteration"] == k:
            _publish(final, out / "best", only=b_agent)
    if cfg.keep:
        kept = {0, *range(max(0, k - cfg.keep + 1), k + 1)}
        for d in sorted((out / "checkpoints").glob("iter_*")):
            if int(d.name.split("_")[1]) not in kept:
                shutil.rmtree(d)
    return final


def _publish(src: Path, dst: Path, only: str | None = None) -> None:
    """Copy player files of checkpoint folder ``src`` into ``dst`` (each copy renamed into place)."""
    dst.mkdir(parents=True, exist_ok=True)
    for agent in (only,) if only else AGENTS:
        with open(src / f"{agent}.safetensors", "rb") as fin, atomic_file(dst / f"{agent}.safetensors", "wb") as fh:
            shutil.copyfileobj(fin, fh)


def load_iteration(out: Path, nets: dict, opts: dict) -> dict:
    """Restore the checkpoint ``latest.json`` names into ``nets`` / ``opts``; returns its state.json."""
    from learners.nets import load_checkpoint

    latest = out / "latest.json"
    if not latest.exists():
        raise SelfPlayError(f"{out}: no checkpoint to resume (latest.json missing); start without --resume")
    ckpt = out / json.loads(latest.read_text())["checkpoint"]
    state = json.loads((ckpt / "state.json").read_text())
    if state.get("version") != RUN_VERSION:
        raise SelfPlayError(f"{ckpt}: run format {state.get('version')!r}, this pe-game writes {RUN_VERSION!r}; start a new run")
    for agent in AGENTS:
        net, _ = load_checkpoint(ckpt / f"{agent}.safetensors")
        nets[agent].load_state_dict(net.state_dict())
    tensors = st_load_file(str(ckpt / "optimizer.safetensors"))
    with open(ckpt / "optimizer.safetensors", "rb") as fh:
        size = int.from_bytes(fh.read(8), "little")
        header = json.loads(fh.read(size))
    groups = json.loads(header["__metadata__"]["param_groups"])
    for agent in AGENTS:
        _load_optimizer(opts[agent], agent, tensors, groups)
    return state


#: What a run folder holds (``--overwrite`` removes exactly these).
RUN_FILES = ("run.json", "latest.json", "summary.json", "curve.csv", "curve.json", "curve.png",
             "checkpoints", "final", "best")


def _identity(cfg: SelfPlayConfig, init: dict) -> dict:
    return {"version": RUN_VERSION, "kind": CHECKPOINT_KIND, "settings": cfg.identity(),
            "init": {a: {"path": v["path"], "sha256": v["sha256"]} for a, v in init.items()}}


def _diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _diff(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: run has {va!r}, now {vb!r}")
    return out


def prepare_out(out: Path, identity: dict, resume: bool, overwrite: bool) -> bool:
    """Check / create the run folder; True when resuming a run found there."""
    run = out / "run.json"
    if run.exists():
        if overwrite:
            for name in RUN_FILES:
                path = out / name
                if path.is_dir():
                    shutil.rmtree(path)
                else:
                    path.unlink(missing_ok=True)
        elif resume:
            old = json.loads(run.read_text())
            diffs = _diff(old, identity)
            if diffs:
                raise SelfPlayError(f"{out}: --resume with other settings than the run there: {'; '.join(diffs[:4])}")
            return True
        else:
            raise SelfPlayError(f"{out} holds a self-play run: pass --resume to continue it or --overwrite to replace it")
    elif resume:
        raise SelfPlayError(f"{out}: nothing to resume (no run.json); start without --resume")
    elif out.exists() and any(out.iterdir()) and not overwrite:
        raise SelfPlayError(f"{out} exists and is not a self-play run folder; choose another --out or pass --overwrite")
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(run, identity)
    return False


# -- curve -----------------------------------------------------------------------------------------


def curve_row(k: int, seconds: float, res: Exploitability, extra: dict | None = None) -> dict:
    """One curve point from an exploitability result (gaps in time steps, shares in [0, 1])."""
    s = res.summary(worst=0)
    row = {"iteration": k, "seconds": round(seconds, 3)}
    for agent in AGENTS:
        row[f"{agent}_mean_gap"] = s[agent]["mean_gap"]
        row[f"{agent}_exploitable_share"] = s[agent]["exploitable_share"]
        row[f"{agent}_max_gap"] = s[agent]["max_gap"]
    row["nash_conv"] = s["nash_conv"]
    for key in CURVE_FIELDS:
        row.setdefault(key, None)
    row.update(extra or {})
    return {k2: row[k2] for k2 in CURVE_FIELDS}


def write_curve(out: Path, curve: list[dict], title: str) -> None:
    """``curve.csv``, ``curve.json`` and ``curve.png`` (mean gap and exploitable share vs seconds)."""
    lines = [",".join(CURVE_FIELDS)]
    for row in curve:
        lines.append(",".join("" if row[k] is None else (f"{row[k]:.10g}" if isinstance(row[k], float) else str(row[k]))
                              for k in CURVE_FIELDS))
    write_text_atomic(out / "curve.csv", "\n".join(lines) + "\n")
    write_json_atomic(out / "curve.json", {"fields": CURVE_FIELDS, "rows": curve})
    plot_curve(curve, out / "curve.png", title)


def read_curve_csv(path: Path) -> list[dict]:
    """The rows of a ``curve.csv`` as dicts of floats (None for empty cells)."""
    with open(path, newline="") as fh:
        return [{k: (float(v) if v != "" else None) for k, v in row.items()} for row in csv.DictReader(fh)]


def plot_curve(curve: list[dict], path: Path, title: str) -> Path:
    """Exploitability of both players against training time; dashed lines at iteration 0 (SMPs)."""
    from pe_game.analysis.plots import _plt, _save

    plt = _plt()
    t = [r["seconds"] for r in curve]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for agent, colour in (("evader", "tab:red"), ("pursuer", "tab:blue")):
        for ax, key, label in ((axes[0], "mean_gap", "mean gap (time steps)"),
                               (axes[1], "exploitable_share", "exploitable share of visible states")):
            y = [r[f"{agent}_{key}"] for r in curve]
            ax.plot(t, y, marker=".", color=colour, label=f"{agent}")
            ax.axhline(y[0], color=colour, ls="--", lw=0.8, label=f"{agent} SMP (iteration 0)")
            ax.set_xlabel("training time (s)")
            ax.set_ylabel(label)
    top = max(max(r[f"{a}_mean_gap"] for r in curve) for a in AGENTS)
    axes[0].set_yscale("symlog", linthresh=0.1)
    axes[0].set_ylim(0, max(1.0, top) * 1.6)
    axes[1].set_ylim(0, None)
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


# -- training loop ---------------------------------------------------------------------------------


OPTIMIZERS = ("adam", "sgd")


def _new_optimizer(net: nn.Module, cfg: SelfPlayConfig) -> torch.optim.Optimizer:
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(net.parameters(), lr=cfg.lr, momentum=0.9)
    return torch.optim.Adam(net.parameters(), lr=cfg.lr)


def learning_rate(cfg: SelfPlayConfig, k: int) -> float:
    """The learning rate of iteration ``k >= 1`` (see ``SelfPlayConfig.lr_decay``)."""
    return cfg.lr if cfg.lr_decay == 0 else cfg.lr / (1.0 + (k - 1) / cfg.lr_decay)


def _better(row: dict, agent: str, best: dict) -> bool:
    return agent not in best or row[f"{agent}_mean_gap"] < best[agent]["mean_gap"] - 1e-12


def train(
    cfg: SelfPlayConfig,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    init: dict[str, nn.Module] | None = None,
) -> SelfPlayResult:
    """Run (or resume) min-max self-play; see the module docstring.

    ``out`` None trains in memory (no files, no resume). ``init`` (``agent -> network``) replaces
    the initial checkpoints (the networks are copied, not modified). Ctrl-C stops after the last
    finished iteration (its checkpoint is on disk) with ``interrupted=True``.
    """
    from tqdm.auto import tqdm

    cfg = cfg.validate()
    if resume and out is None:
        raise SelfPlayError("resume needs a run folder (out)")
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        sol = solve(load_map(cfg.map), cfg.res, rule=cfg.rule, pursuer_stay=cfg.pursuer_stay, progress=progress)
        game = Game(sol.grid.map, cfg.res, cfg.rule, cfg.pursuer_stay, solution=sol)
        if init is None:
            loaded = initial_networks(cfg)
            nets = {a: copy.deepcopy(loaded[a][0]) for a in AGENTS}
            init_info = {a: {"path": loaded[a][1], "sha256": loaded[a][2].get("sha256")} for a in AGENTS}
        else:
            nets = {}
            for a in AGENTS:
                if a not in init:
                    raise SelfPlayError(f"init lacks the {a} network")
                if getattr(init[a], "n_actions", N_ACTIONS[a]) != N_ACTIONS[a]:
                    raise SelfPlayError(f"init {a} network has {init[a].n_actions} outputs, the {a} has {N_ACTIONS[a]} actions")
                nets[a] = copy.deepcopy(init[a]).eval()
            from learners.nets import tensors_digest

            init_info = {a: {"path": "<in memory>", "sha256": tensors_digest(nets[a].state_dict())} for a in AGENTS}
        opts = {a: _new_optimizer(nets[a], cfg) for a in AGENTS}
        out_dir = Path(out) if out is not None else None
        resuming = False
        if out_dir is not None:
            resuming = prepare_out(out_dir, _identity(cfg, init_info), resume, overwrite)
        title = f"min-max self-play, {sol.grid.map.name} res {cfg.res} (H = {cfg.horizon})"
        if resuming:
            state = load_iteration(out_dir, nets, opts)
            start, seconds, curve, best = state["iteration"], state["seconds"], state["curve"], state["best"]
            baseline = state["baseline"]
            tables = measure(sol, nets["evader"], nets["pursuer"], cfg.horizon)
        else:
            t0 = time.perf_counter()
            tables = measure(sol, nets["evader"], nets["pursuer"], cfg.horizon)
            seconds = time.perf_counter() - t0
            curve = [curve_row(0, seconds, tables.result)]
            best = {a: {"iteration": 0, "mean_gap": curve[0][f"{a}_mean_gap"]} for a in AGENTS}
            raw = unmasked_exploitability(sol, nets["evader"], nets["pursuer"], cfg.horizon).summary(worst=0)
            baseline = {f"{a}_unmasked_mean_gap": raw[a]["mean_gap"] for a in AGENTS}
            start = 0
            if out_dir is not None:
                save_iteration(out_dir, cfg, sol, 0, nets, opts, curve, best, baseline, seconds, init_info)
                write_curve(out_dir, curve, title)
        env = make_env(game, cfg.episodes, cfg.horizon)
        anchors = {a: AnchorStates.of(sol, a) for a in AGENTS}
        interrupted = False
        bar = tqdm(total=cfg.iterations, initial=min(start, cfg.iterations), desc="self-play", unit="it",
                   disable=not progress)
        try:
            for k in range(start + 1, cfg.iterations + 1):
                t0 = time.perf_counter()
                rng = np.random.default_rng([cfg.seed, k])
                torch.manual_seed(int(rng.integers(2**62)))
                decisions = collect(env, sol, tables, rng, where=cfg.explore, focus=cfg.pursuer_focus)
                for opt in opts.values():
                    for group in opt.param_groups:
                        group["lr"] = learning_rate(cfg, k)
                greedy = {"evader": tables.greedy_e, "pursuer": tables.greedy_p}
                losses = {a: update(nets[a], opts[a], decisions[a], a, cfg, rng, greedy[a], anchors[a]) for a in AGENTS}
                old = tables
                tables = measure(sol, nets["evader"], nets["pursuer"], cfg.horizon)
                seconds += time.perf_counter() - t0
                extra = {}
                for a, g_old, g_new, where in (("evader", old.greedy_e, tables.greedy_e, sol.visible),
                                               ("pursuer", old.greedy_p, tables.greedy_p, sol.pursuer_set)):
                    adv = decisions[a].advantages(a, cfg.horizon)
                    extra[f"{a}_loss"] = losses[a]
                    extra[f"{a}_improving_share"] = float((adv > 0).mean())
                    extra[f"{a}_changed_states"] = int(((g_old != g_new) & where).sum())
                row = curve_row(k, seconds, tables.result, extra)
                curve.append(row)
                for a in AGENTS:
                    if _better(row, a, best):
                        best[a] = {"iteration": k, "mean_gap": row[f"{a}_mean_gap"]}
                if out_dir is not None:
                    save_iteration(out_dir, cfg, sol, k, nets, opts, curve, best, baseline, seconds, init_info)
                    write_curve(out_dir, curve, title)
                bar.update(1)
                bar.set_postfix(gap_e=f"{row['evader_mean_gap']:.3f}", gap_p=f"{row['pursuer_mean_gap']:.3f}",
                                loss_e=f"{losses['evader']:.2e}", loss_p=f"{losses['pursuer']:.2e}", refresh=False)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
        result = SelfPlayResult(curve, nets, best, seconds, out_dir, interrupted, baseline)
        result.summary = summarize(cfg, sol, result)
        if out_dir is not None:
            write_json_atomic(out_dir / "summary.json", result.summary)
        return result
    finally:
        torch.set_num_threads(threads)


def summarize(cfg: SelfPlayConfig, sol: Solution, res: SelfPlayResult) -> dict:
    """JSON-able summary: per player the SMP (iteration 0), final and best mean gaps."""
    first, last = res.curve[0], res.curve[-1]
    players = {}
    for a in AGENTS:
        b = res.best[a]
        players[a] = {
            "smp_mean_gap": first[f"{a}_mean_gap"],
            "smp_unmasked_mean_gap": res.baseline.get(f"{a}_unmasked_mean_gap"),
            "final_mean_gap": last[f"{a}_mean_gap"],
            "best_mean_gap": b["mean_gap"],
            "best_iteration": b["iteration"],
            "smp_exploitable_share": first[f"{a}_exploitable_share"],
            "final_exploitable_share": last[f"{a}_exploitable_share"],
            "final_below_smp": last[f"{a}_mean_gap"] < first[f"{a}_mean_gap"],
        }
    return {
        "map": sol.grid.map.name, "res": cfg.res, "rule": cfg.rule, "horizon": cfg.horizon,
        "visible_states": sol.visible_states, "iterations": last["iteration"], "seconds": round(res.seconds, 2),
        "interrupted": res.interrupted, "players": players,
        "nash_conv": {"smp": first["nash_conv"], "final": last["nash_conv"]},
        "out": None if res.out_dir is None else str(res.out_dir),
        "gap_note": "mean gap = mean over visible cell states of the exact best-response gain, time steps, "
        f"H-step game (H = {cfg.horizon}); iteration 0 = the initial networks (SMPs)",
    }


__all__ = [
    "CHECKPOINT_KIND",
    "CURVE_FIELDS",
    "EXPLORE",
    "LOSSES",
    "AnchorStates",
    "Decisions",
    "SelfPlayConfig",
    "SelfPlayError",
    "SelfPlayPolicy",
    "SelfPlayResult",
    "Tables",
    "collect",
    "default_smp_path",
    "greedy_actions",
    "improved_table",
    "initial_networks",
    "learning_rate",
    "make_selfplay_policy",
    "measure",
    "selfplay_loss",
    "train",
    "unmasked_exploitability",
]
