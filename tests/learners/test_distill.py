"""Distillation from the exact solution (learners.distill): the optimal sets against the exact
oracle, the set-valued loss, a short run reaching exact NashConv 0 on env1 res 1, the ``distill``
policy kind in a scenario file and in TrackingEnv, seeding, resume, and bad input.

One module-scoped run (env1 res 1, cells only, small networks) is shared by the tests that need
trained players; every other run is a few dozen Adam steps.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from learners.distill import (
    DistillConfig,
    DistillError,
    ShiftedGame,
    optimal_sets,
    set_loss,
    targets,
    train,
)
from learners.distill.measure import leaks, measure
from learners.distill.targets import cell_game, draw_offsets, shifted_games
from learners.nets import NetPolicy, load_checkpoint
from learners.runs import RunDirError
from pe_game.analysis.exploit import PolicyTable, exploitability, state_batch
from pe_game.cli import main as cli_main
from pe_game.maps import load_map
from pe_game.policies import PolicyContext, PolicyError, make_policy
from pe_game.solver import INF, solve

AGENTS = ("evader", "pursuer")
#: A short run that reaches NashConv 0 on the env1 cell game.
FAST = {"map": "env1", "offset_games": 0, "val_games": 1, "dagger_games": 0, "hidden": 64, "steps": 300,
        "epochs": 3}
TINY = {"map": "env1", "offset_games": 1, "val_games": 1, "dagger_games": 1, "hidden": 16, "steps": 5,
        "minibatch": 64, "epochs": 2}


@pytest.fixture(scope="module")
def sol():
    return solve("env1", 1)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("distill") / "run"
    res = train(DistillConfig(**FAST), out)
    assert res.best["nash_conv"] == 0.0, res.curve
    return out


def first_optimal_table(sol, game: ShiftedGame, agent: str) -> PolicyTable:
    """The deterministic table playing the lowest optimal action at every decision state."""
    states, _, mask = game.batch(agent)
    opt = optimal_sets(sol, agent, states, mask)
    probs = np.zeros((4 if agent == "evader" else 5, sol.n, sol.n))
    probs[np.argmax(opt, axis=1), states[:, 0], states[:, 1]] = 1.0
    return PolicyTable.from_probs(sol, agent, probs, f"optimal-{agent}")


@pytest.mark.parametrize("shift", [False, True])
def test_any_optimal_action_everywhere_has_exact_exploitability_zero(sol, shift):
    """Playing the lowest (or the highest) action of each optimal set, in the cell game and in a
    shifted-lattice game, leaves both best responses nothing: the sets hold only optimal actions."""
    game = shifted_games(sol, draw_offsets(1, 1, np.random.default_rng(5), 0.25))[0] if shift else cell_game(sol)
    g = game.solution
    for pick in (np.argmax, lambda o, axis: o.shape[1] - 1 - np.argmax(o[:, ::-1], axis=axis)):
        tabs = {}
        for a in AGENTS:
            states, _, mask = game.batch(a)
            opt = optimal_sets(g, a, states, mask)
            assert opt.any(axis=1).all() and not (opt & ~mask).any()
            probs = np.zeros((4 if a == "evader" else 5, g.n, g.n))
            probs[pick(opt, axis=1), states[:, 0], states[:, 1]] = 1.0
            tabs[a] = PolicyTable.from_probs(g, a, probs, a)
        assert exploitability(g, tabs["evader"], tabs["pursuer"], method="exact").nash_conv == 0.0


def test_a_non_optimal_action_is_exploited(sol):
    """The sets are not too large: replacing a non-trivial state's action by a legal non-optimal
    one makes the pair exploitable there."""
    game = cell_game(sol)
    t = targets(game, "pursuer", 100)
    nxt = sol.grid.evader_next
    reached = np.zeros((sol.n, sol.n), dtype=bool)  # (e', p) an evader move away from an infinite-E state
    for e, p in zip(*np.nonzero(sol.visible & (sol.E == INF)), strict=True):
        reached[nxt[e][nxt[e] >= 0], p] = True
    i = int(np.flatnonzero(reached[t.states[:, 0], t.states[:, 1]])[0])
    tab = first_optimal_table(sol, game, "pursuer")
    probs = tab.probs.copy()
    e, p = t.states[i]
    bad = int(np.flatnonzero(t.mask[i] & ~t.optimal[i])[0])
    probs[:, e, p] = 0.0
    probs[bad, e, p] = 1.0
    worse = PolicyTable.from_probs(sol, "pursuer", probs, "leaky")
    assert exploitability(sol, pursuer=worse, method="exact").pursuer.gap.sum() > 0
    assert leaks(game, worse.actions) >= 1 and leaks(game, tab.actions) == 0


def test_set_loss_accepts_every_optimal_action():
    """The loss is -log of the probability mass on the optimal set: moving mass between optimal
    actions leaves it unchanged, moving it to a non-optimal one raises it."""
    mask = torch.tensor([[True, True, True, False]])
    opt = torch.tensor([[True, True, False, False]])
    w = torch.ones(1)
    a = set_loss(torch.tensor([[3.0, 0.0, 0.0, 9.0]]), mask, opt, w)
    b = set_loss(torch.tensor([[0.0, 3.0, 0.0, -9.0]]), mask, opt, w)
    c = set_loss(torch.tensor([[0.0, 0.0, 3.0, 0.0]]), mask, opt, w)
    assert torch.isclose(a, b) and c > a + 1.0


def test_a_short_run_reaches_exact_nash_conv_zero_and_publishes_it(run_dir, sol):
    """The best players reach NashConv 0 on the cell game, measured independently through the
    public Policy path; the files of the run are there."""
    summary = json.loads((run_dir / "summary.json").read_text())
    nets = {a: load_checkpoint(run_dir / "best" / f"{a}.safetensors")[0] for a in AGENTS}
    pols = {a: NetPolicy(nets[a], a) for a in AGENTS}
    assert exploitability(sol, pols["evader"], pols["pursuer"]).nash_conv == 0.0
    assert summary["best"]["nash_conv"] == 0.0 and summary["epochs"] < FAST["epochs"] + 1
    assert (run_dir / "curve.png").stat().st_size > 0 and (run_dir / "state.safetensors").exists()
    assert measure(cell_game(sol), nets, 100)["nash_conv"] == 0.0


def test_distill_players_in_a_scenario_and_in_tracking_env(run_dir, sol, tmp_path):
    """The ``distill`` kind plays the run's ``best/`` in a scenario file (escape after exactly E,
    never where E is infinite) and in TrackingEnv."""
    from pe_game.analysis.evaluate import run_scenario
    from pe_game.analysis.scenario import load_scenario
    from pe_game.envs.parallel import EVADER, PURSUER, Phase, TrackingEnv

    scn = tmp_path / "d.toml"
    scn.write_text(f'map = "env1"\nres = 1\ngames = 100\nhorizon = 60\nseed = 0\n'
                   f'[evader]\nkind = "distill"\ncheckpoint = "{run_dir / "best"}"\n'
                   f'[pursuer]\nkind = "distill"\ncheckpoint = "{run_dir / "best"}"\n[initial]\nmode = "visible-cells"\n')
    result = run_scenario(load_scenario(scn))
    assert result.evader_name == "distill-evader" and result.games == 100
    assert (result.escape == result.truth).all()
    ctx = PolicyContext("pursuer", load_map("env1"), 1, base_dir=tmp_path)
    spec = {"kind": "distill", "checkpoint": str(run_dir / "best")}
    pols = {EVADER: make_policy(spec, PolicyContext("evader", load_map("env1"), 1, base_dir=tmp_path)),
            PURSUER: make_policy(spec, ctx)}
    env = TrackingEnv("env1", horizon=40)
    states, _, _ = state_batch(sol, "evader")
    for ce, cp in states[np.random.default_rng(1).choice(len(states), 15, replace=False)]:
        obs, _ = env.reset(options={"state": [*sol.grid.centres[ce], *sol.grid.centres[cp]]})
        while env.agents:
            mover = EVADER if env.phase == Phase.EVADER else PURSUER
            o = obs[mover]
            a = int(pols[mover].act(o["observation"][None], o["action_mask"][None])[0])
            obs, *_ = env.step({mover: a})
        E = sol.E[ce, cp]
        assert (env.time_step == E) if E != INF else env.time_step == 40


def test_a_checkpoint_of_another_game_is_refused(run_dir, tmp_path):
    ctx = PolicyContext("pursuer", load_map("env3"), 1, base_dir=tmp_path)
    with pytest.raises(PolicyError, match="map_digest") as err:
        make_policy({"kind": "distill", "checkpoint": str(run_dir / "best")}, ctx)
    assert "\n" not in str(err.value)
    with pytest.raises(PolicyError, match="pe-game train distill env3 --res 2"):
        make_policy({"kind": "distill", "checkpoint": "nowhere"}, PolicyContext("pursuer", load_map("env3"), 2, base_dir=tmp_path))


def values(curve):
    return [{k: v for k, v in row.items() if k != "seconds"} for row in curve]


def test_same_seed_same_curve_and_resume_continues_exactly(tmp_path):
    cfg = DistillConfig(**TINY)
    straight = train(cfg, tmp_path / "a")
    assert values(train(cfg, None).curve) == values(straight.curve)
    assert values(train(replace(cfg, seed=1), None).curve) != values(straight.curve)
    train(replace(cfg, epochs=1), tmp_path / "b")
    again = train(cfg, tmp_path / "b", resume=True)
    assert values(again.curve) == values(straight.curve)
    for a in AGENTS:
        x = load_checkpoint(tmp_path / "a" / "best" / f"{a}.safetensors")[0].state_dict()
        y = load_checkpoint(tmp_path / "b" / "best" / f"{a}.safetensors")[0].state_dict()
        assert all(torch.equal(x[k], y[k]) for k in x)


def test_screening_in_turn_covers_each_state_once_per_cycle():
    from learners.distill.training import screened

    for n, every in ((10, 1), (10, 3), (7, 8)):
        seen = np.concatenate([np.arange(n)[screened(k, every)] for k in range(5, 5 + every)])
        assert sorted(seen.tolist()) == list(range(n))
    assert np.arange(10)[screened(4, 3)].tolist() == [1, 4, 7]


def test_a_pool_gathers_base_and_aggregated_rows_as_if_joined(sol):
    """Drawn minibatches read the base and the aggregated states in place of one joined array."""
    from learners.distill.targets import targets
    from learners.distill.training import Pool, merge

    games = [cell_game(sol)] + shifted_games(sol, draw_offsets(1, 2, np.random.default_rng(5), 0.25))
    base, extra = targets(games[0], "pursuer", 100), merge([targets(g, "pursuer", 100) for g in games[1:]])
    pool = Pool(base, np.ones(len(base.obs)), extra, np.ones(len(extra.obs)), len(base.obs))
    n = len(base.obs) + len(extra.obs)
    for idx in (torch.arange(len(base.obs)), torch.from_numpy(np.random.default_rng(0).integers(0, n, 300))):
        for got, field in zip(pool.rows(idx), ("obs", "mask", "optimal"), strict=True):
            joined = np.concatenate([getattr(base, field), getattr(extra, field)])
            assert np.array_equal(got.numpy(), joined[idx.numpy()])
    assert len(pool.sampling_weights(DistillConfig())) == n


def test_batched_logits_do_not_depend_on_the_batch():
    from learners.batching import batched_logits
    from learners.nets import ThesisMLP

    torch.manual_seed(0)
    net = ThesisMLP(5, 32, 4).eval()
    x = torch.rand(1000, 4) * 8
    whole = batched_logits(net, x, batch=4096)
    assert whole.dtype == np.float64 and whole.shape == (1000, 5)
    assert np.array_equal(batched_logits(net, x, batch=77), whole)
    assert batched_logits(net, x[:0]).shape == (0, 5)


def test_bfloat16_and_screening_in_turn_keep_seeding_and_resume_exact(tmp_path):
    cfg = replace(DistillConfig(**TINY), epochs=3, bfloat16=True, screen_every=2)
    straight = train(cfg, tmp_path / "a")
    assert values(train(cfg, None).curve) == values(straight.curve)
    assert values(train(replace(cfg, bfloat16=False), None).curve) != values(straight.curve)
    train(replace(cfg, epochs=1), tmp_path / "b")
    assert values(train(cfg, tmp_path / "b", resume=True).curve) == values(straight.curve)
    # the options enter a run's identity only when set, so runs without them keep theirs
    assert not {"bfloat16", "screen_every", "cell_weight"} & set(DistillConfig().identity())
    assert cfg.identity()["bfloat16"] is True and cfg.identity()["screen_every"] == 2
    for a in AGENTS:  # published players are float32 networks
        net = load_checkpoint(tmp_path / "a" / "best" / f"{a}.safetensors")[0]
        assert all(t.dtype == torch.float32 for t in net.state_dict().values())


def test_subcell_inputs_train_publish_and_play_off_the_centres(tmp_path, sol):
    cfg = replace(DistillConfig(**TINY), res=2, inputs="subcell")
    res = train(cfg, tmp_path / "s")
    net, meta = load_checkpoint(tmp_path / "s" / "best" / "pursuer.safetensors")
    assert meta["architecture"]["inputs"] == "subcell" and meta["architecture"]["res"] == 2
    obs = torch.tensor([[0.25, 0.25, 1.25, 0.75], [0.3, 0.25, 1.25, 0.75]])
    assert torch.equal(net(obs), res.nets["pursuer"](obs))
    assert torch.equal(net.transform(obs)[0, 6:], torch.zeros(4)) and net.transform(obs)[1, 6] != 0


def test_run_folder_misuse_is_refused(tmp_path):
    cfg = DistillConfig(**TINY)
    with pytest.raises(RunDirError, match="nothing to resume"):
        train(cfg, tmp_path / "r", resume=True)
    train(replace(cfg, epochs=1), tmp_path / "r")
    with pytest.raises(RunDirError, match="pass --resume to continue it or --overwrite"):
        train(cfg, tmp_path / "r")
    with pytest.raises(RunDirError, match=r"settings\.seed \(0 there, 1 here\)"):
        train(replace(cfg, seed=1), tmp_path / "r", resume=True)


@pytest.mark.parametrize("field,value", [("epochs", 0), ("steps", -1), ("val_games", 0), ("offset_games", -2),
                                         ("offset_sd", 0.5), ("offset_sd", 0.0), ("growth", 0.5), ("lr", 0.0),
                                         ("inputs", "polar"), ("res", 0), ("screen_every", 0),
                                         ("bfloat16", 1), ("cell_weight", 0.0)])
def test_bad_settings_are_clear_errors(field, value):
    with pytest.raises(DistillError, match=field):
        DistillConfig(**{field: value}).validate()


@pytest.mark.parametrize("argv,message", [
    (["--test-games", "0"], "--test-games 0: must be between 1 and 4096"),
    (["--epochs", "0"], "epochs 0: must be an integer in [1, 100000]"),
    (["--set", "offset_sd=3"], "offset_sd 3.0: must be a number > 0.0 and < 0.5"),
])
def test_cli_bad_input_is_a_one_line_error(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert cli_main(["train", "distill", "env1", "--no-progress", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_tiny_cli_run_prints_the_held_out_figures(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    sets = [x for k, v in TINY.items() if k != "map" for x in ("--set", f"{k}={v}")]
    assert cli_main(["train", "distill", "env1", "--no-progress", "--test-games", "2", *sets]) == 0
    out = capsys.readouterr().out
    assert "2 held-out offset games" in out and 'kind = "distill"' in out
    s = json.loads((tmp_path / "runs" / "distill" / "env1" / "res1" / "summary.json").read_text())
    assert s["test"]["offsets"]["games"] == 2 and s["test"]["centre"]["nash_conv"] >= 0


def test_regrets_weigh_a_possible_leak_by_the_horizon(sol):
    """Where the pursuer can keep sight forever, a legal reply that lets the evader out loses about
    H; elsewhere a mistake loses at most the longest finite escape."""
    from learners.distill.targets import action_values

    t = targets(cell_game(sol), "pursuer", 100)
    best = action_values(sol, "pursuer", t.states).max(axis=1)
    holdable = best == INF
    assert holdable.any() and (~holdable).any()
    assert (t.regret[holdable] >= 100 - sol.max_finite).all()
    assert (t.regret[~holdable] <= sol.max_finite + 1).all() and (t.regret > 0).all()


def test_a_scenario_naming_the_removed_selfplay_kind_is_one_line(tmp_path):
    ctx = PolicyContext("pursuer", load_map("env1"), 1, base_dir=tmp_path, source="old.toml")
    with pytest.raises(PolicyError, match="policy kind 'selfplay' was removed") as err:
        make_policy({"kind": "selfplay", "checkpoint": "runs/selfplay/env1/res1/best"}, ctx)
    assert "\n" not in str(err.value) and "pe-game train distill env1 --res 1" in str(err.value)


def test_presets_are_valid_settings():
    from learners.config import load_presets, with_settings
    from learners.distill.cli import PRESETS

    presets = load_presets(PRESETS)
    assert {"quick", "many-offsets"} <= set(presets)
    for name, settings in presets.items():
        with_settings(DistillConfig(), settings, f"--preset {name}:").validate()


def test_fine_tuning_a_generalist_publishes_generalist_players(tmp_path, sol):
    from learners.generalist.model import MapNet, load_generalist, save_generalist

    torch.manual_seed(0)
    init = tmp_path / "gen"
    for a in AGENTS:
        net = MapNet(4 if a == "evader" else 5, (8, 12), 4, 16)
        save_generalist(init / f"{a}.safetensors", net, a, {"res": 1, "rule": "thesis", "pursuer_stay": True})
    cfg = replace(DistillConfig(**TINY), init=str(init), steps=15)  # enough steps to move past the start
    assert cfg.identity()["init"] == str(init)
    res = train(cfg, tmp_path / "run")
    assert res.best["epoch"] >= 1
    assert values(train(cfg, None).curve) == values(res.curve)
    for a in AGENTS:
        net, meta = load_generalist(tmp_path / "run" / "best" / f"{a}.safetensors")
        assert meta["fine_tuned_on"] == "env1" and meta["epoch"] == res.best["epoch"]
        started = load_generalist(init / f"{a}.safetensors")[0].state_dict()
        assert any(not torch.equal(v, started[k]) for k, v in net.state_dict().items())  # it trained
    ctx = PolicyContext("pursuer", load_map("env1"), 1, base_dir=tmp_path)
    pol = make_policy({"kind": "generalist", "checkpoint": str(tmp_path / "run" / "best")}, ctx)
    mine = NetPolicy(res.nets["pursuer"], "pursuer")
    states, obs, mask = state_batch(sol, "pursuer")
    assert np.array_equal(pol.act(obs, mask), mine.act(obs, mask))
    with pytest.raises(DistillError, match="bfloat16 true with init"):
        replace(cfg, bfloat16=True).validate()
    with pytest.raises(DistillError, match=r"init .*field 'res' = 1, expected 2"):
        train(replace(cfg, res=2), None)
