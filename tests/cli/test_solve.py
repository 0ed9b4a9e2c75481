"""End to end: the solve command's JSON, export and summary."""

from __future__ import annotations

import json

import numpy as np

from pe_game.cli import main


def test_solve_json(capsys):
    assert main(["solve", "env1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["map"] == "env1" and out["res"] == 1 and out["rule"] == "thesis"
    assert out["pursuer_stay"] is True
    assert (out["free_cells"], out["visible_states"], out["pursuer_states"]) == (45, 1209, 1425)
    assert out["infinite_states"] == 643 and out["max_finite"] == 9


def test_solve_no_stay_env3(capsys):
    assert main(["solve", "env3", "--no-pursuer-stay", "--json", "--no-cache"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["infinite_states"] == 5608 and out["pursuer_stay"] is False
    assert out["from_cache"] is False and out["solve_seconds"] > 0


def test_export_npz(tmp_path, capsys):
    path = tmp_path / "E.npz"
    assert main(["solve", "env1", "--res", "2", "--export", str(path)]) == 0
    capsys.readouterr()
    with np.load(path, allow_pickle=False) as data:
        E, cells = data["E"], data["cells"]
    assert E.dtype == np.int32 and E.shape == (180, 180) and cells.shape == (180, 2)
    assert (E == -1).sum() == 6572 and E.max() == 20
    order = cells[:, 0] * 20 + cells[:, 1]
    assert np.all(np.diff(order) > 0)


def test_export_bad_path(tmp_path, capsys):
    assert main(["solve", "env1", "--export", str(tmp_path / "nowhere" / "E.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_human_summary(capsys):
    assert main(["solve", "env4"]) == 0
    out = capsys.readouterr().out
    assert "visible states" in out and "3,692" in out and "#" in out


def test_bench_solver_quick(capsys):
    assert main(["bench", "solver", "--quick", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {(r["map"], r["res"]): r for r in result["rows"]}
    assert rows[("env1", 2)]["literal_s"] > rows[("env1", 2)]["solve_s"]
    assert rows[("env1", 1)]["thesis_s"] == 0.17


def test_a_closed_pipe_is_not_an_error():
    """``pe-game maps --json | head -c 1``: the reader leaves early; exit 0, nothing on stderr."""
    import subprocess
    import sys

    code = "import sys; from pe_game.cli import main; sys.exit(main(['maps', '--json']))"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.read(1)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0 and "Error" not in err and "error" not in err, err
