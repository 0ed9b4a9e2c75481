"""Min-max RL under 8-connectivity: the Bellman targets enumerate the 8-move tables (the exact
8-move value is their fixed point), the command's run and its players, bad input.

The exact ``E`` appears here only to check the targets and the measurements."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learners.minimax import CellModel, MinimaxConfig, MinimaxError, targets, train
from learners.nets import read_metadata
from pe_game.analysis.exploit import exploitability
from pe_game.cli import main as cli_main
from pe_game.game import Game
from pe_game.maps import load_map
from pe_game.policies import PolicyContext, PolicyError, make_policy
from pe_game.rules import Rules
from pe_game.solver import INF, solve

AGENTS = ("evader", "pursuer")
TINY = {"hidden": 32, "depth": 2, "games": 64, "game_steps": 10, "steps": 8, "minibatch": 128, "measure_every": 2,
        "horizon": 30}


@pytest.fixture(scope="module")
def sol8():
    return solve("env1", 1, rules=Rules(moves=8))


def test_the_8_move_value_is_the_fixed_point_of_the_targets(sol8):
    model = CellModel.of(sol8.grid, sol8.rule, sol8.pursuer_stay)
    assert model.e_next.shape[1] == 8 and model.p_next.shape[1] == 9
    np.testing.assert_array_equal(model.p_next, sol8.replies)
    gamma = 0.8
    E = np.where(sol8.E == INF, np.inf, sol8.E.astype(float))
    G = np.where(sol8.visible, 1.0 - gamma**E, 0.0)
    ye, yp = targets(model, G, gamma)
    assert ye.shape[1] == 8 and yp.shape[1] == 9
    es = model.evader_states
    legal = model.e_next[es[:, 0]] >= 0
    assert legal[:, 4:].any()  # the diagonals are enumerated
    np.testing.assert_allclose(-np.where(legal, ye, -np.inf).max(1), G[es[:, 0], es[:, 1]], rtol=0, atol=1e-6)


def test_cli_moves_8_run_and_its_players(tmp_path, sol8, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["train", "minimax", "env1", "--moves", "8", "--rounds", "2", "--no-progress", "--json"]
    for key, value in TINY.items():
        args += ["--set", f"{key}={value}"]
    assert cli_main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["moves"] == 8 and summary["offset_games"] == 0 and summary["final"]["offset_nash_conv"] is None
    out = tmp_path / "runs" / "minimax" / "env1" / "res1-m8"
    assert json.loads((out / "run.json").read_text())["identity"]["settings"]["moves"] == 8
    for agent, width in (("evader", 8), ("pursuer", 9)):
        meta = read_metadata(out / "final" / f"{agent}.safetensors")
        assert meta["moves"] == 8 and meta["architecture"]["n_actions"] == width == len(meta["encoding"])
    game = Game("env1", rules=Rules(moves=8))
    ctx = {a: PolicyContext(a, game.map, 1, base_dir=tmp_path, game=game) for a in AGENTS}
    pols = {a: make_policy({"kind": "minimax", "checkpoint": str(out / "final")}, ctx[a]) for a in AGENTS}
    s = exploitability(sol8, evader=pols["evader"], pursuer=pols["pursuer"], horizon=30).summary(worst=0)
    assert summary["final"]["nash_conv"] == pytest.approx(s["nash_conv"], rel=1e-9, abs=1e-12)
    with pytest.raises(PolicyError, match=r"field 'moves' = 8, expected 4") as err:
        make_policy({"kind": "minimax", "checkpoint": str(out / "final")}, PolicyContext("pursuer", load_map("env1"), 1))
    assert "\n" not in str(err.value)


def test_moves_bad_input_and_the_default_identity(capsys):
    assert "moves" not in MinimaxConfig().identity()
    assert MinimaxConfig(moves=8).identity()["moves"] == 8
    with pytest.raises(MinimaxError, match="train_offsets 2: shifted-lattice games are exact for 4 moves only"):
        train(MinimaxConfig(moves=8, train_offsets=2, rounds=1, **TINY), None)
    assert cli_main(["train", "minimax", "env1", "--moves", "6", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "moves 6: must be 4 or 8" in err and err.count("\n") == 1
