"""Pursuer-RL training (Algorithms 3-5): the update's direction, the best-weights rule,
reproducibility, resume, run folders and checkpoints."""

from __future__ import annotations

import copy
import csv
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

import learners.rl.train as rl_train
from learners.nets import CheckpointError, NetPolicy, load_checkpoint, save_checkpoint
from learners.rl.config import HyperOverrides, RLConfig
from learners.rl.episodes import LoopEpisodes, Rollout, collect, evaluate_greedy, policy_dist
from learners.rl.evaluate import play_pursuer
from learners.rl.ppo import gae_targets, ppo_update
from learners.rl.task import RLConfigError, evaluation_states, load_task
from learners.rl.train import build_learner, reinforce_update, selection_states, train
from learners.runs import RunDirError
from pe_game.policies import PolicyContext, PolicyError, make_policy
from tests.learners.rl_helpers import net, stay, tiny


@pytest.fixture(scope="module")
def env1():
    return load_task("env1")


@pytest.fixture(scope="module")
def env3():
    return load_task("env3")


def _strip(curve):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in curve]


# -- the update moves the policy the right way ----------------------------------------------------


def _two_action_rollout(returns: tuple[float, float], behaviour: torch.Tensor) -> Rollout:
    """Two one-step episodes from the same input, stay or right legal: action 0 earns
    ``returns[0]``, action 1 ``returns[1]``; the cap is reached (no next decision)."""
    obs = torch.tensor([[[1.5, 1.5, 0.5, 0.5]], [[1.5, 1.5, 0.5, 0.5]]])
    mask = torch.tensor([[[True, True, False, False, False]]] * 2)
    return Rollout(obs=obs, mask=mask, action=torch.tensor([[0], [1]]), reward=torch.tensor([[returns[0]], [returns[1]]]),
                   valid=torch.ones(2, 1, dtype=torch.bool), behaviour=behaviour, other=torch.zeros(2, 1, dtype=torch.bool),
                   next_obs=obs.clone())


def _probs(learner, roll):
    with torch.no_grad():
        return policy_dist(learner.actor, roll.obs[:, 0], roll.mask[:, 0]).probs[0, :2].tolist()


def test_reinforce_update_raises_the_better_action(env1):
    """Both actions are rewarded, action 0 more: its probability rises, action 1's falls.
    A flipped loss sign (gradient ascent on the loss) moves both the other way."""
    cfg = RLConfig(hyper=HyperOverrides(alpha=1e-3))
    learner = build_learner(cfg, env1, rl_train.hyperparameters(cfg, env1), None)
    roll = _two_action_rollout((1.0, 0.25), torch.ones(2, 1))
    before = _probs(learner, roll)
    loss = reinforce_update(learner, roll, 0.99, cfg)
    after = _probs(learner, roll)
    assert after[0] > before[0] + 1e-4 and after[1] < before[1] - 1e-4
    assert loss == pytest.approx(-(1.0 * np.log(before[0]) + 0.25 * np.log(before[1])) / 2, rel=1e-5)


def test_ppo_update_raises_the_better_action(env1):
    """The same hand-built batch through the PPO update (behaviour = the current policy)."""
    cfg = RLConfig(variants=("ppo",), ppo_epochs=1, ppo_minibatches=1, hyper=HyperOverrides(alpha=1e-3))
    learner = build_learner(cfg, env1, rl_train.hyperparameters(cfg, env1), None)
    roll = _two_action_rollout((1.0, 0.25), torch.ones(2, 1))
    before = _probs(learner, roll)
    roll.behaviour = torch.tensor([[before[0]], [before[1]]])
    adv, _ = gae_targets(roll, learner.critic, 0.99, 0.95)
    assert adv[0, 0, 0] > adv[1, 0, 0]  # same state, higher return
    ppo_update(learner.ppo_loss, learner.opt, learner.params, roll, learner.critic, cfg, 0.99, np.random.default_rng(0))
    after = _probs(learner, roll)
    assert after[0] > before[0] + 1e-4 and after[1] < before[1] - 1e-4


# -- the best-weights rule -------------------------------------------------------------------------


def test_best_weights_are_the_strict_best_and_ties_keep_the_earlier(env1, tmp_path, monkeypatch):
    """A scripted sequence of test rewards: the kept weights are those evaluated at the first
    strict maximum (update 4 of 3, 5, 5, 4, 7, 7, 2), in memory and in best.safetensors."""
    script = [3.0, 5.0, 5.0, 4.0, 7.0, 7.0, 2.0]
    seen = []

    def scripted(task, net, states):
        seen.append(copy.deepcopy(net.state_dict()))
        return np.full(len(states), script[len(seen) - 1])

    monkeypatch.setattr(rl_train, "evaluate_greedy", scripted)
    res = train(env1, tiny(episodes=84, seed=2), None, progress=False)
    assert len(seen) == 7
    assert res.best_test == 7.0 and res.best_update == 4
    assert [r["best_test_reward"] for r in res.curve] == [3.0, 5.0, 5.0, 5.0, 7.0, 7.0, 7.0]
    assert all(torch.equal(v, seen[4][k]) for k, v in res.net.state_dict().items())
    assert any(not torch.equal(seen[4][k], seen[5][k]) for k in seen[4])  # the weights did move on
    seen.clear()
    train(env1, tiny(episodes=84, seed=2), tmp_path / "run", progress=False)
    saved, meta = load_checkpoint(tmp_path / "run" / "best.safetensors")
    assert all(torch.equal(v, seen[4][k]) for k, v in saved.state_dict().items())
    assert meta["best_test_reward"] == 7.0 and meta["best_update"] == 4 and meta["episodes_seen"] == 60


def test_tiny_runs_return_weights_that_score_their_best(env1):
    for algo in ("rmp", "irmp", "mrmp"):
        res = train(env1, tiny(episodes=36, algo=algo, seed=1), None, progress=False, smp_net=net(4))
        assert len(res.curve) == 3
        assert evaluate_greedy(env1, res.net, env1.test_states).mean() == pytest.approx(res.best_test)


def test_select_states_join_the_test_states(env1):
    cfg = tiny(episodes=24, select_states=10)
    states = selection_states(cfg, env1)
    assert len(states) == 16 and np.array_equal(states[:6], env1.test_states)
    extra = states[6:]
    assert (env1.game.snap(extra[:, 2:]) >= 0).all()  # cells (the default select_positions)
    assert (np.linalg.norm(extra[:, :2] - extra[:, 2:], axis=1) <= env1.evaluation_distance + 1e-9).all()
    assert not np.array_equal(extra, evaluation_states(env1, n=10, positions="cells"))  # never the evaluation set
    res = train(env1, cfg, None, progress=False)
    assert evaluate_greedy(env1, res.net, states).mean() == pytest.approx(res.best_test)


# -- the algorithms --------------------------------------------------------------------------------


def test_alg4_starts_from_the_smp_weights_and_leaves_them(env1):
    smp = net(11)
    before = {k: v.clone() for k, v in smp.state_dict().items()}
    cfg = RLConfig(algo="irmp")
    learner = build_learner(cfg, env1, rl_train.hyperparameters(cfg, env1), smp)
    assert learner.net is not smp
    assert all(torch.equal(learner.net.state_dict()[k], before[k]) for k in before)
    train(env1, tiny(algo="irmp"), None, progress=False, smp_net=smp)
    assert all(torch.equal(smp.state_dict()[k], before[k]) for k in before)  # the SMP stays frozen


def test_alg5_with_eps_one_plays_the_smp_master(env1):
    smp = net(5)
    cfg = tiny(algo="mrmp", states="fixed")
    cfg = replace(cfg, hyper=replace(cfg.hyper, eps_max=1.0, eps_min=1.0))
    res = train(env1, cfg, None, progress=False, smp_net=smp)
    want = play_pursuer(env1, NetPolicy(smp, "pursuer", masked=False), env1.s0[None])[0]
    assert [r["batch_reward"] for r in res.curve] == [float(want)] * 3
    assert all(r["other_fraction"] == 1.0 for r in res.curve)


def test_same_seed_same_curve(env1):
    def curve(seed):
        return _strip(train(env1, tiny(episodes=48, seed=seed), None, progress=False).curve)

    a = curve(3)
    assert a == curve(3) and a != curve(4)


# -- run folders, checkpoints, resume -------------------------------------------------------------


def test_run_folder_checkpoint_resume_and_refusal(env1, tmp_path):
    cfg = tiny(episodes=72, seed=5)
    full = train(env1, cfg, tmp_path / "full", progress=False)
    part = train(env1, cfg, tmp_path / "part", progress=False, stop_after=3)
    assert part.interrupted and len(part.curve) == 3
    best_before = (tmp_path / "part" / "best.safetensors").read_bytes()
    n, meta = load_checkpoint(tmp_path / "part" / "best.safetensors")
    assert evaluate_greedy(env1, n, env1.test_states).mean() == pytest.approx(meta["best_test_reward"])
    with pytest.raises(RunDirError, match="--resume"):
        train(env1, cfg, tmp_path / "part", progress=False)
    resumed = train(env1, cfg, tmp_path / "part", progress=False, resume=True)
    assert _strip(resumed.curve) == _strip(full.curve) and resumed.best_test == full.best_test
    assert all(torch.equal(v, full.net.state_dict()[k]) for k, v in resumed.net.state_dict().items())
    if resumed.best_update < 3:  # the best came before the interruption: the file is untouched
        assert (tmp_path / "part" / "best.safetensors").read_bytes() == best_before
    with (tmp_path / "part" / "curve.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 6
    summary = json.loads((tmp_path / "part" / "summary.json").read_text())
    assert summary["updates"] == 6 and summary["best_test_reward"] == full.best_test
    assert summary["thesis_training_hours"] == 9.21  # thesis Table 5.4, env1 generalized RMP
    assert (tmp_path / "part" / "curve.png").stat().st_size > 1000
    meta = load_checkpoint(tmp_path / "full" / "best.safetensors")[1]
    assert meta["map_digest"] == env1.map_digest and meta["agent"] == "pursuer" and meta["algo"] == "rmp"
    assert meta["settings"]["hyper"]["batch_size"] == 12 and meta["settings"]["hyper"]["gamma"] == 0.99
    with pytest.raises(RunDirError, match="algo"):
        train(env1, replace(cfg, algo="mrmp"), tmp_path / "full", progress=False, smp_net=net(0))
    with pytest.raises(RunDirError):
        train(env1, cfg, tmp_path / "empty", progress=False, resume=True)


def test_a_folder_of_an_older_pe_game_refuses_resume_in_one_line(env1, tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    (out / "run.json").write_text(json.dumps({"identity": {"settings": {"algo": "rmp"}}}))
    (out / "resume.pt").write_bytes(b"old torch pickle")
    with pytest.raises(RunDirError, match="older pe-game.*start again with --overwrite") as err:
        train(env1, tiny(episodes=12), out, progress=False, resume=True)
    assert "\n" not in str(err.value)
    res = train(env1, tiny(episodes=12), out, progress=False, overwrite=True)
    assert len(res.curve) == 1 and not (out / "resume.pt").exists()


def test_ppo_variant_resumes_exactly(env1, tmp_path):
    cfg = replace(tiny(episodes=36, seed=1, variants=("ppo", "entropy")), ppo_epochs=2, ppo_minibatches=2)
    part = train(env1, cfg, tmp_path / "ppo", progress=False, stop_after=2)
    assert part.interrupted and len(part.curve) == 2
    again = train(env1, cfg, tmp_path / "ppo", progress=False, resume=True)  # the critic resumes too
    ref = train(env1, cfg, None, progress=False)
    assert [r["loss"] for r in again.curve] == [r["loss"] for r in ref.curve]


def test_gae_targets_terminal_and_truncation(env1):
    """Losing sight is terminal (no bootstrap); reaching the cap bootstraps the next value."""

    class Const(torch.nn.Module):
        def forward(self, x):
            return torch.full((len(x), 1), 10.0)

    roll = collect(LoopEpisodes(env1), env1.s0[None], stay)  # rewards 1, 1, 0 (sight lost at step 3)
    _, target = gae_targets(roll, Const(), 0.5, 1.0)
    assert target[0, :, 0].tolist() == pytest.approx([1.5, 1.0, 0.0])  # lambda 1: the Monte-Carlo return
    roll = collect(LoopEpisodes(replace(env1, cap=2)), env1.s0[None], stay)  # rewards 1, 1, then the cap
    _, target = gae_targets(roll, Const(), 0.5, 1.0)
    assert target[0, :, 0].tolist() == pytest.approx([1 + 0.5 * (1 + 0.5 * 10), 1 + 0.5 * 10])


def test_rl_policy_kind_and_smp_for_another_map(env1, env3, tmp_path):
    res = train(env1, tiny(episodes=24), tmp_path / "run", progress=False)
    spec = {"kind": "rl", "checkpoint": str(tmp_path / "run" / "best.safetensors")}
    pol = make_policy(spec, PolicyContext("pursuer", env1.game.map, 1))
    states = evaluation_states(env1, n=20, seed=1)
    assert play_pursuer(env1, pol, states).tolist() == evaluate_greedy(env1, res.net, states).astype(int).tolist()
    with pytest.raises(PolicyError, match="map_digest"):
        make_policy(spec, PolicyContext("pursuer", env3.game.map, 1))
    with pytest.raises(PolicyError, match="pursuer only"):
        make_policy(spec, PolicyContext("evader", env1.game.map, 1))
    # an SMP pursuer trained on env3 cannot initialise or guide an env1 run
    smp3 = tmp_path / "smp3.safetensors"
    save_checkpoint(smp3, net(0), {"map": "env3", "map_digest": env3.map_digest, "res": 1, "rule": "thesis",
                                   "pursuer_stay": True, "agent": "pursuer"})
    for algo in ("irmp", "mrmp"):
        with pytest.raises(CheckpointError, match="map_digest"):
            train(env1, tiny(algo=algo, smp=str(smp3)), None, progress=False)
    with pytest.raises(RLConfigError, match="not found"):
        train(env1, tiny(algo="irmp", smp=str(tmp_path / "missing.safetensors")), None, progress=False)


def test_bad_configuration_values_are_named(env1):
    with pytest.raises(RLConfigError, match="larger than the 12 handpicked"):
        train(env1, tiny(batch=13, states="handpicked"), None, progress=False)
    with pytest.raises(RLConfigError, match="'variants' = 'iw'"):
        train(env1, tiny(variants=("iw",)), None, progress=False)
    with pytest.raises(RLConfigError, match="'inputs' = 'normalized'"):
        train(env1, tiny(inputs="normalized"), None, progress=False)
    with pytest.raises(RLConfigError, match="'episodes' = 0"):
        train(env1, tiny(episodes=0), None, progress=False)


def test_bench_quick():
    out = rl_train.bench(type("A", (), {"quick": True})())
    assert [r["algo"] for r in out["rows"]] == ["rmp", "irmp", "mrmp"]
    assert all(r["seconds"] > 0 and r["episodes"] == 120 for r in out["rows"])
