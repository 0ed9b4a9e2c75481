"""Continuous-action scenarios: a continuous pursuer (the scripted ``towards``, a ``cppo``
checkpoint) against a discrete evader, the mean time in view; bad input is one line naming the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pe_game.analysis.evaluate import run_scenario, time_in_view
from pe_game.analysis.report import scenario_summary
from pe_game.analysis.scenario import load_scenario, parse_overrides
from pe_game.policies import PolicyError

VARIANTS = Path(__file__).resolve().parents[2] / "scenarios" / "variants"
HERE = Path(__file__).resolve()


def _load(*sets: str, name: str = "continuous.toml"):
    return load_scenario(VARIANTS / name, parse_overrides(list(sets)), allow_python=True)


def test_towards_pursuer_plays_the_continuous_evaluation_states():
    scn = _load()
    a = run_scenario(scn)
    assert a.games == 160 and (a.evader_name, a.pursuer_name) == ("loop-evader", "towards-pursuer")
    v = a.variant
    assert v["actions"] == "continuous" and v["r_max"] == 1.0 and v["horizon"] == 33
    assert v["mean_time_in_view"] == pytest.approx(float(time_in_view(a.escape, 33).mean()))
    assert v["mean_time_in_view"] > 30  # it stays within one step of the evader
    assert np.array_equal(a.escape, run_scenario(scn).escape)
    summary = scenario_summary(a)
    assert summary["definition"]["actions"] == "continuous" and summary["variant"] == v
    assert "actions" not in scenario_summary(run_scenario(load_scenario(VARIANTS / "moves8.toml",
                                                                        parse_overrides(["games=5"]))))["definition"]
    slow = run_scenario(_load("r_max=0.5"))  # half the evader's speed: it loses the evader
    assert slow.variant["mean_time_in_view"] < v["mean_time_in_view"]


def test_continuous_games_follow_the_continuous_env():
    from pe_game.envs.continuous import ContinuousTrackingEnv
    from pe_game.policies import PolicyContext, make_policy

    rows = np.loadtxt(VARIANTS.parent / "rl" / "env1" / "eval-continuous.csv", delimiter=",", skiprows=1)[::20]
    scn = _load(f"games={len(rows)}", "initial.mode=list", f"initial.states={rows.tolist()}")
    result = run_scenario(scn, record=True)
    assert result.trajectory.shape[1:] == (len(rows), 4)
    env = ContinuousTrackingEnv("env1", 1)
    towards = make_policy("towards", PolicyContext("pursuer", "env1", 1, r_max=1.0))
    for k, start in enumerate(result.initial):
        loop = make_policy(scn.evader, PolicyContext("evader", "env1", 1, game=env.game))
        loop.reset(1)
        obs, _ = env.reset(options={"state": start.tolist()})
        steps = 0
        while env.agents and steps < scn.horizon:
            a = int(loop.act(obs["evader_0"][None], None)[0])
            obs, *_ = env.step({"evader_0": (1.0, a * np.pi / 2)})
            obs, *_ = env.step({"pursuer_0": tuple(towards.act(obs["pursuer_0"][None])[0])})
            steps += 1
            assert np.allclose(env.positions, result.trajectory[steps, k], atol=1e-9), (k, steps)
        assert result.escape[k] == (-1 if env.agents else steps)


def _tiny_cppo(tmp_path: Path) -> Path:
    from learners.rl.continuous import CPPOConfig, GaussianHead, make_net, save_actor
    from learners.rl.task import load_task

    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    task = load_task("env1")
    cfg = CPPOConfig(warm_steps=0, updates=0, hidden=16, depth=1)
    actor = GaussianHead(make_net(task, cfg, 2), cfg.log_std)
    return save_actor(tmp_path / "best.safetensors", actor, task, cfg, {})


def test_cppo_checkpoint_plays_as_its_trainer_plays_it(tmp_path):
    from learners.rl.continuous import load_actor, play
    from learners.rl.task import load_task

    path = _tiny_cppo(tmp_path)
    scn = _load("pursuer.kind=cppo", f"pursuer.checkpoint='{tmp_path}'")
    result = run_scenario(scn)
    assert result.pursuer_name == "cppo-pursuer"
    actor, _ = load_actor(path)
    score = play(load_task("env1"), actor, result.initial, 1.0).score
    assert np.array_equal(time_in_view(result.escape, 33), score)


def test_a_missing_cppo_checkpoint_names_the_train_command(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # runs/ is relative to the working folder: none here
    with pytest.raises(PolicyError, match=r"'\{runs\}/rl/env1/cppo-s0/best.safetensors': runs/rl/env1/cppo-s0/"
                                          r"best.safetensors not found; train it with 'pe-game train cppo env1'$"):
        run_scenario(_load("pursuer.kind=cppo"))
    with pytest.raises(PolicyError, match=r"field 'checkpoint' = .*not found; train it with 'pe-game train cppo env1'") as info:
        run_scenario(_load("pursuer.kind=cppo", f"pursuer.checkpoint='{tmp_path}/none.safetensors'"))
    assert "\n" not in str(info.value)
    with pytest.raises(PolicyError, match=r"trained with r_max = 1.0, the game's r_max is 0.5"):
        _tiny_cppo(tmp_path)
        run_scenario(_load("pursuer.kind=cppo", f"pursuer.checkpoint='{tmp_path}'", "r_max=0.5"))


def make_too_far(params, ctx):
    """A continuous pursuer whose steps leave the box (for the refusal test)."""
    from pe_game.policies.continuous import TowardsPolicy

    class TooFar(TowardsPolicy):
        def act(self, obs, mask=None):
            out = super().act(obs, mask)
            out[:, 0] = 2.0
            return out

    return TooFar(ctx, ctx.r_max)


@pytest.mark.parametrize(
    "name,sets,match",
    [
        ("continuous.toml", ["pursuer.kind=dmp"], r"key 'pursuer.kind' = 'dmp': a scenario with actions = \"continuous\" "
                                                  r"needs a continuous pursuer"),
        ("continuous.toml", ["evader.kind=towards"], r"key 'evader.kind' = 'towards': .* plays a discrete evader"),
        ("continuous.toml", ["rules.moves=8"], r"key 'rules.moves' = 8: a scenario with actions = \"continuous\" plays "
                                               r"the default moves \(4\) only"),
        ("continuous.toml", ["rules.slip=0.1"], r"key 'rules.slip' = 0.1: .*default slip"),
        ("continuous.toml", ["rules.pursuers=2"], r"key 'rules.pursuers' = 2: .*default pursuers"),
        ("continuous.toml", ["output.exact_truth=true"], r"key 'output.exact_truth' = True: not computed"),
        ("continuous.toml", ["r_max=0"], r"key 'r_max' = 0: must be a number > 0"),
        ("continuous.toml", ["actions='hybrid'"], r"key 'actions' = 'hybrid': must be one of discrete, continuous"),
        ("moves8.toml", ["r_max=1.0"], r"key 'r_max' = 1.0: the largest continuous step is set only with actions"),
        ("moves8.toml", ["pursuer.kind=towards"], r"key 'pursuer.kind' = 'towards': a continuous-action kind plays only"),
        ("moves8.toml", ["pursuer.kind=cppo"], r"key 'pursuer.kind' = 'cppo': a continuous-action kind plays only"),
        ("continuous.toml", ["pursuer.kind=python", "pursuer.callable='pe_game.policies.builtin:make_random'"],
         r"key 'pursuer.kind' = 'python': built random-pursuer, which plays discrete actions; this scenario's pursuer "
         r"plays continuous ones"),
        ("continuous.toml", ["pursuer.kind=python", f"pursuer.callable='{HERE}:make_too_far'"],
         r"towards-pursuer: action \[2.0, .*\] of game 0 is outside the box r in \[0, 1.0\]"),
    ],
)
def test_what_continuous_scenarios_do_not_play_is_one_line(name, sets, match):
    with pytest.raises(ValueError, match=match) as info:
        run_scenario(_load(*sets, name=name))
    assert "\n" not in str(info.value)


def test_continuous_kinds_refuse_a_discrete_context():
    from pe_game.policies import PolicyContext, make_policy

    ctx = PolicyContext("pursuer", "env1", 1)
    with pytest.raises(PolicyError, match=r"policy kind 'towards' plays continuous actions .* actions = \"continuous\""):
        make_policy("towards", ctx)
    with pytest.raises(PolicyError, match=r"plays the pursuer only, not the evader"):
        make_policy("towards", PolicyContext("evader", "env1", 1, r_max=1.0))


def test_watch_replays_a_continuous_game(tmp_path, capsys):
    from pe_game.cli import main

    pytest.importorskip("pygame")
    out = tmp_path / "g.gif"
    assert main(["watch", str(VARIANTS / "continuous.toml"), "--game", "3", "--save", str(out)]) == 0
    assert out.is_file() and "towards-pursuer" in capsys.readouterr().out
