"""The analysis scripts under tools/ (run on a reproduce folder without checkpoints: DMP rows only)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

TOOLS = Path(__file__).resolve().parents[2] / "tools"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generalization_pairs_dmp_rows(tmp_path, capsys):
    tool = _load("generalization_pairs")
    assert tool.main(["env1", "1", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "(292 games)" in out and "thesis SMPs: 8 / 78 = 86; half: 43.0" in out
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in out.splitlines() if line.startswith("| ") and "DMP |" in line[:14]}
    # optimal play from the perturbed starts disagrees with the cell reference in 57 games, all Z
    assert rows["exact DMP"][1] == "0 / 57 = 57"
    assert rows["cell DMP"][0] == "0 / 119 = 119"
    assert set(rows) == {"cell DMP", "exact DMP"}  # no checkpoints in tmp_path: no SMP rows
    assert tool.main(["env1"]) == 2
