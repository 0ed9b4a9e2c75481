"""The slip DMPs as players: greedy on the slip game's capped values with the steps left.

:class:`SlipDMPPolicy` plays :func:`pe_game.slip.evader_dmp` or :func:`pe_game.slip.pursuer_dmp`
of a solved slip game (:class:`~pe_game.slip.SlipSolution`) in the batched policy protocol:
before each time step it is told the steps left ``k`` (``set_steps_left``, see
:mod:`pe_game.policies.base`) and acts greedily on ``V_{k-1}``; never told, it acts on ``V_H``
(a stationary player). Positions map to the free subcell that contains them (slip games are
played from subcell centres, where every move lands on a centre). The actions it returns are the
chosen ones; the game's seeded slip (:meth:`pe_game.game.Game.slip_actions`) replaces them.
"""

from __future__ import annotations

import numpy as np

from pe_game.policies.base import PolicyError
from pe_game.slip import SlipSolution, evader_dmp, pursuer_dmp


class SlipDMPPolicy:
    """The slip DMP of ``agent`` on a solved slip game (module docstring)."""

    def __init__(self, sol: SlipSolution, agent: str, grid):
        if agent not in ("evader", "pursuer"):
            raise PolicyError(f"slip DMP: agent {agent!r} must be 'evader' or 'pursuer'")
        self.agent = agent
        self.name = f"slip-DMP-{agent}"
        self.sol = sol
        self.grid = grid
        self.steps_left: int | None = None

    def reset(self, n_games: int, seed: int | None = None) -> None:
        self.steps_left = None

    def set_steps_left(self, k: int) -> None:
        """The number of time steps left, ``1 <= k <= H``, for the next ``act`` calls."""
        self.steps_left = int(k)

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        e = self.grid.points_to_cells(obs[:, 0:2])
        p = self.grid.points_to_cells(obs[:, 2:4])
        if (e < 0).any() or (p < 0).any():
            bad = obs[(e < 0) | (p < 0)][0]
            raise PolicyError(f"{self.name}: observation {bad.tolist()} lies outside the free space")
        decide = evader_dmp if self.agent == "evader" else pursuer_dmp
        return decide(self.sol, e, p, self.steps_left)
