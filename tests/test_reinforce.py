"""Pursuer deep RL (thesis chapter 5, Algorithms 3-5): schedule, returns, loss, episodes, the
exact ceiling, the best-weights rule, reproducibility, resume, checkpoints and bad input."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from learners.nets import ThesisMLP
from learners.reinforce import (
    Behaviour,
    CeilingPolicy,
    LoopEpisodes,
    NetPolicy,
    RunDirError,
    Settings,
    _new_net,
    collect,
    discounted_returns,
    epsilon,
    evaluate_greedy,
    greedy_actions,
    load_rl_checkpoint,
    loop_ceiling,
    make_actor,
    reinforce_loss,
    train,
)
from learners.rl_config import (
    Hyperparameters,
    RLConfigError,
    evaluation_states,
    generalized_states,
    load_rl_config,
    parse_rl_config,
    with_loop,
)
from learners.rl_eval import play_pursuer, time_in_view
from pe_game.game import play
from pe_game.policies import PolicyContext, PolicyError, make_policy


@pytest.fixture(scope="module")
def env1():
    return load_rl_config("env1")


@pytest.fixture(scope="module")
def env3():
    return load_rl_config("env3")


def _net(seed: int = 0) -> ThesisMLP:
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        return ThesisMLP(5)


class StayPolicy:
    agent, name = "pursuer", "stay"

    def reset(self, n, seed=None):
        pass

    def act(self, obs, mask):
        return np.zeros(len(obs), dtype=np.int64)


def _tiny(task, episodes=36, batch=12, **kw) -> Settings:
    hp = replace(task.hyperparameters, episodes=episodes, batch_size=batch)
    return Settings(hyper=hp, **kw)


# -- schedule, returns, loss ----------------------------------------------------------------------


def test_epsilon_schedule_matches_thesis_formula():
    hp = Hyperparameters(eps_max=1.0, eps_min=0.1, decay=0.001)
    assert epsilon(0, hp) == pytest.approx(1.0)
    assert epsilon(1000, hp) == pytest.approx(0.1 + 0.9 * math.exp(-1))  # 0.43109
    assert epsilon(1000, hp) == pytest.approx(0.431091, abs=1e-6)
    e = epsilon(np.arange(0, 20000, 500), hp)
    assert np.all(np.diff(e) < 0) and e[-1] == pytest.approx(0.1, abs=1e-4)


def test_returns_by_hand():
    # two padded episodes: rewards 1, 1, 1, 0 (escape at the 4th step) and 1, 0
    r = torch.tensor([[1.0, 1.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    G = discounted_returns(r, 0.5)
    assert torch.allclose(G, torch.tensor([[1.75, 1.5, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0]]))
    G99 = discounted_returns(r, 0.99)
    assert G99[0, 0].item() == pytest.approx(1 + 0.99 + 0.99**2)


def test_loss_and_gradient_by_hand():
    # one decision, two legal actions with equal logits, action 0 taken, G = 2:
    # loss = -log(0.5) * 2, d loss / d logits = -G (onehot - p) = [-1, 1]
    z = torch.zeros(1, 2, requires_grad=True)
    lp = torch.log_softmax(z, dim=1)[:, :1]
    loss = reinforce_loss(lp, torch.tensor([[2.0]]), torch.tensor([[True]]))
    assert loss.item() == pytest.approx(2 * math.log(2))
    loss.backward()
    assert torch.allclose(z.grad, torch.tensor([[-1.0, 1.0]]))
    # padded steps contribute nothing; the batch mean divides by the number of episodes
    lp2 = torch.tensor([[-1.0, -2.0], [-3.0, -4.0]])
    G2 = torch.tensor([[1.0, 1.0], [2.0, 5.0]])
    valid = torch.tensor([[True, True], [True, False]])
    assert reinforce_loss(lp2, G2, valid).item() == pytest.approx(-(-1 - 2 - 6) / 2)
    w = torch.tensor([[0.5, 1.0], [1.0, 1.0]])
    assert reinforce_loss(lp2, G2, valid, w).item() == pytest.approx(-(-0.5 - 2 - 6) / 2)


def test_tiny_episode_rewards_returns_loss(env1):
    """s0 with a pursuer that stays in its corner: in view after steps 1, 2, lost at step 3."""
    env = LoopEpisodes(env1)
    roll = collect(
        env,
        env1.s0[None],
        lambda o, m: (np.zeros(len(o), dtype=np.int64), np.ones(len(o)), np.zeros(len(o), bool)),
    )
    assert roll.reward.tolist() == [[1.0, 1.0, 0.0]]
    assert roll.obs[0, 0].tolist() == [
        2.5,
        1.5,
        0.5,
        0.5,
    ]  # evader already moved to the next loop cell
    G = discounted_returns(roll.reward, 0.99)
    assert G.tolist()[0] == pytest.approx([1.99, 1.0, 0.0])
    # the same game through pe_game.game.play: escape at step 3 = time in view 2
    res = play(
        env1.game,
        make_policy({"kind": "loop", "loop": env1.loop}, PolicyContext("evader", env1.game.map, 1)),
        StayPolicy(),
        env1.s0[None, :2],
        env1.s0[None, 2:],
        env1.cap,
    )
    assert res.escape.tolist() == [3] and time_in_view(res.escape, env1.cap).tolist() == [2]
    # loss of a uniform policy over the legal moves (stay, right, down at the corner): log(1/3)
    net = torch.nn.Linear(4, 5)
    torch.nn.init.zeros_(net.weight)
    torch.nn.init.zeros_(net.bias)
    dist = make_actor(net).get_dist(
        __import__("tensordict").TensorDict(
            observation=roll.obs[0], action_mask=roll.mask[0], batch_size=[3]
        )
    )
    lp = dist.log_prob(roll.action[0])[None]
    assert lp[0].tolist() == pytest.approx([math.log(1 / 3)] * 3)
    assert reinforce_loss(lp, G, roll.valid).item() == pytest.approx(-math.log(1 / 3) * 2.99)


# -- episodes and the ceiling -------------------------------------------------------------------


@pytest.mark.parametrize("positions", ["continuous", "cells"])
def test_batched_episodes_match_play(env1, positions):
    """The training rollout (LoopEpisodes) is the slow twin of pe_game.game.play + LoopPolicy."""
    states = evaluation_states(env1, n=60, seed=3, positions=positions)
    net = _net(7)
    fast = evaluate_greedy(env1, net, states)
    slow = play_pursuer(env1, NetPolicy(net), states)
    assert fast.tolist() == slow.tolist()


def test_ceiling_on_cells_is_played_exactly_and_bounds_others(env1, env3):
    for task, n in ((env1, 80), (env3, 60)):
        states = evaluation_states(task, n=n, seed=5, positions="cells")
        ceil = loop_ceiling(task, states)
        assert play_pursuer(task, CeilingPolicy(task), states).tolist() == ceil.tolist()
        dmp = play_pursuer(
            task, make_policy("dmp", PolicyContext("pursuer", task.game.map, 1)), states
        )
        rnd = play_pursuer(task, NetPolicy(_net(1)), states)
        assert (ceil >= dmp).all() and (ceil >= rnd).all() and (ceil <= task.cap).all()


def test_ceiling_values(env1, env3):
    # env1 test states: the DMP pursuer scores 33, 33, 8, 8, 5, 33 (mean 20 = the thesis' footnote 6),
    # and nothing does better
    assert loop_ceiling(env1, env1.test_states).tolist() == [33, 33, 8, 8, 5, 33]
    dmp = make_policy("dmp", PolicyContext("pursuer", env1.game.map, 1))
    assert play_pursuer(env1, dmp, env1.test_states).mean() == pytest.approx(
        env1.thesis["dmp_test_mean"]
    )
    assert loop_ceiling(env3, env3.test_states).tolist() == [101] * 7
    # every hand-picked state can be kept in view to the cap (the documented choice)
    assert (loop_ceiling(env1, env1.handpicked_states) == env1.cap).all()
    # env1 cell evaluation states all reach the cap; env3 (distance <= 3) averages about 94
    assert (loop_ceiling(env1, evaluation_states(env1, positions="cells")) == 33).all()
    assert 92 < loop_ceiling(env3, evaluation_states(env3, positions="cells")).mean() < 95


def test_ceiling_continuous_bounds_play(env1):
    states = evaluation_states(env1, n=40, seed=9)
    ceil = loop_ceiling(env1, states)
    for pol in (
        NetPolicy(_net(2)),
        make_policy("dmp", PolicyContext("pursuer", env1.game.map, 1)),
        StayPolicy(),
    ):
        assert (play_pursuer(env1, pol, states) <= ceil).all()


def test_state_samplers_are_seeded_and_valid(env1):
    a = generalized_states(env1, 160, 0)
    b = generalized_states(env1, 160, 0)
    assert np.array_equal(a, b) and len(a) == 160
    assert not np.array_equal(a, generalized_states(env1, 160, 1))
    assert env1.game.visible(a[:, 2:], a[:, :2]).all() and (env1.loop_phase(a[:, :2]) >= 0).all()
    ev = evaluation_states(env1)
    assert len(ev) == 160 and (np.linalg.norm(ev[:, :2] - ev[:, 2:], axis=1) <= 1 + 1e-9).all()
    cells = evaluation_states(env1, positions="cells")
    assert (env1.game.snap(cells[:, 2:]) >= 0).all()


# -- the algorithms -------------------------------------------------------------------------------


def test_alg5_with_eps_one_plays_the_master(env1):
    master = make_policy("dmp", PolicyContext("pursuer", env1.game.map, 1))
    states = evaluation_states(env1, n=30, seed=2)
    rng = np.random.default_rng(0)
    roll = collect(
        LoopEpisodes(env1), states, Behaviour("mrmp", make_actor(_net(3)), np.ones(30), rng, master)
    )
    v = roll.valid
    want = master.act(roll.obs[v].numpy(), roll.mask[v].numpy().astype(np.int8))
    assert roll.action[v].tolist() == want.tolist() and roll.other[v].all()
    # through train(): with eps fixed at 1 every batch reward is the master's time in view from s0
    s = _tiny(env1, algo="mrmp", states="fixed")
    s = replace(s, hyper=replace(s.hyper, eps_max=1.0, eps_min=1.0))
    res = train(env1, s, None, progress=False, master=master)
    assert [r["batch_reward"] for r in res.curve] == [33.0] * 3
    assert all(r["other_fraction"] == 1.0 for r in res.curve)


def test_alg3_explores_uniformly_over_legal_moves(env1):
    states = np.repeat(env1.s0[None], 400, axis=0)
    rng = np.random.default_rng(1)
    b = Behaviour("rmp", make_actor(_net(0)), np.ones(400), rng)
    env = LoopEpisodes(env1)
    env.start(states)
    obs, mask = env.observe()
    a, mu, other = b(obs, mask)
    assert other.all() and set(a.tolist()) == {0, 1, 4}  # corner (0, 0): stay, right, down
    assert np.allclose(mu, 1 / 3)
    assert min(np.bincount(a, minlength=5)[[0, 1, 4]]) > 100


def test_alg4_starts_from_the_smp_weights(env1):
    smp = _net(11)
    before = {k: v.clone() for k, v in smp.state_dict().items()}
    net = _new_net(Settings(algo="irmp"), env1, smp)
    assert net is not smp
    assert all(torch.equal(net.state_dict()[k], before[k]) for k in before)
    train(env1, _tiny(env1, algo="irmp"), None, progress=False, smp_net=smp)
    assert all(torch.equal(smp.state_dict()[k], before[k]) for k in before)  # the SMP stays frozen


@pytest.mark.parametrize("algo", ["rmp", "irmp", "mrmp"])
def test_tiny_run_keeps_the_best_weights(env1, algo):
    res = train(
        env1, _tiny(env1, episodes=60, algo=algo, seed=1), None, progress=False, smp_net=_net(4)
    )
    tests = [r["test_reward"] for r in res.curve]
    assert len(res.curve) == 5 and res.best_test == max(tests)
    assert tests.index(res.best_test) == res.best_update  # the first time the best was reached
    again = evaluate_greedy(env1, res.net, env1.test_states).mean()
    assert again == pytest.approx(res.best_test)


def test_same_seed_same_curve(env1):
    def curve(seed):
        res = train(
            env1, _tiny(env1, episodes=48, seed=seed, variants=("iw",)), None, progress=False
        )
        return [{k: v for k, v in r.items() if k != "seconds"} for r in res.curve]

    a, b = curve(3), curve(3)
    assert a == b
    assert a != curve(4)


def test_variants_run_and_change_the_update(env1):
    base = train(env1, _tiny(env1, episodes=24, seed=2), None, progress=False).curve
    for v in (("whiten",), ("baseline",), ("entropy",), ("iw", "whiten")):
        other = train(
            env1, _tiny(env1, episodes=24, seed=2, variants=v), None, progress=False
        ).curve
        assert other[0]["batch_reward"] == base[0]["batch_reward"]  # same first batch (same seed)
        assert other[0]["loss"] != base[0]["loss"]


# -- run directories, checkpoints, resume ---------------------------------------------------------


def test_run_dir_checkpoint_resume_and_refusal(env1, tmp_path):
    s = _tiny(env1, episodes=72, seed=5)
    full = train(env1, s, tmp_path / "full", progress=False)
    part = train(env1, s, tmp_path / "part", progress=False, stop_after=3)
    assert part.interrupted and len(part.curve) == 3
    best_before = (tmp_path / "part" / "best.safetensors").read_bytes()
    net, meta = load_rl_checkpoint(tmp_path / "part" / "best.safetensors")
    assert evaluate_greedy(env1, net, env1.test_states).mean() == pytest.approx(
        meta["best_test_reward"]
    )
    with pytest.raises(RunDirError, match="already holds this run"):
        train(env1, s, tmp_path / "part", progress=False)
    resumed = train(env1, s, tmp_path / "part", progress=False, resume=True)
    strip = [{k: v for k, v in r.items() if k != "seconds"} for r in resumed.curve]
    assert strip == [{k: v for k, v in r.items() if k != "seconds"} for r in full.curve]
    assert resumed.best_test == full.best_test
    if resumed.best_update < 3:  # the best came before the interruption: the file is untouched
        assert (tmp_path / "part" / "best.safetensors").read_bytes() == best_before
    with (tmp_path / "part" / "train.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 6
    summary = json.loads((tmp_path / "part" / "summary.json").read_text())
    assert summary["updates"] == 6 and summary["best_test_reward"] == full.best_test
    assert (tmp_path / "part" / "curve.png").stat().st_size > 1000
    meta = load_rl_checkpoint(tmp_path / "full" / "best.safetensors")[1]
    assert (
        meta["map_digest"] == env1.map_digest
        and meta["agent"] == "pursuer"
        and meta["algo"] == "rmp"
    )
    assert meta["settings"]["hyper"]["batch_size"] == 12 and meta["res"] == 1
    with pytest.raises(RunDirError, match="different run"):
        train(env1, replace(s, algo="mrmp", master="dmp"), tmp_path / "full", progress=False)
    with pytest.raises(RunDirError, match="nothing to resume"):
        train(env1, s, tmp_path / "empty", progress=False, resume=True)


def test_rl_policy_kind_and_smp_for_another_map(env1, env3, tmp_path):
    from learners.nets import CheckpointError, save_checkpoint

    res = train(env1, _tiny(env1, episodes=24), tmp_path / "run", progress=False)
    ckpt = tmp_path / "run" / "best.safetensors"
    pol = make_policy(
        {"kind": "rl", "checkpoint": str(ckpt)}, PolicyContext("pursuer", env1.game.map, 1)
    )
    states = evaluation_states(env1, n=20, seed=1)
    assert (
        play_pursuer(env1, pol, states).tolist()
        == evaluate_greedy(env1, res.net, states).astype(int).tolist()
    )
    with pytest.raises(PolicyError, match="map_digest"):
        make_policy(
            {"kind": "rl", "checkpoint": str(ckpt)}, PolicyContext("pursuer", env3.game.map, 1)
        )
    with pytest.raises(PolicyError, match="pursuer only"):
        make_policy(
            {"kind": "rl", "checkpoint": str(ckpt)}, PolicyContext("evader", env1.game.map, 1)
        )
    # an SMP pursuer trained on env3 cannot initialise or guide an env1 run
    smp3 = tmp_path / "smp3.safetensors"
    save_checkpoint(
        smp3,
        _net(0),
        {
            "map": "env3",
            "map_digest": env3.map_digest,
            "res": 1,
            "rule": "thesis",
            "pursuer_stay": True,
            "agent": "pursuer",
        },
    )
    for algo in ("irmp", "mrmp"):
        with pytest.raises(CheckpointError, match="map_digest"):
            train(env1, _tiny(env1, algo=algo, smp=str(smp3)), None, progress=False)
    with pytest.raises(RLConfigError, match="not found"):
        train(
            env1,
            _tiny(env1, algo="irmp", smp=str(tmp_path / "missing.safetensors")),
            None,
            progress=False,
        )


# -- bad input ---------------------------------------------------------------------------------------


def test_bad_loops_and_states(env1):
    with pytest.raises(RLConfigError, match=r"loop\[2\].*not a free cell"):
        with_loop(env1, [[1, 1], [1, 2], [2, 2], [2, 1]])  # (2, 2) is inside the obstacle
    with pytest.raises(RLConfigError, match="4-adjacent"):
        with_loop(env1, [[0, 0], [0, 2], [1, 2], [1, 0]])
    with pytest.raises(RLConfigError, match="4-adjacent"):
        with_loop(env1, [[0, 0], [0, 1], [0, 2]])  # not closed
    data = __import__("tomllib").loads((__import__("pathlib").Path(env1.source)).read_text())
    bad = dict(data, test_states=[[1.5, 1.5, 2.5, 3.5]])  # pursuer inside the obstacle
    with pytest.raises(RLConfigError, match=r"test_states\[0\].*outside the free space"):
        parse_rl_config(bad, "bad.toml")
    bad = dict(data, test_states=[[0.5, 0.5, 1.5, 1.5]])  # evader off the loop
    with pytest.raises(RLConfigError, match=r"test_states\[0\].*loop cell"):
        parse_rl_config(bad, "bad.toml")
    with pytest.raises(RLConfigError, match="unknown"):
        parse_rl_config(dict(data, hyperparameters={"episodes": 5, "lr": 1.0}), "bad.toml")


def test_batch_larger_than_training_set(env1):
    with pytest.raises(RLConfigError, match="larger than the 12 handpicked"):
        train(env1, _tiny(env1, batch=13, states="handpicked"), None, progress=False)
    ok = train(
        env1,
        _tiny(env1, episodes=13, batch=13, states="handpicked", sampling="with"),
        None,
        progress=False,
    )
    assert len(ok.curve) == 1
    with pytest.raises(RLConfigError, match="variant 'ppo2'"):
        train(env1, _tiny(env1, variants=("ppo2",)), None, progress=False)


def test_cli_train_rl_smoke(tmp_path, capsys):
    from pe_game.cli import main

    out = tmp_path / "run"
    argv = [
        "train",
        "rl",
        "env1",
        "--algo",
        "rmp",
        "--episodes",
        "24",
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main(argv) == 0
    assert {"run.json", "train.csv", "curve.png", "best.safetensors", "summary.json"} <= {
        p.name for p in out.iterdir()
    }
    assert (
        main(
            [
                "train",
                "rl",
                "env1",
                "--algo",
                "mrmp",
                "--master",
                "dmp",
                "--episodes",
                "24",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 2
    )
    assert "different run" in capsys.readouterr().err
    assert main(argv + ["--resume"]) == 0
    assert (
        main(
            [
                "train",
                "rl",
                "env1",
                "--algo",
                "rmp",
                "--states",
                "handpicked",
                "--batch-size",
                "20",
                "--episodes",
                "40",
                "--no-progress",
                "--out",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
    assert "without replacement" in capsys.readouterr().err


def test_ppo_variant_runs_and_keeps_the_best(env1, tmp_path):
    s = _tiny(env1, episodes=36, seed=1, variants=("ppo", "entropy"))
    s = replace(s, ppo_epochs=2, ppo_minibatches=2)
    res = train(env1, s, tmp_path / "ppo", progress=False, stop_after=2)
    assert res.interrupted and len(res.curve) == 2
    again = train(env1, s, tmp_path / "ppo", progress=False, resume=True)  # the critic resumes too
    ref = train(env1, s, None, progress=False)
    assert [r["loss"] for r in again.curve] == [r["loss"] for r in ref.curve]
    assert again.best_test == max(r["test_reward"] for r in again.curve)
    with pytest.raises(RLConfigError, match="ppo"):
        train(env1, _tiny(env1, variants=("ppo", "whiten")), None, progress=False)


def test_gae_targets_terminal_and_truncation(env1):
    """Losing sight is terminal (no bootstrap); reaching the cap bootstraps the next value."""
    from learners.reinforce import gae_targets

    class Const(torch.nn.Module):
        def forward(self, x):
            return torch.full((len(x), 1), 10.0)

    env = LoopEpisodes(env1)
    stay = lambda o, m: (np.zeros(len(o), dtype=np.int64), np.ones(len(o)), np.zeros(len(o), bool))  # noqa: E731
    roll = collect(env, env1.s0[None], stay)  # rewards 1, 1, 0 (sight lost at step 3)
    adv, target = gae_targets(roll, Const(), 0.5, 1.0)
    # lambda = 1: target = Monte-Carlo return, no bootstrap after the terminal step
    assert target[0, :, 0].tolist() == pytest.approx([1.5, 1.0, 0.0])
    short = replace(env1, cap=2)
    roll = collect(LoopEpisodes(short), env1.s0[None], stay)  # rewards 1, 1, then the cap
    adv, target = gae_targets(roll, Const(), 0.5, 1.0)
    assert target[0, :, 0].tolist() == pytest.approx([1 + 0.5 * (1 + 0.5 * 10), 1 + 0.5 * 10])


def test_rl_eval_report_and_scenarios(env1, tmp_path):
    from learners.rl_eval import main

    train(env1, _tiny(env1, episodes=24), tmp_path / "run", progress=False)
    ckpt = tmp_path / "run" / "best.safetensors"
    out = tmp_path / "eval"
    assert (
        main(
            [
                "env1",
                "--rmp",
                str(ckpt),
                "--policy",
                f"other={ckpt}",
                "--states",
                "20",
                "--out",
                str(out),
                "--write-scenarios",
                str(tmp_path / "scn"),
            ]
        )
        == 0
    )
    rep = json.loads((out / "evaluation-cells.json").read_text())
    assert set(rep["policies"]) == {"RMP", "other", "DMP", "ceiling"}
    assert rep["policies"]["RMP"] == rep["policies"]["other"] | {"thesis_mean": 13.51}
    assert rep["policies"]["ceiling"]["mean"] == 33.0 and rep["policies"]["DMP"]["mean"] == 33.0
    assert sum(rep["policies"]["RMP"]["histogram"]) == 20
    for name in ("bars-cells.png", "box-cells.png", "hist-cells.png", "evaluation-continuous.md"):
        assert (out / name).stat().st_size > 100
    # the scenario files run through pe-game's scenario runner with the same games
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.analysis.scenario import load_scenario

    res = run_scenario(load_scenario(tmp_path / "scn" / "rmp-cells.toml"))
    states = evaluation_states(env1, n=20, positions="cells")
    assert np.allclose(res.initial, states)
    mine = play_pursuer(
        env1,
        make_policy(
            {"kind": "rl", "checkpoint": str(ckpt)}, PolicyContext("pursuer", env1.game.map, 1)
        ),
        states,
    )
    assert time_in_view(res.escape, env1.cap).tolist() == mine.tolist()


def test_bench_quick():
    from learners.reinforce import bench

    out = bench(type("A", (), {"quick": True})())
    assert [r["algo"] for r in out["rows"]] == ["rmp", "irmp", "mrmp"]
    assert all(r["seconds"] > 0 and r["episodes"] == 120 for r in out["rows"])


def test_select_states_join_the_test_states(env1):
    from learners.reinforce import SELECT_SEED_OFFSET

    res = train(env1, _tiny(env1, episodes=24, select_states=10), None, progress=False)
    extra = evaluation_states(
        env1, n=10, seed=SELECT_SEED_OFFSET + env1.evaluation_seed, positions="cells"
    )
    both = np.concatenate([env1.test_states, extra])
    assert evaluate_greedy(env1, res.net, both).mean() == pytest.approx(res.best_test)


def test_settings_round_trip_through_checkpoint_metadata():
    from learners.reinforce import settings_from_dict

    s = Settings(algo="mrmp", variants=("ppo", "entropy"), select_states=5, master="dmp")
    assert settings_from_dict(json.loads(json.dumps(s.to_dict()))).to_dict() == s.to_dict()


def test_all_actions_offers_five_moves_and_its_checkpoint_acts_unmasked(env1, tmp_path):
    # the thesis' Algorithm 3 line 11 read literally: all five moves, an illegal one stays put
    states = np.repeat(env1.s0[None], 400, axis=0)
    env = LoopEpisodes(env1, all_actions=True)
    env.start(states)
    obs, mask = env.observe()
    assert mask.all()  # the corner (0, 0) offers up and left too
    b = Behaviour("rmp", make_actor(_net(0)), np.ones(400), np.random.default_rng(1))
    a, mu, _ = b(obs, mask)
    assert set(a.tolist()) == {0, 1, 2, 3, 4} and np.allclose(mu, 1 / 5)
    p0 = env.p.copy()
    env.step(np.full(400, 2))  # up from the top row: illegal, the pursuer stays
    assert np.array_equal(env.p, p0)

    s = _tiny(env1, episodes=24, actions="all")
    assert s.label.endswith("+allactions") and Settings().to_dict().get("actions") is None
    res = train(env1, s, tmp_path / "run", progress=False)
    pol = make_policy(
        {"kind": "rl", "checkpoint": str(tmp_path / "run" / "best.safetensors")},
        PolicyContext("pursuer", env1.game.map, 1),
    )
    assert pol.masked is False
    eval_states = evaluation_states(env1, n=20, seed=1)
    assert (
        play_pursuer(env1, pol, eval_states).tolist()
        == evaluate_greedy(env1, res.net, eval_states, all_actions=True).astype(int).tolist()
    )
    with pytest.raises(RLConfigError, match="actions"):
        Settings(actions="some").validate()


def test_greedy_exploit_takes_the_argmax_of_pi_when_not_exploring(env1):
    # "an epsilon-greedy strategy as in Q-learning" (thesis 5.1) read literally: line 13 takes
    # the training policy's argmax; exploration (eps) stays uniform over the legal moves
    states = evaluation_states(env1, n=200, seed=5)
    env = LoopEpisodes(env1)
    env.start(states)
    obs, mask = env.observe()
    net = _net(2)
    want = greedy_actions(net, obs, mask)
    a, mu, other = Behaviour(
        "rmp", make_actor(net), np.zeros(200), np.random.default_rng(0), exploit="greedy"
    )(obs, mask)
    assert not other.any() and a.tolist() == want.tolist() and np.allclose(mu, 1.0)
    a, mu, other = Behaviour(
        "rmp", make_actor(net), np.full(200, 0.5), np.random.default_rng(0), exploit="greedy"
    )(obs, mask)
    assert other.any() and (~other).any()
    assert a[~other].tolist() == want[~other].tolist()
    n_legal = mask.sum(axis=1)
    assert np.allclose(mu, 0.5 / n_legal + 0.5 * (a == want))  # the behaviour probability of a

    s = _tiny(env1, episodes=24, exploit="greedy")
    assert s.label.endswith("+greedyexploit") and "exploit" not in Settings().to_dict()
    assert s.to_dict()["exploit"] == "greedy"
    train(env1, s, None, progress=False)
    with pytest.raises(RLConfigError, match="exploit"):
        Settings(exploit="argmax").validate()
    with pytest.raises(RLConfigError, match="ppo"):
        Settings(exploit="greedy", variants=("ppo",)).validate()
