"""Data sets, checkpoints and ``train smp`` of game variants: the network's outputs follow the
rules, identities carry ``moves`` / ``range`` / ``slip`` and are checked both ways; the slip
game's sets are labelled by the slip DMPs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from learners.datasets import DatasetError, build_datasets, game_meta, load_dataset, save_dataset
from learners.nets import (
    CheckpointError,
    ThesisMLP,
    encoding,
    game_fields,
    load_checkpoint,
    save_checkpoint,
)
from pe_game.analysis.exploit import exploitability
from pe_game.cli import main
from pe_game.game import Game
from pe_game.policies import PolicyContext, make_policy
from pe_game.policies.base import PolicyError
from pe_game.rules import Rules
from pe_game.solver import solve

M8 = Rules(moves=8)


def test_variant_datasets_and_their_identity(tmp_path):
    sol = solve("env1", 1, rules=M8)
    sets = build_datasets(sol)
    assert len(sets["evader"]) == sol.visible_states and len(sets["pursuer"]) == sol.pursuer_states
    assert sets["evader"].n_actions == 8 and sets["pursuer"].n_actions == 9
    assert sets["evader"].labels.max() >= 4  # diagonal moves are chosen
    assert sets["pursuer"].meta["encoding"][5:] == ["up_right", "up_left", "down_left", "down_right"]
    path = save_dataset(tmp_path / "e.npz", sets["evader"])
    assert load_dataset(path, expect=game_meta(sol)).meta["moves"] == 8
    with pytest.raises(DatasetError, match=r"field 'moves' = 8, expected 4"):
        load_dataset(path, expect=game_meta(solve("env1", 1)))
    default = save_dataset(tmp_path / "d.npz", build_datasets(solve("env1", 1))["evader"])
    with pytest.raises(DatasetError, match=r"field 'range' = None, expected 3"):
        load_dataset(default, expect=game_meta(solve("env1", 1, rules=Rules(sight_range=3))))
    assert "moves" not in game_meta(solve("env1", 1))


def test_checkpoint_identity_carries_moves(tmp_path):
    meta = game_fields("env1", 1, agent="pursuer", rules=M8)
    assert meta["moves"] == 8 and "range" not in meta
    assert "moves" not in game_fields("env1", 1, agent="pursuer")
    meta = meta | {"map": "env1"}
    path = save_checkpoint(tmp_path / "p.safetensors", ThesisMLP(9), meta)
    _, back = load_checkpoint(path, expect=meta)
    assert back["encoding"] == encoding("pursuer", 8)
    with pytest.raises(CheckpointError, match=r"field 'moves' = 8, expected 4"):
        load_checkpoint(path, expect=game_fields("env1", 1, agent="pursuer"))
    with pytest.raises(CheckpointError, match="model has 5 outputs, the pursuer has 9 actions"):
        save_checkpoint(tmp_path / "q.safetensors", ThesisMLP(5), meta)


def test_train_smp_variant_plays_and_is_measured_exactly(tmp_path, capsys):
    torch.manual_seed(0)
    argv = ["train", "smp", "env1", "--agent", "evader", "--moves", "8", "--epochs", "2",
            "--out", str(tmp_path), "--json", "--threads", "1"]
    assert main(argv) == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["moves"] == 8 and run["thesis"] is None
    path = tmp_path / "env1" / "res1-m8" / "evader.safetensors"
    assert path.exists() and not (tmp_path / "env1" / "res1").exists()
    game = Game("env1", rules=M8)
    net = make_policy({"kind": "smp", "checkpoint": str(path)}, PolicyContext("evader", game.map, 1, game=game))
    assert net.net.n_actions == 8
    gap = exploitability(game.solution, evader=net, horizon=20).summary()["evader"]["mean_gap"]
    assert np.isfinite(gap) and gap >= 0
    with pytest.raises(PolicyError, match=r"field 'moves' = 8, expected 4"):
        make_policy({"kind": "smp", "checkpoint": str(path)}, PolicyContext("evader", game.map, 1))


def test_dataset_refuses_two_pursuers_in_one_line(tmp_path, capsys):
    path = tmp_path / "m.toml"
    path.write_text('name = "m"\nheight = 3\nwidth = 4\nobstacles = []\n[rules]\npursuers = 2\n')
    assert main(["dataset", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "key 'pursuers'" in err
    assert not (tmp_path / "out").exists()


def test_slip_datasets_label_the_slip_dmps_on_the_same_states():
    from learners.datasets import build_slip_datasets
    from pe_game import slip

    sol = solve("env1", 1)
    sets, plain = build_slip_datasets(sol, 0.2, 30), build_datasets(sol)
    game = slip.solve_slip(sol, 0.2, 30)
    for agent, dmp in (("evader", slip.evader_dmp), ("pursuer", slip.pursuer_dmp)):
        ds = sets[agent]
        assert np.array_equal(ds.features, plain[agent].features)
        assert np.array_equal(ds.labels, dmp(game, ds.e_cells, ds.p_cells))
        assert ds.meta["slip"] == 0.2 and ds.meta["slip_horizon"] == 30
    # a slip changes choices: the slip DMPs are not the deterministic ones everywhere
    assert (sets["pursuer"].labels != plain["pursuer"].labels).any()


def test_train_smp_under_slip_carries_the_slip_and_plays_the_slip_scenario(tmp_path, capsys):
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.analysis.scenario import load_scenario

    argv = ["train", "smp", "env1", "--agent", "pursuer", "--slip", "0.1", "--epochs", "2",
            "--out", str(tmp_path), "--json", "--threads", "1"]
    assert main(argv) == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["slip"] == 0.1 and run["thesis"] is None
    path = tmp_path / "env1" / "res1-s0.1" / "pursuer.safetensors"
    assert path.exists() and not (tmp_path / "env1" / "res1").exists()
    over = {"pursuer": {"kind": "smp", "checkpoint": str(path)}, "games": 20}
    res = run_scenario(load_scenario("scenarios/variants/slip.toml", over))
    assert res.variant["slip"] == 0.1 and len(res.escape) == 20
    with pytest.raises(PolicyError, match=r"field 'slip' = 0.1, expected 0.0"):
        make_policy({"kind": "smp", "checkpoint": str(path)}, PolicyContext("pursuer", Game("env1").map, 1))


@pytest.mark.parametrize("extra,message", [
    (["--slip", "0.1", "--offset-games", "2"], "--offset-games 2: shifted-lattice sets are not built for the slip game"),
    (["--horizon", "20"], "key '--horizon' = 20: only with a slip"),
    (["--slip", "1"], "key '--slip' = 1"),
])
def test_slip_options_are_checked_in_one_line(tmp_path, capsys, extra, message):
    assert main(["train", "smp", "env1", "--agent", "pursuer", "--out", str(tmp_path / "out"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "out").exists()
