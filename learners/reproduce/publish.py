"""Publishing the thesis SMPs of a ``pe-game reproduce`` run where the rest of the CLI looks.

The built-in scenarios and ``pe-game train rl --algo irmp|mrmp`` read
``runs/smp/MAP/resR/AGENT.safetensors``; a reproduce run trains its SMPs under its own folder. After a
run, :func:`publish_smps` copies each ``smp/MAP/resR/AGENT`` checkpoint there (atomically), and writes
``AGENT.published.json`` beside it: the source and the SHA-256 of the copy. A file already there is
replaced only when that record says it is an earlier published copy (same SHA-256), so an SMP
trained with ``pe-game train smp`` is never overwritten.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from learners.runs import SMP_ROOT, smp_checkpoint
from pe_game.atomic import write_bytes_atomic, write_json_atomic

#: where ``pe-game train smp`` writes, relative to the working folder
PUBLISH_ROOT = SMP_ROOT


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _record(target: Path) -> Path:
    return target.with_name(target.name.removesuffix(".safetensors") + ".published.json")


def _was_published(target: Path) -> bool:
    """Whether ``target`` is the copy its ``.published.json`` record describes."""
    try:
        record = json.loads(_record(target).read_text())
        return record.get("sha256") == _sha256(target)
    except (OSError, ValueError, AttributeError):
        return False


def publish_smps(results: dict, run: Path, root: Path = PUBLISH_ROOT) -> tuple[list[Path], list[Path]]:
    """Copy the checkpoint of every ``smp/MAP/resR/AGENT`` result to ``root/MAP/resR/AGENT.safetensors``;
    returns the published and the skipped targets (a file there that no reproduce run published)."""
    published, skipped = [], []
    for name, result in results.items():
        parts = name.split("/")
        if len(parts) != 4 or parts[0] != "smp" or not result.get("checkpoint"):
            continue
        source = Path(result["checkpoint"])
        target = smp_checkpoint(parts[1], int(parts[2].removeprefix("res")), parts[3], root)
        if target.exists() and not _was_published(target):
            skipped.append(target)
            continue
        data = source.read_bytes()
        write_bytes_atomic(target, data)
        write_json_atomic(_record(target), {"source": str(source), "step": name, "run": str(Path(run).resolve()),
                                            "sha256": hashlib.sha256(data).hexdigest()})
        published.append(target)
    return published, skipped


def publish_message(published: list[Path], skipped: list[Path]) -> str:
    """The log line of :func:`publish_smps`."""
    parts = []
    if published:
        parts.append("published " + ", ".join(str(p) for p in published))
    if skipped:
        parts.append("skipped " + ", ".join(str(p) for p in skipped)
                     + " (kept: not a copy published by reproduce; remove it to publish this run's)")
    return "SMPs: " + ("; ".join(parts) if parts else "none to publish")
