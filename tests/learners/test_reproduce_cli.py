"""``pe-game reproduce`` on the command line: bad arguments fail in one line before any step runs."""

from __future__ import annotations

import pytest

from pe_game.cli import main


@pytest.mark.parametrize(("argv", "message"), [
    (["--maps", "env9"], "--maps 'env9': 'env9' is not in the --quick plan (maps: env1)"),
    (["--full", "--maps", "env1,env5"], "'env5' is not in the --full plan (maps: env1, env2, env3, env4)"),
    (["--jobs", "0"], "--jobs 0: must be >= 1"),
])
def test_bad_arguments_fail_in_one_line(tmp_path, capsys, argv, message):
    assert main(["reproduce", *argv, "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "rep").exists()  # nothing ran


def test_help_lists_the_six_flags(capsys):
    with pytest.raises(SystemExit):
        main(["reproduce", "--help"])
    out = capsys.readouterr().out
    for flag in ("--quick", "--full", "--maps", "--out", "--jobs", "--force"):
        assert flag in out
