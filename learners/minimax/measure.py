"""The exact oracle on both networks, for measuring only: each network read greedily as a policy
table on its decision states, and the exact exploitability of the pair
(:func:`pe_game.analysis.exploit.exploitability`). Nothing here feeds the learning signal."""

from __future__ import annotations

import numpy as np
from torch import nn

from learners.nets import NetPolicy, greedy_actions
from pe_game.analysis.exploit import Exploitability, PolicyTable, exploitability, state_batch
from pe_game.grid import n_actions
from pe_game.policies.base import AGENTS
from pe_game.solver import Solution


def greedy_policy_table(sol: Solution, net: nn.Module, agent: str) -> PolicyTable:
    """``net`` read as the ``minimax`` policy kind plays it (argmax over the legal moves, lowest
    index on ties) on ``agent``'s decision states, as a deterministic :class:`PolicyTable`."""
    states, obs, mask = state_batch(sol, agent)
    actions = greedy_actions(net, obs, mask)
    probs = np.zeros((n_actions(sol.grid.moves)[agent], sol.n, sol.n), dtype=np.float64)
    probs[actions, states[:, 0], states[:, 1]] = 1.0
    return PolicyTable.from_probs(sol, agent, probs, f"minimax-{agent}")


def centre_exploitability(sol: Solution, nets: dict[str, nn.Module], horizon: int) -> Exploitability:
    """Exact exploitability of the greedy networks on the cell states (time steps, H-step game)."""
    tables = {a: greedy_policy_table(sol, nets[a], a) for a in AGENTS}
    return exploitability(sol, evader=tables["evader"], pursuer=tables["pursuer"], horizon=horizon, method="exact")


def held_share(res: Exploitability) -> float:
    """Share of the infinite-E visible cell states the greedy pursuer keeps in sight forever."""
    return float(res.figures()["pursuer_held_share"])


def offset_figures(sol: Solution, nets: dict[str, nn.Module], horizon: int, games: int, seed: int) -> dict:
    """Exact figures of the greedy pair over ``games`` shifted-lattice games from perturbed starts
    drawn from ``seed`` (:func:`pe_game.analysis.offsets.offset_exploitability`): the mean H-step
    NashConv, the mean share of infinite-E states the pursuer holds forever, and the share of
    games where it holds at least 99 % of them."""
    from pe_game.analysis.offsets import offset_exploitability

    pols = {a: NetPolicy(nets[a], a) for a in AGENTS}
    res = offset_exploitability(sol, pols["evader"], pols["pursuer"], n_games=games, seed=seed, horizon=horizon)
    return {
        "offset_nash_conv": float(np.mean(res.values("nash_conv"))),
        "offset_held_share": float(np.mean(res.values("pursuer_held_share"))),
        "offset_held_enough_share": res.held_enough_share,
    }
