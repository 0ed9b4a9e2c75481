"""Min-max RL (learners.minimax): the Bellman targets against the exact game value, the greedy
self-play games against the rules played step by step, tiny runs measured independently,
seeding, resume, the ``minimax`` policy kind in a scenario and in ``TrackingEnv``, bad input.

The exact ``E`` appears here only to check the targets and the measurements; training never reads it.
"""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from learners.minimax import (
    CHECKPOINT_KIND,
    CellModel,
    Greedy,
    MinimaxConfig,
    MinimaxError,
    centre_exploitability,
    play,
    rollout_values,
    targets,
    train,
)
from learners.minimax.model import EVADER_OFF, PURSUER_OFF, train_offsets
from learners.nets import NetPolicy, ThesisMLP, greedy_actions
from learners.runs import RunDirError, RunFolder
from pe_game.analysis.exploit import exploitability, policy_table, state_batch
from pe_game.analysis.offsets import offset_exploitability
from pe_game.cli import main as cli_main
from pe_game.maps import load_map
from pe_game.policies import PolicyContext, PolicyError, make_policy
from pe_game.solver import INF, solve

AGENTS = ("evader", "pursuer")
TINY = {"hidden": 32, "depth": 2, "games": 64, "game_steps": 10, "steps": 8, "minibatch": 128, "measure_every": 2,
        "horizon": 30, "offset_games": 0}


@pytest.fixture(scope="module")
def sol():
    return solve("env1", 1)


@pytest.fixture(scope="module")
def model(sol):
    return CellModel.of(sol.grid, sol.rule, sol.pursuer_stay)


def nets_pair(seed: int = 0) -> dict:
    torch.manual_seed(seed)
    return {"evader": ThesisMLP(4, 32, 2), "pursuer": ThesisMLP(5, 32, 2)}


def values(curve: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in ("seconds", "cpu_seconds")} for row in curve]


def read_curve(path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


# -- the targets and the games ---------------------------------------------------------------------


def test_the_simulator_is_the_solved_games_rules(sol, model):
    """Visibility and moves the learner sees are the rules the solver solves (no E in them)."""
    np.testing.assert_array_equal(model.visible, sol.visible)
    np.testing.assert_array_equal(model.e_next, sol.evader_next)
    np.testing.assert_array_equal(model.p_next, sol.replies)
    assert len(model.evader_states) == sol.visible_states


@pytest.mark.parametrize("gamma", [0.5, 0.9])
def test_the_exact_value_is_the_fixed_point_of_the_targets(sol, model, gamma):
    """With ``G = 1 - gamma^E`` (1 where E is infinite) each evader state's best target is its
    own value, and the best pursuer target is the value of its best reply; illegal outputs sit
    below every legal one."""
    E = np.where(sol.E == INF, np.inf, sol.E.astype(float))
    G = np.where(sol.visible, 1.0 - gamma**E, 0.0)
    ye, yp = targets(model, G, gamma)
    es, ps = model.evader_states, model.pursuer_states
    legal_e = model.e_next[es[:, 0]] >= 0
    np.testing.assert_allclose(-np.where(legal_e, ye, -np.inf).max(1), G[es[:, 0], es[:, 1]], rtol=0, atol=1e-6)
    assert (ye[~legal_e] == np.float32(EVADER_OFF)).all() and (ye[legal_e] > EVADER_OFF).all()
    # pursuer: the best reply's value is 1 - gamma^(1 + best continuation)
    legal_p = model.p_next[ps[:, 1]] >= 0
    reply = np.where(legal_p, model.p_next[ps[:, 1]], 0)
    seen = sol.visible[ps[:, 0][:, None], reply]
    T = np.where(seen, 1 + E[ps[:, 0][:, None], reply], 1.0)
    np.testing.assert_allclose(yp[legal_p], (1.0 - gamma**T)[legal_p], rtol=0, atol=1e-6)
    assert (yp[~legal_p] == np.float32(PURSUER_OFF)).all()


def test_greedy_rollouts_are_the_networks_playing_step_by_step(sol, model):
    """``rollout_values`` (table look-ups) equals the networks playing the rules move by move
    through ``greedy_actions`` on their observations, then the evader network's bootstrap."""
    nets = nets_pair(3)
    greedy = Greedy.read(model, nets["evader"], nets["pursuer"])
    gamma, nstep = 0.8, 4
    G = rollout_values(model, greedy, gamma, nstep)
    np.testing.assert_array_equal(rollout_values(model, greedy, gamma, 0), greedy.value)
    grid = sol.grid
    rng = np.random.default_rng(0)
    picks = model.evader_states[rng.choice(len(model.evader_states), 40, replace=False)]

    def obs(e, p):
        return np.concatenate([grid.centres[e], grid.centres[p]])[None].astype(np.float32)

    for e0, p0 in picks:
        e, p, ret, disc, alive = e0, p0, 0.0, 1.0, True
        for _ in range(nstep):
            e = grid.evader_next[e, greedy_actions(nets["evader"], obs(e, p), (grid.evader_next[e] >= 0)[None])[0]]
            p = grid.pursuer_next[p, greedy_actions(nets["pursuer"], obs(e, p), (grid.pursuer_next[p] >= 0)[None])[0]]
            ret += alive * disc * (1 - gamma)
            disc *= gamma
            alive = alive and bool(sol.visible[e, p])
        if alive:
            out = nets["evader"](torch.from_numpy(obs(e, p)))[0].detach().numpy()
            ret += disc * float(np.clip(-out[grid.evader_next[e] >= 0].max(), 0, 1))
        assert G[e0, p0] == pytest.approx(ret, abs=1e-5)


def test_a_shifted_lattice_simulator_is_the_offset_game(sol, model):
    """The visibility of a trained-on shifted lattice is that of the exact offset game
    (:mod:`pe_game.offset_game`); at zero offset it is the cell table; observations are shifted."""
    from pe_game.offset_game import OffsetGames

    games = OffsetGames(sol)
    for d in (np.zeros(4), train_offsets(1, 3, seed=2)[1]):
        shifted = CellModel.of(sol.grid, sol.rule, sol.pursuer_stay, d)
        np.testing.assert_array_equal(shifted.visible, games.solution(d[:2], d[2:]).visible)
        np.testing.assert_array_equal(shifted.e_next, model.e_next)
        obs = shifted.obs(np.array([[3, 7]])).numpy()[0]
        np.testing.assert_allclose(obs, np.concatenate([sol.grid.centres[3] + d[:2], sol.grid.centres[7] + d[2:]]),
                                   atol=1e-6)
    d = train_offsets(2, 500, seed=0)
    assert (np.abs(d) <= 0.45 / 2).all() and d.std() == pytest.approx(0.125, rel=0.1)


def test_presets_are_valid_settings():
    from learners.config import load_presets, with_settings
    from learners.minimax.cli import PRESETS

    presets = load_presets(PRESETS)
    assert {"quick", "env3"} <= set(presets)
    for name, settings in presets.items():
        with_settings(MinimaxConfig(), settings, f"--preset {name}:").validate()


def test_self_play_games_visit_decision_states_only(model):
    nets = nets_pair(1)
    greedy = Greedy.read(model, nets["evader"], nets["pursuer"])
    ie, ip = play(model, greedy, 200, 15, 0.5, np.random.default_rng(4))
    assert len(ie) and len(ip) and ie.max() < len(model.evader_states) and ip.max() < len(model.pursuer_states)
    assert (ie >= 0).all() and (ip >= 0).all()
    again = play(model, greedy, 200, 15, 0.5, np.random.default_rng(4))
    np.testing.assert_array_equal(again[0], ie)
    np.testing.assert_array_equal(again[1], ip)


# -- tiny runs -------------------------------------------------------------------------------------------


PILLAR = """name = "pillar"
description = "a 4 x 6 room with one 2 x 2 pillar"
height = 4
width = 6
obstacles = [[[1, 2], [1, 4], [3, 4], [3, 2]]]
"""


def test_training_from_play_reaches_the_exact_equilibrium_of_a_small_map(tmp_path):
    """On a 20-cell room (168 of its 216 visible states have infinite E) the thesis-size networks
    reach exact NashConv 0 from play alone: every state held, every escape taken at once."""
    path = tmp_path / "pillar.toml"
    path.write_text(PILLAR)
    cfg = MinimaxConfig(map=str(path), rounds=15, **(TINY | {"hidden": 256, "depth": 4, "steps": 20,
                                                              "measure_every": 15, "horizon": 100}))
    res = train(cfg, None)
    assert [r["round"] for r in res.curve] == [0, 15]
    assert res.curve[0]["nash_conv"] > 50 and res.curve[0]["held_share"] == 0.0
    assert res.best == {"round": 15, "nash_conv": pytest.approx(0.0, abs=0.05), "population_gap": pytest.approx(0.0, abs=0.05)}
    assert res.oracle_best == {"round": 15, "nash_conv": res.best["nash_conv"]}
    assert res.curve[-1]["held_share"] == 1.0
    # the measured NashConv is the public exploitability of the greedy networks
    sol = solve(load_map(path), 1)
    pols = {a: NetPolicy(res.best_nets[a], a) for a in AGENTS}
    s = exploitability(sol, evader=pols["evader"], pursuer=pols["pursuer"], horizon=100).summary(worst=0)
    assert s["nash_conv"] == pytest.approx(res.best["nash_conv"], rel=1e-9, abs=1e-12)


def test_cli_run_writes_its_folder_and_the_minimax_kind_plays_it(tmp_path, sol, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["train", "minimax", "env1", "--rounds", "4", "--no-progress", "--json"]
    for key, value in (TINY | {"offset_games": 3, "offset_seed": 9}).items():
        args += ["--set", f"{key}={value}"]
    assert cli_main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    out = tmp_path / "runs" / "minimax" / "env1" / "res1"
    for name in ("run.json", "state.safetensors", "curve.csv", "curve.png", "summary.json",
                 "final/evader.safetensors", "final/pursuer.safetensors", "best/evader.safetensors",
                 "best/pursuer.safetensors"):
        assert (out / name).is_file(), name
    rows = read_curve(out / "curve.csv")
    assert [int(r["round"]) for r in rows] == [0, 2, 4]
    ctx = {a: PolicyContext(a, load_map("env1"), 1, base_dir=tmp_path) for a in AGENTS}
    pols = {a: make_policy({"kind": "minimax", "checkpoint": str(out / "final")}, ctx[a]) for a in AGENTS}
    full = exploitability(sol, evader=pols["evader"], pursuer=pols["pursuer"], horizon=30)
    s, s_full = full.summary(worst=0), full.figures()
    assert float(rows[-1]["nash_conv"]) == pytest.approx(s["nash_conv"], rel=1e-9, abs=1e-12)
    assert summary["final"]["nash_conv"] == pytest.approx(s["nash_conv"], rel=1e-9, abs=1e-12)
    assert float(rows[-1]["held_share"]) == pytest.approx(s_full["pursuer_held_share"], abs=1e-12)
    assert pols["pursuer"].name == "minimax-pursuer"
    # off the centres: measured at round 0 and at the last round, over the same 3 held-out games
    assert [r["offset_nash_conv"] != "" for r in rows] == [True, False, True]
    off = offset_exploitability(sol, pols["evader"], pols["pursuer"], n_games=3, seed=9, horizon=30)
    assert float(rows[-1]["offset_nash_conv"]) == pytest.approx(np.mean(off.values("nash_conv")), rel=1e-9, abs=1e-12)
    assert float(rows[-1]["offset_held_share"]) == pytest.approx(np.mean(off.values("pursuer_held_share")), abs=1e-12)
    assert summary["final"]["offset_held_enough_share"] == off.held_enough_share


def test_same_seed_same_curve_other_seed_other_run():
    cfg = MinimaxConfig(map="env1", rounds=4, seed=5, **TINY)
    a, b = train(cfg, None), train(cfg, None)
    assert values(a.curve) == values(b.curve)
    for agent in AGENTS:
        for x, y in zip(a.nets[agent].state_dict().values(), b.nets[agent].state_dict().values(), strict=True):
            assert torch.equal(x, y)
    c = train(replace(cfg, seed=6), None)
    assert any(not torch.equal(x, y) for x, y in
               zip(a.nets["pursuer"].state_dict().values(), c.nets["pursuer"].state_dict().values(), strict=True))


def test_resume_continues_exactly_as_an_uninterrupted_run(tmp_path):
    straight = train(MinimaxConfig(map="env1", rounds=6, **TINY), tmp_path / "a")
    train(MinimaxConfig(map="env1", rounds=4, **TINY), tmp_path / "b")
    resumed = train(MinimaxConfig(map="env1", rounds=6, **TINY), tmp_path / "b", resume=True)
    assert values(resumed.curve) == values(straight.curve)
    assert [r["round"] for r in resumed.curve] == [0, 2, 4, 6]
    for agent in AGENTS:
        for x, y in zip(straight.nets[agent].state_dict().values(), resumed.nets[agent].state_dict().values(), strict=True):
            assert torch.equal(x, y)
        for x, y in zip(straight.best_nets[agent].state_dict().values(), resumed.best_nets[agent].state_dict().values(), strict=True):
            assert torch.equal(x, y)
    assert resumed.best == straight.best


def test_minimax_players_in_a_scenario_and_in_the_tracking_env(tmp_path, sol):
    """The ``minimax`` kind plays its checkpoints in a scenario file (against the DMP pursuer: never
    shorter in sight than E) and in ``TrackingEnv`` (the actions of the greedy network)."""
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.analysis.scenario import load_scenario
    from pe_game.envs.parallel import TrackingEnv

    res = train(MinimaxConfig(map="env1", rounds=2, **TINY), tmp_path / "run")
    scn = tmp_path / "mm.toml"
    scn.write_text('map = "env1"\nres = 1\ngames = 60\nhorizon = 40\nseed = 0\n'
                   '[evader]\nkind = "minimax"\ncheckpoint = "run/best"\n[pursuer]\nkind = "dmp"\n'
                   '[initial]\nmode = "visible-cells"\n')
    result = run_scenario(load_scenario(scn))
    assert result.evader_name == "minimax-evader" and result.games == 60
    finite = result.truth >= 0
    assert ((result.escape[finite] < 0) | (result.escape[finite] >= result.truth[finite])).all()
    ctx = {a: PolicyContext(a, load_map("env1"), 1, base_dir=tmp_path) for a in AGENTS}
    pols = {a: make_policy({"kind": "minimax", "checkpoint": "run/final"}, ctx[a]) for a in AGENTS}
    env = TrackingEnv("env1", res=1, max_cycles=20)
    obs, infos = env.reset(seed=3)
    moves = 0
    while env.agents:
        actions = {}
        for name in env.agents:
            agent = name.split("_")[0]
            o, m = obs[name]["observation"][None], obs[name]["action_mask"][None]
            actions[name] = int(pols[agent].act(o, m)[0])
            if m[0].sum() > 1:
                assert actions[name] == int(greedy_actions(res.nets[agent], o, m)[0])
                moves += 1
        obs, *_ = env.step(actions)
    assert moves > 0


def test_measure_reads_the_networks_as_the_policy_kind_plays_them(sol):
    nets = nets_pair(2)
    ours = centre_exploitability(sol, nets, 30).summary(worst=0)
    theirs = exploitability(sol, evader=NetPolicy(nets["evader"], "evader"), pursuer=NetPolicy(nets["pursuer"], "pursuer"),
                            horizon=30).summary(worst=0)
    assert ours["nash_conv"] == pytest.approx(theirs["nash_conv"], rel=1e-12)
    for agent in AGENTS:
        _, obs, mask = state_batch(sol, agent)
        table = policy_table(NetPolicy(nets[agent], agent), sol, agent)
        np.testing.assert_array_equal(table.actions[table.states], greedy_actions(nets[agent], obs, mask))


# -- bad input -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("field,value", [("rounds", 0), ("games", 0), ("steps", -1), ("minibatch", 0), ("horizon", 0),
                                         ("measure_every", 0), ("nstep", -1), ("seed", -1), ("gamma", 1.0),
                                         ("gamma", 0.0), ("explore", 1.5), ("lr", 0.0), ("max_seconds", -5.0),
                                         ("inputs", "polar")])
def test_bad_settings_are_clear_errors(field, value):
    with pytest.raises(MinimaxError, match=field):
        MinimaxConfig(**{field: value}).validate()


def test_cli_bad_input_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for args, text in ((["--rounds", "0"], "rounds 0: must be an integer >= 1"),
                       (["--set", "gamma=1"], "gamma 1.0: must be a number in (0, 1)"),
                       (["--set", "temperature=2"], "no setting 'temperature'")):
        assert cli_main(["train", "minimax", "env1", "--no-progress", *args]) == 2
        err = capsys.readouterr().err
        assert text in err and "Traceback" not in err and err.count("\n") == 1


def test_checkpoint_of_another_game_is_refused(tmp_path):
    train(MinimaxConfig(map="env1", rounds=1, **TINY), tmp_path / "run")
    for game_map, res, field in (("env3", 1, "map_digest"), ("env1", 2, "res")):
        ctx = PolicyContext("pursuer", load_map(game_map), res, base_dir=tmp_path)
        with pytest.raises(PolicyError, match=field) as err:
            make_policy({"kind": "minimax", "checkpoint": "run/best"}, ctx)
        assert "\n" not in str(err.value)
    ctx = PolicyContext("pursuer", load_map("env1"), 1, base_dir=tmp_path)
    with pytest.raises(PolicyError, match="pe-game train minimax env1 --res 1"):
        make_policy({"kind": "minimax", "checkpoint": "nowhere"}, ctx)


def test_run_folder_misuse_is_refused(tmp_path):
    cfg = MinimaxConfig(map="env1", rounds=1, **TINY)
    with pytest.raises(RunDirError, match="nothing to resume"):
        train(cfg, tmp_path / "r", resume=True)
    train(cfg, tmp_path / "r")
    with pytest.raises(RunDirError, match="pass --resume to continue it or --overwrite"):
        train(cfg, tmp_path / "r")
    with pytest.raises(RunDirError, match=r"settings\.seed \(0 there, 1 here\)"):
        train(replace(cfg, seed=1), tmp_path / "r", resume=True)
    with pytest.raises(MinimaxError, match="resume needs a run folder"):
        train(cfg, None, resume=True)


@pytest.mark.parametrize("change,message", [
    (lambda t, s: s.__setitem__("round", 1e9), "field 'round' = 1000000000.0: expected int"),
    (lambda t, s: s.__setitem__("round", 1), "field 'curve' does not end at round 1"),
    (lambda t, s: s.pop("oracle_best"), "field 'oracle_best' is missing"),
    (lambda t, s: s.__setitem__("population", [0]), "field 'population' does not list the curve's rounds"),
    (lambda t, s: t.pop("population/matrix"), "tensor 'population/matrix' is missing"),
    (lambda t, s: t.pop("population/2/evader/body.0.weight"), "population/2/evader/body.0.weight"),
    (lambda t, s: t.__setitem__("net/evader/body.0.weight", torch.zeros(2, 6)), "tensor net/evader/body.0.weight has shape"),
    (lambda t, s: t.pop("seen/pursuer"), "tensor 'seen/pursuer' is missing"),
    (lambda t, s: s["optimizers"].pop("pursuer"), "field 'optimizers.pursuer' is missing"),
])
def test_a_tampered_state_is_refused_in_one_line(tmp_path, change, message):
    cfg = MinimaxConfig(map="env1", rounds=2, **TINY)
    train(cfg, tmp_path / "t")
    folder = RunFolder(tmp_path / "t", CHECKPOINT_KIND)
    tensors, state = folder.load_state()
    change(tensors, state)
    folder.save_state(tensors, state)
    with pytest.raises(RunDirError, match=message) as err:
        train(replace(cfg, rounds=4), tmp_path / "t", resume=True)
    assert "\n" not in str(err.value) and "--overwrite" in str(err.value)


def test_a_diverging_fit_stops_in_one_line(tmp_path, monkeypatch):
    import learners.minimax.training as training

    real, calls = training.fit, []

    def diverge(net, *args):
        calls.append(1)
        loss = real(net, *args)
        if len(calls) >= 3:  # round 2
            with torch.no_grad():
                net.body[0].weight.fill_(float("nan"))
            return float("nan")
        return loss

    monkeypatch.setattr(training, "fit", diverge)
    with pytest.raises(MinimaxError, match="round 2: the evader's loss or weights became NaN .*lower lr") as err:
        train(MinimaxConfig(map="env1", rounds=3, **TINY), tmp_path / "d")
    assert "\n" not in str(err.value)
    tensors, state = RunFolder(tmp_path / "d", CHECKPOINT_KIND).load_state()
    assert state["round"] == 0 and all(torch.isfinite(t).all() for t in tensors.values() if t.is_floating_point())
