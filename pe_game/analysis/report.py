"""Scenario reports (JSON, Markdown) and the environment facts every report carries for provenance."""

from __future__ import annotations

import os
import platform
from pathlib import Path

import numpy as np

from pe_game.atomic import atomic_folder, write_json_atomic, write_text_atomic


def environment_info(deterministic: bool = False) -> dict:
    """Versions (and, unless ``deterministic``, machine facts) for a report's provenance block."""
    info = {"python": platform.python_version(), "numpy": np.__version__}
    if not deterministic:
        info.update({"machine": platform.machine(), "cpus": os.cpu_count()})
    try:
        from importlib.metadata import version

        info["pe_game"] = version("pe-game")
    except Exception:
        pass
    return info


# -- scenario reports --------------------------------------------------------------------------


def scenario_summary(result) -> dict:
    """The JSON-able numbers of one scenario run (deterministic: no timings, no dates)."""
    scn = result.scenario
    conf = result.confusion()
    diffs = result.differences()
    values, counts = np.unique(diffs, return_counts=True) if len(diffs) else (np.array([]), np.array([]))
    out = {
        "scenario": scn.name,
        "description": scn.description,
        "definition": scn.describe(),
        "evader": result.evader_name,
        "pursuer": result.pursuer_name,
        "games": result.games,
        "horizon": scn.horizon,
        "seed": scn.seed,
        "confusion": conf,
        "off_diagonal": conf["Y"] + conf["Z"],
        "agreement": round((conf["X"] + conf["W"]) / max(1, result.games), 6),
        "mean_escape": round(float(result.capped_escape().mean()), 6),
        "mean_escape_dmp": round(float(result.capped_truth().mean()), 6),
        "escaped": int((result.escape >= 0).sum()),
        "difference_histogram": {str(int(v)): int(c) for v, c in zip(values, counts, strict=True)},
        "mean_difference": round(float(diffs.mean()), 6) if len(diffs) else None,
        "illegal_moves": {"evader": int(result.illegal[:, 0].sum()), "pursuer": int(result.illegal[:, 1].sum())},
        "per_game": {
            "initial": [[round(float(v), 9) for v in row] for row in result.initial],
            "truth_E": result.truth.tolist(),
            "escape": result.escape.tolist(),
        },
        "versions": environment_info(deterministic=True),
    }
    thesis = scn.thesis.get("confusion")
    if thesis:
        x, y, z, w = thesis
        out["thesis"] = {"confusion": {"X": x, "Y": y, "Z": z, "W": w}, "off_diagonal": y + z}
    exact = result.confusion_exact()
    if exact is not None:
        out["exact_truth"] = {
            "confusion": exact,
            "off_diagonal": exact["Y"] + exact["Z"],
            # starts whose exact value disagrees with their origin cell's E on escape / no escape
            "reference_disagreements": int(((result.exact_truth >= 0) != (result.truth >= 0)).sum()),
        }
        out["per_game"]["exact_E"] = result.exact_truth.tolist()
    if getattr(result, "variant", None):  # a game variant's figures (slip, two pursuers)
        out["variant"] = result.variant
    return out


def write_scenario_report(result, out_dir: str | Path, plots: bool = True) -> dict:
    """``report.json``, ``report.md`` and (with ``plots``) PNG plots of one scenario: the folder
    ``out_dir`` is written whole and then renamed into place (:func:`pe_game.atomic.atomic_folder`)."""
    summary = scenario_summary(result)
    with atomic_folder(out_dir) as stage:
        if plots:
            _scenario_plots(result, summary, stage)
        if result.trajectory is not None:
            from pe_game.cache import atomic_savez

            atomic_savez(stage / "trajectories.npz", trajectory=result.trajectory, initial=result.initial)
        write_json_atomic(stage / "report.json", summary)
        write_text_atomic(stage / "report.md", scenario_markdown(summary, result.seconds))
    return summary


def _scenario_plots(result, summary: dict, out_dir: Path) -> None:
    from pe_game.analysis import plots

    scn = result.scenario
    title = f"{scn.name}: {result.evader_name} vs {result.pursuer_name} ({result.games} games)"
    plots.confusion_plot(out_dir / "confusion.png", summary["confusion"], title, scn.thesis.get("confusion"))
    plots.difference_histogram(out_dir / "difference.png", result.differences(), result.games, title)
    plots.escape_histograms(out_dir / "escape.png", {"policies": result.capped_escape(), "DMPs (E)": result.capped_truth()},
                            scn.horizon, title)


def scenario_markdown(s: dict, seconds: float | None = None) -> str:
    c = s["confusion"]
    lines = [
        f"# {s['scenario']}",
        "",
        s["description"] or "",
        "",
        f"- map `{s['definition']['map']}` res {s['definition']['res']}, rule `{s['definition']['rule']}`",
        f"- evader **{s['evader']}** vs pursuer **{s['pursuer']}**, {s['games']} games, horizon {s['horizon']}, seed {s['seed']}",
        f"- initial states: `{s['definition']['initial']}`",
        "",
        "## Confusion matrix (thesis Table 4.6)",
        "",
        "| | policies escape | policies don't |",
        "|---|---|---|",
        f"| DMPs escape | X = {c['X']} | Y = {c['Y']} |",
        f"| DMPs don't | Z = {c['Z']} | W = {c['W']} |",
        "",
    ]
    if "thesis" in s:
        t = s["thesis"]["confusion"]
        lines += [f"Thesis: X = {t['X']}, Y = {t['Y']}, Z = {t['Z']}, W = {t['W']} "
                  f"(off-diagonal {s['thesis']['off_diagonal']}; ours {s['off_diagonal']}).", ""]
    if "exact_truth" in s:
        e = s["exact_truth"]["confusion"]
        lines += [
            "## Against the exact value of each start (beyond the thesis)",
            "",
            "The same games, with the exact DMP-vs-DMP escape length of the continuous game from each "
            "actual start as the reference, in place of `E` of the cell it was drawn from. "
            f"The two references disagree on {s['exact_truth']['reference_disagreements']} of "
            f"{s['games']} starts.",
            "",
            "| | policies escape | policies don't |",
            "|---|---|---|",
            f"| exact DMPs escape | X = {e['X']} | Y = {e['Y']} |",
            f"| exact DMPs don't | Z = {e['Z']} | W = {e['W']} |",
            "",
            f"Off-diagonal {s['exact_truth']['off_diagonal']} (against the cells: {s['off_diagonal']}).",
            "",
        ]
    if "variant" in s:
        lines += ["## Game variant", "", s["variant"]["text"] + ".", ""]
    lines += [
        f"Mean escape length {s['mean_escape']:.3f} (DMPs {s['mean_escape_dmp']:.3f}); no escape counts as the horizon.",
        f"Illegal moves: evader {s['illegal_moves']['evader']}, pursuer {s['illegal_moves']['pursuer']}.",
        "",
        "![confusion](confusion.png)",
        "",
        "![difference](difference.png)",
        "",
        "![escape](escape.png)",
        "",
    ]
    if seconds is not None:
        lines.append(f"Played in {seconds:.3f} s.")
    return "\n".join(lines) + "\n"


def comparison_markdown(summaries: list[dict]) -> str:
    """Several scenarios in one table (e.g. the four thesis scenarios, Tables 4.7-4.10)."""
    lines = [
        "# Scenario comparison",
        "",
        "| scenario | evader | pursuer | games | X | Y | Z | W | Y+Z | thesis X/Y/Z/W | thesis Y+Z | mean escape | DMP mean |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        c = s["confusion"]
        t = s.get("thesis", {}).get("confusion")
        tt = f"{t['X']}/{t['Y']}/{t['Z']}/{t['W']}" if t else ""
        to = s["thesis"]["off_diagonal"] if t else ""
        lines.append(
            f"| {s['scenario']} | {s['evader']} | {s['pursuer']} | {s['games']} | {c['X']} | {c['Y']} | {c['Z']} | {c['W']} "
            f"| {s['off_diagonal']} | {tt} | {to} | {s['mean_escape']:.2f} | {s['mean_escape_dmp']:.2f} |"
        )
    return "\n".join(lines) + "\n"
