"""The exact oracle on both networks, for measuring only: each network read greedily as a policy
table on its decision states, and the exact exploitability of the pair
(:func:`pe_game.analysis.exploit.exploitability`). Nothing here feeds the learning signal."""

from __future__ import annotations

import numpy as np
from torch import nn

from learners.nets import greedy_actions
from pe_game.analysis.exploit import Exploitability, PolicyTable, exploitability, state_batch
from pe_game.policies.base import AGENTS, N_ACTIONS
from pe_game.solver import Solution


def greedy_policy_table(sol: Solution, net: nn.Module, agent: str) -> PolicyTable:
    """``net`` read as the ``minimax`` policy kind plays it (argmax over the legal moves, lowest
    index on ties) on ``agent``'s decision states, as a deterministic :class:`PolicyTable`."""
    states, obs, mask = state_batch(sol, agent)
    actions = greedy_actions(net, obs, mask)
    probs = np.zeros((N_ACTIONS[agent], sol.n, sol.n), dtype=np.float64)
    probs[actions, states[:, 0], states[:, 1]] = 1.0
    return PolicyTable.from_probs(sol, agent, probs, f"minimax-{agent}")


def centre_exploitability(sol: Solution, nets: dict[str, nn.Module], horizon: int) -> Exploitability:
    """Exact exploitability of the greedy networks on the cell states (time steps, H-step game)."""
    tables = {a: greedy_policy_table(sol, nets[a], a) for a in AGENTS}
    return exploitability(sol, evader=tables["evader"], pursuer=tables["pursuer"], horizon=horizon, method="exact")
