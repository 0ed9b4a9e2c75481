"""The ``pe-game reproduce`` report: one row per result, the thesis' numbers beside ours.

:func:`build_report` turns the step results into sections of rows (a JSON-able dict, written as
``report.json``); :func:`render_markdown` and :func:`render_html` print those sections as tables.
The thesis' numbers come from :mod:`pe_game.thesis`, never from a copy.

Every number the report prints follows one rounding rule: the stored binary double is rounded
correctly, ties (exact in binary) to even -- the rule of Python's ``round`` and of its ``format``
specs, applied by :func:`rounded`, :func:`fixed` and :func:`significant`. So a mean of 5.675
(908/160, stored as 5.67499999999999982...) prints as 5.67 wherever it appears; ``numpy.round``,
which scales by 100 first (567.5 after rounding the product) and gives 5.68, is not used.
"""

from __future__ import annotations

import base64
import json
import math
import platform
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from learners.reproduce import league
from learners.reproduce.budget import SCENARIO_KINDS, Budget
from pe_game import thesis
from pe_game.analysis.report import environment_info

# -- the rounding rule ---------------------------------------------------------------------


def rounded(x, digits: int):
    """``x`` rounded to ``digits`` decimals under the report's rule, as a Python float; ints, None
    and non-finite values pass unchanged (numpy scalars become Python floats first)."""
    if x is None or isinstance(x, bool | int):
        return x
    x = float(x)
    return round(x, digits) if math.isfinite(x) else x


def percent(fraction, digits: int = 2):
    """A fraction in [0, 1] as a percentage rounded by :func:`rounded` (None passes)."""
    return None if fraction is None else rounded(100 * float(fraction), digits)


def fixed(x, digits: int = 2) -> str:
    """``x`` with exactly ``digits`` decimals under the report's rule ("" for None)."""
    if x is None:
        return ""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return str(x)
    return f"{float(x):.{digits}f}"


def significant(x: float, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits under the report's rule, trailing zeros dropped."""
    return f"{float(x):.{digits}g}"


# -- the sections --------------------------------------------------------------------------


def label(ours, theirs, higher_is_better: bool = True, tol: float = 0.0) -> str:
    """``exact match`` / ``better`` / ``worse`` of one number against the thesis'."""
    if theirs is None or ours is None:
        return "n/a"
    if abs(ours - theirs) <= tol:
        return "exact match"
    return "better" if (ours > theirs) == higher_is_better else "worse"


def _half_target(off_diagonal: int | None, thesis_off_diagonal: int | None) -> str | None:
    """The halving target on one scenario: ``met`` when Y+Z is at most half the thesis' Y+Z."""
    if off_diagonal is None or thesis_off_diagonal is None:
        return None
    return "met" if off_diagonal <= thesis_off_diagonal / 2 else "missed"


def _of(results: dict, *prefixes: str) -> list[dict]:
    """The results of the steps whose names start with one of ``prefixes`` (``"solve/"``, ...)."""
    return [r for name, r in results.items() if name.startswith(prefixes)]


def solve_rows(results: dict) -> list[dict]:
    """Data-set sizes and E-table times against Tables 4.4 / C.1 and 3.1 / 4.3."""
    sizes, times = thesis.dataset_sizes(), thesis.e_table_seconds()
    rows = []
    for r in _of(results, "solve/"):
        key = (r["map"], r["res"])
        tv, tp = sizes.get(key, (None, None))
        ts = times.get(key)
        seconds = r["visibility_seconds"] + r["solve_seconds"]
        rows.append({"map": r["map"], "res": r["res"], "free_cells": r["free_cells"],
                     "evader_set": r["visible_states"], "thesis_evader_set": tv,
                     "evader_label": label(r["visible_states"], tv),
                     "pursuer_set": r["pursuer_states"], "thesis_pursuer_set": tp,
                     "pursuer_label": label(r["pursuer_states"], tp),
                     "E_seconds": rounded(seconds, 4), "thesis_E_seconds": ts,
                     "E_label": label(seconds, ts, higher_is_better=False),
                     "speedup": rounded(ts / max(seconds, 1e-9), 1) if ts else None,
                     "infinite_states": r["infinite_states"], "max_finite": r["max_finite"]})
    return rows


def _fit_label(r: dict) -> str:
    if r.get("fit") == "all":
        return "all + cosine (deployment)"
    if r.get("offset_games"):
        return f"80/20, cells + {r['offset_games']} offset games, cosine"
    return "80/20 (thesis)"


def smp_rows(results: dict) -> list[dict]:
    """SMP training against Table 4.5 / C.1 (the deployment SMPs have no validation split)."""
    table = thesis.smp_training()
    rows = []
    for r in _of(results, "smp/", "smp-all/", "smp-offsets/"):
        t = table.get((r["map"], r["res"], r["agent"]), {})
        val = percent(r["val_acc"]) if r.get("fit") != "all" else None
        rows.append({"map": r["map"], "res": r["res"], "agent": r["agent"], "fit": _fit_label(r),
                     "optimizer": r["optimizer"],
                     "epochs": r["epochs_run"], "best_epoch": r["best_epoch"], "seconds": r["seconds"],
                     "train_acc": percent(r["train_acc"]), "val_acc": val,
                     "thesis_epochs": t.get("epochs"), "thesis_seconds": t.get("seconds"),
                     "thesis_val_acc": t.get("val_acc"),
                     "val_label": label(val, t.get("val_acc")) if val is not None else "n/a",
                     "time_label": label(r["seconds"], t.get("seconds"), higher_is_better=False),
                     "curves_png": r.get("curves_png")})
    return rows


def scenario_rows(results: dict) -> list[dict]:
    """Confusion matrices of the four scenarios against Tables 4.7-4.10 / C.2, per set of policies,
    in the thesis' order of scenarios (a cached result holds them sorted by name)."""
    rows = []
    for r in _of(results, "scenarios/", "scenarios-all/", "scenarios-offsets/"):
        order = sorted(r["scenarios"], key=lambda k: (SCENARIO_KINDS.index(k) if k in SCENARIO_KINDS else 99, k))
        for kind in order:
            s = r["scenarios"][kind]
            c = s["confusion"]
            t = (s.get("thesis") or {}).get("confusion")
            t_off = (s.get("thesis") or {}).get("off_diagonal")
            opt = s.get("optimal_pair") or {}
            ex = s.get("exact_truth") or {}
            rows.append({"map": r["map"], "res": r["res"], "policies": r.get("variant", "thesis SMPs"),
                         "scenario": kind, "games": s["games"],
                         "X": c["X"], "Y": c["Y"], "Z": c["Z"], "W": c["W"], "off_diagonal": s["off_diagonal"],
                         "thesis": [t["X"], t["Y"], t["Z"], t["W"]] if t else None, "thesis_off_diagonal": t_off,
                         "half_target": _half_target(s["off_diagonal"], t_off),
                         "optimal_pair_off_diagonal": opt.get("off_diagonal"),
                         "exact_off_diagonal": ex.get("off_diagonal"),
                         "half_target_exact": _half_target(ex.get("off_diagonal"), t_off),
                         "label": label(s["off_diagonal"], t_off, higher_is_better=False),
                         "figures": s.get("figures", {})})
    return rows


def exploit_rows(results: dict) -> list[dict]:
    """Exact exploitability of each pair of policies."""
    rows = []
    for r in _of(results, "exploit/"):
        for pair, m in r["pairs"].items():
            rows.append({"map": r["map"], "res": r["res"], "policies": pair,
                         "evader_mean_gap": m.get("exploit/evader_mean_gap"),
                         "evader_exploitable_share": m.get("exploit/evader_exploitable_share"),
                         "pursuer_mean_gap": m.get("exploit/pursuer_mean_gap"),
                         "pursuer_exploitable_share": m.get("exploit/pursuer_exploitable_share"),
                         "nash_conv": m.get("exploit/nash_conv")})
    return rows


def _rl_name(r: dict) -> str:
    return r.get("name", r["algo"].upper())


def _rl_row(r: dict) -> dict:
    """One seed-0 RL run against the thesis' mean time in view and training hours (Tables 5.2-5.6)."""
    a = _rl_name(r)
    reported = thesis.rl(r["map"])
    ours = rounded(r["means"].get(a), 2)
    theirs = reported.get("mean_escape", {}).get(a)
    hours = reported.get("training_hours", {}).get("generalized", {}).get(r["algo"])
    return {"map": r["map"], "algo": a if a != "best" else f"best variant ({r.get('label', 'rmp')})",
            "episodes": r["episodes"], "train_s": r["train_seconds"], "thesis_hours": hours,
            "time_label": label(r["train_seconds"], hours * 3600 if hours else None, higher_is_better=False),
            "mean": ours, "thesis_mean": theirs, "mean_label": label(ours, theirs),
            **{k: rounded(r["means"].get(k, float("nan")), 2) for k in ("SMP", "DMP", "ceiling")},
            "cap": r["cap"], "curves_png": r.get("curve_png")}


def _by_map_then_algo(row: dict) -> tuple:
    return row["map"], {"RMP": 0, "IRMP": 1, "MRMP": 2}.get(row["algo"], 3)


def rl_sections(results: dict) -> tuple[list[dict], list[dict]]:
    """The seed-0 table of every RL algorithm, and the over-seeds table of the thesis' algorithms."""
    by_algo: dict[tuple[str, str], list[dict]] = {}
    rows = []
    for r in _of(results, "rl/"):
        if _rl_name(r) != "best":
            by_algo.setdefault((r["map"], _rl_name(r)), []).append(r)
        if not r.get("seed", 0):  # other seeds: only in the over-seeds table
            rows.append(_rl_row(r))
    return sorted(rows, key=_by_map_then_algo), sorted(rl_seed_rows(by_algo), key=_by_map_then_algo)


#: Step prefixes of the two-sided section: one per trainer of both players; each step returns
#: ``map``, ``res``, ``trainer``, ``seconds``, ``test_games`` and ``policy`` / ``smp`` as
#: :func:`learners.distill.pair_figures` gives them.
TWO_SIDED_STEPS = ("distill/", "minimax/")


def _pair_cells(prefix: str, fig: dict) -> dict:
    c, o = fig["centre"], fig["offsets"]
    return {f"{prefix}nash_conv": rounded(c["nash_conv"], 4), f"{prefix}offsets_nash_conv": rounded(o["nash_conv"], 4),
            f"{prefix}offsets_sd": rounded(o["nash_conv_sd"], 4), f"{prefix}held_share": rounded(o["held_share"], 4),
            f"{prefix}held_enough_share": rounded(o["held_enough_share"], 4), f"{prefix}leaks": rounded(o["leaks"], 2),
            f"{prefix}centre_held_share": rounded(c["pursuer_held_share"], 4)}


def two_sided_rows(results: dict) -> list[dict]:
    """One row per (trainer, map, res): the trained pair's exact figures beside the SMP pair's on
    the same games (centre NashConv; mean / sd of NashConv, mean held share, share of games held
    >= 99 %, mean leaks over the held-out offset games)."""
    rows = []
    for prefix in TWO_SIDED_STEPS:
        for r in _of(results, prefix):
            row = {"trainer": r["trainer"], "map": r["map"], "res": r["res"], "seconds": r["seconds"],
                   "test_games": r["test_games"]}
            smp = _pair_cells("smp_", r["smp"])
            rows.append(row | _pair_cells("", r["policy"]) | smp | {"figures": dict(r.get("figures") or {})})
            if r.get("search"):
                rows.append(row | {"trainer": f"{r['trainer']} + search {r['search_depth']}"}
                            | _pair_cells("", r["search"]) | smp)
    return rows


def generalist_rows(results: dict) -> list[dict]:
    """One row per set of maps the ``generalist`` step measured (training, held-out generated, thesis
    maps): median and mean exact NashConv at the cell centres, each player's share of optimal
    decisions (%), the share of maps where the pursuer holds >= 90 % of the infinite-E states (%);
    the first row also gives the training (maps, best epoch, seconds) and the curve."""
    r = results.get("generalist")
    if r is None:
        return []
    rows = []
    for s in r["sets"]:  # a list: a cached result keeps its order
        if not s.get("maps"):
            continue
        rows.append({"set": s["set"], "maps": s["maps"], "nash_conv_median": rounded(s["nash_conv_median"], 4),
                     "nash_conv_mean": rounded(s["nash_conv_mean"], 4), "evader_optimal": percent(s["evader_optimal"]),
                     "pursuer_optimal": percent(s["pursuer_optimal"]), "hold90_share": percent(s["hold90_share"])})
    if rows:
        rows[0] |= {"train_maps": r["train_maps"], "best_epoch": r["best"]["epoch"], "seconds": r["seconds"],
                    "preset": r.get("preset"), "figures": dict(r.get("figures") or {})}
    return rows


def generalist_map_rows(results: dict) -> list[dict]:
    """One row per thesis map of the ``generalist`` step: each player's share of optimal decisions
    (%) beside the thesis' SMP validation accuracy (%, resolution 1), and the pair's exact NashConv
    beside the NashConv of this run's thesis-set-up SMP pair on the map (its ``exploit/MAP/res1``
    step; None where the run has none), with the pursuer's held share (%)."""
    r = results.get("generalist")
    if r is None:
        return []
    smp = thesis.smp_training()
    searched = {m["map"]: m for m in r.get("thesis_maps_search", [])}
    rows = []
    for m in r["thesis_maps"]:
        exploit = results.get(f"exploit/{m['map']}/res1", {}).get("pairs", {}).get("SMP", {})
        acc = [smp.get((m["map"], 1, a), {}).get("val_acc") for a in ("evader", "pursuer")]
        s = searched.get(m["map"], {})
        rows.append({"map": m["map"], "free_cells": m["free_cells"], "evader_optimal": percent(m["evader_optimal"]),
                     "thesis_evader_acc": acc[0], "pursuer_optimal": percent(m["pursuer_optimal"]),
                     "thesis_pursuer_acc": acc[1], "nash_conv": rounded(m["nash_conv"], 4),
                     "smp_nash_conv": rounded(exploit.get("exploit/nash_conv"), 4), "hold": percent(m["hold"]),
                     "search_evader_optimal": percent(s.get("evader_optimal")),
                     "search_pursuer_optimal": percent(s.get("pursuer_optimal")),
                     "search_nash_conv": rounded(s.get("nash_conv"), 4), "search_hold": percent(s.get("hold"))})
    return rows


def build_report(budget: Budget, results: dict, status: dict, seconds: float) -> dict:
    """The report of one run: its budget and machine, each step's status, and every section's rows."""
    rl, rl_seeds = rl_sections(results)
    sections = {"datasets_and_E": solve_rows(results), "smp": smp_rows(results),
                "scenarios": scenario_rows(results), "exploitability": exploit_rows(results),
                "rl": rl, "rl_seeds": rl_seeds, "two_sided": two_sided_rows(results),
                "league": league.league_rows(results), "generalist": generalist_rows(results),
                "generalist_maps": generalist_map_rows(results)}
    step_seconds = sum(r.get("step_seconds", 0.0) for r in results.values())
    return {
        "title": "pe-game reproduction of the thesis 'Game based deep reinforcement learning for target tracking'",
        "budget": budget.name,
        "budget_note": budget.note,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()}, {environment_info().get('cpus')} CPUs, {platform.platform()}",
        "seconds": rounded(seconds, 1),
        "step_seconds": rounded(step_seconds, 1),
        "cached_steps": sum(1 for v in status.values() if v == "cached"),
        "steps": status,
        "summary": summary_rows(sections),
        "sections": sections,
    }


def _slash(values) -> str:
    return " / ".join(_cell(v) for v in values)


def summary_rows(sections: dict) -> list[dict]:
    """The headline numbers against the thesis: SMP validation accuracy, the thesis SMPs' Y+Z per
    scenario, the RL means and the two-sided NashConv (every number as the sections print it)."""
    rows = []
    smp: dict = {}
    for r in sections["smp"]:
        if r["fit"] == "80/20 (thesis)":
            smp.setdefault((r["map"], r["res"]), {})[r["agent"]] = r
    for (m, res), by in smp.items():
        agents = [a for a in ("evader", "pursuer") if a in by]
        rows.append({"what": f"{m} res {res}: SMP validation accuracy % ({' / '.join(agents)})",
                     "ours": _slash(by[a]["val_acc"] for a in agents),
                     "thesis": _slash(by[a]["thesis_val_acc"] for a in agents)})
    scen: dict = {}
    for r in sections["scenarios"]:
        if r["policies"] == "thesis SMPs":
            scen.setdefault((r["map"], r["res"]), []).append(r)
    for (m, res), rs in scen.items():
        rows.append({"what": f"{m} res {res}: Y+Z of the thesis SMPs ({' / '.join(r['scenario'] for r in rs)}; "
                             f"{rs[0]['games']} games)",
                     "ours": _slash(r["off_diagonal"] for r in rs),
                     "thesis": _slash(r["thesis_off_diagonal"] for r in rs)})
    rl: dict = {}
    for r in sections["rl"]:
        if not r["algo"].startswith("best"):
            rl.setdefault(r["map"], []).append(r)
    for m, rs in rl.items():
        rows.append({"what": f"{m}: pursuer RL mean time in view ({' / '.join(r['algo'] for r in rs)}; "
                             f"cap {rs[0]['cap']})",
                     "ours": _slash(r["mean"] for r in rs), "thesis": _slash(r["thesis_mean"] for r in rs)})
    for r in sections["two_sided"]:
        rows.append({"what": f"{r['map']} res {r['res']}: NashConv of both players, SMP pair -> {r['trainer']} "
                             f"(cell game; mean over {r['test_games']} held-out offset games)",
                     "ours": f"{_cell(r['smp_nash_conv'])} -> {_cell(r['nash_conv'])}; "
                             f"{_cell(r['smp_offsets_nash_conv'])} -> {_cell(r['offsets_nash_conv'])}",
                     "thesis": "(not measured)"})
    return rows + _generalist_summary(sections)


def _generalist_summary(sections: dict) -> list[dict]:
    """The generalist's headline rows: held-out generated maps, then each thesis map."""
    rows = []
    for r in sections.get("generalist", []):
        name, _, search = r["set"].partition(", ")
        if name == "held-out generated maps":
            how = f"the map-conditioned pair with {search}" if search else "one map-conditioned network per player"
            rows.append({"what": f"{r['maps']} unseen generated maps: {how}, median NashConv; maps held >= 90 % (%)",
                         "ours": f"{_cell(r['nash_conv_median'])}; {_cell(r['hold90_share'])}",
                         "thesis": "(not measured)"})
    for r in sections.get("generalist_maps", []):
        pair = "" if r["smp_nash_conv"] is None else f"{_cell(r['smp_nash_conv'])} -> "
        after = "" if r["search_nash_conv"] is None else f" -> {_cell(r['search_nash_conv'])}"
        rows.append({"what": f"{r['map']} res 1 (a map it never trained on): map-conditioned pair, optimal % evader / "
                             f"pursuer (thesis: SMP accuracy %); NashConv{' (SMP pair -> map-conditioned)' if pair else ''}"
                             f"{' -> with search' if after else ''}",
                     "ours": f"{_slash((r['evader_optimal'], r['pursuer_optimal']))}; {pair}{_cell(r['nash_conv'])}{after}",
                     "thesis": _slash((r["thesis_evader_acc"], r["thesis_pursuer_acc"]))})
    return rows


def rl_seed_rows(by_algo: dict[tuple[str, str], list[dict]]) -> list[dict]:
    """Per (map, algorithm) with more than one seed: the seeds' mean time in view, its spread and range,
    and how the thesis' single run compares (``within range`` when it lies between our worst and best
    seed)."""
    rows = []
    for (m, a), runs in by_algo.items():
        if len(runs) < 2:
            continue
        runs = sorted(runs, key=lambda r: r.get("seed", 0))
        v = np.array([r["means"][a] for r in runs], dtype=np.float64)
        theirs = thesis.rl(m).get("mean_escape", {}).get(a)
        if theirs is None:
            where = None
        elif v.mean() >= theirs:
            where = "seed mean better"
        elif v.max() >= theirs:
            where = f"within range ({int((v >= theirs).sum())} of {len(v)} seeds better)"
        else:
            where = "every seed worse"
        rows.append({"map": m, "algo": a, "seeds": len(v), "per_seed": [rounded(x, 2) for x in v],
                     "mean": rounded(v.mean(), 2), "sd": rounded(v.std(ddof=1), 2),
                     "min": rounded(v.min(), 2), "max": rounded(v.max(), 2),
                     "train_s_mean": rounded(np.mean([r["train_seconds"] for r in runs]), 1),
                     "thesis_mean": theirs, "thesis_vs_seeds": where})
    return rows


# -- rendering -----------------------------------------------------------------------------


def _table(rows: list[dict], cols: list[tuple[str, str]]) -> list[str]:
    if not rows:
        return ["(no results in this run)", ""]
    head = "| " + " | ".join(title for _, title in cols) + " |"
    out = [head, "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(_cell(r.get(k)) for k, _ in cols) + " |")
    return out + [""]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return significant(v, 4)
    if isinstance(v, list):
        return "/".join(str(x) for x in v)
    return str(v)


SECTION_TITLES = {
    "datasets_and_E": "Data-set sizes (Table 4.4, C.1) and E-table times (Tables 3.1, 4.3)",
    "smp": "SMP training (Table 4.5, C.1)",
    "scenarios": "SMP evaluation scenarios: confusion matrices (Tables 4.7-4.10, C.2)",
    "exploitability": "Exact exploitability (beyond the thesis)",
    "rl": "Pursuer deep RL (Tables 5.2-5.6, Figs. 5.15, 5.25)",
    "rl_seeds": "Pursuer deep RL over training seeds (the thesis reports one run)",
    "two_sided": "Both players learned: from the exact solution, and from play alone, beside the SMP pair (beyond the thesis)",
    "league": league.TITLE,
    "generalist": "Policies for unseen maps (one map-conditioned network per player)",
    "generalist_maps": "Policies for unseen maps on the thesis maps, beside the thesis' SMPs and this run's SMP pair",
}
#: A paragraph under a section's title: what its less obvious columns mean.
SECTION_NOTES = {
    "league": league.NOTE,
    "exploitability": "The SMP row plays the unmasked argmax (as the `smp` policy kind acts in the scenarios).",
    "two_sided": "Each row: a trainer of both players (`distill`: `pe-game train distill`, networks trained on the "
                 "exact solution; `minimax`: `pe-game train minimax`, min-max RL from play alone, whose kept round "
                 "is the one of least population gap, chosen without the oracle) and the SMP pair of the same game; "
                 "a row `+ search D`: the same two networks playing the search of depth D at play time (a "
                 "full-width minimax over both players' next D moves with the networks playing out the leaves; "
                 "it never reads E). All measured exactly on the cell game and on held-out shifted-lattice games from perturbed "
                 "starts (`pe-game exploit --offsets`). *Held*: share of the infinite-E states the pursuer keeps "
                 "in sight forever against the evader's best response; *>= 99 % games*: share of the offset games "
                 "where it holds at least 99 % of them; *leaks*: pursuer decisions that leave the infinite-E "
                 "region where a reply stays in it. The figures show the held region before (SMP pursuer) and "
                 "after.",
    "generalist": "One network per player that reads the map (`pe-game train generalist`), trained on generated "
                  "maps (`pe-game maps generate`, `pe-game dataset multimap`), the checkpoint chosen by exact NashConv "
                  "on generated validation maps, measured exactly at the cell centres (H = 100) on the first training "
                  "maps, on held-out generated maps and on the thesis maps, none of which it trained or was selected on; "
                  "each set again with both players playing the search of depth D (`, search D`: a full-width minimax "
                  "over their next D moves, the networks playing out the leaves). "
                  "*Optimal %*: share of decision states where the greedy action (over legal moves) keeps the exact "
                  "value; *maps held >= 90 %*: share of the maps where the pursuer keeps >= 90 % of the infinite-E "
                  "states in sight forever against the evader's best response.",
    "generalist_maps": "*Optimal %* accepts any optimal action, the thesis' SMP accuracy agreement with one DMP "
                       "label (stricter): beside each other, not equal measures. *SMP pair NashConv*: this run's "
                       "thesis-set-up SMP pair on the same map (the exploitability section, unmasked argmax), blank "
                       "where the run trained none.",
    "scenarios": "Ground truth is `E` of the cells each start was drawn from (thesis 4.3). For the "
                 "generalization scenario on maps with few free cells, *exact-DMP pair Y+Z* is how often "
                 "optimal play from the perturbed starts itself disagrees with that reference, and "
                 "*Y+Z vs exact value* scores the same games against the exact escape length of the "
                 "continuous game from each perturbed start (`pe_game.offset_game`, beyond the thesis).",
}
#: The terms the tables use, printed under the summary.
LEGEND = [
    ("X / Y / Z / W", "the confusion matrix of thesis Table 4.6 over a scenario's games: X = the reference "
     "(`E` of the start cells, the DMP pair) and the policies' game both end in an escape; Y = the reference "
     "escapes, the policies' game does not; Z = the reference has no escape, the policies' game escapes; "
     "W = neither escapes. Y+Z (the off-diagonal) counts the games where the policies disagree with the "
     "reference: lower is better"),
    ("half the thesis", "*<= half thesis* is *met* when a Y+Z is at most half the thesis' Y+Z on the same "
     "scenario (the project's target), *missed* otherwise"),
    ("thesis SMPs", "SMPs trained as the thesis trains them: 80/20 split, the best validation epoch kept"),
    ("deployment", "SMPs fit on every state (no validation split) with a cosine learning rate until every "
     "DMP decision is reproduced (`pe-game train smp --preset deployment`)"),
    ("offset-trained", "a pursuer SMP trained on the cell set plus exactly labelled games from start points "
     "off the cell centres (shifted lattices), played against the deployment evader"),
    ("exact ceiling", "the best mean time in view any pursuer reaches against the loop evader from the same "
     "evaluation states (an exact dynamic programme, `learners.rl.ceiling`)"),
    ("cap", "the longest a chapter-5 game lasts; a game kept in view to the cap scores the cap"),
    ("NashConv", "evader mean gap + pursuer mean gap to the exact best responses (0: both play optimally). "
     "*Masked*: the networks act by the argmax over legal moves (as the distilled players do); *unmasked*: over every "
     "move, an illegal argmax leaving the mover in place (as the `smp` policy kind acts in the scenarios)"),
    ("vs thesis", "*exact match*, *better* or *worse* than the thesis' number (times: lower is better; "
     "Y+Z: lower is better)"),
]
SECTION_COLUMNS = {
    "league": league.COLUMNS,
    "datasets_and_E": [("map", "map"), ("res", "res"), ("free_cells", "free cells"), ("evader_set", "evader set"),
                       ("thesis_evader_set", "thesis"), ("evader_label", "vs thesis"), ("pursuer_set", "pursuer set"),
                       ("thesis_pursuer_set", "thesis"), ("pursuer_label", "vs thesis"), ("E_seconds", "E time (s)"),
                       ("thesis_E_seconds", "thesis (s)"), ("speedup", "speed-up"), ("E_label", "time vs thesis")],
    "smp": [("map", "map"), ("res", "res"), ("agent", "agent"), ("fit", "fit"), ("optimizer", "optimizer"),
            ("epochs", "epochs"),
            ("seconds", "time (s)"), ("thesis_seconds", "thesis (s)"), ("time_label", "time vs thesis"),
            ("train_acc", "train acc %"), ("val_acc", "val acc %"), ("thesis_val_acc", "thesis val %"),
            ("val_label", "val vs thesis")],
    "scenarios": [("map", "map"), ("res", "res"), ("policies", "policies"), ("scenario", "scenario"),
                  ("games", "games"), ("X", "X"), ("Y", "Y"), ("Z", "Z"), ("W", "W"), ("thesis", "thesis X/Y/Z/W"),
                  ("off_diagonal", "Y+Z"), ("thesis_off_diagonal", "thesis Y+Z"), ("label", "Y+Z vs thesis"),
                  ("half_target", "<= half thesis"), ("optimal_pair_off_diagonal", "exact-DMP pair Y+Z"),
                  ("exact_off_diagonal", "Y+Z vs exact value"), ("half_target_exact", "<= half (exact value)")],
    "rl": [("map", "map"), ("algo", "algorithm"), ("episodes", "episodes"), ("train_s", "train (s)"),
           ("thesis_hours", "thesis (h)"), ("time_label", "time vs thesis"), ("mean", "mean time in view"),
           ("thesis_mean", "thesis"), ("mean_label", "mean vs thesis"), ("SMP", "SMP"), ("DMP", "DMP"),
           ("ceiling", "exact ceiling"), ("cap", "cap")],
    "rl_seeds": [("map", "map"), ("algo", "algorithm"), ("seeds", "seeds"), ("per_seed", "per seed"),
                 ("mean", "mean"), ("sd", "sd"), ("min", "min"), ("max", "max"), ("train_s_mean", "train (s)"),
                 ("thesis_mean", "thesis"), ("thesis_vs_seeds", "thesis vs our seeds")],
    "two_sided": [("trainer", "trainer"), ("map", "map"), ("res", "res"), ("seconds", "train (s)"),
                  ("smp_nash_conv", "SMP NashConv"), ("nash_conv", "NashConv"),
                  ("smp_offsets_nash_conv", "SMP offsets mean"), ("smp_offsets_sd", "sd"),
                  ("offsets_nash_conv", "offsets mean"), ("offsets_sd", "sd"),
                  ("smp_held_share", "SMP held"), ("held_share", "held"),
                  ("smp_held_enough_share", "SMP >= 99 % games"), ("held_enough_share", ">= 99 % games"),
                  ("smp_leaks", "SMP leaks"), ("leaks", "leaks"), ("test_games", "offset games")],
    "generalist": [("set", "set of maps"), ("maps", "maps"), ("nash_conv_median", "median NashConv"),
                   ("nash_conv_mean", "mean NashConv"), ("evader_optimal", "evader optimal %"),
                   ("pursuer_optimal", "pursuer optimal %"), ("hold90_share", "maps held >= 90 % (%)"),
                   ("train_maps", "training maps"), ("best_epoch", "best epoch"), ("seconds", "train (s)")],
    "generalist_maps": [("map", "map"), ("free_cells", "free cells"), ("evader_optimal", "evader optimal %"),
                        ("thesis_evader_acc", "thesis SMP evader acc %"), ("pursuer_optimal", "pursuer optimal %"),
                        ("thesis_pursuer_acc", "thesis SMP pursuer acc %"), ("smp_nash_conv", "SMP pair NashConv"),
                        ("nash_conv", "NashConv"), ("hold", "held %"),
                        ("search_evader_optimal", "search: evader optimal %"),
                        ("search_pursuer_optimal", "search: pursuer optimal %"),
                        ("search_nash_conv", "search: NashConv"), ("search_hold", "search: held %")],
    "exploitability": [("map", "map"), ("res", "res"), ("policies", "policies"),
                       ("evader_mean_gap", "evader mean gap"), ("evader_exploitable_share", "evader exploitable"),
                       ("pursuer_mean_gap", "pursuer mean gap"),
                       ("pursuer_exploitable_share", "pursuer exploitable"), ("nash_conv", "NashConv")],
}


def _relative(path: str, root: Path | None) -> str:
    if root is None:
        return path
    try:
        return str(Path(path).resolve().relative_to(Path(root).resolve()))
    except ValueError:
        return path


SUMMARY_COLUMNS = [("what", "headline"), ("ours", "ours"), ("thesis", "thesis")]


def _run_line(report: dict) -> str:
    """When, where and how long; a run served (partly) from the cache also gives the steps' own time."""
    steps = len(report.get("steps", {}))
    cached = report.get("cached_steps", 0)
    line = f"Run: `--{report['budget']}`, {report['date']}, {report['machine']}, {report['seconds']} s"
    if "step_seconds" not in report:
        return line + "."
    if cached:
        return line + (f" ({cached} of {steps} steps from the cache; the steps took "
                       f"{report['step_seconds']} s when they ran).")
    return line + f" ({report['step_seconds']} s of step time)."


def render_markdown(report: dict, root: Path | None = None) -> str:
    """The report as Markdown; figure links relative to ``root`` (the report's folder)."""
    lines = [f"# {report['title']}", "", _run_line(report), "", f"Budget: {report['budget_note']}", "",
             "## Summary", ""]
    lines += _table(report.get("summary", []), SUMMARY_COLUMNS)
    lines += ["Terms:", ""] + [f"- **{term}**: {text}" for term, text in LEGEND] + [""]
    for key, title in SECTION_TITLES.items():
        lines += [f"## {title}", ""]
        if key in SECTION_NOTES:
            lines += [SECTION_NOTES[key], ""]
        rows = report["sections"].get(key, [])
        if key in SECTION_COLUMNS:
            lines += _table(rows, SECTION_COLUMNS[key])
        else:
            lines += [f"```json\n{json.dumps(rows, indent=1)[:4000]}\n```", ""] if rows else ["(not run)", ""]
        for r in rows:
            for fig in (r.get("figures") or {}).values():
                lines.append(f"![{Path(fig).stem}]({_relative(fig, root)})")
            if r.get("curves_png"):
                lines.append(f"![curves]({_relative(r['curves_png'], root)})")
        lines.append("")
    lines += ["## Steps", ""] + [f"- `{k}`: {v}" for k, v in report["steps"].items()]
    return "\n".join(lines) + "\n"


def _html_table(rows: list[dict], cols: list[tuple[str, str]]) -> str:
    import html

    out = ["<table><tr>" + "".join(f"<th>{html.escape(t)}</th>" for _, t in cols) + "</tr>"]
    for r in rows:
        cells = []
        for k, _ in cols:
            text = _cell(r.get(k))
            cls = {"better": "better", "worse": "worse", "exact match": "exact"}.get(text, "")
            cells.append(f"<td class='{cls}'>{html.escape(text)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    return "\n".join(out + ["</table>"])


def render_html(report: dict) -> str:
    """A self-contained HTML page (PNG figures embedded as data URIs)."""
    import html

    def img(path: str) -> str:
        p = Path(path)
        if not p.exists():
            return ""
        data = base64.b64encode(p.read_bytes()).decode()
        return f'<img alt="{html.escape(p.stem)}" src="data:image/png;base64,{data}" style="max-width:480px">'

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>pe-game reproduction</title>",
             "<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}.better{color:#070}.worse{color:#a00}"
             ".exact{color:#007}</style></head><body>",
             f"<h1>{html.escape(report['title'])}</h1>",
             f"<p>{html.escape(_run_line(report))}</p><p>Budget: {html.escape(report['budget_note'])}</p>",
             "<h2>Summary</h2>", _html_table(report.get("summary", []), SUMMARY_COLUMNS),
             "<p>Terms:</p><ul>" + "".join(f"<li><b>{html.escape(t)}</b>: {html.escape(d)}</li>" for t, d in LEGEND)
             + "</ul>"]
    for key, title in SECTION_TITLES.items():
        parts.append(f"<h2>{html.escape(title)}</h2>")
        if key in SECTION_NOTES:
            parts.append(f"<p>{html.escape(SECTION_NOTES[key])}</p>")
        rows = report["sections"].get(key, [])
        if not rows:
            parts.append("<p>(not run)</p>")
            continue
        if key in SECTION_COLUMNS:
            parts.append(_html_table(rows, SECTION_COLUMNS[key]))
        else:
            parts.append(f"<pre>{html.escape(json.dumps(rows, indent=1)[:4000])}</pre>")
        for r in rows:
            for fig in (r.get("figures") or {}).values():
                parts.append(img(fig))
            if r.get("curves_png"):
                parts.append(img(r["curves_png"]))
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


#: The report's folder inside a reproduce run folder.
REPORT_FOLDER = "report"


def _figure_rows(report: dict):
    for rows in report["sections"].values():
        for r in rows:
            if isinstance(r, dict):
                yield r


def _copy_figures(report: dict, steps: Path, dest: Path) -> tuple[dict, dict]:
    """Every figure the report shows copied into ``dest`` (named after its step folder); two copies
    of the report: one pointing at the copies (to embed them), one at ``figures/NAME`` (to keep)."""
    import copy
    import shutil

    here, kept = copy.deepcopy(report), copy.deepcopy(report)
    dest.mkdir(parents=True, exist_ok=True)
    names: dict[str, str] = {}

    def place(path: str) -> str:
        if path not in names:
            try:
                name = "-".join(Path(path).resolve().relative_to(steps.resolve()).parts)
            except ValueError:
                name = Path(path).name
            while name in names.values():
                name = "x-" + name
            shutil.copyfile(path, dest / name)
            names[path] = name
        return names[path]

    for mine, theirs in zip(_figure_rows(here), _figure_rows(kept), strict=True):
        for key, fig in (mine.get("figures") or {}).items():
            mine["figures"][key] = str(dest / place(fig))
            theirs["figures"][key] = f"figures/{place(fig)}"
        if mine.get("curves_png"):
            theirs["curves_png"] = f"figures/{place(mine['curves_png'])}"
            mine["curves_png"] = str(dest / place(mine["curves_png"]))
    return here, kept


def write_report_folder(report: dict, run_folder: Path) -> tuple[dict, Path]:
    """``RUN/report/``: ``report.json``, ``report.md``, ``report.html`` and ``figures/`` (copies of
    every figure shown), written whole and then renamed into place, so a killed re-run never mixes
    an old report with new figures. Returns the report as kept (figure paths relative to the folder)
    and the folder."""
    from pe_game.atomic import atomic_folder, write_json_atomic, write_text_atomic

    folder = run_folder / REPORT_FOLDER
    with atomic_folder(folder) as stage:
        here, kept = _copy_figures(report, run_folder / "steps", stage / "figures")
        write_json_atomic(stage / "report.json", kept)
        write_text_atomic(stage / "report.md", render_markdown(kept))
        write_text_atomic(stage / "report.html", render_html(here))
    return kept, folder
