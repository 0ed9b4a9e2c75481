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
    ``optimal`` bool ``(N, A)`` optimal actions (a non-empty strict subset of the legal ones).
    """

    states: np.ndarray
    obs: np.ndarray
    mask: np.ndarray
    optimal: np.ndarray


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


def optimal_sets(sol: Solution, agent: str, states: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``(N, A)`` bool optimal actions of ``agent`` at ``states`` (see the module docstring)."""
    a, b = states[:, 0], states[:, 1]
    if agent == "evader":
        vals = evader_values(sol, a, b)  # illegal: INF + 1
        best = vals == vals.min(axis=1, keepdims=True)
        return np.where((sol.E[a, b] == INF)[:, None], mask, best & mask)
    reps = sol.replies[b]
    legal = reps >= 0
    vals = np.where(legal, sol.E[a[:, None], np.where(legal, reps, 0)].astype(np.int64), -1)
    return legal & (vals == vals.max(axis=1, keepdims=True))


def targets(game: ShiftedGame, agent: str) -> Targets:
    """The non-trivial decision states of ``agent`` in ``game`` with their optimal sets."""
    states, obs, mask = game.batch(agent)
    opt = optimal_sets(game.solution, agent, states, mask)
    keep = (opt != mask).any(axis=1) & opt.any(axis=1)
    return Targets(states[keep], obs[keep], mask[keep], opt[keep])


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
