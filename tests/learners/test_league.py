"""League tables with learned policies: checkpoints of another map are refused in one line, missing
ones are named with how to train them while the rest is played, the thesis' scenarios appear as
cells with the numbers of their scenario files, and the reproduce section plays the built-in
league with the run's networks."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from learners.nets import ThesisMLP, game_fields, save_checkpoint
from learners.reproduce.budget import QUICK
from learners.reproduce.league import NETWORKS, league_rows, league_steps, step_league
from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.league import load_league, run_league
from pe_game.analysis.league_report import league_summary
from pe_game.analysis.scenario import load_scenario
from pe_game.cli import main
from pe_game.resources import scenarios_dir


def _checkpoint(path: Path, agent: str, map_name: str = "env1", seed: int = 0) -> Path:
    torch.manual_seed(seed)
    net = ThesisMLP(4 if agent == "evader" else 5, hidden=16, depth=2)
    return save_checkpoint(path, net, {"map": map_name, **game_fields(map_name, 1, agent=agent)})


def _league(tmp_path: Path, evaders: str, pursuers: str, games="thesis", horizon: int = 200) -> Path:
    path = tmp_path / "l.toml"
    path.write_text(f'map = "env1"\nres = 1\ngames = {games!r}\nhorizon = {horizon}\nseed = 0\n'
                    '[initial]\nmode = "visible-cells"\nreplace = false\n'.replace("'", '"') + evaders + pursuers)
    return path


DMP_E = '[[evaders]]\nlabel = "DMP"\nkind = "dmp"\n'
DMP_P = '[[pursuers]]\nlabel = "DMP"\nkind = "dmp"\n'


def _smp(side: str, path: Path, label: str = "SMP", train: str | None = None) -> str:
    extra = f'train = "{train}"\n' if train else ""
    return f'[[{side}]]\nlabel = "{label}"\nkind = "smp"\ncheckpoint = "{path}"\n{extra}'


def test_a_checkpoint_for_another_map_is_one_line_naming_the_field(tmp_path, capsys):
    other = _checkpoint(tmp_path / "env3.safetensors", "evader", "env3")
    path = _league(tmp_path, DMP_E + _smp("evaders", other), DMP_P, games=10)
    assert main(["league", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "evaders[1] (label 'SMP'): field 'checkpoint'" in err
    assert "field 'map_digest'" in err and "made for another game" in err


def test_a_learned_kind_on_the_wrong_side_is_refused_even_without_its_checkpoint(tmp_path, capsys):
    rl = '[[evaders]]\nlabel = "RMP"\nkind = "rl"\ncheckpoint = "nowhere.safetensors"\n'
    assert main(["league", str(_league(tmp_path, DMP_E + rl, DMP_P, games=10)), "--out", str(tmp_path / "o")]) == 2
    assert "evaders[1] (label 'RMP'): policy kind 'rl' plays the pursuer only" in capsys.readouterr().err
    pursuer = _checkpoint(tmp_path / "p.safetensors", "pursuer")
    path = _league(tmp_path, DMP_E + _smp("evaders", pursuer), DMP_P, games=10)
    assert main(["league", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "field 'agent' = 'pursuer', expected 'evader'" in capsys.readouterr().err


def test_missing_checkpoints_are_named_with_how_to_train_them_and_the_rest_is_played(tmp_path, capsys):
    there = _checkpoint(tmp_path / "p.safetensors", "pursuer")
    evaders = DMP_E + _smp("evaders", tmp_path / "gone.safetensors", train="pe-game train smp env1 --agent evader")
    pursuers = DMP_P + _smp("pursuers", there) + _smp("pursuers", tmp_path / "none/", label="other")
    path = _league(tmp_path, evaders, pursuers, games=10)
    assert main(["league", str(path), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "missing: " in out and "train it with 'pe-game train smp env1 --agent evader'" in out
    assert "pursuers[2] (label 'other')" in out and "train it with 'pe-game train smp env1" in out  # the kind's hint
    assert "2 pairs played" in out  # DMP against DMP and the SMP pursuer
    untrained = run_league(load_league(path, {"pursuer": {"SMP": None}}))
    s = league_summary(untrained)
    assert s["payoff"] == [[s["value"]["mean_time_in_view"], None, None], [None, None, None]]
    assert any("(label 'SMP'): not trained by this run" in m for m in s["missing"])


def test_the_thesis_scenarios_are_cells_with_the_numbers_of_their_files(tmp_path):
    ev, pu = _checkpoint(tmp_path / "e.safetensors", "evader"), _checkpoint(tmp_path / "p.safetensors", "pursuer", seed=1)
    path = _league(tmp_path, DMP_E + _smp("evaders", ev), DMP_P + _smp("pursuers", pu))
    s = league_summary(run_league(load_league(path)))
    cells = {c["scenario"]: c for c in s["thesis_cells"]}
    assert set(cells) == {"evader", "pursuer", "simultaneous"}  # generalization starts off the centres
    for kind, cell in cells.items():
        scn = load_scenario(scenarios_dir() / "env1/res1" / f"{kind}.toml",
                            {f"{a}.checkpoint": str(ev if a == "evader" else pu) for a in ("evader", "pursuer")
                             if getattr(load_scenario(scenarios_dir() / f"env1/res1/{kind}.toml"), a)["kind"] == "smp"})
        assert cell["confusion"] == run_scenario(scn).confusion()
        assert [cell["thesis"][k] for k in "XYZW"] == scn.thesis["confusion"]
    assert (cells["evader"]["evader"], cells["evader"]["pursuer"]) == ("SMP", "DMP")


def _results(tmp_path: Path) -> dict:
    """Synthetic results of the quick plan's training steps (networks saved where each step keeps them)."""
    results = {"solve/env1/res1": {"free_cells": 45}}
    for agent in ("evader", "pursuer"):
        results[f"smp/env1/res1/{agent}"] = {"checkpoint": str(_checkpoint(tmp_path / f"smp-{agent}.safetensors", agent))}
    for algo in ("rmp", "irmp", "mrmp"):
        run = tmp_path / algo / "run"
        _checkpoint(run / "best.safetensors", "pursuer")
        results[f"rl/env1/{algo}"] = {"curve_png": str(run / "curve.png")}
    for trainer in ("distill", "minimax"):
        run = tmp_path / trainer / "run"
        for agent in ("evader", "pursuer"):
            _checkpoint(run / "best" / f"{agent}.safetensors", agent)
        results[f"{trainer}/env1/res1"] = {"figures": {"curve": str(run / "curve.png")}}
    return results


def test_the_reproduce_league_plays_the_run_s_networks_and_names_the_rest(tmp_path):
    results = _results(tmp_path)
    (step,) = league_steps(results, QUICK, None)
    assert step.name == "league/env1/res1"
    assert set(step.deps) == set(results) - {"solve/env1/res1"}
    ck = step.kwargs["checkpoints"]
    assert ck["pursuer"]["best"] is None  # no best-variant step in --quick
    assert ck["pursuer"]["RMP"] == str(tmp_path / "rmp/run/best.safetensors")
    assert ck["evader"]["distill"] == str(tmp_path / "distill/run/best")
    assert {(a, label) for a in ck for label in ck[a]} <= set(NETWORKS)
    assert league_steps(results, QUICK, ["env3"]) == []
    out = step_league(tmp_path / "step", **step.kwargs | {"settings": {"games": 6, "horizon": 20, "exploit.offsets": 1}})
    assert out["evaders"] == ["DMP", "random", "loop", "SMP", "distill", "minimax"]
    assert len(out["pursuers"]) == 9 and all(Path(f).is_file() for f in out["figures"].values())
    assert out["missing"] and "train it with 'pe-game train rl env1 --preset best'" in out["missing"][0]
    rows = league_rows({step.name: out})
    assert rows[0]["side"] == "value" and set(rows[0]["figures"]) == {"payoff", "escape"}
    best = next(r for r in rows if r["label"] == "best")
    assert best["status"] == "train it with 'pe-game train rl env1 --preset best'"
    assert sum(r["status"] == "played" for r in rows[1:]) == 6 + 8


@pytest.mark.parametrize("map_name", ["env1", "env3"])
def test_the_built_in_leagues_load_and_name_every_learned_kind_the_reproduce_section_fills(map_name):
    league = load_league(scenarios_dir() / map_name / "res1/league.toml")
    labels = {(e.agent, e.label) for a in ("evader", "pursuer") for e in league.side(a) if "checkpoint" in e.spec}
    assert labels == set(NETWORKS)
    assert all(e.train for a in ("evader", "pursuer") for e in league.side(a) if "checkpoint" in e.spec)
    assert [e.label for e in league.evaders][:3] == ["DMP", "random", "loop"] and league.offsets == 16
