"""Slip-game benchmark: the slip solver against the deterministic ``E`` solver on the same map, in
one run (best wall and best CPU time of 5 repeats taken in turn; the visibility table, shared by
both, is not timed), with the plain value iteration's sweeps beside the certified stop."""

from __future__ import annotations

import platform
import time
from functools import partial

import numpy as np

from pe_game.grid import Grid
from pe_game.slip import SlipGame, expected_escape, literal_values, never_escape
from pe_game.solver import INF, Solution, escape_table, evader_moves, pursuer_replies
from pe_game.visibility import visibility_table

#: Slip probability and horizon (time steps) of the benchmark.
Q = 0.1
HORIZON = 100
#: Target: the slip solve (value and never-escape probability) within this factor of ``E``'s.
TARGET_RATIO = 20
CASES = [("env1", 1), ("env2", 1), ("env3", 1), ("env4", 1), ("env1", 2)]
QUICK = [("env1", 1)]
#: Horizon of the literal reference run on env1 res 1.
LITERAL_HORIZON = 8


def _timed(fn):
    """``((wall s, CPU s of this process), result)`` of one call."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return (time.perf_counter() - w0, time.process_time() - c0), out


def _best(times: list[tuple[float, float]]) -> tuple[float, float]:
    return min(t[0] for t in times), min(t[1] for t in times)


def measure(map_name: str, res: int, repeats: int = 5) -> dict:
    """One row: deterministic ``E``, then the slip game's value and never-escape probability, each
    timed from the tables (the value's timing includes building the sweep tables, which the
    never-escape computation then shares, as in :func:`~pe_game.slip.solve_slip`); the three are
    timed in turn ``repeats`` times, so that they share the machine's load, and the best wall and
    best CPU time of each kept."""
    grid = Grid(map_name, res)
    visible = visibility_table(grid, "thesis").visible
    replies = pursuer_replies(grid, True)
    E = escape_table(visible, grid, replies)
    sol = Solution(grid, "thesis", True, visible, E, 0.0, 0.0)

    def fresh() -> SlipGame:  # a new game per timing: its first use builds the sweep tables
        return SlipGame.from_solution(sol, Q)

    det, value, hold_t = [], [], []
    for _ in range(repeats):
        det.append(_timed(lambda: escape_table(visible, grid, replies))[0])
        game = fresh()
        dt, V = _timed(partial(expected_escape, game, HORIZON))
        value.append(dt)
        dt, hold = _timed(partial(never_escape, game))
        hold_t.append(dt)
    (t_det, c_det), (t_value, c_value), (t_hold, c_hold) = _best(det), _best(value), _best(hold_t)
    (t_plain, _), plain = _timed(lambda: never_escape(fresh(), certificate=False))
    zero = SlipGame.from_solution(sol, 0.0)
    q0_equal = bool(
        np.array_equal(expected_escape(zero, HORIZON), np.minimum(E, HORIZON).astype(np.float64))
        and np.array_equal(never_escape(zero).prob, (E == INF).astype(np.float64))
    )
    total = t_value + t_hold
    vis = visible
    return {
        "map": map_name, "res": res, "free_cells": grid.n, "states": grid.n**2,
        "deterministic_s": round(t_det, 5), "slip_value_s": round(t_value, 5), "slip_hold_s": round(t_hold, 5),
        "slip_total_s": round(total, 5), "ratio": round(total / t_det, 1),
        "ratio_cpu": round((c_value + c_hold) / c_det, 1),
        "within_target": total <= TARGET_RATIO * t_det,
        "mean_value": round(float(V[vis].mean()), 4), "mean_E_capped": round(float(np.minimum(E, HORIZON)[vis].mean()), 4),
        "never_escape_states": int((hold.prob >= 1).sum()), "infinite_E_states": int((E == INF).sum()),
        "hold_method": hold.method, "hold_sweeps": hold.sweeps, "safe_sweeps": hold.safe_sweeps,
        "plain_vi_sweeps": plain.sweeps, "plain_vi_s": round(t_plain, 4), "q0_equal": q0_equal,
    }


def literal_row() -> dict:
    """The literal reference against the fast solver on env1 res 1 (``LITERAL_HORIZON`` steps)."""
    grid = Grid("env1", 1)
    visible = visibility_table(grid, "thesis").visible
    game = SlipGame(visible, evader_moves(grid), pursuer_replies(grid, True), grid.cells, Q)
    (t_fast, _), fast = _timed(lambda: expected_escape(game, LITERAL_HORIZON))
    (t_lit, _), lit = _timed(lambda: literal_values(visible, game.moves, game.replies, Q, LITERAL_HORIZON))
    return {
        "map": "env1", "res": 1, "horizon": LITERAL_HORIZON, "fast_s": round(t_fast, 5),
        "literal_s": round(t_lit, 4), "max_abs_difference": float(np.abs(fast - lit).max()),
    }


def run(args) -> dict:
    expected_escape(SlipGame(np.ones((2, 2), bool), np.array([[1], [0]]), np.array([[0], [1]]),
                             np.zeros((2, 2), np.int64), Q), 2)  # first-call imports out of the timings
    cases = QUICK if getattr(args, "quick", False) else CASES
    rows = [measure(m, r) for m, r in cases]
    return {
        "benchmark": "slip",
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "slip": Q, "horizon": HORIZON, "target_ratio": TARGET_RATIO,
        "note": "deterministic_s: escape_table (E) alone; slip_value_s: the capped expected escape time"
        " (HORIZON backward sweeps); slip_hold_s: the never-escape probability (safe set, then value"
        " iteration with the certified stop); ratio = slip_total_s / deterministic_s"
        " (ratio_cpu: the same with this process' CPU seconds, less sensitive to a shared machine);"
        " best of 5 wall times each, measured in turn in the same run; plain_vi_*: value iteration to the tolerance without the certificate.",
        "rows": rows,
        "literal": literal_row(),
    }
