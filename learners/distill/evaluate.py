"""The figures a distilled pair (or any pair of policies) is reported with: exact exploitability on
the cell game and over held-out shifted-lattice games (:mod:`pe_game.analysis.offsets`).

The held-out games are :func:`pe_game.analysis.offsets.perturbed_offsets` draws from
:data:`TEST_SEED`; training and validation draw their offsets from other random streams
(:mod:`learners.distill.training`), so no held-out game is trained or selected on.
"""

from __future__ import annotations

from pe_game.analysis.exploit import exploitability
from pe_game.analysis.offsets import HELD_ENOUGH, offset_exploitability
from pe_game.solver import Solution

#: Seed of the held-out offset games.
TEST_SEED = 0


def pair_figures(sol: Solution, evader, pursuer, test_games: int, horizon: int) -> dict:
    """JSON-able figures of a policy pair (e.g. two :class:`~learners.nets.NetPolicy`).

    ``centre``: NashConv and both mean gaps (time steps, H-step game) on the cell game, plus the
    horizon-free figures (``pursuer_held_share``, ``pursuer_leaks``, ...). ``offsets``: over
    ``test_games`` held-out offset games, the mean / sd of NashConv, the mean held share and
    leaks, and ``held_enough_share`` (games where the pursuer holds >= 99 % of the infinite-``E``
    states).
    """
    res = exploitability(sol, evader=evader, pursuer=pursuer, horizon=horizon)
    m = res.metrics(prefix="")
    centre = {"nash_conv": float(res.nash_conv), "evader_gap": m["evader_mean_gap"],
              "pursuer_gap": m["pursuer_mean_gap"], **res.figures()}
    off = offset_exploitability(sol, evader, pursuer, n_games=test_games, seed=TEST_SEED, horizon=horizon)
    agg = off.aggregate()
    offsets = {
        "games": test_games, "seed": TEST_SEED,
        "nash_conv": agg["nash_conv"]["mean"], "nash_conv_sd": agg["nash_conv"]["sd"],
        "nash_conv_max": agg["nash_conv"]["max"],
        "held_share": agg["pursuer_held_share"]["mean"], "leaks": agg["pursuer_leaks"]["mean"],
        "held_enough": HELD_ENOUGH, "held_enough_share": off.held_enough_share,
        "seconds": round(off.seconds["total"], 3),
    }
    return {"horizon": horizon, "centre": centre, "offsets": offsets}
