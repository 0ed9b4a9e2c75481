"""`train smp` in the two-pursuer game: data sets from E2 and the joint DMP, one network per
player, checkpoints under res{r}-p2, playable in TwoPursuerEnv."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from learners.datasets import TWO_PLAYERS, build_two_dataset, load_dataset, save_dataset
from learners.smp import TwoPursuerSMPs
from pe_game.cli import main
from pe_game.envs.two_pursuers import TwoPursuerEnv
from pe_game.maps import parse_map
from pe_game.two_pursuers import pursuers_dmp_two, solve_two

#: A 4 x 4 map with an L-shaped obstacle (11 free cells).
L_TOML = 'name = "ell"\nheight = 4\nwidth = 4\nobstacles = [[[1, 1], [1, 3], [2, 3], [2, 2], [3, 2], [3, 1]]]\n'


def test_two_datasets_labels_are_the_joint_dmp(tmp_path):
    game_map = parse_map({"height": 4, "width": 4, "obstacles": [[[1, 1], [1, 3], [2, 3], [2, 2], [3, 2], [3, 1]]]},
                         source="ell")
    two = solve_two(game_map)
    sets = {p: build_two_dataset(two, p) for p in TWO_PLAYERS}
    ev = sets["evader"]
    assert len(ev) == int((two.E > 0).sum()) and ev.features.shape == (len(ev), 6) and ev.meta["pursuers"] == 2
    p0, p1 = sets["pursuer_0"], sets["pursuer_1"]
    assert np.array_equal(p0.features, p1.features) and p0.n_actions == 5
    a0, a1 = pursuers_dmp_two(two, p0.e_cells, p0.p_cells[:, 0], p0.p_cells[:, 1])
    assert np.array_equal(p0.labels, a0) and np.array_equal(p1.labels, a1)
    path = save_dataset(tmp_path / "p1.npz", p1)
    back = load_dataset(path, expect={"pursuers": 2, "player": "pursuer_1"})
    assert np.array_equal(back.labels, p1.labels) and back.player == "pursuer_1"


def test_train_smp_two_pursuers_writes_three_players_playable_in_the_env(tmp_path, capsys):
    path = tmp_path / "ell.toml"
    path.write_text(L_TOML)
    out = tmp_path / "smp"
    argv = ["train", "smp", str(path), "--pursuers", "2", "--agent", "both", "--out", str(out), "--json",
            "--fit", "all", "--epochs", "5", "--set", "batch_size=64"]
    assert main(argv) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert [r["player"] for r in runs] == list(TWO_PLAYERS) and all(r["pursuers"] == 2 for r in runs)
    assert min(r["train_acc"] for r in runs) > 0.5
    folder = out / "ell" / "res1-p2"
    assert sorted(p.name for p in folder.glob("*.safetensors")) == [f"{p}.safetensors" for p in TWO_PLAYERS]
    players = TwoPursuerSMPs.load(folder, masked=True)
    env = TwoPursuerEnv(map=str(path), horizon=30)
    obs, infos = env.reset(seed=0)
    steps = 0
    while env.agents:
        obs, _, _, _, infos = env.step(players.actions(obs, infos["evader"]["phase"]))
        steps += 1
    assert steps > 0 and sum(i["illegal_moves"] for i in infos.values()) == 0  # masked: legal moves only
    with pytest.raises(ValueError, match="field 'player'"):
        shutil.copyfile(folder / "pursuer_0.safetensors", folder / "pursuer_1.safetensors")
        TwoPursuerSMPs.load(folder)


def test_two_pursuer_options_refused_in_one_line(tmp_path, capsys):
    for extra, message in ((["--pursuers", "3"], "key '--pursuers' = 3"), (["--pursuers", "2", "--offset-games", "2"],
                                                                          "--offset-games")):
        assert main(["train", "smp", "env1", "--agent", "evader", "--out", str(tmp_path), *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1
