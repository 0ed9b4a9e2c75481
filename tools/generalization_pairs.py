"""Generalization-scenario Y+Z for every pairing of evader and pursuer policies on one (map, res).

The thesis' generalization scenario (4.3, scenario 4) scores a pair by how often its outcome from a
perturbed start disagrees with ``E`` of the cell the start was drawn from. This table shows which
part of that disagreement comes from the game itself (the exact pair, optimal off the centres) and
which from each learned player, using the checkpoints of a ``pe-game reproduce --full`` run:

    python tools/generalization_pairs.py env3 1 [runs/reproduce-full]

Rows: evaders (cell DMP, exact DMP, thesis SMP, deployment SMP); columns: pursuers (cell DMP, exact
DMP, offset-trained SMP). Each cell is ``Y / Z = Y+Z`` over the scenario's games. Policies whose
checkpoint is missing from the run are left out. Progress (one line per pairing) goes to stderr;
bad arguments fail in one line.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.scenario import load_scenario
from pe_game.resources import scenarios_dir


def checkpoint(run: Path, step: str, map: str, res: int, agent: str) -> Path | None:
    """The checkpoint that reproduce step ``{step}/{map}/res{res}/{agent}`` recorded, if it ran."""
    result = run / "steps" / step / map / f"res{res}" / agent / "result.json"
    if not result.exists():
        return None
    return Path(json.loads(result.read_text())["result"]["checkpoint"])


def policies(run: Path, map: str, res: int, agent: str) -> dict[str, dict]:
    out = {"cell DMP": {"kind": "dmp"}, "exact DMP": {"kind": "dmp", "offsets": "exact"}}
    steps = {
        "evader": (("thesis SMP", "smp"), ("deployment SMP", "smp-all")),
        "pursuer": (("offset-trained SMP", "smp-offsets"),),
    }[agent]
    for name, step in steps:
        path = checkpoint(run, step, map, res, agent)
        if path is not None and path.exists():
            out[name] = {"kind": "smp", "checkpoint": str(path.resolve())}
    return out


def main(argv: list[str]) -> int:
    if len(argv) not in (2, 3):
        print(__doc__)
        return 2
    map, res = argv[0], argv[1]
    if not res.isdigit() or int(res) < 1:
        print(f"generalization_pairs: resolution {res!r}: must be a positive integer", file=sys.stderr)
        return 2
    res = int(res)
    run = Path(argv[2]) if len(argv) == 3 else Path("runs/reproduce-full")
    path = scenarios_dir() / map / f"res{res}" / "generalization.toml"
    if not path.exists():
        print(f"generalization_pairs: {path}: no generalization scenario for {map} at res {res}", file=sys.stderr)
        return 2
    if len(argv) == 3 and not run.is_dir():
        print(f"generalization_pairs: {run}: no such reproduce folder", file=sys.stderr)
        return 2
    base = load_scenario(path)
    pursuers = policies(run, map, res, "pursuer")
    evaders = policies(run, map, res, "evader")
    lines, games, done = [], None, 0
    for e_name, e_spec in evaders.items():
        cells = []
        for p_name, p_spec in pursuers.items():
            overrides = {f"evader.{k}": v for k, v in e_spec.items()}
            overrides |= {f"pursuer.{k}": v for k, v in p_spec.items()}
            done += 1
            print(f"[{done}/{len(evaders) * len(pursuers)}] {e_name} vs {p_name}", file=sys.stderr, flush=True)
            result = run_scenario(load_scenario(path, overrides))
            games, c = result.games, result.confusion()
            cells.append(f"{c['Y']} / {c['Z']} = {c['Y'] + c['Z']}")
        lines.append(f"| {e_name} | " + " | ".join(cells) + " |")
    print(f"{map} res {res}, generalization ({games} games); Y / Z = Y+Z")
    thesis = base.thesis.get("confusion")
    if thesis:
        off = thesis[1] + thesis[2]
        print(f"thesis SMPs: {thesis[1]} / {thesis[2]} = {off}; half: {off / 2}")
    print()
    print("| evader \\ pursuer | " + " | ".join(pursuers) + " |")
    print("|---|" + "---|" * len(pursuers))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except (ValueError, OSError) as exc:  # a bad checkpoint or scenario: one line, no traceback
        sys.exit(f"generalization_pairs: {exc}")
