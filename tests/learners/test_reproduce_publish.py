"""Publishing a reproduce run's thesis SMPs to ``runs/smp``: copies, records, and files it keeps."""

from __future__ import annotations

import json

from learners.reproduce.publish import PUBLISH_ROOT, publish_message, publish_smps
from learners.runs import smp_checkpoint


def _results(tmp_path, tag: bytes) -> dict:
    out = {}
    for name in ("smp/env1/res1/evader", "smp/env1/res1/pursuer", "smp-all/env1/res1/pursuer"):
        ckpt = tmp_path / "run" / "steps" / name / "ckpt.safetensors"
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        ckpt.write_bytes(tag + name.encode())
        out[name] = {"checkpoint": str(ckpt)}
    out["solve/env1/res1"] = {"free_cells": 45}
    return out


def test_publish_copies_the_thesis_smps_and_replaces_only_its_own_copies(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    published, skipped = publish_smps(_results(tmp_path, b"one "), tmp_path / "run")
    ev, pu = smp_checkpoint("env1", 1, "evader"), smp_checkpoint("env1", 1, "pursuer")
    assert (published, skipped) == ([PUBLISH_ROOT / "env1/res1/evader.safetensors", ev.with_name("pursuer.safetensors")], [])
    assert published == [ev, pu]  # where train rl / the scenarios look
    assert ev.read_bytes() == b"one smp/env1/res1/evader" and pu.read_bytes() == b"one smp/env1/res1/pursuer"
    record = json.loads(ev.with_name("evader.published.json").read_text())
    assert record["step"] == "smp/env1/res1/evader" and len(record["sha256"]) == 64
    assert sorted(p.name for p in ev.parent.iterdir()) == [
        "evader.published.json", "evader.safetensors", "pursuer.published.json", "pursuer.safetensors"]

    pu.write_bytes(b"trained by pe-game train smp")  # a user's own SMP over the published copy
    published, skipped = publish_smps(_results(tmp_path, b"two "), tmp_path / "run")
    assert (published, skipped) == ([ev], [pu])
    assert ev.read_bytes() == b"two smp/env1/res1/evader" and pu.read_bytes() == b"trained by pe-game train smp"
    message = publish_message(published, skipped)
    assert message == (f"SMPs: published {ev}; skipped {pu} (kept: not a copy published by reproduce; "
                       "remove it to publish this run's)")
    (ev.with_name("evader.published.json")).unlink()  # no record: not ours either
    assert publish_smps(_results(tmp_path, b"three "), tmp_path / "run") == ([], [ev, pu])
    assert publish_message([], []) == "SMPs: none to publish"
