"""Exact exploitability of the two networks on a game (cell or shifted lattice), and the figures
the checkpoint selection and the report use.

The networks act greedily (argmax of the logits over the legal moves, lowest index on ties, as
the ``distill`` policy kind acts); read on every decision state of a game at its shifted
positions, they are deterministic tables and the exact oracle of
:mod:`pe_game.analysis.exploit` gives both gaps (time steps, H-step game) without sampling.
"""

from __future__ import annotations

import numpy as np
from torch import nn

from learners.distill.targets import ShiftedGame
from learners.nets import greedy_actions
from pe_game.analysis.exploit import PolicyTable, exploitability
from pe_game.policies.base import AGENTS, N_ACTIONS
from pe_game.solver import INF


def greedy_table(game: ShiftedGame, net: nn.Module, agent: str) -> tuple[np.ndarray, PolicyTable]:
    """``net`` read greedily on ``agent``'s decision states of ``game``: ``((n, n) actions, table)``."""
    sol = game.solution
    states, obs, mask = game.batch(agent)
    a = greedy_actions(net, obs, mask)
    actions = np.zeros((sol.n, sol.n), dtype=np.int64)
    actions[states[:, 0], states[:, 1]] = a
    probs = np.zeros((N_ACTIONS[agent], sol.n, sol.n), dtype=np.float64)
    probs[a, states[:, 0], states[:, 1]] = 1.0
    return actions, PolicyTable.from_probs(sol, agent, probs, f"distill-{agent}")


def leaks(game: ShiftedGame, pursuer_actions: np.ndarray) -> int:
    """Pursuer states ``(e', p)`` where a reply keeps ``E`` infinite but the pursuer's move does not."""
    sol = game.solution
    reps = sol.replies
    legal = reps >= 0
    E_rep = np.where(legal[None], sol.E[:, np.where(legal, reps, 0)], 0)  # (n, n, 5): E[e', reply of p]
    holdable = (E_rep == INF).any(axis=2) & sol.pursuer_set
    nxt = sol.grid.pursuer_next
    cell = np.where(nxt >= 0, nxt, np.arange(sol.n)[:, None])  # illegal move: stays
    moved = cell[np.arange(sol.n)[None, :], pursuer_actions]  # (n, n) pursuer cell after its move
    kept = sol.E[np.arange(sol.n)[:, None], moved] == INF
    return int((holdable & ~kept).sum())


def measure(game: ShiftedGame, nets: dict[str, nn.Module], horizon: int) -> dict:
    """Both networks' exact exploitability on ``game``: ``nash_conv``, ``evader_gap``,
    ``pursuer_gap`` (mean gaps over the visible states, time steps, H-step game), ``hold`` (share
    of the visible infinite-``E`` states where the greedy pursuer keeps sight forever against the
    evader's best response; 1 where there are none), ``leaks`` (:func:`leaks`)."""
    tables = {a: greedy_table(game, nets[a], a) for a in AGENTS}
    res = exploitability(game.solution, evader=tables["evader"][1], pursuer=tables["pursuer"][1],
                         horizon=horizon, method="exact")
    sol = game.solution
    region = sol.visible & (sol.E == INF)
    hold = float(np.isinf(res.pursuer.exact[region]).mean()) if region.any() else 1.0
    m = res.metrics(prefix="")
    return {"nash_conv": float(res.nash_conv), "evader_gap": m["evader_mean_gap"],
            "pursuer_gap": m["pursuer_mean_gap"], "hold": hold, "leaks": leaks(game, tables["pursuer"][0])}


def mean_figures(games: list[ShiftedGame], nets: dict[str, nn.Module], horizon: int) -> dict:
    """:func:`measure` over ``games``: mean and sd of NashConv, mean gaps, mean hold share, the
    share of games where the pursuer holds >= 99 % of the infinite-``E`` states, mean leaks."""
    rows = [measure(g, nets, horizon) for g in games]
    nc = np.array([r["nash_conv"] for r in rows])
    hold = np.array([r["hold"] for r in rows])
    return {
        "games": len(rows),
        "nash_conv": float(nc.mean()), "nash_conv_sd": float(nc.std()), "nash_conv_max": float(nc.max()),
        "evader_gap": float(np.mean([r["evader_gap"] for r in rows])),
        "pursuer_gap": float(np.mean([r["pursuer_gap"] for r in rows])),
        "hold": float(hold.mean()), "hold99_share": float((hold >= 0.99).mean()),
        "leaks": float(np.mean([r["leaks"] for r in rows])),
    }
