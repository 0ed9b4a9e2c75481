"""Solver benchmark: visibility and ``E`` times per built-in map and resolution, peak memory,
the thesis' Table 3.1 / 4.3 times beside ours, and our literal Algorithm 2 measured in the same
run where it finishes in reasonable time."""

from __future__ import annotations

import platform
import time
import tracemalloc

import numpy as np

from pe_game import thesis
from pe_game.grid import Grid
from pe_game.solver import escape_table, evader_moves, literal_algorithm2, pursuer_replies
from pe_game.visibility import visibility_table

#: Thesis Tables 3.1 / 4.3: seconds to compute E with its O(n^6) method (i7-9750H laptop).
#: (map, res) where the literal Algorithm 2 runs beside the fast one.
LITERAL = {("env1", 1), ("env1", 2), ("env2", 1), ("env4", 1)}
FULL = [(m, r) for m in ("env1", "env2", "env3", "env4") for r in (1, 2, 3)] + [("env3", 4)]
QUICK = [("env1", 1), ("env1", 2), ("env2", 1), ("env3", 1), ("env4", 1)]


def _timed(repeats: int, fn):
    """Best wall time of ``repeats`` calls, and the last result."""
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def measure(map_name: str, res: int, literal: bool) -> dict:
    """One row: fresh visibility + solve (no cache; best of 3 when a run is under a second),
    peak traced memory of one more run, and the literal Algorithm 2 where requested."""
    grid = Grid(map_name, res)
    replies = pursuer_replies(grid, True)
    t_vis, vt = _timed(1, lambda: visibility_table(grid, "thesis"))
    if t_vis < 1:
        t_vis, vt = _timed(3, lambda: visibility_table(grid, "thesis"))
    t_solve, E = _timed(1, lambda: escape_table(vt.visible, grid, replies))
    if t_solve < 1:
        t_solve, E = _timed(3, lambda: escape_table(vt.visible, grid, replies))
    tracemalloc.start()
    escape_table(visibility_table(grid, "thesis").visible, grid, replies)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    row = {
        "map": map_name, "res": res, "free_cells": grid.n, "states": grid.n**2,
        "visibility_s": round(t_vis, 4), "solve_s": round(t_solve, 4), "total_s": round(t_vis + t_solve, 4),
        "peak_MB": round(peak / 2**20, 1),
        "thesis_s": thesis.e_table_seconds().get((map_name, res)),
    }
    row["speedup_vs_thesis"] = round(row["thesis_s"] / row["solve_s"], 1) if row["thesis_s"] else None
    row["literal_s"] = None
    row["speedup_vs_literal"] = None
    if literal:
        t3 = time.perf_counter()
        L = literal_algorithm2(vt.visible, evader_moves(grid), pursuer_replies(grid, True))
        t4 = time.perf_counter()
        if not np.array_equal(L, E):
            raise AssertionError(f"literal Algorithm 2 disagrees with the fast solver on {map_name} res {res}")
        row["literal_s"] = round(t4 - t3, 3)
        row["speedup_vs_literal"] = round((t4 - t3) / row["solve_s"], 1)
    return row


def _warm_up():
    grid = Grid("env1", 1)
    return visibility_table(grid, "thesis").visible, grid, pursuer_replies(grid, True)


def run(args) -> dict:
    escape_table(*_warm_up())  # first-call imports and allocations out of the timings
    cases = QUICK if getattr(args, "quick", False) else FULL
    rows = [measure(m, r, (m, r) in LITERAL) for m, r in cases]
    return {
        "benchmark": "solver",
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "note": "solve_s is our E table alone; thesis_s is the thesis' E-table time (Table 3.1/4.3);"
        " literal_s is our plain-Python Algorithm 2 on the same visibility table, same run.",
        "rows": rows,
    }
