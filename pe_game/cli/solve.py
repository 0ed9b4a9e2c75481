"""``pe-game solve``: the escape-length table of a map, with a summary or JSON.

With a slip (``--slip q`` or ``[rules] slip = q``) it also solves the slip game
(:func:`pe_game.slip.solve_slip`: the capped expected escape time ``V_H`` and the never-escape
probability); with ``--pursuers 2`` (or ``[rules] pursuers = 2``) the two-pursuer game
(:func:`pe_game.two_pursuers.solve_two`) and the infinite region the second pursuer adds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pe_game.cli.base import add_game_arguments, add_parser, rules_from_args, slip_horizon_option

#: Default horizon of the slip game on the command line (time steps).
DEFAULT_SLIP_HORIZON = 100

EXAMPLES = """  pe-game solve env1
  pe-game solve env3 --res 2 --json
  pe-game solve env3 --no-pursuer-stay --json      # the author's released program (no stay)
  pe-game solve my_map.toml --res 3 --export E.npz  # E int32 (-1 = infinite) and cells
  pe-game solve env2 --res 3 --no-cache            # recompute and report true times
  pe-game solve env1 --moves 8 --range 3 --json     # 8-connectivity, sight range 3 cells
  pe-game solve env1 --slip 0.1 --horizon 200       # the slip game: expected escape time, never-escape
  pe-game solve env3 --pursuers 2 --json            # two pursuers: E2 on n^3 states, the added region"""


def register(subparsers) -> None:
    p = add_parser(subparsers, "solve", "solve the discrete game: visibility and escape table E", EXAMPLES)
    p.add_argument("map", metavar="MAP", help="built-in map name (see 'pe-game maps') or path to a map .toml")
    add_game_arguments(p, "pursuer must move in the min-max recursion (the released program)")
    p.add_argument("--slip", type=float, default=None, metavar="Q",
                   help="action slip probability in [0, 1): also solve the slip game (default: the map's, else 0)")
    p.add_argument("--horizon", type=int, default=None, metavar="H",
                   help=f"slip game: cap of the expected escape time, in time steps (default {DEFAULT_SLIP_HORIZON})")
    p.add_argument("--pursuers", type=int, default=None, metavar="1|2",
                   help="number of pursuers; 2 also solves the two-pursuer game (default: the map's, else 1)")
    p.add_argument("--export", metavar="FILE.npz", help="write E (int32, -1 = infinite) and cells (row, col); "
                   "with a slip also value and never_escape (float64), with 2 pursuers E2 (int32, n x n x n)")
    p.add_argument("--no-cache", dest="cache", action="store_false", help="recompute; don't read or write the cache")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    p.set_defaults(func=run)


def run(args) -> int:
    from pe_game.cache import atomic_savez
    from pe_game.grid import Grid
    from pe_game.maps import load_map
    from pe_game.solver import INF, solve

    game_map = load_map(args.map)
    rules = variant_rules(args, rules_from_args(args, game_map))
    grid = Grid(game_map, args.res, rules.moves)
    path = _export_path(args.export)
    show_progress = not args.json
    solution = solve(grid, rules=rules, cache=args.cache, progress=show_progress)
    summary = solution.summary()
    arrays = {"E": solution.exported_E(), "cells": grid.cells}
    lines = [format_summary(solution)]
    if rules.slip > 0:
        from pe_game.slip import solve_slip

        slip = solve_slip(solution, rules.slip, args.horizon)
        summary["slip_game"] = slip.summary()
        arrays.update(value=slip.value, never_escape=slip.hold.prob)
        lines.append(format_slip(slip))
    if rules.pursuers == 2:
        from pe_game.two_pursuers import added_region, solve_two

        two = solve_two(grid, single=solution)
        summary["two_pursuers"] = {**two.summary(), "added_region": added_region(two)}
        arrays["E2"] = np.where(two.E == INF, -1, two.E).astype(np.int32)
        lines.append(format_two(summary["two_pursuers"]))
    if path is not None:
        atomic_savez(path, **arrays)
        summary["export"] = str(path)
    if args.json:
        print(json.dumps(summary))
        return 0
    print("\n".join(lines))
    if path is not None:
        extra = "".join(f", {k}" for k in arrays if k not in ("E", "cells"))
        print(f"wrote {args.export}: E int32 ({grid.n} x {grid.n}, -1 = infinite), cells ({grid.n} x 2){extra}")
    return 0


def variant_rules(args, rules):
    """``rules`` with ``--slip`` / ``--pursuers`` applied and checked for the exact solvers: a slip
    in ``[0, 1)``, at most two pursuers, not both; ``--horizon`` only with a slip (set to
    :data:`pe_game.slip.DEFAULT_HORIZON` when left out, :func:`~pe_game.cli.base.slip_horizon_option`).
    One line naming the option otherwise."""
    from pe_game.rules import RulesError, check_pursuers_value, check_slip_value

    changes = {}
    if args.slip is not None:
        changes["slip"] = check_slip_value(args.slip, "command line", "--slip")
    if args.pursuers is not None:
        changes["pursuers"] = check_pursuers_value(args.pursuers, "command line", "--pursuers")
    if "pursuers" in changes:
        check_pursuers_value(changes["pursuers"], "command line", "--pursuers", exact=True)
    else:
        check_pursuers_value(rules.pursuers, args.map, "rules.pursuers", exact=True)
    slip, pursuers = changes.get("slip", rules.slip), changes.get("pursuers", rules.pursuers)
    if slip and pursuers != 1:
        raise RulesError(f"command line: key '--slip' = {slip} with {pursuers} pursuers: a slip is supported "
                         "with one pursuer only")
    rules = rules.with_(**changes) if changes else rules
    args.horizon = slip_horizon_option(args.horizon, rules.slip)
    return rules


def _export_path(text: str | None) -> Path | None:
    if not text:
        return None
    path = Path(text)
    if path.suffix != ".npz":
        raise ValueError(f"--export {text!r}: the file name must end in .npz")
    if not path.parent.exists():
        raise ValueError(f"--export {text!r}: folder {path.parent} does not exist")
    return path


def format_slip(slip) -> str:
    """The slip game's figures: value, never-escape probability, iterations, times."""
    s = slip.summary()
    vis = slip.game.visible
    value = slip.value[vis]
    return "\n".join([
        f"  slip game          q = {s['slip']}, horizon H = {s['horizon']} time steps",
        f"  expected escape    mean {s['mean_value_visible']:.4f}, largest {float(value.max()) if value.size else 0:.4f}"
        "   (V_H over visible states, min(T, H) under optimal play)",
        f"  never escape       {s['never_escape_states']:>10,} states with probability 1, mean "
        f"{s['mean_never_escape_visible']:.4f} over visible states",
        f"  iterations         value: {s['horizon']} sweeps; never-escape: {s['hold_sweeps']} sweeps "
        f"({s['hold_method']}, gap {s['hold_gap']:.3g}) after {s['hold_safe_sweeps']} safe-set sweeps",
        f"  slip time          value {s['value_seconds']:.3f} s, never-escape {s['hold_seconds']:.3f} s",
    ])


def format_two(t: dict) -> str:
    """The two-pursuer game's figures and the infinite region the second pursuer adds."""
    r = t["added_region"]
    return "\n".join([
        f"  two pursuers       {t['states']:>10,} states (e, p0, p1), {t['seen_states']:,} seen, "
        f"{t['infinite_states']:,} infinite, largest finite E2 {t['max_finite']}, {t['levels']} levels, "
        f"{t['solve_seconds']:.3f} s",
        f"  added region       {r['added_states']:,} states ({r['added_share']:.2%} of all) infinite with two "
        f"pursuers, not with either alone ({r['single_infinite_share']:.2%} -> {r['two_infinite_share']:.2%}; "
        f"{r['added_of_lost']:.2%} of the seen states neither holds alone)",
        f"  evader cells held  {r['cell_held_share_one']:.2%} of seen placements with one pursuer, "
        f"{r['cell_held_share_two']:.2%} with two",
    ])


def format_summary(solution) -> str:
    """A short human summary with an ASCII picture of the map."""
    from pe_game.solver import INF

    s = solution.summary()
    E = solution.E
    finite = E[(E != INF) & solution.visible]
    hist = np.bincount(finite, minlength=s["max_finite"] + 1) if finite.size else np.zeros(1, int)
    source = "cache" if s["from_cache"] else "computed"
    lines = [
        f"{s['map']} at resolution {s['res']} (rule {s['rule']}, pursuer {'may' if s['pursuer_stay'] else 'may not'} stay"
        + "".join(f", {k} {v}" for k, v in solution.rules.variant().items()) + ")",
        solution.grid.map.ascii(),
        "",
        f"  free cells         {s['free_cells']:>10,}",
        f"  states             {s['states']:>10,}",
        f"  visible states     {s['visible_states']:>10,}   (evader data set)",
        f"  pursuer states     {s['pursuer_states']:>10,}   (pursuer data set)",
        f"  infinite states    {s['infinite_states']:>10,}   (pursuer keeps sight forever)",
        f"  largest finite E   {s['max_finite']:>10}",
        f"  time               visibility {s['visibility_seconds']:.3f} s, solve {s['solve_seconds']:.3f} s ({source})",
        "  finite E (visible) " + " ".join(f"{k}:{v}" for k, v in enumerate(hist) if v),
    ]
    return "\n".join(lines)
