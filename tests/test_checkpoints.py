"""Checkpoints: safetensors round trip, metadata checks, pickle payloads and corruption refused."""

from __future__ import annotations

import json
import pickle
import struct

import pytest
import torch
from safetensors.torch import save_file

from learners.checkpoints import (
    CheckpointError,
    expected_metadata,
    load_checkpoint,
    read_metadata,
    save_checkpoint,
)
from learners.models import ThesisMLP, build_model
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
    model, meta = load_checkpoint(path, expect=expected_metadata("env1", 1, agent="pursuer"))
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
        {"inputs": "normalized", "extent": (5, 10)},
        {"inputs": "relative", "extent": (15, 15)},
        {"inputs": "lattice", "extent": (5, 10), "res": 3},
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
        (expected_metadata("env1", 2), "field 'res' = 1, expected 2"),
        (expected_metadata("env2", 1), "field 'map_digest'"),
        (
            expected_metadata("env1", 1, rule="interior"),
            "field 'rule' = 'thesis', expected 'interior'",
        ),
        (
            expected_metadata("env1", 1, agent="pursuer"),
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
        ({"architecture": meta["architecture"] | {"hidden": 128}}, "do not fit"),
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


@pytest.mark.parametrize("inputs", ["raw", "normalized", "relative"])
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


def test_lattice_inputs_give_the_position_inside_the_subcell():
    net = _net(5, inputs="lattice", extent=(5, 10), res=2)
    # subcell centres (res 2: k/2 + 1/4) -> offset features 0; a quarter subcell off -> +-0.5
    centre = torch.tensor([[0.25, 1.75, 4.75, 9.25]])
    off = centre + torch.tensor([[0.125, -0.125, 0.0, 0.0625]])
    for obs, want in ((centre, [0.0, 0.0, 0.0, 0.0]), (off, [0.5, -0.5, 0.0, 0.25])):
        t = net.transform(obs)
        assert t.shape == (1, 8)
        assert torch.allclose(t[0, :4], obs[0] / torch.tensor([5.0, 10.0, 5.0, 10.0]) * 2 - 1)
        assert torch.allclose(t[0, 4:], torch.tensor(want), atol=1e-6)
    assert net.architecture()["res"] == 2 and "res" not in _net(5).architecture()
    with pytest.raises(ValueError, match="not an affine"):
        net.folded()
    with pytest.raises(ValueError, match="res"):
        ThesisMLP(5, inputs="lattice", res=0)
