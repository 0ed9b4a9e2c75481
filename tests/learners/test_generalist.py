"""The generalist: its input planes, a tiny training run on a 3-map data set (same seed, same
result; selection by exact NashConv on a validation map), the policy kind on unseen maps in
exploit and TrackingEnv, the checkpoint's identity check and the raster limit, the command."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from learners import multimap
from learners.executors import InlineExecutor
from learners.generalist.config import GeneralistConfig, GeneralistError
from learners.generalist.model import BoundNet, MapNet, load_generalist, map_tables, planes
from learners.generalist.training import train
from learners.nets import CheckpointError
from pe_game import mapgen
from pe_game.analysis.exploit import exploitability
from pe_game.cli import main
from pe_game.grid import Grid
from pe_game.policies import PolicyContext, make_policy
from pe_game.policies.base import PolicyError
from pe_game.solver import solve
from pe_game.visibility import visibility_table

TINY = dict(epochs=2, steps=3, minibatch=32, channels=4, hidden=16, raster_h=8, raster_w=12, eval_train_maps=1)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("gen")
    maps = mapgen.generate_maps(3, 7, sizes=[(5, 6)], density=0.2)
    multimap.build(root / "data", maps, multimap.MultimapSettings(offset_games=1, maps_per_shard=2),
                   InlineExecutor(), log=lambda *a: None)
    (root / "val").mkdir()
    val = mapgen.generate_map(8, 0, sizes=[(5, 6)], density=0.2)
    (root / "val" / "v.toml").write_text(val.to_toml())
    cfg = GeneralistConfig(data=str(root / "data"), val=str(root / "val"), **TINY)
    res = train(cfg, root / "run")
    return root, cfg, res


def test_planes_mark_the_players_and_what_they_see():
    grid = Grid("env1")
    vis = visibility_table(grid).visible
    t = map_tables([grid], [vis], (8, 12))
    e, p = torch.tensor([0]), torch.tensor([20])
    x, at, rel = planes(t, torch.tensor([0]), e, p, torch.tensor([[0.1, -0.2, 0.0, 0.3]]))
    x = x[0]
    assert x[0, 5:, :].all() and x[0, :5, 10:].all()  # the padding counts as blocked
    assert (x[0, :5, :10].numpy() == ~grid.free).all()
    (ey, ex), (py, px) = grid.cells[0], grid.cells[20]
    assert x[3, ey, ex] == 1 and x[3].sum() == 1 and x[4, py, px] == 1
    assert x[5, ey, ex] == pytest.approx(0.1) and x[8, py, px] == pytest.approx(0.3)
    seen = x[1, :5, :10].numpy()[grid.cells[:, 0], grid.cells[:, 1]]
    assert (seen == vis[:, 20]).all() and at.tolist() == [[ey * 12 + ex, py * 12 + px]]


@pytest.mark.parametrize("stay", [True, False])
def test_lookahead_planes_match_a_literal_reading_of_the_moves(stay):
    grid = Grid("env1")
    vis = visibility_table(grid).visible
    t = map_tables([grid], [vis], (8, 12), pursuer_stay=stay)
    e, p = 7, 20
    x = planes(t, torch.tensor([0]), torch.tensor([e]), torch.tensor([p]), torch.zeros(1, 4))[0][0]
    replies = [q for q in grid.pursuer_next[p][(0 if stay else 1):] if q >= 0]
    moves = [q for q in grid.evader_next[e] if q >= 0]
    for c, (y, xx) in enumerate(grid.cells):
        assert bool(x[9, y, xx]) == any(vis[c, q] for q in replies)
        assert bool(x[10, y, xx]) == all(vis[q, c] for q in moves)
    assert not x[9, 5:, :].any() and not x[10, :, 10:].any()  # nothing on the padding


def test_training_is_deterministic_and_selects_by_validation(setup):
    root, cfg, res = setup
    again = train(cfg)
    assert [r["val_nash_conv"] for r in again.curve] == [r["val_nash_conv"] for r in res.curve]
    assert res.best["val_nash_conv"] == min(r["val_nash_conv"] for r in res.curve)
    net, meta = load_generalist(root / "run" / "best" / "pursuer.safetensors")
    assert meta["raster"] == [8, 12] and meta["epoch"] == res.best["epoch"] and "map_digest" not in meta
    assert (root / "run" / "curve.csv").exists()


@pytest.mark.parametrize("search", [0, 2])
def test_policy_kind_plays_an_unseen_map_in_exploit_and_the_env(setup, search):
    root = setup[0]
    game_map = mapgen.generate_map(9, 0, sizes=[(6, 7)], density=0.2)
    sol = solve(game_map)
    pols = {a: make_policy({"kind": "generalist", "checkpoint": str(root / "run" / "best"), "search": search},
                           PolicyContext(a, game_map, 1)) for a in ("evader", "pursuer")}
    assert pols["evader"].name == "generalist-evader" + ("-search2" if search else "")
    res = exploitability(sol, evader=pols["evader"], pursuer=pols["pursuer"])
    assert res.nash_conv >= 0
    from pe_game.envs.parallel import Phase, TrackingEnv

    env = TrackingEnv(map=game_map, horizon=30)
    obs, _ = env.reset(seed=0)
    steps = 0
    while env.agents:
        mover = "evader_0" if env.phase == Phase.EVADER else "pursuer_0"
        pol = pols["evader" if mover == "evader_0" else "pursuer"]
        o = obs[mover]
        obs, *_ = env.step({mover: int(pol.act(o["observation"][None], o["action_mask"][None])[0])})
        steps += 1
    assert 1 <= steps <= 60


def test_identity_and_raster_are_checked(setup):
    root = setup[0]
    best = str(root / "run" / "best")
    with pytest.raises(PolicyError, match="'rule'"):
        make_policy({"kind": "generalist", "checkpoint": best}, PolicyContext("evader", "env1", 1, rule="interior"))
    with pytest.raises(PolicyError, match="'pursuer_stay'"):
        make_policy({"kind": "generalist", "checkpoint": best}, PolicyContext("pursuer", "env1", 1, pursuer_stay=False))
    with pytest.raises(PolicyError, match="larger than the network's raster 8 x 12"):
        make_policy({"kind": "generalist", "checkpoint": best}, PolicyContext("evader", "env3", 1))
    smp = MapNet(4, (8, 12), 4, 16)
    with pytest.raises(CheckpointError, match="not a generalist checkpoint"):
        from learners.nets import ThesisMLP, save_checkpoint

        save_checkpoint(root / "mlp.safetensors", ThesisMLP(4, 8, 1), {"map": "env1", "map_digest": "x", "res": 1,
                                                                      "rule": "thesis", "agent": "evader"})
        load_generalist(root / "mlp.safetensors")
    assert BoundNet(smp, Grid("env1"), visibility_table(Grid("env1")).visible)(torch.tensor([[0.5, 0.5, 0.5, 1.5]])).shape == (1, 4)


def test_bad_settings_are_one_line(setup):
    root, cfg, _ = setup
    with pytest.raises(GeneralistError, match="val: give the validation maps"):
        train(dataclasses.replace(cfg, val=""))
    (root / "leak").mkdir(exist_ok=True)
    (root / "leak" / "t.toml").write_text(mapgen.generate_maps(1, 7, sizes=[(5, 6)], density=0.2)[0].to_toml())
    with pytest.raises(GeneralistError, match="one of the training maps"):
        train(dataclasses.replace(cfg, val=str(root / "leak")))
    with pytest.raises(GeneralistError, match="not a multimap data set"):
        train(dataclasses.replace(cfg, data=str(root / "val")))


def test_a_data_set_of_another_version_is_refused(setup, tmp_path):
    root, cfg, _ = setup
    old = tmp_path / "old"
    old.mkdir()
    manifest = json.loads((root / "data" / "manifest.json").read_text()) | {"version": "0"}
    (old / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(GeneralistError, match=r"field 'version' = '0', this pe-game reads '1'; rebuild it"):
        train(dataclasses.replace(cfg, data=str(old)))


def test_command_writes_the_evaluation(setup, capsys):
    root = setup[0]
    sets = [f"--set={k}={v}" for k, v in TINY.items()]
    rc = main(["train", "generalist", str(root / "data"), "--val", str(root / "val"), "--heldout", str(root / "val"),
               "--out", str(root / "cmd"), "--no-progress", "--no-thesis", "--json", *sets])
    assert rc == 0
    report = json.loads((root / "cmd" / "eval.json").read_text())
    assert report["summary"]["training maps"]["maps"] == 1 and report["summary"]["held-out generated maps"]["maps"] == 1
    row = report["sets"]["training maps"][0]
    assert 0 <= row["evader_optimal"] <= 1 and row["nash_conv"] >= 0
    assert "## training maps" in (root / "cmd" / "eval.md").read_text()
    assert report["search"] == 4 and report["summary"]["training maps, search 4"]["maps"] == 1
    # a finished run measured again without training, with another search depth
    before = (root / "cmd" / "best" / "evader.safetensors").read_bytes()
    assert main(["train", "generalist", str(root / "data"), "--val", str(root / "val"), "--heldout", str(root / "val"),
                 "--out", str(root / "cmd"), "--no-thesis", "--json", "--evaluate", "--search", "1", *sets]) == 0
    again = json.loads((root / "cmd" / "eval.json").read_text())
    assert set(again["summary"]) == {"training maps", "held-out generated maps", "thesis maps", "training maps, search 1",
                                     "held-out generated maps, search 1", "thesis maps, search 1"}
    assert again["sets"]["training maps"] == report["sets"]["training maps"]
    assert again["best"] == report["best"] and (root / "cmd" / "best" / "evader.safetensors").read_bytes() == before
    capsys.readouterr()
    assert main(["train", "generalist", str(root / "data"), "--val", str(root / "val"), "--out", str(root / "cmd"),
                 "--evaluate", *sets]) == 2
    assert "holds a run of other settings (differs in: settings.heldout" in capsys.readouterr().err


def test_scenario_file_plays_the_generalist_on_a_map_file(setup, capsys):
    root = setup[0]
    (root / "sc").mkdir()
    (root / "sc" / "m.toml").write_text(mapgen.generate_map(9, 1, sizes=[(5, 7)], density=0.2).to_toml())
    best = root / "run" / "best"
    (root / "sc" / "s.toml").write_text(
        f'name = "gen"\nmap = "m.toml"\nres = 1\ngames = 12\nhorizon = 30\nseed = 0\n'
        f'[evader]\nkind = "generalist"\ncheckpoint = "{best}"\nsearch = 1\n[pursuer]\nkind = "generalist"\ncheckpoint = "{best}"\n'
        f'[initial]\nmode = "perturbed"\n')
    assert main(["evaluate", str(root / "sc" / "s.toml"), "--out", str(root / "ev"), "--no-plots", "--json"]) == 0
    assert json.loads((root / "ev" / "report.json").read_text())["games"] == 12



def test_bfloat16_training_is_deterministic_and_publishes_float32(setup, tmp_path):
    root, cfg, res = setup
    fast = dataclasses.replace(cfg, bfloat16=True)
    a, b = train(fast, tmp_path / "run"), train(fast)
    assert [r["val_nash_conv"] for r in a.curve] == [r["val_nash_conv"] for r in b.curve]
    assert [r["evader_loss"] for r in a.curve] != [r["evader_loss"] for r in res.curve]
    net, meta = load_generalist(tmp_path / "run" / "best" / "evader.safetensors")
    assert meta["settings"]["bfloat16"] is True and "bfloat16" not in cfg.identity()
    assert all(p.dtype == torch.float32 for p in net.parameters())
    with pytest.raises(GeneralistError, match="bfloat16 'yes': must be true or false"):
        train(dataclasses.replace(cfg, bfloat16="yes"))
