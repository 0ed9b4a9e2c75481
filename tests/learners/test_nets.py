"""Checkpoints: safetensors round trip, metadata checks, pickle payloads and corruption refused."""

from __future__ import annotations

import json
import pickle
import struct

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from learners.nets import (
    CheckpointError,
    ThesisMLP,
    build_model,
    game_fields,
    load_checkpoint,
    read_metadata,
    save_checkpoint,
)
from pe_game.maps import load_map


def _meta(map_name="env1", res=1, agent="evader"):
    gm = load_map(map_name)
    return {
        "map": gm.name,
        "map_digest": gm.digest(),
        "res": res,
        "rule": "thesis",
        "pursuer_stay": True,
        "agent": agent,
    }


def _net(n_actions=4, seed=0, **kw):
    torch.manual_seed(seed)
    return ThesisMLP(n_actions, **kw)


def test_roundtrip_identical_outputs(tmp_path):
    net = _net(5)
    path = save_checkpoint(
        tmp_path / "p.safetensors", net, _meta(agent="pursuer") | {"note": [1, 2]}
    )
    model, meta = load_checkpoint(path, expect=game_fields("env1", 1, agent="pursuer"))
    assert isinstance(model, ThesisMLP) and not model.training
    x = torch.rand(64, 4) * torch.tensor([5.0, 10.0, 5.0, 10.0])
    assert torch.equal(model(x), net(x))
    assert meta["encoding"] == ["stay", "right", "up", "left", "down"] and meta["note"] == [1, 2]
    assert meta["architecture"] == net.architecture() and meta["version"] == "1"
    assert read_metadata(path) == meta
    assert [p.name for p in tmp_path.iterdir()] == ["p.safetensors"]


@pytest.mark.parametrize(
    "kw",
    [
        {"inputs": "relative", "extent": (15, 15)},
        {"hidden": (20, 100, 20)},
        {"hidden": 32, "depth": 6},
    ],
)
def test_variants_roundtrip(tmp_path, kw):
    net = _net(4, **kw)
    assert build_model(net.architecture()).architecture() == net.architecture()
    path = save_checkpoint(tmp_path / "v.safetensors", net, _meta())
    model, _ = load_checkpoint(path)
    x = torch.rand(16, 4) * 5
    assert torch.equal(model(x), net(x))


def test_thesis_architecture():
    net = ThesisMLP(4)
    linears = [m for m in net.body if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [
        (4, 256),
        (256, 256),
        (256, 256),
        (256, 256),
        (256, 4),
    ]
    assert sum(isinstance(m, torch.nn.ReLU) for m in net.body) == 4
    assert not isinstance(net.body[-1], torch.nn.ReLU | torch.nn.Softmax)  # logits out


@pytest.mark.parametrize(
    ("expect", "message"),
    [
        (game_fields("env1", 2), "field 'res' = 1, expected 2"),
        (game_fields("env2", 1), "field 'map_digest'"),
        (
            game_fields("env1", 1, rule="interior"),
            "field 'rule' = 'thesis', expected 'interior'",
        ),
        (
            game_fields("env1", 1, agent="pursuer"),
            "field 'agent' = 'evader', expected 'pursuer'",
        ),
    ],
)
def test_other_game_refused(tmp_path, expect, message):
    path = save_checkpoint(tmp_path / "e.safetensors", _net(), _meta())
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(path, expect=expect)


class _Payload:
    """Unpickling this would create a marker file: a checkpoint loader must never do it."""

    marker = None

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_pickle_payload_refused(tmp_path):
    marker = tmp_path / "pwned"
    _Payload.marker = marker
    raw = tmp_path / "raw.safetensors"
    raw.write_bytes(pickle.dumps({"weights": _Payload()}))
    with pytest.raises(CheckpointError, match="pickle payload; refused"):
        load_checkpoint(raw)
    zipped = tmp_path / "torch.safetensors"
    torch.save({"state": _net().state_dict(), "evil": _Payload()}, zipped)
    with pytest.raises(CheckpointError, match="torch.save format"):
        load_checkpoint(zipped)
    with pytest.raises(CheckpointError, match="pickle"):
        read_metadata(zipped)
    assert not marker.exists()


def test_corrupt_and_foreign_files_refused(tmp_path):
    path = save_checkpoint(tmp_path / "e.safetensors", _net(), _meta())
    blob = path.read_bytes()
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(CheckpointError, match="corrupted|truncated"):
        load_checkpoint(cut)
    flipped = bytearray(blob)
    flipped[-5] ^= 0xFF  # a weight byte
    bad = tmp_path / "flip.safetensors"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(bad)
    plain = tmp_path / "plain.safetensors"
    save_file({"w": torch.zeros(2)}, plain)
    with pytest.raises(CheckpointError, match="without pe-game metadata"):
        load_checkpoint(plain)
    (tmp_path / "empty.safetensors").write_bytes(b"")
    with pytest.raises(CheckpointError, match="not a safetensors checkpoint"):
        load_checkpoint(tmp_path / "empty.safetensors")
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "missing.safetensors")


def test_newer_version_and_wrong_shapes_refused(tmp_path):
    path = save_checkpoint(tmp_path / "e.safetensors", _net(), _meta())
    blob = path.read_bytes()
    (size,) = struct.unpack("<Q", blob[:8])
    header = json.loads(blob[8 : 8 + size])
    meta = json.loads(header["__metadata__"]["pe_game"])
    for change, message in (
        ({"version": "99"}, "field 'version' = '99'"),
        ({"architecture": meta["architecture"] | {"hidden": 128}}, r"describes 50,\d{3} parameters, the file stores 199,\d{3}"),
    ):
        header["__metadata__"]["pe_game"] = json.dumps(meta | change)
        text = json.dumps(header).encode()
        text += b" " * (-len(text) % 8)
        edited = tmp_path / "edited.safetensors"
        edited.write_bytes(struct.pack("<Q", len(text)) + text + blob[8 + size :])
        with pytest.raises(CheckpointError, match=message):
            load_checkpoint(edited)


def test_save_errors_leave_nothing(tmp_path):
    with pytest.raises(CheckpointError, match="agent"):
        save_checkpoint(tmp_path / "x.safetensors", _net(), _meta() | {"agent": "hunter"})
    with pytest.raises(CheckpointError, match="5 actions"):
        save_checkpoint(tmp_path / "x.safetensors", _net(4), _meta(agent="pursuer"))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OSError):
        save_checkpoint(blocker / "x.safetensors", _net(), _meta())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.parametrize("inputs", ["raw", "relative"])
def test_input_variants_fold_into_the_thesis_architecture(inputs):
    net = _net(5, inputs=inputs, extent=(15, 15))
    raw = net.folded()
    assert (
        raw.inputs == "raw"
        and [m.in_features for m in raw.body if isinstance(m, torch.nn.Linear)][0] == 4
    )
    x = torch.rand(2000, 4) * 15
    assert torch.allclose(raw(x), net(x), atol=1e-4)
    assert (raw(x).argmax(1) == net(x).argmax(1)).float().mean() > 0.999  # up to near-ties


def test_subcell_inputs_carry_the_subcell_offsets_and_round_trip(tmp_path):
    net = ThesisMLP(4, 8, 2, inputs="subcell", extent=(5, 10), res=2)
    x = torch.tensor([[0.25, 0.75, 1.25, 9.75], [0.30, 0.75, 1.2, 9.99]])  # subcell centres, then off them
    f = net.transform(x)
    assert f.shape == (2, 10) and torch.allclose(f[0, 6:], torch.zeros(4))
    assert torch.allclose(f[1, 6:], torch.tensor([0.2, 0.0, -0.2, 0.96]), atol=1e-5)
    assert torch.allclose(f[:, :6], ThesisMLP(4, 8, 2, inputs="relative", extent=(5, 10)).transform(x))
    path = save_checkpoint(tmp_path / "l.safetensors", net, _meta())
    back, _ = load_checkpoint(path)
    assert back.res == 2 and back.inputs == "subcell" and torch.equal(back(x), net(x))
    with pytest.raises(ValueError, match="not affine"):
        net.folded()


def test_checkpoint_with_a_removed_input_mode_fails_in_one_line_saying_retrain(tmp_path):
    net = _net(4)
    path = save_checkpoint(tmp_path / "old.safetensors", net, _meta())
    blob = path.read_bytes()
    (size,) = struct.unpack("<Q", blob[:8])
    header = json.loads(blob[8 : 8 + size])
    meta = json.loads(header["__metadata__"]["pe_game"])
    meta["architecture"]["inputs"] = "lattice"  # an input mode older versions had
    header["__metadata__"]["pe_game"] = json.dumps(meta)
    new = json.dumps(header).encode()
    path.write_bytes(struct.pack("<Q", len(new)) + new + blob[8 + size :])
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(path)
    msg = str(err.value)
    assert "\n" not in msg and "'lattice'" in msg and "retrain" in msg


# -- the greedy network policy and the learned kinds ----------------------------------------------


class _FixedLogits(torch.nn.Module):
    """A 'network' whose logits are given per row; the observation's first value is the row."""

    n_actions = 5

    def __init__(self, logits):
        super().__init__()
        self.logits = torch.tensor(logits, dtype=torch.float32)

    def forward(self, obs):
        return self.logits[obs[:, 0].long()]


def test_greedy_actions_masked_unmasked_ties_and_rows_without_legal_moves():
    from learners.nets import greedy_actions

    net = _FixedLogits([[0, 3, 3, 1, 2], [5, 1, 1, 1, 1], [0, 1, 2, 3, 4]])
    obs = np.zeros((3, 4), dtype=np.float32)
    obs[:, 0] = [0, 1, 2]
    mask = np.array([[1, 1, 1, 1, 1], [0, 1, 0, 1, 1], [0, 0, 0, 0, 0]], dtype=np.int8)
    # ties go to the lowest index; an illegal best is skipped when masked; no legal move: all count
    assert greedy_actions(net, obs, mask).tolist() == [1, 1, 4]
    assert greedy_actions(net, obs, mask, masked=False).tolist() == [1, 0, 4]
    # batching gives the same answer as one pass
    assert greedy_actions(net, obs, mask, batch=1).tolist() == [1, 1, 4]


def _ctx(agent, tmp_path, game_map="env1"):
    from pe_game.policies import PolicyContext

    return PolicyContext(agent, load_map(game_map), 1, base_dir=tmp_path, source="spec.toml")


@pytest.mark.parametrize("kind", ["smp", "rl", "distill"])
def test_every_learned_kind_is_one_greedy_policy_checked_against_the_game(tmp_path, kind):
    from learners.nets import NetPolicy
    from pe_game.policies import PolicyError, make_policy

    net = _net(5)
    save_checkpoint(tmp_path / "run" / "pursuer.safetensors", net, _meta(agent="pursuer"))
    spec = {"kind": kind, "checkpoint": "run/pursuer.safetensors"}
    policy = make_policy(spec, _ctx("pursuer", tmp_path))
    assert isinstance(policy, NetPolicy) and policy.masked == (kind != "smp")
    obs = np.random.default_rng(0).uniform(0, 5, (50, 4)).astype(np.float32)
    mask = np.ones((50, 5), dtype=np.int8)
    mask[:, 1] = 0
    with torch.no_grad():
        logits = net(torch.as_tensor(obs)).numpy()
    want = np.argmax(np.where(mask > 0, logits, -np.inf), 1) if policy.masked else logits.argmax(1)
    assert policy.act(obs, mask).tolist() == want.tolist()
    # a folder holding AGENT.safetensors is accepted too
    assert make_policy({"kind": kind, "checkpoint": "run"}, _ctx("pursuer", tmp_path)).agent == "pursuer"
    with pytest.raises(PolicyError, match="map_digest"):
        make_policy(spec, _ctx("pursuer", tmp_path, "env3"))
    with pytest.raises(PolicyError, match="not found; train it with 'pe-game train"):
        make_policy({"kind": kind, "checkpoint": "nothing.safetensors"}, _ctx("pursuer", tmp_path))
    with pytest.raises(PolicyError, match="no parameter 'epochs'"):
        make_policy(spec | {"epochs": 3}, _ctx("pursuer", tmp_path))


def test_rl_kind_plays_the_pursuer_only_and_refuses_removed_training_options(tmp_path):
    from pe_game.policies import PolicyError, make_policy

    save_checkpoint(tmp_path / "e.safetensors", _net(4), _meta(agent="evader"))
    with pytest.raises(PolicyError, match="plays the pursuer"):
        make_policy({"kind": "rl", "checkpoint": "e.safetensors"}, _ctx("evader", tmp_path))
    old = _meta(agent="pursuer") | {"settings": {"actions": "all"}}
    save_checkpoint(tmp_path / "all.safetensors", _net(5), old)
    with pytest.raises(PolicyError, match="removed option actions = 'all'; retrain"):
        make_policy({"kind": "rl", "checkpoint": "all.safetensors"}, _ctx("pursuer", tmp_path))


def test_a_header_describing_a_huge_network_is_refused_before_anything_is_built(tmp_path, monkeypatch):
    import learners.nets as nets

    path = save_checkpoint(tmp_path / "e.safetensors", _net(), _meta())
    blob = path.read_bytes()
    (size,) = struct.unpack("<Q", blob[:8])
    header = json.loads(blob[8 : 8 + size])
    meta = json.loads(header["__metadata__"]["pe_game"])
    header["__metadata__"]["pe_game"] = json.dumps(meta | {"architecture": meta["architecture"] | {"hidden": 100_000}})
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    edited = tmp_path / "edited.safetensors"
    edited.write_bytes(struct.pack("<Q", len(text)) + text + blob[8 + size :])
    monkeypatch.setattr(nets, "build_model", lambda arch: pytest.fail("a network was built"))
    with pytest.raises(CheckpointError, match=r"describes 30,001,\d{3},\d{3} parameters, the file stores 199,\d{3}"):
        load_checkpoint(edited)
