"""Write the built-in scenario files under scenarios/ (run from the repository root).

For every thesis (map, resolution) of Table 4.4: the four evaluation scenarios of thesis 4.3
(evader, pursuer, simultaneous, generalization) with the SMP checkpoints where
``pe-game train smp`` puts them, and a DMP-vs-DMP baseline. The thesis confusion matrices
(Tables 4.7-4.10, C.2) are transcribed into the files that have one.

    python tools/make_scenarios.py

The (map, resolution) list comes from :mod:`pe_game.thesis`; each folder written is printed.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pe_game import thesis

THESIS_CONFUSION = {
    ("env1", 1): {"evader": [118, 22, 0, 152], "pursuer": [140, 0, 136, 16], "simultaneous": [138, 2, 118, 34],
                  "generalization": [132, 8, 78, 74]},
    ("env1", 2): {"evader": [252, 0, 0, 125], "pursuer": [252, 0, 97, 28], "simultaneous": [252, 0, 61, 64],
                  "generalization": [245, 7, 43, 82]},
    ("env2", 1): {"evader": [233, 18, 0, 102], "pursuer": [251, 0, 99, 3], "simultaneous": [241, 10, 63, 39],
                  "generalization": [233, 18, 54, 48]},
    ("env3", 1): {"evader": [293, 6, 0, 80], "pursuer": [299, 0, 69, 11], "simultaneous": [296, 3, 53, 27],
                  "generalization": [287, 12, 43, 37]},
    ("env4", 1): {"evader": [177, 4, 0, 168], "pursuer": [181, 0, 148, 20], "simultaneous": [180, 1, 130, 38],
                  "generalization": [179, 2, 124, 44]},
}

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
        return f'[{agent}]\nkind = "smp"\ncheckpoint = "../../../runs/smp/{name}/res{res}/{agent}.safetensors"\n'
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
    thesis = THESIS_CONFUSION.get((name, res), {}).get(kind)
    if thesis:
        lines += ["", "[thesis]", f"confusion = {thesis}   # X, Y, Z, W"]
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
