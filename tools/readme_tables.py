"""Print the README's results tables from a ``pe-game reproduce`` report.

    python tools/readme_tables.py runs/reproduce-full/report/report.json

Only formats what the report holds (no number is typed by hand), with the report's rounding
rule (:func:`learners.reproduce.report.fixed`). A missing or malformed report fails in one line.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict

from learners.reproduce.report import fixed

SECTIONS = ("datasets_and_E", "smp", "scenarios", "rl", "two_sided")


def fmt(v, digits=2) -> str:
    return fixed(v, digits) if isinstance(v, float) else ("" if v is None else str(v))


def load(path: str) -> dict:
    """The report at ``path``; a ``ValueError`` naming the file and what is wrong otherwise."""
    try:
        with open(path) as fh:
            rep = json.load(fh)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such report (run pe-game reproduce first)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable JSON report ({exc})") from None
    missing = [k for k in ("budget", "date", "machine", "seconds") if k not in rep]
    missing += [f"sections.{k}" for k in SECTIONS if k not in rep.get("sections", {})]
    if missing:
        raise ValueError(f"{path}: not a pe-game reproduce report (missing {', '.join(missing)})")
    return rep


def main(path: str) -> None:
    rep = load(path)
    sec = rep["sections"]
    print(f"Run: `pe-game reproduce --{rep['budget']} --jobs 2`, {rep['date']}, {rep['machine']}, "
          f"{fixed(rep['seconds'] / 60, 0)} min end to end.\n")

    print("E table (visibility + solve, seconds) and data-set sizes:\n")
    print("| map, res | free cells | evader / pursuer set | thesis | ours (s) | thesis (s) | speed-up |")
    print("|---|---|---|---|---|---|---|")
    for r in sec["datasets_and_E"]:
        same = "equal" if r["evader_label"] == r["pursuer_label"] == "exact match" else "DIFFERENT"
        print(f"| {r['map']}, {r['res']} | {r['free_cells']} | {r['evader_set']} / {r['pursuer_set']} | {same} | "
              f"{fixed(r['E_seconds'], 3)} | {fmt(r['thesis_E_seconds'])} | {fmt(r['speedup'], 0)}x |")

    print("\nSMP training, thesis architecture (validation accuracy %, seconds per network on one core):\n")
    print("| map, res | evader val | thesis | pursuer val | thesis | time evader / pursuer (s) | thesis (s, GPU) |")
    print("|---|---|---|---|---|---|---|")
    smp = defaultdict(dict)
    for r in sec["smp"]:
        if r["fit"] == "80/20 (thesis)":
            smp[(r["map"], r["res"])][r["agent"]] = r
    for (m, res), a in smp.items():
        e, p = a["evader"], a["pursuer"]
        print(f"| {m}, {res} | {fixed(e['val_acc'])} | {fmt(e['thesis_val_acc'])} | {fixed(p['val_acc'])} | "
              f"{fmt(p['thesis_val_acc'])} | {fixed(e['seconds'], 0)} / {fixed(p['seconds'], 0)} | "
              f"{fmt(e['thesis_seconds'], 0)} / {fmt(p['thesis_seconds'], 0)} |")

    print("\nOff-diagonal Y+Z of the four thesis scenarios (evader / pursuer / simultaneous / generalization):\n")
    print("| map, res | thesis SMPs | deployment SMPs (fit all) | deployment evader + offset-trained pursuer "
          "| thesis | half the thesis | exact-DMP pair, generalization "
          "| generalization against the exact value: thesis SMPs / deployment / deployment + offset |")
    print("|---|---|---|---|---|---|---|---|")
    table = defaultdict(lambda: defaultdict(dict))
    for r in sec["scenarios"]:
        table[(r["map"], r["res"])][r["policies"]][r["scenario"]] = r
    order = ("evader", "pursuer", "simultaneous", "generalization")
    for (m, res), by in table.items():
        thesis_rows = by.get("thesis SMPs", {})
        deploy = by.get("deployment SMPs (fit all, cosine)", {})
        mixed = by.get("deployment evader + offset-trained pursuer", {})

        def line(rows):
            return " / ".join(fmt(rows[k]["off_diagonal"]) if k in rows else "" for k in order)

        thesis = " / ".join(fmt(thesis_rows[k]["thesis_off_diagonal"]) if k in thesis_rows else "" for k in order)
        half = " / ".join(
            fmt(thesis_rows[k]["thesis_off_diagonal"] / 2, 1)
            if k in thesis_rows and thesis_rows[k]["thesis_off_diagonal"] is not None else "" for k in order)
        opt = thesis_rows.get("generalization", {}).get("optimal_pair_off_diagonal")
        exact = [rows.get("generalization", {}).get("exact_off_diagonal") for rows in (thesis_rows, deploy, mixed)]
        exact_text = " / ".join(fmt(v) if v is not None else "" for v in exact) if any(
            v is not None for v in exact) else ""
        print(f"| {m}, {res} | {line(thesis_rows)} | {line(deploy) if deploy else ''} | "
              f"{line(mixed) if mixed else ''} | {thesis if thesis.strip(' /') else ''} | "
              f"{half if half.strip(' /') else ''} | {fmt(opt)} | {exact_text} |")

    print("\nPursuer RL, mean time in view on the thesis' evaluation states (continuous), training seed 0:\n")
    print("| map | algorithm | ours | thesis | train (s) | thesis (h) | SMP | DMP | exact ceiling |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in sec["rl"]:
        print(f"| {r['map']} | {r['algo']} | {fmt(r['mean'])} of {r['cap']} | {fmt(r['thesis_mean'])} | "
              f"{fixed(r['train_s'], 0)} | {fmt(r['thesis_hours'])} | {fmt(r['SMP'])} | {fmt(r['DMP'])} | {fmt(r['ceiling'])} |")

    if sec.get("rl_seeds"):
        print("\nThesis algorithms over training seeds (mean time in view, continuous evaluation states):\n")
        print("| map | algorithm | per seed | mean ± sd | thesis (one run) | thesis vs our seeds |")
        print("|---|---|---|---|---|---|")
        for r in sec["rl_seeds"]:
            print(f"| {r['map']} | {r['algo']} | {' / '.join(fmt(x) for x in r['per_seed'])} | "
                  f"{fmt(r['mean'])} ± {fmt(r['sd'])} | {fmt(r['thesis_mean'])} | {r['thesis_vs_seeds']} |")

    print("\nBoth players (exact NashConv, time steps; offsets: mean ± sd over the held-out offset games):\n")
    print("| trainer | map, res | train (s) | cell game: SMP -> trained | offsets: SMP -> trained | "
          "pursuer held: SMP -> trained | games held >= 99 %: SMP -> trained |")
    print("|---|---|---|---|---|---|---|")
    for r in sec["two_sided"]:
        print(f"| {r['trainer']} | {r['map']}, {r['res']} | {fixed(r['seconds'], 0)} | {fmt(r['smp_nash_conv'], 3)} -> "
              f"{fmt(r['nash_conv'], 3)} | {fmt(r['smp_offsets_nash_conv'])} ± {fmt(r['smp_offsets_sd'])} -> "
              f"{fmt(r['offsets_nash_conv'])} ± {fmt(r['offsets_sd'])} | {fmt(r['smp_held_share'], 3)} -> "
              f"{fmt(r['held_share'], 3)} | {fmt(r['smp_held_enough_share'])} -> {fmt(r['held_enough_share'])} |")


if __name__ == "__main__":
    try:
        main(sys.argv[1] if len(sys.argv) > 1 else "runs/reproduce-full/report/report.json")
    except (ValueError, KeyError) as exc:
        sys.exit(f"readme_tables: {exc.args[0] if isinstance(exc, ValueError) else f'report lacks key {exc}'}")
