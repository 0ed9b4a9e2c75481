"""Pursuer RL under 8-connectivity: the task's rules, the 9-action env, checkpoints, warm start,
master, ceiling, rl-eval and its scenarios."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learners.nets import CheckpointError, ThesisMLP, game_fields, read_metadata, save_checkpoint
from learners.rl.ceiling import CeilingPolicy, loop_ceiling
from learners.rl.episodes import LoopEpisodes, collect
from learners.rl.evaluate import play_pursuer, pursuer_from_checkpoint
from learners.rl.task import RLConfigError, evaluation_states, load_task, parse_task, with_moves
from learners.rl.train import load_smp, train
from pe_game.cli import main
from pe_game.policies.base import PolicyError
from pe_game.resources import read_toml, scenarios_dir
from tests.learners.rl_helpers import net, stay, tiny


@pytest.fixture(scope="module")
def env1():
    return load_task("env1")


@pytest.fixture(scope="module")
def env1_m8(env1):
    return with_moves(env1, 8)


def test_task_rules_table_and_bad_values(env1, env1_m8):
    data = read_toml(scenarios_dir() / "rl" / "env1.toml", RLConfigError)
    task = parse_task(data | {"rules": {"moves": 8}}, "t.toml")
    assert task.moves == 8 and task.game.n_actions == {"evader": 8, "pursuer": 9}
    assert env1.moves == 4 and env1.rules is None and env1_m8.game.n_actions["pursuer"] == 9
    assert with_moves(env1_m8, 4).moves == 4 and with_moves(env1, 4) is env1
    with pytest.raises(RLConfigError, match=r"t.toml: key 'rules.moves' = 6: must be 4 or 8"):
        parse_task(data | {"rules": {"moves": 6}}, "t.toml")
    with pytest.raises(RLConfigError, match=r"key 'slip' = 0.1: RL pursuers are made for the deterministic game"):
        parse_task(data | {"rules": {"slip": 0.1}}, "t.toml")
    with pytest.raises(RLConfigError, match=r"'--moves' = 6"):
        with_moves(env1, 6)


def test_loop_episodes_step_as_the_game_moves(env1_m8):
    """The batched step with 9 actions equals Game.move (cell and off-centre starts)."""
    game = env1_m8.game
    env = LoopEpisodes(env1_m8)
    rng = np.random.default_rng(3)
    states = np.concatenate([evaluation_states(env1_m8, n=40, seed=1, positions="cells"),
                             evaluation_states(env1_m8, n=40, seed=2)])
    env.start(states)
    for _ in range(4):
        obs, mask = env.observe()
        assert mask.shape == (80, 9) and mask[:, 5:].any()
        a = rng.integers(0, 9, size=80)
        p0, alive = env.p.copy(), env.alive.copy()
        env.step(a)
        want, _ = game.move(p0[alive], a[alive], "pursuer")
        assert np.allclose(env.p[alive], want)
    roll = collect(LoopEpisodes(env1_m8), states[:0], stay)
    assert roll.mask.shape == (0, 0, 9)


def test_rmp_checkpoint_carries_moves_and_plays_only_its_game(env1, env1_m8, tmp_path):
    res = train(env1_m8, tiny(24), tmp_path / "m8", progress=False)
    ckpt = tmp_path / "m8" / "best.safetensors"
    meta = read_metadata(ckpt)
    assert meta["moves"] == 8 and len(meta["encoding"]) == 9 and meta["architecture"]["n_actions"] == 9
    assert "8 down-right" in meta["rl_encoding"]["actions"]
    assert res.net.n_actions == 9
    assert json.loads((tmp_path / "m8" / "run.json").read_text())["identity"]["task"]["moves"] == 8
    # played by the rl kind in an 8-move game; refused in one line by the 4-move game, and back
    states = evaluation_states(env1_m8, n=10, positions="cells")
    assert play_pursuer(env1_m8, pursuer_from_checkpoint(env1_m8, ckpt), states).shape == (10,)
    with pytest.raises(PolicyError, match=r"field 'moves' = 8, expected 4") as err:
        pursuer_from_checkpoint(env1, ckpt)
    assert "\n" not in str(err.value)
    train(env1, tiny(12), tmp_path / "m4", progress=False)
    assert "moves" not in read_metadata(tmp_path / "m4" / "best.safetensors")
    with pytest.raises(PolicyError, match=r"field 'moves' = 4, expected 8"):
        pursuer_from_checkpoint(env1_m8, tmp_path / "m4" / "best.safetensors")


def test_irmp_and_mrmp_follow_the_8_move_smp(env1, env1_m8, tmp_path):
    smp = net(4, n_out=9)
    res = train(env1_m8, tiny(24, algo="irmp"), None, progress=False, smp_net=smp)
    assert res.net.n_actions == 9
    assert train(env1_m8, tiny(24, algo="mrmp"), None, progress=False, smp_net=smp).net.n_actions == 9
    with pytest.raises(RLConfigError, match="5 outputs, the pursuer of this game 9"):
        train(env1_m8, tiny(12, algo="irmp"), None, progress=False, smp_net=net(4))
    # an SMP checkpoint of the 4-move game is refused by the 8-move task, in one line
    path = tmp_path / "smp.safetensors"
    save_checkpoint(path, ThesisMLP(5), {"map": "env1", "kind": "smp", **game_fields("env1", 1, agent="pursuer")})
    with pytest.raises(CheckpointError, match=r"field 'moves' = 4, expected 8"):
        load_smp(path, env1_m8)
    assert load_smp(path, env1)[0].n_actions == 5
    with pytest.raises(RLConfigError, match=r"res1-m8/pursuer.safetensors not found: .* --moves 8"):
        train(env1_m8, tiny(12, algo="irmp"), None, progress=False)


def test_ceiling_under_8_moves_is_played_and_dominates(env1, env1_m8):
    states = evaluation_states(env1_m8, n=30, seed=5, positions="cells", max_distance=3.0)
    ceil8 = loop_ceiling(env1_m8, states)
    assert play_pursuer(env1_m8, CeilingPolicy(env1_m8), states).tolist() == ceil8.tolist()
    assert (ceil8 >= loop_ceiling(env1, states)).all()
    cont = evaluation_states(env1_m8, n=20, seed=6)
    assert (play_pursuer(env1_m8, pursuer_from_net(env1_m8), cont) <= loop_ceiling(env1_m8, cont)).all()


def pursuer_from_net(task):
    from learners.nets import NetPolicy

    return NetPolicy(net(2, n_out=9), "pursuer", "net", n_actions=9)


def test_cli_moves_8_train_and_rl_eval_scenarios(tmp_path, capsys):
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.analysis.scenario import load_scenario

    run = tmp_path / "run"
    argv = ["train", "rl", "env1", "--moves", "8", "--episodes", "12", "--out", str(run), "--no-progress", "--json"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["label"] == "rmp-generalized"
    ckpt = run / "best.safetensors"
    assert main(["rl-eval", "env1", "--policy", f"RMP={ckpt}", "--states", "8", "--positions", "cells",
                 "--out", str(tmp_path / "eval")]) == 2
    assert "field 'moves' = 8, expected 4" in capsys.readouterr().err
    assert main(["rl-eval", "env1", "--moves", "8", "--policy", f"RMP={ckpt}", "--states", "8", "--positions",
                 "cells", "--out", str(tmp_path / "eval"), "--write-scenarios", str(tmp_path / "scn")]) == 0
    capsys.readouterr()
    scn = load_scenario(tmp_path / "scn" / "rmp-cells.toml")
    assert scn.rules.moves == 8
    rep = json.loads((tmp_path / "eval" / "evaluation-cells.json").read_text())
    res = run_scenario(scn)
    assert (res.escape.shape[0] == 8) and rep["policies"]["RMP"]["games"] == 8
    assert main(["train", "rl", "env1", "--moves", "6", "--no-progress", "--out", str(tmp_path / "x")]) == 2
    assert "'--moves' = 6: must be 4 or 8" in capsys.readouterr().err
