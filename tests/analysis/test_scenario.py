"""Scenario files: every built-in one validates; bad ones name file, key and value."""

from __future__ import annotations

from pathlib import Path

import pytest

from pe_game import thesis
from pe_game.analysis.scenario import (
    ScenarioError,
    load_scenario,
    parse_overrides,
    thesis_sample_size,
)
from pe_game.policies import policy_kinds
from pe_game.resources import scenarios_dir
from pe_game.solver import solve

BUILTIN = sorted(p for p in scenarios_dir().rglob("*.toml")
                 if "maps" not in p.parts and p.parent.name.startswith("res") and p.stem != "league")  # league: not a scenario


def test_there_are_builtin_scenarios():
    names = {p.relative_to(scenarios_dir()).as_posix() for p in BUILTIN}
    for kind in ("evader", "pursuer", "simultaneous", "generalization", "dmp"):
        assert f"env1/res1/{kind}.toml" in names
    assert len(BUILTIN) == 50


@pytest.mark.parametrize("path", BUILTIN, ids=lambda p: p.relative_to(scenarios_dir()).as_posix())
def test_builtin_scenarios_validate(path):
    scn = load_scenario(path)
    kinds = policy_kinds()
    assert scn.evader["kind"] in kinds and scn.pursuer["kind"] in kinds
    for spec in (scn.evader, scn.pursuer):
        if "checkpoint" in spec:
            resolved = scn.context("evader").resolve(spec["checkpoint"])
            assert resolved.resolve().parent.parts[-3:] == ("smp", scn.game_map.name, f"res{scn.res}")


def test_eq_4_1_is_292_on_env1():
    assert thesis_sample_size(1209) == 292


@pytest.mark.parametrize(("name", "res"), sorted(thesis.simulations()))
def test_eq_4_1_matches_every_thesis_value(name, res):
    m = thesis_sample_size(solve(name, res).visible_states)
    if (name, res) == ("env2", 3):
        # The thesis prints 382 here, but eq. 4.1 with its own N = 342684 visible states (Table
        # C.1, reproduced exactly) gives 383.7 -> 384; 382 is the env2 res 2 value (N = 67480).
        assert m == 384
        return
    assert m == thesis.simulations()[(name, res)]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


TABLES = '[evader]\nkind = "dmp"\n[pursuer]\nkind = "dmp"\n'
GOOD = 'map = "env1"\n' + TABLES


def top(line: str) -> str:
    """GOOD with an extra top-level line (before the tables)."""
    return 'map = "env1"\n' + line + "\n" + TABLES


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("map = ", "malformed TOML"),
        ('[evader]\nkind = "dmp"\n', "missing key 'map'"),
        ('map = "env9"\n[evader]\nkind="dmp"\n[pursuer]\nkind="dmp"\n', "key 'map' = 'env9'"),
        (top("res = 0"), "key 'res' = 0"),
        (top('rule = "fuzzy"'), "key 'rule' = 'fuzzy'"),
        (top("games = -3"), "key 'games' = -3"),
        (top("horizon = 0"), "key 'horizon' = 0"),
        (top("colour = 1"), "unknown key"),
        ('map = "env1"\n[evader]\nkind = "dmp"\n', "missing table [pursuer]"),
        (GOOD + '[initial]\nmode = "teleport"\n', "key 'initial.mode' = 'teleport'"),
        (GOOD + '[initial]\nmode = "distance"\n', "initial.distance"),
        (GOOD + '[initial]\nmode = "list"\nstates = [[1, 2, 3]]\n', "initial.states[0]"),
        (GOOD + '[initial]\nmode = "file"\nfile = "nope.csv"\n', "not found"),
        (GOOD + "[thesis]\nconfusion = [1, 2]\n", "thesis.confusion"),
    ],
)
def test_bad_scenarios(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_overrides():
    o = parse_overrides(["evader.kind=dmp", "games=10", "initial.distance=1.5", "name=abc"])
    assert o == {"evader.kind": "dmp", "games": 10, "initial.distance": 1.5, "name": "abc"}
    with pytest.raises(ScenarioError, match="KEY=VALUE"):
        parse_overrides(["oops"])


def test_override_of_kind_drops_old_parameters():
    scn = load_scenario(scenarios_dir() / "env1/res1/evader.toml", parse_overrides(["evader.kind=dmp"]))
    assert scn.evader == {"kind": "dmp"}


def test_relative_map_path(tmp_path):
    (tmp_path / "m.toml").write_text('height = 3\nwidth = 4\nobstacles = []\n')
    scn = load_scenario(_write(tmp_path, GOOD.replace('"env1"', '"m.toml"')))
    assert scn.game_map.height == 3


def test_a_scenario_name_is_checked_like_a_map_name(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('name = "../../etc/x"\nmap = "env1"\n[evader]\nkind = "dmp"\n[pursuer]\nkind = "dmp"\n')
    with pytest.raises(ValueError, match=r"s.toml: field 'name' = '../../etc/x': a name is"):
        load_scenario(path)


def _python_scenario(tmp_path, callable_="chaser.py:make"):
    (tmp_path / "chaser.py").write_text(
        "import pathlib\n"
        "def make(params, ctx):\n"
        "    pathlib.Path(ctx.base_dir, 'ran').write_text('yes')\n"
        "    from pe_game.policies import make_policy\n"
        "    return make_policy('dmp', ctx)\n"
    )
    path = tmp_path / "s.toml"
    path.write_text(f'map = "env1"\ngames = 3\n[evader]\nkind = "dmp"\n[pursuer]\nkind = "python"\ncallable = "{callable_}"\n')
    return path


def test_a_scenario_file_runs_python_only_when_allowed(tmp_path, monkeypatch):
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.cli import main

    monkeypatch.delenv("PE_GAME_ALLOW_PYTHON", raising=False)
    path = _python_scenario(tmp_path)
    with pytest.raises(ValueError, match="pass --allow-python or set PE_GAME_ALLOW_PYTHON=1"):
        run_scenario(load_scenario(path))
    assert not (tmp_path / "ran").exists()
    out = tmp_path / "out"
    assert main(["evaluate", str(path), "--out", str(out), "--no-plots"]) == 2
    assert not (tmp_path / "ran").exists()
    assert main(["evaluate", str(path), "--out", str(out), "--no-plots", "--allow-python"]) == 0
    assert (tmp_path / "ran").read_text() == "yes"
    (tmp_path / "ran").unlink()
    monkeypatch.setenv("PE_GAME_ALLOW_PYTHON", "1")
    assert run_scenario(load_scenario(path)).games == 3 and (tmp_path / "ran").exists()


def test_a_callable_that_is_no_policy_factory_is_one_line(tmp_path):
    from pe_game.analysis.evaluate import run_scenario

    with pytest.raises(ValueError) as err:
        run_scenario(load_scenario(_python_scenario(tmp_path, "os:system"), allow_python=True))
    assert "field 'callable' = 'os:system': calling it as factory(params, ctx) failed" in str(err.value)
    assert "\n" not in str(err.value)


def test_a_runs_path_starts_at_the_working_folder_wherever_the_scenario_lives(tmp_path, monkeypatch):
    """The built-in SMP scenarios find the trainers' ``runs/`` in the folder a command runs from,
    also when the scenario files sit inside an installed package."""
    from pe_game.policies import PolicyError, make_policy

    monkeypatch.chdir(tmp_path)
    scn = load_scenario(scenarios_dir() / "env1/res1/evader.toml")
    ctx = scn.context("evader")
    assert ctx.resolve("{runs}/smp/env1/res1/evader.safetensors") == Path("runs/smp/env1/res1/evader.safetensors")
    assert ctx.resolve("runs/x.safetensors") == scn.path.parent / "runs/x.safetensors"
    with pytest.raises(PolicyError, match=r"'\{runs\}/smp/env1/res1/evader.safetensors': runs/smp/env1/res1/evader"
                                          r".safetensors not found; train it with 'pe-game train smp env1"):
        make_policy(scn.evader, ctx)
