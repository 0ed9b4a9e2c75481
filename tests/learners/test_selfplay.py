"""Min-max self-play (learners.selfplay): exact cross-checks of the games and the update,
tiny-budget runs checked against independent exploitability computations, seeding, resume,
the ``selfplay`` policy kind in scenarios, and bad input.

The initial networks are small :class:`~learners.nets.ThesisMLP` s saved as SMP checkpoints at
the default path ``runs/smp/env1/res1/AGENT.safetensors`` under a temporary working folder, so
the runs go through the real loading path; every run is a few iterations of a few hundred games.
"""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from learners.nets import (
    NetPolicy,
    ThesisMLP,
    game_fields,
    greedy_actions,
    load_checkpoint,
    save_checkpoint,
)
from learners.runs import RunDirError, RunFolder
from learners.selfplay import (
    Decisions,
    SelfPlayConfig,
    SelfPlayError,
    collect,
    improved_table,
    make_env,
    measure,
    selfplay_loss,
    train,
)
from learners.selfplay.folder import CHECKPOINT_KIND
from pe_game.analysis.exploit import exploitability, policy_table, state_batch
from pe_game.cli import main as cli_main
from pe_game.game import Game
from pe_game.maps import load_map
from pe_game.policies import PolicyContext, PolicyError, make_policy
from pe_game.solver import INF, solve

TINY = {"episodes": 256, "minibatch": 128, "epochs": 1, "lr": 1e-3}
AGENTS = ("evader", "pursuer")


def tiny_net(agent: str, seed: int) -> ThesisMLP:
    torch.manual_seed(seed)
    return ThesisMLP(4 if agent == "evader" else 5, hidden=32, depth=2)


def save_player(path: Path, net: ThesisMLP, agent: str, map_name: str = "env1", res: int = 1) -> Path:
    meta = {"map": map_name, **game_fields(map_name, res, agent=agent), "kind": "smp"}
    return save_checkpoint(path, net, meta)


@pytest.fixture
def smp_dir(tmp_path, monkeypatch):
    """A working folder holding tiny 'SMPs' of env1 res 1 at the default paths."""
    monkeypatch.chdir(tmp_path)
    for i, agent in enumerate(AGENTS):
        save_player(tmp_path / "runs" / "smp" / "env1" / "res1" / f"{agent}.safetensors", tiny_net(agent, i), agent)
    return tmp_path


@pytest.fixture(scope="module")
def sol():
    return solve("env1", 1)


def nets_pair(seed: int = 0) -> dict:
    return {"evader": tiny_net("evader", seed), "pursuer": tiny_net("pursuer", seed + 1)}


def values(curve: list[dict]) -> list[dict]:
    """Curve rows without the wall-clock column."""
    return [{k: v for k, v in row.items() if k != "seconds"} for row in curve]


def policy_exploitability(sol, nets: dict, horizon: int) -> dict:
    """The summary of :func:`exploitability` of two networks read through the public Policy path."""
    pols = {a: NetPolicy(nets[a], a) for a in AGENTS}
    return exploitability(sol, evader=pols["evader"], pursuer=pols["pursuer"], horizon=horizon).summary(worst=0)


# -- exact cross-checks of the games ---------------------------------------------------------------


def test_greedy_games_reproduce_the_exact_best_response_values(sol):
    """torchrl rollouts of the greedy networks against the oracle's best responses score exactly
    the oracle's values: the baseline identity behind the advantages (ret == base)."""
    nets = nets_pair(3)
    tables = measure(sol, nets["evader"], nets["pursuer"], horizon=30)
    env = make_env(Game("env1", 1, solution=sol), episodes=300, horizon=30)
    dec = collect(env, sol, tables, np.random.default_rng(0), explore=False, focus=0.5)
    for agent in AGENTS:
        d = dec[agent]
        assert len(d.ret) == 300
        np.testing.assert_array_equal(d.ret, d.base)
        np.testing.assert_array_equal(d.action, d.greedy)
        assert (d.ret >= 1).all()  # every recorded decision is taken in a game still running
    e, p = dec["evader"].cells.T
    assert sol.visible[e, p].all() and (sol.E[e, p] != INF).all()  # the evader starts where E is finite


def test_explored_returns_never_beat_the_game_value(sol):
    """Against a best responder no first action does better than the solved game allows:
    evader returns >= min(E(s0), H); pursuer returns <= min(1 + E(e', p'), H)."""
    H = 40
    nets = nets_pair(5)
    tables = measure(sol, nets["evader"], nets["pursuer"], horizon=H)
    env = make_env(Game("env1", 1, solution=sol), episodes=400, horizon=H)
    dec = collect(env, sol, tables, np.random.default_rng(1))
    grid = sol.grid
    E = np.where(sol.E == INF, np.inf, sol.E.astype(np.float64))
    d = dec["evader"]
    sub = np.floor(d.obs * grid.res).astype(int)
    e0, p0 = grid.index[sub[:, 0], sub[:, 1]], grid.index[sub[:, 2], sub[:, 3]]
    assert (d.ret >= np.minimum(E[e0, p0], H)).all()
    assert (d.action != d.greedy)[d.mask.sum(axis=1) > 1].all()  # explores a non-greedy move
    d = dec["pursuer"]
    sub = np.floor(d.obs * grid.res).astype(int)
    e1, p = grid.index[sub[:, 0], sub[:, 1]], grid.index[sub[:, 2], sub[:, 3]]
    p1 = grid.pursuer_next[p, d.action]
    bound = np.where(sol.visible[e1, p1], np.minimum(1 + E[e1, p1], H), 1)
    assert (d.ret <= bound).all()


def test_pairwise_loss_pulls_up_the_better_action():
    """One Adam step on a decision whose explored action won raises its probability; one where
    the greedy action won raises the greedy one; a tie changes nothing."""
    obs = torch.tensor([[0.5, 0.5, 0.5, 1.5]])
    mask = torch.ones(1, 4, dtype=torch.bool)
    for adv, target in ((0.5, 2), (-0.5, 0)):
        net = tiny_net("evader", 0)
        before = torch.softmax(net(obs), 1)[0, target].item()
        opt = torch.optim.Adam(net.parameters(), lr=1e-2)
        loss = selfplay_loss(net, obs, mask, torch.tensor([2]), torch.tensor([0]), torch.tensor([adv]))
        opt.zero_grad()
        loss.backward()
        opt.step()
        assert torch.softmax(net(obs), 1)[0, target].item() > before
    net = tiny_net("evader", 0)
    loss = selfplay_loss(net, obs, mask, torch.tensor([2]), torch.tensor([0]), torch.tensor([0.0]))
    loss.backward()
    assert all(p.grad is None or not p.grad.any() for p in net.parameters())


def test_improved_table_writes_the_best_explored_action():
    greedy = np.zeros((3, 3), dtype=np.int64)
    cells = np.array([[0, 1], [0, 1], [2, 2], [1, 0]])
    dec = Decisions(np.zeros((4, 4), np.float32), np.ones((4, 4), bool), np.array([1, 3, 2, 1]),
                    np.zeros(4, np.int64), np.zeros(4), np.zeros(4), cells)
    table = improved_table(greedy, dec, np.array([0.2, 0.5, -0.1, 0.0], dtype=np.float32))
    expect = greedy.copy()
    expect[0, 1] = 3  # the larger of two improvements in one state
    np.testing.assert_array_equal(table, expect)
    assert not greedy.any()  # the input is not modified


def test_training_from_weak_networks_lowers_exact_exploitability(sol):
    """Four iterations from two untrained networks lower both players' exact exploitability,
    and NashConv by more than a quarter, measured independently of the trainer (the networks
    read through the Policy interface); an update towards the worse action of each pair raises it."""
    H = 30
    cfg = SelfPlayConfig(map="env1", iterations=4, horizon=H, episodes=1024, minibatch=128, epochs=4, lr=1e-2,
                         lr_decay=0, seed=0)
    init = nets_pair(0)
    before = policy_exploitability(sol, init, H)
    res = train(cfg, None, init=init)
    after = policy_exploitability(sol, res.nets, H)
    assert res.curve[0]["nash_conv"] == pytest.approx(before["nash_conv"], abs=1e-12)
    assert res.curve[-1]["nash_conv"] == pytest.approx(after["nash_conv"], abs=1e-12)
    assert before["nash_conv"] > 20  # the start is weak
    assert after["nash_conv"] < 0.75 * before["nash_conv"]
    for agent in AGENTS:
        assert after[agent]["mean_gap"] < before[agent]["mean_gap"] - 1.0, agent


# -- runs ------------------------------------------------------------------------------------------


def read_curve(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: (float(v) if v != "" else None) for k, v in row.items()} for row in csv.DictReader(fh)]


def test_tiny_cli_run_reports_the_exact_exploitability_of_its_players(smp_dir, sol, capsys):
    """The curve's first point is the exploitability of the initial SMPs and its last point that
    of the published final players, each computed here through the ``selfplay`` policy kind."""
    rc = cli_main(["train", "selfplay", "env1", "--iterations", "2", "--episodes", "256", "--set", "minibatch=128",
                   "--set", "epochs=1", "--set", "horizon=50", "--no-progress", "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    out = smp_dir / "runs" / "selfplay" / "env1" / "res1"
    assert summary["out"] == str(Path("runs/selfplay/env1/res1"))
    for name in ("run.json", "state.safetensors", "curve.csv", "curve.png", "summary.json",
                 "final/evader.safetensors", "final/pursuer.safetensors", "best/evader.safetensors",
                 "best/pursuer.safetensors"):
        assert (out / name).is_file(), name
    rows = read_curve(out / "curve.csv")
    assert [r["iteration"] for r in rows] == [0, 1, 2]
    for row, folder, name in ((rows[0], "runs/smp/env1/res1", "selfplay-{}"), (rows[-1], str(out / "final"), "SP2-{}")):
        ctx = {a: PolicyContext(a, load_map("env1"), 1, base_dir=smp_dir) for a in AGENTS}
        pols = {a: make_policy({"kind": "selfplay", "checkpoint": folder}, ctx[a]) for a in AGENTS}
        s = exploitability(sol, evader=pols["evader"], pursuer=pols["pursuer"], horizon=50).summary()
        for agent in AGENTS:
            assert row[f"{agent}_mean_gap"] == pytest.approx(s[agent]["mean_gap"], rel=1e-9, abs=1e-12)
            assert row[f"{agent}_exploitable_share"] == pytest.approx(s[agent]["exploitable_share"], rel=1e-9)
            assert row[f"{agent}_max_gap"] == s[agent]["max_gap"]
            if folder != "runs/smp/env1/res1":
                assert pols[agent].name == name.format(agent)
        assert row["nash_conv"] == pytest.approx(s["nash_conv"], rel=1e-9)
    for agent in AGENTS:
        p = summary["players"][agent]
        assert p["smp_mean_gap"] == pytest.approx(rows[0][f"{agent}_mean_gap"], rel=1e-9)
        assert p["final_mean_gap"] == pytest.approx(rows[-1][f"{agent}_mean_gap"], rel=1e-9)
        # the SMPs acting by the argmax over all outputs, as the smp kind plays them
        ctx = {a: PolicyContext(a, load_map("env1"), 1, base_dir=smp_dir) for a in AGENTS}
        smp = {a: make_policy({"kind": "smp", "checkpoint": "runs/smp/env1/res1"}, ctx[a]) for a in AGENTS}
        raw = exploitability(sol, evader=smp["evader"], pursuer=smp["pursuer"], horizon=50).summary()
        assert p["smp_unmasked_mean_gap"] == pytest.approx(raw[agent]["mean_gap"], rel=1e-9, abs=1e-12)


def test_reloaded_checkpoint_acts_identically(smp_dir, sol):
    cfg = SelfPlayConfig(map="env1", iterations=1, horizon=30, **TINY)
    res = train(cfg, smp_dir / "run")
    for agent in AGENTS:
        _, obs, mask = state_batch(sol, agent)
        ctx = PolicyContext(agent, load_map("env1"), 1, base_dir=smp_dir)
        pol = make_policy({"kind": "selfplay", "checkpoint": f"run/final/{agent}.safetensors"}, ctx)
        np.testing.assert_array_equal(pol.act(obs, mask), greedy_actions(res.nets[agent], obs, mask))
        table = policy_table(pol, sol, agent)
        assert table.deterministic
        np.testing.assert_array_equal(table.actions[table.states],
                                      policy_table(NetPolicy(res.nets[agent], agent), sol, agent).actions[table.states])


def test_same_seed_same_curve_other_seed_other_run():
    cfg = SelfPlayConfig(map="env1", iterations=3, horizon=30, seed=7, **TINY)
    a = train(cfg, None, init=nets_pair())
    b = train(cfg, None, init=nets_pair())
    assert values(a.curve) == values(b.curve)
    for agent in AGENTS:
        for x, y in zip(a.nets[agent].state_dict().values(), b.nets[agent].state_dict().values(), strict=True):
            assert torch.equal(x, y)
    c = train(SelfPlayConfig(map="env1", iterations=3, horizon=30, seed=8, **TINY), None, init=nets_pair())
    assert any(not torch.equal(x, y) for x, y in
               zip(a.nets["pursuer"].state_dict().values(), c.nets["pursuer"].state_dict().values(), strict=True))


def test_resume_continues_exactly_as_an_uninterrupted_run(smp_dir):
    straight = train(SelfPlayConfig(map="env1", iterations=3, horizon=30, **TINY), smp_dir / "a")
    train(SelfPlayConfig(map="env1", iterations=2, horizon=30, **TINY), smp_dir / "b")
    resumed = train(SelfPlayConfig(map="env1", iterations=3, horizon=30, **TINY), smp_dir / "b", resume=True)
    assert values(resumed.curve) == values(straight.curve)
    assert [r["iteration"] for r in resumed.curve] == [0, 1, 2, 3]
    for agent in AGENTS:
        for x, y in zip(straight.nets[agent].state_dict().values(), resumed.nets[agent].state_dict().values(), strict=True):
            assert torch.equal(x, y)
    assert [r["iteration"] for r in read_curve(smp_dir / "b" / "curve.csv")] == [0, 1, 2, 3]
    # resuming at the target is a no-op that still reports the run
    again = train(SelfPlayConfig(map="env1", iterations=3, horizon=30, **TINY), smp_dir / "b", resume=True)
    assert values(again.curve) == values(straight.curve)


def test_selfplay_players_in_a_scenario_against_the_dmps(smp_dir, sol):
    """A scenario pits a self-play evader against the DMP pursuer: the optimal pursuer keeps it at
    least as long in sight as E says (never shorter), whatever the evader learned."""
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.analysis.scenario import load_scenario

    train(SelfPlayConfig(map="env1", iterations=1, horizon=30, **TINY), smp_dir / "run")
    scn = smp_dir / "sp.toml"
    scn.write_text('map = "env1"\nres = 1\ngames = 120\nhorizon = 60\nseed = 0\n'
                   '[evader]\nkind = "selfplay"\ncheckpoint = "run/best"\n[pursuer]\nkind = "dmp"\n'
                   '[initial]\nmode = "visible-cells"\n')
    result = run_scenario(load_scenario(scn))
    assert result.evader_name.endswith("-evader") and result.games == 120
    finite = result.truth >= 0
    assert ((result.escape[finite] < 0) | (result.escape[finite] >= result.truth[finite])).all()
    assert (result.escape[~finite] < 0).all()


# -- bad input --------------------------------------------------------------------------------------


@pytest.mark.parametrize("field,value", [("iterations", 0), ("iterations", -3), ("episodes", 0), ("horizon", 0),
                                         ("lr", 0.0), ("lr_decay", -1), ("seed", -1), ("anchor_evader", -1.0),
                                         ("pursuer_focus", 1.5)])
def test_bad_settings_are_clear_errors(field, value):
    with pytest.raises(SelfPlayError, match=field):
        SelfPlayConfig(**{field: value}).validate()


def test_cli_bad_input_is_a_one_line_error(smp_dir, capsys):
    assert cli_main(["train", "selfplay", "env1", "--iterations", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "iterations 0: must be an integer >= 1" in err and "Traceback" not in err
    for removed in ("loss=pg", "explore=path", "anchor_pursuer=1", "optimizer=sgd"):
        assert cli_main(["train", "selfplay", "env1", "--set", removed, "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert removed.split("=")[0] in err and "Traceback" not in err


def test_checkpoint_of_another_map_or_resolution_is_refused(smp_dir):
    with pytest.raises(SelfPlayError, match="res"):
        train(SelfPlayConfig(map="env1", res=2, iterations=1, **TINY,
                             evader_init="runs/smp/env1/res1/evader.safetensors",
                             pursuer_init="runs/smp/env1/res1/pursuer.safetensors"), None)
    with pytest.raises(SelfPlayError, match="map_digest"):
        train(SelfPlayConfig(map="env3", iterations=1, **TINY, evader_init="runs/smp/env1/res1"), None)
    with pytest.raises(SelfPlayError, match="pe-game train smp env2 --agent evader --res 1"):
        train(SelfPlayConfig(map="env2", iterations=1, **TINY), None)
    ctx = PolicyContext("pursuer", load_map("env3"), 1, base_dir=smp_dir)
    with pytest.raises(PolicyError, match="map_digest"):
        make_policy({"kind": "selfplay", "checkpoint": "runs/smp/env1/res1"}, ctx)
    with pytest.raises(PolicyError, match="not found"):
        make_policy({"kind": "selfplay", "checkpoint": "nowhere"}, ctx)
    with pytest.raises(PolicyError, match="no parameter 'temperature'"):
        make_policy({"kind": "selfplay", "checkpoint": "runs/smp/env1/res1", "temperature": 2}, ctx)


def test_run_folder_misuse_is_refused(smp_dir):
    cfg = SelfPlayConfig(map="env1", iterations=1, horizon=30, **TINY)
    with pytest.raises(RunDirError, match="nothing to resume"):
        train(cfg, smp_dir / "r", resume=True)
    train(cfg, smp_dir / "r")
    with pytest.raises(RunDirError, match="pass --resume to continue it or --overwrite"):
        train(cfg, smp_dir / "r")
    other = SelfPlayConfig(map="env1", iterations=2, horizon=30, seed=1, **TINY)
    with pytest.raises(RunDirError, match=r"settings\.seed \(0 there, 1 here\)"):
        train(other, smp_dir / "r", resume=True)
    res = train(other, smp_dir / "r", overwrite=True)
    assert len(res.curve) == 3


def test_old_run_folder_refuses_resume_in_one_line(smp_dir):
    """A run folder of the former layout (checkpoints/ + latest.json) is not resumed."""
    old = smp_dir / "old"
    (old / "checkpoints" / "iter_00001").mkdir(parents=True)
    (old / "run.json").write_text(json.dumps({"version": "1", "kind": "pe-game/selfplay", "settings": {}}))
    (old / "latest.json").write_text(json.dumps({"iteration": 1, "checkpoint": "checkpoints/iter_00001"}))
    with pytest.raises(RunDirError) as info:
        train(SelfPlayConfig(map="env1", iterations=2, horizon=30, **TINY), old, resume=True)
    msg = str(info.value)
    assert "\n" not in msg and "--overwrite" in msg


def test_presets_flags_and_set_build_the_config():
    """A preset's values, then explicit flags, then --set: each layer overrides the one before."""
    import argparse

    from learners.config import config_from_args, load_presets
    from learners.selfplay import cli as selfplay_cli

    parser = argparse.ArgumentParser()
    selfplay_cli.add_arguments(parser)
    args = parser.parse_args(["env3", "--preset", "env3-report", "--iterations", "7", "--set", "horizon=50",
                              "--set", "pursuer_stay=false", "--set", "lr=1e-3"])
    cfg = config_from_args(SelfPlayConfig, args)
    preset = load_presets(selfplay_cli.PRESETS)["env3-report"]
    assert cfg.episodes == preset["episodes"] == 16384 and cfg.iterations == 7
    assert (cfg.horizon, cfg.pursuer_stay, cfg.lr) == (50, False, 1e-3)
    assert SelfPlayConfig().episodes == 4096 and SelfPlayConfig().horizon == 100  # defaults untouched


@pytest.mark.parametrize("change,message", [
    (lambda t, s: s.__setitem__("iteration", 1e9), "field 'iteration' = 1000000000.0: expected int"),
    (lambda t, s: s.__setitem__("iteration", 5), "field 'curve' holds 2 rows, expected 6"),
    (lambda t, s: s.pop("best"), "field 'best' is missing"),
    (lambda t, s: s["best"]["pursuer"].__setitem__("iteration", 9), "field 'best.pursuer.iteration' = 9: expected int in \\[0, 1\\]"),
    (lambda t, s: t.__setitem__("net/evader/body.0.weight", torch.zeros(2, 4)), "tensor net/evader/body.0.weight has shape"),
    (lambda t, s: s["optimizers"].pop("pursuer"), "field 'optimizers.pursuer' is missing"),
])
def test_a_tampered_state_is_refused_in_one_line(smp_dir, change, message):
    cfg = SelfPlayConfig(map="env1", iterations=1, horizon=30, **TINY)
    train(cfg, smp_dir / "t")
    folder = RunFolder(smp_dir / "t", CHECKPOINT_KIND)
    tensors, state = folder.load_state()
    change(tensors, state)
    folder.save_state(tensors, state)
    with pytest.raises(RunDirError, match=message) as err:
        train(replace(cfg, iterations=2), smp_dir / "t", resume=True)
    assert "\n" not in str(err.value) and "--overwrite" in str(err.value)


def test_a_diverging_update_stops_in_one_line_and_keeps_best(smp_dir, monkeypatch):
    import learners.selfplay.training as training

    real, calls = training.update, []

    def diverge(net, *args):
        calls.append(1)
        loss = real(net, *args)
        if len(calls) >= 3:  # iteration 2
            with torch.no_grad():
                net.body[0].weight.fill_(float("nan"))
            return float("nan")
        return loss

    monkeypatch.setattr(training, "update", diverge)
    with pytest.raises(SelfPlayError, match="iteration 2: the evader's loss or weights became NaN .*lower lr") as err:
        train(SelfPlayConfig(map="env1", iterations=3, horizon=30, **TINY), smp_dir / "d")
    assert "\n" not in str(err.value)
    tensors, state = RunFolder(smp_dir / "d", CHECKPOINT_KIND).load_state()
    assert state["iteration"] == 1 and all(torch.isfinite(t).all() for t in tensors.values() if t.is_floating_point())
    for agent in AGENTS:
        assert torch.isfinite(load_checkpoint(smp_dir / "d" / "best" / f"{agent}.safetensors")[0].body[0].weight).all()
