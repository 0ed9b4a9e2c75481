"""The evaluation of a generalist pair on sets of maps: per map, the share of optimal decisions,
the exact NashConv at the cell centres and the held share of the infinite-``E`` states.

Per map (cell game, H-step exact exploitability, time steps): ``nash_conv``, ``evader_gap``,
``pursuer_gap``, ``hold`` (share of the visible infinite-``E`` states where the greedy pursuer
keeps sight forever against the evader's best response), ``leaks``, and per agent
``A_optimal`` (share of its decision states where its greedy action is optimal) and
``A_optimal_nontrivial`` (the same over the states where some legal action is not optimal; the
share the training loss sees). Per set: the median and mean NashConv, the mean shares, and
``hold90_share``, the share of maps where the pursuer holds >= 90 % of the infinite-``E`` states.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from learners.distill.measure import measure
from learners.distill.targets import cell_game, optimal_sets
from learners.nets import greedy_actions
from pe_game.analysis.exploit import state_batch
from pe_game.policies.base import AGENTS
from pe_game.solver import Solution

#: The thesis' per-map SMP validation accuracy (%), evader / pursuer, resolution 1.
THESIS_SMP_ACCURACY = {"env1": (85.89, 86.62), "env2": (90.11, 97.29), "env3": (94.41, 92.86), "env4": (73.58, 74.03)}
#: Exact NashConv (H = 100) at the centres of each map's own thesis-set-up SMP pair, res 1, measured:
#: ``pe-game train smp MAP --agent both``, then ``pe-game exploit MAP --evader SMP --pursuer SMP``.
SMP_PAIR_NASH_CONV = {"env1": 53.31, "env2": 27.03, "env3": 19.80, "env4": 47.21}
HOLD_TARGET = 0.9


class _Memo(nn.Module):
    """A network whose logits are remembered per input batch (the evaluation reads each batch twice)."""

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net, self.n_actions, self.memo = net, net.n_actions, {}

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        key = obs.numpy().tobytes()
        if key not in self.memo:
            self.memo[key] = self.net(obs)
        return self.memo[key]


def map_figures(sol: Solution, nets: dict[str, nn.Module], horizon: int) -> dict:
    """The figures of one map (see the module docstring); ``nets`` act on the thesis input of ``sol``'s map."""
    memo = {a: _Memo(nets[a]) for a in AGENTS}
    row = {"map": sol.grid.map.name, "free_cells": int(sol.n), **measure(cell_game(sol), memo, horizon)}
    for a in AGENTS:
        states, obs, mask = state_batch(sol, a)
        g = greedy_actions(memo[a], obs, mask)
        opt = optimal_sets(sol, a, states, mask != 0)
        hit = opt[np.arange(len(g)), g]
        hard = (opt != (mask != 0)).any(axis=1) & opt.any(axis=1)
        row[f"{a}_optimal"] = float(hit.mean()) if len(hit) else 1.0
        row[f"{a}_optimal_nontrivial"] = float(hit[hard].mean()) if hard.any() else 1.0
    return row


def set_figures(rows: list[dict]) -> dict:
    """The summary of one set of maps (see the module docstring)."""
    if not rows:
        return {"maps": 0}
    nc = np.array([r["nash_conv"] for r in rows])
    out = {"maps": len(rows), "nash_conv_median": float(np.median(nc)), "nash_conv_mean": float(nc.mean()),
           "nash_conv_max": float(nc.max()), "hold_mean": float(np.mean([r["hold"] for r in rows])),
           "hold90_share": float(np.mean([r["hold"] >= HOLD_TARGET for r in rows]))}
    for a in AGENTS:
        for k in (f"{a}_optimal", f"{a}_optimal_nontrivial"):
            out[k] = float(np.mean([r[k] for r in rows]))
    return out


def _pct(x: float) -> str:
    return f"{100 * x:.2f}"


def markdown(report: dict) -> str:
    """``eval.md``: per set a summary line and a per-map table; the thesis maps beside the thesis' SMPs."""
    lines = [f"# Generalist evaluation ({report['train_maps']} training maps, H = {report['horizon']})", "",
             "Exact figures at the cell centres. optimal %: share of decision states where the greedy action is "
             "optimal (all / non-trivial states); hold: share of the infinite-E states the pursuer keeps forever.", ""]
    for name, rows in report["sets"].items():
        s = report["summary"][name]
        if not rows:
            continue
        lines += [f"## {name} ({s['maps']} maps)", "",
                  f"median NashConv {s['nash_conv_median']:.3f}, mean {s['nash_conv_mean']:.3f}; pursuer holds >= 90 % "
                  f"on {_pct(s['hold90_share'])} % of the maps; optimal % evader {_pct(s['evader_optimal'])} / "
                  f"pursuer {_pct(s['pursuer_optimal'])} (non-trivial {_pct(s['evader_optimal_nontrivial'])} / "
                  f"{_pct(s['pursuer_optimal_nontrivial'])})", "",
                  "| map | free cells | optimal % evader / pursuer | non-trivial | thesis SMP accuracy | NashConv | "
                  "SMP pair NashConv | hold | leaks |", "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            th = THESIS_SMP_ACCURACY.get(r["map"])
            smp = SMP_PAIR_NASH_CONV.get(r["map"])
            lines.append(f"| {r['map']} | {r['free_cells']} | {_pct(r['evader_optimal'])} / {_pct(r['pursuer_optimal'])} | "
                         f"{_pct(r['evader_optimal_nontrivial'])} / {_pct(r['pursuer_optimal_nontrivial'])} | "
                         f"{'' if th is None else f'{th[0]} / {th[1]}'} | {r['nash_conv']:.3f} | "
                         f"{'' if smp is None else smp} | {_pct(r['hold'])} | {r['leaks']} |")
        lines.append("")
    return "\n".join(lines)
