"""pe-game watch SCENARIO.toml --game K replays game K exactly as the scenario runner played it."""

from __future__ import annotations

from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.scenario import load_scenario
from pe_game.cli import main
from pe_game.resources import scenarios_dir


def test_watch_scenario_game_writes_gif(tmp_path, capsys):
    path = scenarios_dir() / "env3/res1/dmp.toml"
    result = run_scenario(load_scenario(path))
    k = int((result.escape > 2).nonzero()[0][0])
    gif = tmp_path / "g.gif"
    assert main(["watch", str(path), "--game", str(k), "--save", str(gif)]) == 0
    out = capsys.readouterr().out
    assert f"game {k}:" in out and f"escape after {result.escape[k]} time steps" in out
    assert f"({result.escape[k] + 1} frames)" in out and gif.stat().st_size > 0


def test_watch_scenario_bad_game(tmp_path, capsys):
    path = scenarios_dir() / "env1/res1/dmp.toml"
    assert main(["watch", str(path), "--game", "292", "--save", str(tmp_path / "x.gif")]) == 2
    assert "has games 0..291" in capsys.readouterr().err
    assert main(["watch", "env1", "--game", "3"]) == 2
    assert "only with a scenario file" in capsys.readouterr().err
