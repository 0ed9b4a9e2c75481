"""Both networks read as greedy tables, and the exact oracle on them: each side's
exploitability and the opponent's best response (:mod:`pe_game.analysis.exploit`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from torch import nn

from learners.nets import greedy_actions
from pe_game.analysis.exploit import Exploitability, PolicyTable, exploitability, state_batch
from pe_game.policies.base import N_ACTIONS
from pe_game.solver import Solution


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


def one_hot_table(sol: Solution, agent: str, states: np.ndarray, actions: np.ndarray, name: str) -> PolicyTable:
    """The deterministic :class:`PolicyTable` playing ``actions`` at ``states`` (``(N, 2)`` cells)."""
    probs = np.zeros((N_ACTIONS[agent], sol.n, sol.n), dtype=np.float64)
    probs[actions, states[:, 0], states[:, 1]] = 1.0
    return PolicyTable.from_probs(sol, agent, probs, name)


def greedy_table(sol: Solution, net: nn.Module, agent: str, name: str) -> tuple[np.ndarray, PolicyTable]:
    """``net`` read greedily on ``agent``'s decision states: ``((n, n) int64 actions, PolicyTable)``."""
    states, obs, mask = state_batch(sol, agent)
    a = greedy_actions(net, obs, mask)
    actions = np.zeros((sol.n, sol.n), dtype=np.int64)
    actions[states[:, 0], states[:, 1]] = a
    return actions, one_hot_table(sol, agent, states, a, name)


def unmasked_exploitability(sol: Solution, evader: nn.Module, pursuer: nn.Module, horizon: int) -> Exploitability:
    """Exploitability of two networks acting by the argmax over *all* actions (an illegal argmax
    leaves the mover in place), as the ``smp`` policy kind acts by default (thesis)."""
    tabs = {}
    for agent, net in (("evader", evader), ("pursuer", pursuer)):
        states, obs, mask = state_batch(sol, agent)
        a = greedy_actions(net, obs, mask, masked=False)
        tabs[agent] = one_hot_table(sol, agent, states, a, f"{agent}-unmasked")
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
