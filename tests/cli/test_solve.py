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


def test_solve_slip_figures_and_q0_is_the_deterministic_game(capsys, tmp_path):
    assert main(["solve", "env1", "--slip", "0.1", "--horizon", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    slip = out["slip_game"]
    assert slip["slip"] == 0.1 and slip["horizon"] == 30 and slip["hold_method"] == "certificate"
    assert 0 < slip["mean_value_visible"] < 30 and out["visible_states"] == 1209
    path = tmp_path / "V.npz"
    assert main(["solve", "env1", "--slip", "0", "--export", str(path)]) == 0
    text = capsys.readouterr().out
    assert "expected escape" not in text  # slip 0 is the deterministic game: no slip figures
    assert main(["solve", "env1", "--slip", "0.25", "--export", str(path)]) == 0
    text = capsys.readouterr().out
    assert "slip game          q = 0.25, horizon H = 100" in text and "never escape" in text
    with np.load(path, allow_pickle=False) as data:
        assert data["value"].shape == (45, 45) and data["never_escape"].dtype == np.float64


def test_solve_two_pursuers_summary_and_added_region(capsys):
    assert main(["solve", "env1", "--pursuers", "2", "--json"]) == 0
    two = json.loads(capsys.readouterr().out)["two_pursuers"]
    assert two["states"] == 45**3 and two["pursuers"] == 2
    region = two["added_region"]
    assert region["single_superset_ok"] and region["added_states"] > 0
    assert main(["solve", "env1", "--pursuers", "2"]) == 0
    assert "added region" in capsys.readouterr().out


def test_solve_variants_bad_input_is_one_line(capsys, tmp_path):
    cases = [
        (["--slip", "1"], "key '--slip' = 1.0: a slip is a probability in [0, 1)"),
        (["--slip", "-0.5"], "key '--slip' = -0.5"),
        (["--pursuers", "3"], "key '--pursuers' = 3: the exact solver handles at most 2 pursuers"),
        (["--pursuers", "0"], "key '--pursuers' = 0: the number of pursuers is an integer >= 1"),
        (["--horizon", "5"], "key '--horizon' = 5: only with a slip"),
        (["--slip", "0.1", "--pursuers", "2"], "a slip is supported with one pursuer only"),
    ]
    for argv, message in cases:
        assert main(["solve", "env1", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (argv, err)
    m3 = tmp_path / "m3.toml"
    m3.write_text('name = "m"\nheight = 3\nwidth = 4\nobstacles = []\n[rules]\npursuers = 3\n')
    assert main(["solve", str(m3)]) == 2
    assert "key 'rules.pursuers' = 3: the exact solver" in capsys.readouterr().err
