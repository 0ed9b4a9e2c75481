"""``pe-game reproduce`` on the command line: bad arguments fail in one line before any step runs."""

from __future__ import annotations

import pytest

import learners.reproduce.plan
from pe_game.cli import main


@pytest.mark.parametrize(("argv", "message"), [
    (["--maps", "env9"], "--maps 'env9': 'env9' is not in the --quick plan (maps: env1)"),
    (["--full", "--maps", "env1,env5"], "'env5' is not in the --full plan (maps: env1, env2, env3, env4)"),
    (["--jobs", "0"], "--jobs 0: must be >= 1"),
    (["--force", "smpx"], "--force 'smpx': no step of the --quick plan is named so or lies under it "
                          "(step prefixes: solve, smp, smp-all, smp-offsets, generalist, scenarios, scenarios-all, "
                          "scenarios-offsets, exploit, rl, distill, minimax, league;"),
    (["--force", "smp", "--force", "rl/env3"], "--force 'rl/env3': no step of the --quick plan"),
    (["--full", "--maps", "env1", "--force", "smp/env2"], "--force 'smp/env2': no step of the --full plan"),
])
def test_bad_arguments_fail_in_one_line(tmp_path, capsys, monkeypatch, argv, message):
    ran = []
    monkeypatch.setattr(learners.reproduce.plan, "reproduce", lambda *a, **k: ran.append(a))
    assert main(["reproduce", *argv, "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not ran and not (tmp_path / "rep").exists()  # nothing ran


def test_help_lists_the_six_flags(capsys):
    with pytest.raises(SystemExit):
        main(["reproduce", "--help"])
    out = capsys.readouterr().out
    for flag in ("--quick", "--full", "--maps", "--out", "--jobs", "--force"):
        assert flag in out


def test_arguments_reach_the_pipeline(tmp_path, monkeypatch):
    ran = []
    monkeypatch.setattr(learners.reproduce.plan, "reproduce", lambda *a, **k: ran.append(a))
    out = tmp_path / "rep"
    assert main(["reproduce", "--full", "--maps", "env3,env1", "--jobs", "2", "--force", "smp",
                 "--force", "rl/env1", "--out", str(out)]) == 0
    (budget, path, maps, force, jobs), = ran
    assert (budget.name, path, maps, force, jobs) == ("full", out, ["env3", "env1"], ("smp", "rl/env1"), 2)


def test_force_accepts_whole_step_names_and_prefixes(tmp_path, monkeypatch):
    ran = []
    monkeypatch.setattr(learners.reproduce.plan, "reproduce", lambda *a, **k: ran.append(a))
    forces = ["solve", "smp/", "scenarios-offsets/env1", "rl/env1/irmp", "distill/env1", "exploit/env1/res1"]
    argv = [x for f in forces for x in ("--force", f)]
    assert main(["reproduce", *argv, "--out", str(tmp_path / "rep")]) == 0
    assert ran[0][3] == tuple(forces)
