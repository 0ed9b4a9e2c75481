"""The training targets: each side's optimal action sets in the cell game and in shifted-lattice games.

In a solved game (:mod:`pe_game.solver`) an action is *optimal* when it keeps the exact value:

* evader at a visible state ``(e, p)`` with finite ``E``: the moves ``a`` minimising
  ``max over replies p' of E[e_a, p']`` (:func:`pe_game.dmp.evader_values`); where ``E`` is
  infinite every move is optimal (the pursuer keeps sight whatever the evader does);
* pursuer at a pursuer state ``(e', p)`` (:attr:`~pe_game.solver.Solution.pursuer_set`): the
  replies maximising ``E[e', p']``.

A policy that plays an optimal action at every decision state realises ``E`` against every
opponent (its exact exploitability is 0); so the loss accepts every optimal action
(:func:`set_loss`). States where every legal action is optimal carry no loss and are left out.

A shifted-lattice game (:mod:`pe_game.offset_game`) moves the evader's lattice by ``d_e`` and the
pursuer's by ``d_p`` (unit coordinates, each axis inside ``(-1/(2r), 1/(2r))``); its exact solution
gives the targets at the shifted positions ``centre + d``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pe_game.analysis.exploit import state_batch
from pe_game.dmp import evader_values
from pe_game.offset_game import OffsetGames
from pe_game.solver import INF, Solution

#: Offsets are clipped to this many subcells from the centre (strictly inside the subcell).
OFFSET_LIMIT = 0.499


@dataclass
class Targets:
    """One agent's non-trivial decision states of one game.

    ``states`` int64 ``(N, 2)`` cell pairs (``(e, p)`` evader, ``(e', p)`` pursuer); ``obs`` float32
    ``(N, 4)`` the thesis input at the (shifted) positions; ``mask`` bool ``(N, A)`` legal moves;
    ``optimal`` bool ``(N, A)`` optimal actions (a non-empty strict subset of the legal ones);
    ``regret`` float32 ``(N,)`` the H-step value (time steps) the worst legal action loses against an
    optimal one (:func:`regrets`).
    """

    states: np.ndarray
    obs: np.ndarray
    mask: np.ndarray
    optimal: np.ndarray
    regret: np.ndarray

    def subset(self, idx: np.ndarray) -> Targets:
        """The states ``idx`` (an index array, a boolean mask, or a slice: then views)."""
        return Targets(self.states[idx], self.obs[idx], self.mask[idx], self.optimal[idx], self.regret[idx])


@dataclass
class ShiftedGame:
    """A game the networks train or are measured on: its solution and the two lattice offsets
    (unit coordinates; zero for the cell game)."""

    solution: Solution
    d_e: np.ndarray
    d_p: np.ndarray

    def batch(self, agent: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`~pe_game.analysis.exploit.state_batch` with the observations shifted."""
        states, obs, mask = state_batch(self.solution, agent)
        return states, (obs + np.concatenate([self.d_e, self.d_p]).astype(np.float32)), mask != 0


def action_values(sol: Solution, agent: str, states: np.ndarray) -> np.ndarray:
    """``(N, A)`` int64 exact value of each action (escape length after it under optimal play):
    evader ``max over replies of E[e_a, p']`` (illegal: ``INF + 1``); pursuer ``E[e', p_b]`` for its
    replies (not a reply: -1)."""
    a, b = states[:, 0], states[:, 1]
    if agent == "evader":
        return evader_values(sol, a, b)
    reps = sol.replies[b]
    legal = reps >= 0
    return np.where(legal, sol.E[a[:, None], np.where(legal, reps, 0)].astype(np.int64), -1)


def optimal_sets(sol: Solution, agent: str, states: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``(N, A)`` bool optimal actions of ``agent`` at ``states`` (see the module docstring)."""
    vals = action_values(sol, agent, states)
    if agent == "evader":
        best = vals == vals.min(axis=1, keepdims=True)
        return np.where((sol.E[states[:, 0], states[:, 1]] == INF)[:, None], mask, best & mask)
    return (vals >= 0) & (vals == vals.max(axis=1, keepdims=True))


def regrets(sol: Solution, agent: str, states: np.ndarray, mask: np.ndarray, horizon: int) -> np.ndarray:
    """``(N,)`` float32: over the legal actions, the best minus the worst H-step value
    (``min(value, H)``) for ``agent``; a legal move that is not a reply of the solved game counts as
    losing sight at once (value 0)."""
    v = np.minimum(action_values(sol, agent, states), horizon).astype(np.float64)
    if agent == "evader":
        v = np.where(mask, v, np.nan)
        return (np.nanmax(v, axis=1) - np.nanmin(v, axis=1)).astype(np.float32)
    v = np.where(mask, np.maximum(v, 0), np.nan)
    return (np.nanmax(v, axis=1) - np.nanmin(v, axis=1)).astype(np.float32)


def targets(game: ShiftedGame, agent: str, horizon: int) -> Targets:
    """The non-trivial decision states of ``agent`` in ``game`` with their optimal sets and regrets."""
    states, obs, mask = game.batch(agent)
    opt = optimal_sets(game.solution, agent, states, mask)
    keep = (opt != mask).any(axis=1) & opt.any(axis=1)
    states, mask = states[keep], mask[keep]
    return Targets(states, obs[keep], mask, opt[keep], regrets(game.solution, agent, states, mask, horizon))


def draw_offsets(res: int, count: int, rng: np.random.Generator, sd: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` pairs ``(d_e, d_p)`` of lattice offsets in unit coordinates: normal with sd
    ``sd / res`` per axis, clipped to :data:`OFFSET_LIMIT` subcells."""
    limit = OFFSET_LIMIT / res
    out = []
    for _ in range(count):
        d = np.clip(rng.normal(0.0, sd / res, 4), -limit, limit)
        out.append((d[:2], d[2:]))
    return out


def shifted_games(sol: Solution, offsets: list[tuple[np.ndarray, np.ndarray]]) -> list[ShiftedGame]:
    """The exactly solved shifted-lattice game of each offset pair."""
    games = OffsetGames(sol, max_cached=1)
    return [ShiftedGame(games.solution(d_e, d_p), np.asarray(d_e, float), np.asarray(d_p, float)) for d_e, d_p in offsets]


def cell_game(sol: Solution) -> ShiftedGame:
    """The cell game itself (zero offsets)."""
    return ShiftedGame(sol, np.zeros(2), np.zeros(2))


def set_loss(logits: torch.Tensor, mask: torch.Tensor, optimal: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted mean of ``-log P(optimal set)``: the softmax over the legal moves (``mask``) of
    ``logits`` ``(B, A)``, summed over the ``optimal`` actions; ``weight`` ``(B,)``."""
    logp = torch.log_softmax(logits.masked_fill(~mask, -1e9), dim=1)
    per = -torch.logsumexp(logp.masked_fill(~optimal, -1e9), dim=1)
    return (weight * per).sum() / weight.sum()
