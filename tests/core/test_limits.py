"""Size guards: a request past a named limit is refused before anything is allocated."""

from __future__ import annotations

import time

import pytest

from pe_game.limits import MAX_HORIZON, SizeError, parse_bytes
from pe_game.solver import solve, solve_bytes


def _one_line(err) -> str:
    msg = str(err.value)
    assert "\n" not in msg
    return msg


def test_an_oversized_table_is_refused_at_once_with_estimate_and_limit(monkeypatch):
    monkeypatch.delenv("PE_GAME_MAX_MEMORY", raising=False)
    t0 = time.perf_counter()
    with pytest.raises(SizeError) as err:
        solve("env1", 64, cache=False)
    msg = _one_line(err)
    assert time.perf_counter() - t0 < 5
    assert "solving env1 at res 64 (184320 free subcells) needs about 1.7 TiB" in msg
    assert "more than the limit of" in msg and "PE_GAME_MAX_MEMORY" in msg


def test_the_limit_can_be_set_and_a_bad_value_is_one_line(monkeypatch):
    monkeypatch.setenv("PE_GAME_MAX_MEMORY", "1M")
    with pytest.raises(SizeError, match=r"res 2 \(180 free subcells\) needs about .* limit of 1.0 MiB \(PE_GAME_MAX_MEMORY\)"):
        solve("env1", 2, cache=False)
    monkeypatch.setenv("PE_GAME_MAX_MEMORY", "lots")
    with pytest.raises(SizeError, match="PE_GAME_MAX_MEMORY = 'lots': expected a size such as 8G"):
        solve("env1", 2, cache=False)
    assert parse_bytes("8G") == 8 << 30 and parse_bytes("1.5k") == 1536 and parse_bytes("100") == 100


def test_the_estimate_bounds_the_measured_peak():
    """The estimate is conservative: measured peaks (README benchmark) sit below it."""
    from pe_game.grid import Grid

    assert solve_bytes(Grid("env3", 4)) > 294e6  # measured peak of env3 res 4
    assert solve_bytes(Grid("env3", 3)) > 125e6  # measured peak above the interpreter, env3 res 3


def test_cli_max_memory_flag(capsys, tmp_path, monkeypatch):
    from pe_game.cli import main

    monkeypatch.setenv("PE_GAME_CACHE", str(tmp_path))  # nothing cached: the table must be solved
    assert main(["solve", "env1", "--res", "2", "--max-memory", "10K"]) == 2
    assert "limit of 10.0 KiB (--max-memory)" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [("horizon", 10**12, f"between 1 and {MAX_HORIZON}"), ("games", 10_000_000, "between 1 and 1000000")],
)
def test_scenario_counts_have_named_limits(tmp_path, key, value, message):
    from pe_game.analysis.scenario import load_scenario

    path = tmp_path / "s.toml"
    path.write_text(f'map = "env1"\n{key} = {value}\n[evader]\nkind = "dmp"\n[pursuer]\nkind = "dmp"\n')
    with pytest.raises(ValueError, match=message):
        load_scenario(path)


def test_env_horizon_has_a_limit():
    from pe_game.envs.parallel import TrackingEnv

    with pytest.raises(SizeError, match=f"horizon = {10**9}: more than the limit of {MAX_HORIZON}"):
        TrackingEnv(map="env1", horizon=10**9)
