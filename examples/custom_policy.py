"""Plug in a policy of your own: a pursuer that walks straight at the evader.

A policy is any object with ``name``, ``agent``, ``reset(n_games, seed)`` and
``act(obs, mask) -> actions`` (see ``pe_game.policies.base``). Register a factory under a kind name
and every scenario file, ``pe-game evaluate`` and ``pe-game exploit`` can use it. In a scenario
file, without registering anything, the same factory is reachable as::

    [pursuer]
    kind = "python"
    callable = "examples/custom_policy.py:make_chaser"

(a scenario file runs such code only when allowed: ``pe-game evaluate FILE --allow-python`` or
``PE_GAME_ALLOW_PYTHON=1``).

    python examples/custom_policy.py
"""

from __future__ import annotations

import numpy as np

from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.exploit import exploitability
from pe_game.analysis.scenario import parse_scenario
from pe_game.grid import PURSUER_DELTAS
from pe_game.policies import PolicyContext, make_policy, register_policy_kind
from pe_game.solver import solve


class Chaser:
    """Greedy pursuer: the legal move that brings it closest to where the evader went."""

    def __init__(self, ctx: PolicyContext):
        self.agent = "pursuer"
        self.name = "chaser"
        self.step = 1.0 / ctx.res

    def reset(self, n_games: int, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        e, p = obs[:, 0:2], obs[:, 2:4]
        targets = p[:, None, :] + PURSUER_DELTAS[None] * self.step  # (N, 5, 2)
        dist = ((targets - e[:, None, :]) ** 2).sum(axis=-1)
        return np.argmin(np.where(mask > 0, dist, np.inf), axis=1)


def make_chaser(params: dict, ctx: PolicyContext) -> Chaser:
    """Factory: ``(params, ctx) -> Policy``."""
    return Chaser(ctx)


def main() -> None:
    register_policy_kind("chaser", make_chaser, "greedy pursuer walking at the evader")
    scenario = parse_scenario({
        "name": "dmp-vs-chaser", "map": "env1", "games": 292, "seed": 0,
        "evader": {"kind": "dmp"}, "pursuer": {"kind": "chaser"},
    })
    result = run_scenario(scenario)
    print(f"{scenario.name}: confusion {result.confusion()}, mean escape {result.capped_escape().mean():.2f}")

    sol = solve("env1", 1)
    chaser = make_policy("chaser", PolicyContext("pursuer", sol.grid.map, 1))
    report = exploitability(sol, pursuer=chaser)
    print(f"exact exploitability of the chaser: {report.metrics()}")


if __name__ == "__main__":
    main()
