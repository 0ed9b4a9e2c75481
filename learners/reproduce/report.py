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


def selfplay_rows(results: dict) -> list[dict]:
    """Exploitability at the start (the SMPs) and at the end of each self-play run."""
    rows = []
    for r in _of(results, "selfplay/"):
        row = {"map": r["map"], "iterations": r["iterations"], "seconds": r["seconds"]}
        for when in ("start", "final"):
            for k, v in r[when].items():
                row[f"{when} {k}"] = rounded(v, 4) if isinstance(v, float) else v
        row["curves_png"] = r.get("curve_png")
        rows.append(row)
    return rows


def build_report(budget: Budget, results: dict, status: dict, seconds: float) -> dict:
    """The report of one run: its budget and machine, each step's status, and every section's rows."""
    rl, rl_seeds = rl_sections(results)
    sections = {"datasets_and_E": solve_rows(results), "smp": smp_rows(results),
                "scenarios": scenario_rows(results), "exploitability": exploit_rows(results),
                "rl": rl, "rl_seeds": rl_seeds, "selfplay": selfplay_rows(results)}
    return {
        "title": "pe-game reproduction of the thesis 'Game based deep reinforcement learning for target tracking'",
        "budget": budget.name,
        "budget_note": budget.note,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()}, {environment_info().get('cpus')} CPUs, {platform.platform()}",
        "seconds": rounded(seconds, 1),
        "steps": status,
        "sections": sections,
    }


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
    "selfplay": "Min-max self-play (beyond the thesis)",
}
#: A paragraph under a section's title: what its less obvious columns mean.
SECTION_NOTES = {
    "scenarios": "Ground truth is `E` of the cells each start was drawn from (thesis 4.3). For the "
                 "generalization scenario on maps with few free cells, *exact-DMP pair Y+Z* is how often "
                 "optimal play from the perturbed starts itself disagrees with that reference, and "
                 "*Y+Z vs exact value* scores the same games against the exact escape length of the "
                 "continuous game from each perturbed start (`pe_game.offset_game`, beyond the thesis).",
}
SECTION_COLUMNS = {
    "datasets_and_E": [("map", "map"), ("res", "res"), ("free_cells", "free cells"), ("evader_set", "evader set"),
                       ("thesis_evader_set", "thesis"), ("evader_label", ""), ("pursuer_set", "pursuer set"),
                       ("thesis_pursuer_set", "thesis"), ("pursuer_label", ""), ("E_seconds", "E time (s)"),
                       ("thesis_E_seconds", "thesis (s)"), ("speedup", "speed-up"), ("E_label", "")],
    "smp": [("map", "map"), ("res", "res"), ("agent", "agent"), ("fit", "fit"), ("optimizer", "optimizer"),
            ("epochs", "epochs"),
            ("seconds", "time (s)"), ("thesis_seconds", "thesis (s)"), ("time_label", ""),
            ("train_acc", "train acc %"), ("val_acc", "val acc %"), ("thesis_val_acc", "thesis val %"),
            ("val_label", "")],
    "scenarios": [("map", "map"), ("res", "res"), ("policies", "policies"), ("scenario", "scenario"),
                  ("games", "games"), ("X", "X"), ("Y", "Y"), ("Z", "Z"), ("W", "W"), ("thesis", "thesis X/Y/Z/W"),
                  ("off_diagonal", "Y+Z"), ("thesis_off_diagonal", "thesis Y+Z"), ("label", ""),
                  ("half_target", "<= half thesis"), ("optimal_pair_off_diagonal", "exact-DMP pair Y+Z"),
                  ("exact_off_diagonal", "Y+Z vs exact value"), ("half_target_exact", "<= half (exact value)")],
    "rl": [("map", "map"), ("algo", "algorithm"), ("episodes", "episodes"), ("train_s", "train (s)"),
           ("thesis_hours", "thesis (h)"), ("time_label", ""), ("mean", "mean time in view"),
           ("thesis_mean", "thesis"), ("mean_label", ""), ("SMP", "SMP"), ("DMP", "DMP"),
           ("ceiling", "exact ceiling"), ("cap", "cap")],
    "rl_seeds": [("map", "map"), ("algo", "algorithm"), ("seeds", "seeds"), ("per_seed", "per seed"),
                 ("mean", "mean"), ("sd", "sd"), ("min", "min"), ("max", "max"), ("train_s_mean", "train (s)"),
                 ("thesis_mean", "thesis"), ("thesis_vs_seeds", "thesis vs our seeds")],
    "selfplay": [("map", "map"), ("iterations", "iterations"), ("seconds", "time (s)"),
                 ("start evader_mean_gap", "SMP evader gap"), ("final evader_mean_gap", "self-play evader gap"),
                 ("start pursuer_mean_gap", "SMP pursuer gap"), ("final pursuer_mean_gap", "self-play pursuer gap"),
                 ("start nash_conv", "SMP NashConv"), ("final nash_conv", "self-play NashConv")],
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


def render_markdown(report: dict, root: Path | None = None) -> str:
    """The report as Markdown; figure links relative to ``root`` (the report's folder)."""
    lines = [f"# {report['title']}", "",
             f"Run: `--{report['budget']}`, {report['date']}, {report['machine']}, {report['seconds']} s.", "",
             f"Budget: {report['budget_note']}", "",
             "Labels compare each number with the thesis: *exact match*, *better* or *worse* "
             "(times: lower is better; off-diagonal Y+Z: lower is better).", ""]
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
             f"<p>Run <code>--{report['budget']}</code>, {report['date']}, {html.escape(report['machine'])}, "
             f"{report['seconds']} s.</p><p>Budget: {html.escape(report['budget_note'])}</p>"]
    for key, title in SECTION_TITLES.items():
        parts.append(f"<h2>{html.escape(title)}</h2>")
        if key in SECTION_NOTES:
            parts.append(f"<p>{html.escape(SECTION_NOTES[key])}</p>")
        rows = report["sections"].get(key, [])
        if not rows:
            parts.append("<p>(not run)</p>")
            continue
        if key in SECTION_COLUMNS:
            cols = SECTION_COLUMNS[key]
            parts.append("<table><tr>" + "".join(f"<th>{html.escape(t)}</th>" for _, t in cols) + "</tr>")
            for r in rows:
                cells = []
                for k, _ in cols:
                    text = _cell(r.get(k))
                    cls = {"better": "better", "worse": "worse", "exact match": "exact"}.get(text, "")
                    cells.append(f"<td class='{cls}'>{html.escape(text)}</td>")
                parts.append("<tr>" + "".join(cells) + "</tr>")
            parts.append("</table>")
        else:
            parts.append(f"<pre>{html.escape(json.dumps(rows, indent=1)[:4000])}</pre>")
        for r in rows:
            for fig in (r.get("figures") or {}).values():
                parts.append(img(fig))
            if r.get("curves_png"):
                parts.append(img(r["curves_png"]))
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
