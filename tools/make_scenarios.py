"""Write the built-in scenario files under scenarios/ (run from the repository root).

For every thesis (map, resolution) of Table 4.4: the four evaluation scenarios of thesis 4.3
(evader, pursuer, simultaneous, generalization) with the SMP checkpoints where
``pe-game train smp`` puts them, and a DMP-vs-DMP baseline. The thesis confusion matrices
(Tables 4.7-4.10, C.2) come from ``scenarios/thesis.toml`` into the files that have one.

    python tools/make_scenarios.py

The (map, resolution) list comes from :mod:`pe_game.thesis`; each folder written is printed.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pe_game import thesis

KINDS = {
    "evader": ("Thesis 4.3 scenario 1, evader evaluation: SMP evader vs DMP pursuer", "smp", "dmp", "visible-cells"),
    "pursuer": ("Thesis 4.3 scenario 2, pursuer evaluation: DMP evader vs SMP pursuer", "dmp", "smp", "visible-cells"),
    "simultaneous": ("Thesis 4.3 scenario 3, simultaneous evaluation: SMP evader vs SMP pursuer", "smp", "smp",
                     "visible-cells"),
    "generalization": ("Thesis 4.3 scenario 4, generalization: SMP vs SMP from initial states perturbed by "
                       "Gaussian noise (sd 1/(4r))", "smp", "smp", "perturbed"),
    "dmp": ("Baseline: DMP evader vs DMP pursuer (reproduces E exactly: Y = Z = 0)", "dmp", "dmp", "visible-cells"),
}


def policy_table(agent: str, kind: str, name: str, res: int) -> str:
    if kind == "smp":
        return f'[{agent}]\nkind = "smp"\ncheckpoint = "{{runs}}/smp/{name}/res{res}/{agent}.safetensors"\n'
    return f'[{agent}]\nkind = "{kind}"\n'


def scenario_text(name: str, res: int, kind: str) -> str:
    desc, ev, pu, mode = KINDS[kind]
    lines = [
        f"# {desc}.",
        "# Written by tools/make_scenarios.py; SMP checkpoints come from",
        f"#   pe-game train smp {name} --agent evader --res {res}   (and --agent pursuer)",
        f'name = "{name}-res{res}-{kind}"',
        f'description = "{desc}"',
        f'map = "{name}"',
        f"res = {res}",
        'rule = "thesis"',
        "pursuer_stay = true",
        'games = "thesis"          # eq. 4.1 sample size',
        "horizon = 200",
        "seed = 0",
        "",
        policy_table("evader", ev, name, res),
        policy_table("pursuer", pu, name, res),
        "[initial]",
        f'mode = "{mode}"',
        "replace = false",
    ]
    thesis_confusion = thesis.confusions().get((name, res), {}).get(kind)
    if thesis_confusion:
        lines += ["", "[thesis]", f"confusion = {thesis_confusion}   # X, Y, Z, W"]
    return "\n".join(lines) + "\n"


def main() -> int:
    root = Path("scenarios")
    if not (root / "thesis.toml").is_file():
        print(f"make_scenarios: {root.resolve()}: no thesis.toml here; run from the repository root", file=sys.stderr)
        return 2
    for name, res in thesis.dataset_sizes():  # every thesis (map, res), Table 4.4 / C.1
        folder = root / name / f"res{res}"
        folder.mkdir(parents=True, exist_ok=True)
        for kind in KINDS:
            (folder / f"{kind}.toml").write_text(scenario_text(name, res, kind))
        print(f"{folder}: {', '.join(KINDS)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
