"""End to end: the rule-set flags (--moves, --range) of solve, exploit and watch; variant
scenario files through evaluate; bad values are one line naming the key."""

from __future__ import annotations

import json
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import pytest  # noqa: E402

from pe_game.analysis.evaluate import run_scenario  # noqa: E402
from pe_game.analysis.scenario import ScenarioError, load_scenario, parse_overrides  # noqa: E402
from pe_game.cli import main  # noqa: E402
from pe_game.resources import scenarios_dir  # noqa: E402
from pe_game.rules import Rules  # noqa: E402


def test_solve_flags_and_json(capsys):
    assert main(["solve", "env1", "--moves", "8", "--range", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["moves"] == 8 and out["range"] == 3 and out["visible_states"] < 1209
    assert main(["solve", "env1", "--moves", "8"]) == 0
    assert "moves 8" in capsys.readouterr().out.splitlines()[0]


@pytest.mark.parametrize(
    "argv,message",
    [
        (["solve", "env1", "--moves", "6"], "key '--moves' = 6: must be 4 or 8"),
        (["solve", "env1", "--range", "-2"], "key '--range' = -2.0: a sight range"),
        (["solve", "env1", "--range", "0"], "key '--range' = 0.0: a sight range"),
        (["watch", "env1", "--moves", "6"], "key '--moves' = 6"),
    ],
)
def test_bad_flags_are_one_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_exploit_dmp_pair_is_unexploitable_in_a_variant(tmp_path, capsys):
    argv = ["exploit", "env1", "--moves", "8", "--range", "4", "--evader", "dmp", "--pursuer", "dmp",
            "--horizon", "30", "--out", str(tmp_path / "x"), "--json", "--no-plots"]
    assert main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["moves"] == 8 and s["range"] == 4
    assert s["evader"]["mean_gap"] == 0 and s["pursuer"]["mean_gap"] == 0


def test_watch_saves_a_variant_game(tmp_path, capsys):
    path = tmp_path / "g.gif"
    assert main(["watch", "env1", "--moves", "8", "--range", "3", "--save", str(path), "--size", "120"]) == 0
    assert path.stat().st_size > 0


@pytest.mark.parametrize("name", ["moves8", "range"])
def test_variant_scenario_files_reproduce_E(name):
    scn = load_scenario(scenarios_dir() / "variants" / f"{name}.toml")
    assert scn.rules != Rules() and scn.describe()["map_digest"]
    c = run_scenario(scn).confusion()
    assert c["Y"] == 0 and c["Z"] == 0 and c["X"] > 0 and c["W"] > 0


def test_scenario_rules_bad_input_and_overrides():
    path = scenarios_dir() / "variants" / "moves8.toml"
    assert load_scenario(path, parse_overrides(["rules.range=2"])).rules == Rules(moves=8, sight_range=2)
    with pytest.raises(ScenarioError, match=r"moves8.toml: key 'rules.moves' = 6: must be 4 or 8"):
        load_scenario(path, parse_overrides(["rules.moves=6"]))
    with pytest.raises(ScenarioError, match=r"key 'rules.range' = -1"):
        load_scenario(path, parse_overrides(["rules.range=-1"]))
    with pytest.raises(ScenarioError, match=r"key 'rules.rule' = 'interior' conflicts with rule = 'thesis'"):
        load_scenario(path, parse_overrides(["rules.rule=interior"]))


def test_bench_rules_quick(capsys):
    assert main(["bench", "rules", "--quick", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {r["variant"] for r in out["rows"]} == {"default", "moves8", "range3", "moves8+range3"}
    assert all(r["batched_time_steps_per_s"] > 0 and r["parallel_time_steps_per_s"] > 0 for r in out["env_rows"])
    assert out["solver_target"] == 2.0 and isinstance(out["solver_meets_target"], bool)
