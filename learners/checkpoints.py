"""Policy-network checkpoints: safetensors weights plus JSON metadata (SPEC section 6).

A checkpoint is one ``.safetensors`` file: the module's ``state_dict`` tensors and, in the
safetensors header metadata under the key ``"pe_game"``, a JSON object with at least

=================  ==========================================================================
``format``         ``"pe-game-policy"``
``version``        :data:`CHECKPOINT_VERSION`
``map``            map name; ``map_digest``: :meth:`pe_game.maps.GameMap.digest` of its geometry
``res``            resolution; ``rule``: visibility rule; ``pursuer_stay``: solver option
``agent``          ``"evader"`` or ``"pursuer"``
``encoding``       action names by index (thesis encoding, e.g. ``["stay", "right", ...]``)
``architecture``   :meth:`learners.models.ThesisMLP.architecture` (rebuilds the module)
``sha256``         digest of the tensors (names, dtypes, shapes, bytes), checked on load
=================  ==========================================================================

plus whatever the trainer adds (optimizer, epochs, accuracies, ...). Loading never executes
code: the file is parsed as safetensors only, and a file that carries a pickle payload
(``torch.save`` zip archives, raw pickles) is refused with a :class:`CheckpointError` before
anything is deserialised. Files are written to a temporary name and renamed.

Public API (stable; the RL trainers warm-start from SMP checkpoints with it)::

    save_checkpoint(path, model, metadata) -> Path
    load_checkpoint(path, expect=None) -> (ThesisMLP in eval mode, metadata dict)
    read_metadata(path) -> metadata dict          # header only, no tensors
    expected_metadata(game_map, res, rule, pursuer_stay, agent) -> dict for ``expect``
"""

from __future__ import annotations

import hashlib
import json
import struct
from collections.abc import Mapping
from pathlib import Path

import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from learners.datasets import AGENTS, ENCODING, check_meta
from learners.models import ThesisMLP, build_model
from pe_game.atomic import write_bytes_atomic
from pe_game.maps import GameMap, load_map

#: Bump when the checkpoint layout or the meaning of a field changes.
CHECKPOINT_VERSION = "1"
FORMAT = "pe-game-policy"
META_KEY = "pe_game"
REQUIRED_FIELDS = (
    "format",
    "version",
    "map",
    "map_digest",
    "res",
    "rule",
    "agent",
    "encoding",
    "architecture",
)
#: Largest header accepted (bytes); real headers are a few kB.
_MAX_HEADER = 1 << 24


class CheckpointError(ValueError):
    """A checkpoint is unreadable, unsafe, corrupt or made for another game."""


def tensors_digest(tensors: Mapping[str, torch.Tensor]) -> str:
    """SHA-256 over sorted tensor names, dtypes, shapes and bytes."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def expected_metadata(
    game_map: GameMap | str,
    res: int,
    rule: str = "thesis",
    pursuer_stay: bool = True,
    agent: str | None = None,
) -> dict:
    """The ``expect`` dict of a game: map digest, res, rule, pursuer_stay (and agent if given).

    The map is identified by its geometry digest, not its name, so a renamed copy of a map file
    still accepts the checkpoint.
    """
    gm = load_map(game_map)
    out = {
        "map_digest": gm.digest(),
        "res": int(res),
        "rule": rule,
        "pursuer_stay": bool(pursuer_stay),
    }
    if agent is not None:
        out["agent"] = agent
    return out


def save_checkpoint(path: str | Path, model: ThesisMLP, metadata: Mapping) -> Path:
    """Write ``model``'s weights and ``metadata`` (JSON-able) atomically; returns the path.

    ``metadata`` must hold ``map``, ``map_digest``, ``res``, ``rule`` and ``agent``; ``format``,
    ``version``, ``encoding`` (from the agent), ``architecture`` (from the model) and ``sha256``
    are filled in. Raises :class:`CheckpointError` on missing fields, :class:`OSError` when the
    folder cannot be written.
    """
    path = Path(path)
    meta = dict(metadata)
    agent = meta.get("agent")
    if agent not in AGENTS:
        raise CheckpointError(
            f"{path}: metadata field 'agent' = {agent!r}: must be one of {', '.join(AGENTS)}"
        )
    if not hasattr(model, "architecture"):
        raise CheckpointError(
            f"{path}: model {type(model).__name__} has no architecture(); use learners.models.ThesisMLP"
        )
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    meta.update(
        format=FORMAT,
        version=CHECKPOINT_VERSION,
        encoding=ENCODING[agent],
        architecture=model.architecture(),
        sha256=tensors_digest(tensors),
    )
    missing = [k for k in REQUIRED_FIELDS if k not in meta]
    if missing:
        raise CheckpointError(f"{path}: metadata lacks field {missing[0]!r}")
    if model.architecture()["n_actions"] != len(ENCODING[agent]):
        raise CheckpointError(
            f"{path}: model has {model.architecture()['n_actions']} outputs, the {agent} has {len(ENCODING[agent])} actions"
        )
    blob = st_save(tensors, metadata={META_KEY: json.dumps(meta, sort_keys=True)})
    return write_bytes_atomic(path, blob)


def _read_bytes(path: Path) -> bytes:
    if not path.exists():
        raise CheckpointError(f"{path}: checkpoint file not found")
    if path.is_dir():
        raise CheckpointError(f"{path}: is a folder, not a checkpoint file")
    return path.read_bytes()


def _parse_header(path: Path, blob: bytes) -> dict:
    """The safetensors JSON header; pickle payloads and malformed files are refused.

    The bytes are only ever parsed as safetensors (an 8-byte little-endian header length, then a
    JSON header); when that fails, the message says whether the file looks like a pickle.
    """
    header = None
    if len(blob) >= 8:
        (size,) = struct.unpack("<Q", blob[:8])
        if size <= _MAX_HEADER and 8 + size <= len(blob):
            try:
                header = json.loads(blob[8 : 8 + size].decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError):
                header = None
    if isinstance(header, dict):
        return header
    if blob[:4] == b"PK\x03\x04":
        raise CheckpointError(
            f"{path}: a zip archive (torch.save format, which carries a pickle payload); refused: "
            "only safetensors checkpoints are loaded"
        )
    if blob[:1] == b"\x80" or blob.rstrip()[-1:] == b".":
        raise CheckpointError(
            f"{path}: carries a pickle payload; refused: only safetensors checkpoints are loaded"
        )
    raise CheckpointError(
        f"{path}: not a safetensors checkpoint (corrupted or truncated, {len(blob)} bytes)"
    )


def _metadata_from_header(path: Path, header: dict) -> dict:
    raw = (header.get("__metadata__") or {}).get(META_KEY)
    if raw is None:
        raise CheckpointError(
            f"{path}: safetensors file without pe-game metadata (key {META_KEY!r}); not a pe-game checkpoint"
        )
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: metadata is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: metadata is not a JSON object")
    if meta.get("format") != FORMAT:
        raise CheckpointError(
            f"{path}: field 'format' = {meta.get('format')!r}, expected {FORMAT!r}"
        )
    if meta.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: field 'version' = {meta.get('version')!r}, this pe-game reads version {CHECKPOINT_VERSION!r}; retrain it"
        )
    missing = [k for k in REQUIRED_FIELDS if k not in meta]
    if missing:
        raise CheckpointError(f"{path}: metadata lacks field {missing[0]!r}")
    return meta


def read_metadata(path: str | Path) -> dict:
    """The metadata of a checkpoint (header only; no tensors are read into modules)."""
    path = Path(path)
    return _metadata_from_header(path, _parse_header(path, _read_bytes(path)))


def load_checkpoint(path: str | Path, expect: Mapping | None = None) -> tuple[ThesisMLP, dict]:
    """Load a checkpoint as ``(model, metadata)``: the model is a :class:`ThesisMLP` rebuilt
    from ``metadata["architecture"]`` with the saved weights, in eval mode (call ``.train()`` to
    fine-tune it; ``model.state_dict()`` gives the raw tensors).

    Every key of ``expect`` (e.g. :func:`expected_metadata`) must equal the metadata's value;
    otherwise, and for unsafe (pickle), corrupt, truncated or foreign files, raises
    :class:`CheckpointError` with a one-line message naming the file and the field.
    """
    path = Path(path)
    blob = _read_bytes(path)
    meta = _metadata_from_header(path, _parse_header(path, blob))
    check_meta(meta, expect, str(path), CheckpointError)
    try:
        tensors = st_load(blob)
    except Exception as exc:  # safetensors raises its own error type on malformed data
        raise CheckpointError(f"{path}: corrupted safetensors data ({exc})") from None
    if tensors_digest(tensors) != meta.get("sha256"):
        raise CheckpointError(f"{path}: checksum mismatch (weights corrupted or edited)")
    try:
        model = build_model(meta["architecture"])
        model.load_state_dict(tensors, strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"{path}: weights do not fit field 'architecture' = {meta['architecture']!r} ({first})"
        ) from None
    if meta["architecture"].get("n_actions") != len(ENCODING.get(meta["agent"], ())):
        raise CheckpointError(
            f"{path}: field 'agent' = {meta['agent']!r} does not match the network's outputs"
        )
    model.eval()
    return model, meta
