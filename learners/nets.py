"""The networks of the learned policies, their checkpoints, and the one greedy network policy.

* :class:`ThesisMLP` is the thesis network (section 4.1): ``in_features -> hidden x depth (ReLU)
  -> n_actions`` logits. The softmax of the thesis lives in the cross-entropy loss; acting takes
  the argmax, which is the same with or without it. Defaults give ``4 -> 256 x 4 -> 4 | 5``.
  The observation is always the thesis input ``[e_y, e_x, p_y, p_x]`` in unit coordinates, float32
  ``(N, 4)``; an input transform happens inside the module, so a checkpoint acts on raw
  observations. :meth:`ThesisMLP.architecture` is a JSON-able dict from which :func:`build_model`
  rebuilds the same module.
* A **checkpoint** is one ``.safetensors`` file: the module's ``state_dict`` tensors and, in the
  header metadata under the key ``"pe_game"``, a JSON object with at least

  =================  =======================================================================
  ``format``         ``"pe-game-policy"``; ``version``: :data:`CHECKPOINT_VERSION`
  ``map``            map name; ``map_digest``: the map's geometry digest
  ``res``            resolution; ``rule``: visibility rule; ``pursuer_stay``: solver option
  ``agent``          ``"evader"`` or ``"pursuer"``
  ``encoding``       action names by index (thesis encoding, e.g. ``["stay", "right", ...]``)
  ``architecture``   :meth:`ThesisMLP.architecture` (rebuilds the module)
  ``sha256``         digest of the tensors (names, dtypes, shapes, bytes), checked on load
  =================  =======================================================================

  plus whatever the trainer adds. Loading never executes code: the file is parsed as
  safetensors only, and a file that carries a pickle payload is refused before anything is
  deserialised. Files are written to a temporary name and renamed.
* Whether a checkpoint belongs to a game is one check: every field of :func:`game_fields` must
  equal the checkpoint's (``pursuer_stay`` only where the checkpoint records it).
* :class:`NetPolicy` plays a network greedily; the policy kinds ``smp``, ``rl``, ``distill`` and
  ``minimax`` are all built by :func:`network_policy`.
"""

from __future__ import annotations

import hashlib
import json
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import nn

from learners.batching import EVAL_BATCH
from learners.search import SearchNet, checkpoint_files, partner_hint, search_settings, shared_pair
from pe_game.atomic import write_bytes_atomic
from pe_game.grid import EvaderAction, PursuerAction
from pe_game.limits import check_memory
from pe_game.maps import GameMap, load_map
from pe_game.policies.base import AGENTS, N_ACTIONS, PolicyContext, PolicyError
from pe_game.spec import GameSpec
from pe_game.visibility import visibility_table

#: Action names by index per agent (thesis encoding), stored in every checkpoint.
ENCODING: dict[str, list[str]] = {
    "evader": [a.name.lower() for a in EvaderAction],
    "pursuer": [a.name.lower() for a in PursuerAction],
}
#: The diagonal actions that follow them with 8-connectivity (see :mod:`pe_game.grid`).
DIAGONAL_NAMES = ["up_right", "up_left", "down_left", "down_right"]


def encoding(agent: str, moves: int = 4) -> list[str]:
    """Action names by index of ``agent`` with ``moves``-connectivity (4: :data:`ENCODING`)."""
    return ENCODING[agent] + (DIAGONAL_NAMES if moves == 8 else [])


#: Identity fields of a game variant and their values in the default game: a checkpoint or data
#: set without the field was made for the default.
VARIANT_DEFAULTS = {"moves": 4, "range": None, "slip": 0.0, "pursuers": 1}
#: ``raw``: the thesis input as it is; ``relative``: each coordinate scaled to ``[-1, 1]`` by the
#: map extent, plus the evader-minus-pursuer offset ``(e - p) / extent`` (6 features);
#: ``subcell``: the ``relative`` features plus each coordinate's offset from the centre of its
#: subcell at resolution ``res``, in half subcells (``2 (x r - floor(x r)) - 1``, in ``[-1, 1)``;
#: 10 features), so that a game off the cell centres is told apart from the cell game.
INPUT_MODES = ("raw", "relative", "subcell")


class ThesisMLP(nn.Module):
    """Fully connected ReLU network from observations to action logits.

    Args:
        n_actions: output width (4 evader, 5 pursuer).
        hidden: width of every hidden layer, or a sequence of widths (then ``depth`` is ignored).
        depth: number of hidden layers when ``hidden`` is an int.
        in_features: observation width (4 for the thesis inputs).
        inputs: ``"raw"`` (thesis), ``"relative"`` or ``"subcell"`` (:data:`INPUT_MODES`); the
            last two need ``in_features == 4``.
        extent: ``(height, width)`` of the map in unit cells, used by the input transform.
        res: grid resolution (subcells per unit cell) of the ``subcell`` offsets.

    Attributes:
        body: the ``nn.Sequential`` of linear and ReLU layers (last layer linear, logits).
    """

    def __init__(
        self,
        n_actions: int,
        hidden: int | Sequence[int] = 256,
        depth: int = 4,
        in_features: int = 4,
        inputs: str = "raw",
        extent: Sequence[float] = (1.0, 1.0),
        res: int = 1,
    ):
        super().__init__()
        if inputs not in INPUT_MODES:
            raise ValueError(f"inputs {inputs!r}: must be one of {', '.join(INPUT_MODES)}")
        if inputs != "raw" and in_features != 4:
            raise ValueError(f"inputs {inputs!r} needs in_features = 4, got {in_features}")
        widths = [int(hidden)] * int(depth) if isinstance(hidden, int) else [int(w) for w in hidden]
        if not widths or min(widths) < 1 or n_actions < 1:
            raise ValueError(
                f"hidden {hidden!r} / depth {depth!r} / n_actions {n_actions!r}: must be positive"
            )
        self.n_actions = int(n_actions)
        self.widths = widths
        self.in_features = int(in_features)
        self.inputs = inputs
        if isinstance(res, bool) or not isinstance(res, int) or res < 1:
            raise ValueError(f"res {res!r}: must be an integer >= 1")
        self.res = res
        ext = torch.tensor([float(extent[0]), float(extent[1])] * 2, dtype=torch.float32)
        if (ext <= 0).any():
            raise ValueError(f"extent {list(extent)!r}: must be positive")
        self.register_buffer("extent", ext)
        first = body_inputs(in_features, inputs)
        layers: list[nn.Module] = []
        for w in widths:
            layers += [nn.Linear(first, w), nn.ReLU()]
            first = w
        layers.append(nn.Linear(first, self.n_actions))
        self.body = nn.Sequential(*layers)

    def transform(self, obs: torch.Tensor) -> torch.Tensor:
        """The first layer's input for observations ``(N, in_features)``."""
        if self.inputs == "raw":
            return obs
        scaled = obs / self.extent
        features = [scaled * 2 - 1, scaled[:, 0:2] - scaled[:, 2:4]]
        if self.inputs == "subcell":
            sub = obs * self.res
            features.append(2 * (sub - torch.floor(sub)) - 1)
        return torch.cat(features, dim=1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits ``(N, n_actions)`` for float32 observations ``(N, in_features)``."""
        return self.body(self.transform(obs))

    def forward_bfloat16(self, obs: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` with the first layer in float32 and the others under CPU bfloat16
        autocast (3-5x faster on CPUs with bfloat16 units); float32 logits. Positions stay exact
        to float32 in the first layer: bfloat16's 8-bit mantissa would round a coordinate near 16
        to 1/16 of a cell, coarser than the offsets inside a subcell."""
        h = self.body[1](self.body[0](self.transform(obs)))
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return self.body[2:](h).float()

    @torch.no_grad()
    def folded(self) -> ThesisMLP:
        """An equivalent ``inputs="raw"`` network: the input transform (affine in the observation)
        folded into the first linear layer. Outputs agree up to float rounding; a ``relative``
        net is thus a thesis-architecture net, reparametrised. A ``subcell`` net has no such
        form (its offsets are not affine in the observation): ValueError."""
        if self.inputs == "subcell":
            raise ValueError("inputs 'subcell': the subcell offsets are not affine in the observation; nothing to fold")
        out = ThesisMLP(
            self.n_actions,
            tuple(self.widths),
            in_features=self.in_features,
            extent=self.extent[:2].tolist(),
        )
        state = {k: v for k, v in self.state_dict().items() if k != "extent"}
        if self.inputs == "raw":
            out.load_state_dict(state | {"extent": out.extent})
            return out.eval()
        rest = {k: v for k, v in state.items() if not k.startswith("body.0.")}
        missing = out.load_state_dict(rest, strict=False).missing_keys
        assert sorted(missing) == ["body.0.bias", "body.0.weight", "extent"], missing
        # transform(x) = A x + c (affine); first layer W (A x + c) + b = (W A) x + (W c + b)
        zero = torch.zeros(1, self.in_features)
        c = self.transform(zero)[0].double()
        A = (self.transform(torch.eye(self.in_features)).double() - c).T  # (features, in_features)
        w, b = self.body[0].weight.double(), self.body[0].bias.double()
        out.body[0].weight.copy_((w @ A).float())
        out.body[0].bias.copy_((w @ c + b).float())
        return out.eval()

    def architecture(self) -> dict:
        """JSON-able description; ``build_model(m.architecture())`` rebuilds the same module."""
        uniform = len(set(self.widths)) == 1
        arch = {
            "class": "ThesisMLP",
            "n_actions": self.n_actions,
            "hidden": self.widths[0] if uniform else list(self.widths),
            "depth": len(self.widths),
            "in_features": self.in_features,
            "inputs": self.inputs,
            "extent": [float(v) for v in self.extent[:2].tolist()],
        }
        if self.inputs == "subcell":
            arch["res"] = self.res
        return arch


def body_inputs(in_features: int, inputs: str) -> int:
    """Width of the first linear layer's input: ``relative`` adds the evader-pursuer offset,
    ``subcell`` that and the four subcell offsets."""
    return in_features + {"relative": 2, "subcell": 6}.get(inputs, 0)


def build_model(arch: Mapping) -> ThesisMLP:
    """The module an :meth:`ThesisMLP.architecture` dict describes (fresh weights)."""
    if arch.get("class") != "ThesisMLP":
        raise ValueError(f"architecture class {arch.get('class')!r}: only 'ThesisMLP' is known")
    if arch.get("inputs", "raw") not in INPUT_MODES:
        raise ValueError(
            f"architecture inputs {arch.get('inputs')!r}: this pe-game knows {', '.join(INPUT_MODES)}; "
            "retrain the network with this version"
        )
    hidden = arch["hidden"]
    return ThesisMLP(
        n_actions=int(arch["n_actions"]),
        hidden=hidden if isinstance(hidden, int) else tuple(hidden),
        depth=int(arch.get("depth", 4)),
        in_features=int(arch.get("in_features", 4)),
        inputs=str(arch.get("inputs", "raw")),
        extent=tuple(arch.get("extent", (1.0, 1.0))),
        res=int(arch.get("res", 1)),
    )


def mlp_parameters(in_features: int, widths: Sequence[int], n_actions: int) -> int:
    """Number of weights and biases of a :class:`ThesisMLP` with these sizes (nothing allocated)."""
    sizes = [int(in_features), *(int(w) for w in widths), int(n_actions)]
    return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


#: Copies of each parameter a training run holds: weights, gradients, two Adam moments, the best
#: weights, the saved state; an estimate for :func:`check_network_size`.
TRAINING_COPIES = 6


def check_network_size(in_features: int, widths: Sequence[int], n_actions: int, what: str, hint: str) -> int:
    """The parameter count of the network; :class:`~pe_game.limits.SizeError` (one line, the
    estimate against :func:`pe_game.limits.check_memory`'s limit) when training it would not fit."""
    n = mlp_parameters(in_features, widths, n_actions)
    check_memory(n * 4 * TRAINING_COPIES, f"{what} ({n:,} parameters, float32, {TRAINING_COPIES} copies in training)", hint)
    return n


def non_finite_tensor(tensors: Mapping[str, torch.Tensor]) -> str | None:
    """The name of the first floating-point tensor (sorted by name) holding NaN or infinity, or None."""
    for name in sorted(tensors):
        t = tensors[name]
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            return name
    return None


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


# -- checkpoints ---------------------------------------------------------------------------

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


def game_fields(
    game_map: GameMap | str,
    res: int,
    rule: str = "thesis",
    pursuer_stay: bool = True,
    agent: str | None = None,
    *,
    rules=None,
) -> dict:
    """The fields a checkpoint (or data set) of this game must hold: map digest, res, rule,
    pursuer_stay, ``moves`` / ``range`` when they differ from the default (``rules``, a
    :class:`~pe_game.rules.Rules`, replaces ``rule`` / ``pursuer_stay`` when given), and the
    agent if given. The map is identified by its geometry digest, not its name, so a renamed copy
    of a map file still accepts the checkpoint."""
    game_map = load_map(game_map)
    if rules is None:
        spec = GameSpec(game_map, int(res), rule, bool(pursuer_stay))
    else:
        spec = GameSpec.of(game_map, int(res), rules)
    out = spec.identity()
    del out["map"]
    if agent is not None:
        out["agent"] = agent
    return out


#: The order in which :func:`check_fields` reports a mismatch.
CHECKED_FIELDS = ("map", "map_digest", "res", "rule", "pursuer_stay", "moves", "range", "agent")


def check_fields(meta: Mapping, expect: Mapping | None, source: str, error: type[ValueError]) -> None:
    """Raise ``error`` naming the first field of ``expect`` (in :data:`CHECKED_FIELDS` order,
    then the rest) whose value differs from ``meta``. The variant fields
    (:data:`VARIANT_DEFAULTS`) are compared even where one side leaves them out (then it holds
    the default), so a default-game checkpoint never loads into a variant nor the reverse."""
    if not expect:
        return
    if "map_digest" in expect:
        for key, default in VARIANT_DEFAULTS.items():
            have, want = meta.get(key, default), expect.get(key, default)
            if have != want:
                raise error(
                    f"{source}: field {key!r} = {have!r}, expected {want!r} (made for another game variant?)"
                )
    order = [k for k in CHECKED_FIELDS if k in expect] + [k for k in expect if k not in CHECKED_FIELDS]
    for key in order:
        if key not in meta:
            raise error(f"{source}: metadata has no field {key!r} (expected {expect[key]!r})")
        if meta[key] != expect[key]:
            raise error(
                f"{source}: field {key!r} = {meta[key]!r}, expected {expect[key]!r} (made for another game?)"
            )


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
            f"{path}: model {type(model).__name__} has no architecture(); use learners.nets.ThesisMLP"
        )
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    bad = non_finite_tensor(tensors)
    if bad is not None:
        raise CheckpointError(f"{path}: tensor {bad!r} holds NaN or infinite values; refused to write it")
    meta.update(
        format=FORMAT,
        version=CHECKPOINT_VERSION,
        encoding=encoding(agent, meta.get("moves", 4)),
        architecture=model.architecture(),
        sha256=tensors_digest(tensors),
    )
    missing = [k for k in REQUIRED_FIELDS if k not in meta]
    if missing:
        raise CheckpointError(f"{path}: metadata lacks field {missing[0]!r}")
    if model.architecture()["n_actions"] != len(meta["encoding"]):
        raise CheckpointError(
            f"{path}: model has {model.architecture()['n_actions']} outputs, the {agent} has {len(meta['encoding'])} actions"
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


def _check_size(path: Path, arch, stored: int) -> None:
    """The architecture a header describes must have as many parameters as the file stores, so
    an edited header cannot make the loader allocate a network the weights do not fill."""
    try:
        hidden = arch["hidden"]
        widths = [int(hidden)] * int(arch.get("depth", 4)) if isinstance(hidden, int) else [int(w) for w in hidden]
        first = body_inputs(int(arch.get("in_features", 4)), arch.get("inputs", "raw"))
        wanted = mlp_parameters(first, widths, int(arch["n_actions"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: field 'architecture' = {arch!r} is not a network description ({exc})") from None
    if wanted != stored:
        raise CheckpointError(
            f"{path}: field 'architecture' describes {wanted:,} parameters, the file stores {stored:,}; "
            "the header was edited or belongs to other weights"
        )


def load_checkpoint(path: str | Path, expect: Mapping | None = None) -> tuple[ThesisMLP, dict]:
    """Load a checkpoint as ``(model, metadata)``: the model is a :class:`ThesisMLP` rebuilt
    from ``metadata["architecture"]`` with the saved weights, in eval mode (call ``.train()`` to
    fine-tune it; ``model.state_dict()`` gives the raw tensors).

    Every key of ``expect`` (e.g. :func:`game_fields`) must equal the metadata's value;
    otherwise, and for unsafe (pickle), corrupt, truncated or foreign files, raises
    :class:`CheckpointError` with a one-line message naming the file and the field.
    """
    path = Path(path)
    blob = _read_bytes(path)
    meta = _metadata_from_header(path, _parse_header(path, blob))
    check_fields(meta, expect, str(path), CheckpointError)
    try:
        tensors = st_load(blob)
    except Exception as exc:  # safetensors raises its own error type on malformed data
        raise CheckpointError(f"{path}: corrupted safetensors data ({exc})") from None
    if tensors_digest(tensors) != meta.get("sha256"):
        raise CheckpointError(f"{path}: checksum mismatch (weights corrupted or edited)")
    bad = non_finite_tensor(tensors)
    if bad is not None:
        raise CheckpointError(f"{path}: tensor {bad!r} holds NaN or infinite values; retrain the network")
    _check_size(path, meta["architecture"], sum(t.numel() for name, t in tensors.items() if name.startswith("body.")))
    try:
        model = build_model(meta["architecture"])
        model.load_state_dict(tensors, strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"{path}: weights do not fit field 'architecture' = {meta['architecture']!r} ({first})"
        ) from None
    wanted = encoding(meta["agent"], meta.get("moves", 4)) if meta.get("agent") in ENCODING else ()
    if meta["architecture"].get("n_actions") != len(wanted):
        raise CheckpointError(
            f"{path}: field 'agent' = {meta['agent']!r} does not match the network's outputs"
        )
    model.eval()
    return model, meta


# -- the greedy network policy and the learned policy kinds -------------------------------------


def greedy_actions(
    net: nn.Module, obs: np.ndarray, mask: np.ndarray, masked: bool = True, batch: int = EVAL_BATCH,
    bfloat16: bool = False,
) -> np.ndarray:
    """Greedy actions ``(N,)`` int64: the argmax of ``net``'s logits, lowest index on ties.

    ``masked``: over the legal actions (``mask`` nonzero; a row with none takes the argmax of all
    logits). ``masked=False``: over all outputs, as the thesis' SMPs act (an illegal choice then
    leaves the agent in place). ``bfloat16``: a :class:`ThesisMLP` reads the observations with
    :meth:`ThesisMLP.forward_bfloat16` (near-ties may then break differently, so this is for
    screening, never for playing or measuring a policy).
    """
    out = np.empty(len(obs), dtype=np.int64)
    forward = net.forward_bfloat16 if bfloat16 and isinstance(net, ThesisMLP) else net
    with torch.no_grad():
        for s in range(0, len(obs), batch):
            logits = forward(torch.as_tensor(np.asarray(obs[s : s + batch], dtype=np.float32)))
            if masked:
                legal = torch.as_tensor(np.asarray(mask[s : s + batch]) != 0)
                legal = torch.where(legal.any(dim=1, keepdim=True), legal, torch.ones_like(legal))
                logits = logits.masked_fill(~legal, -torch.inf)
            out[s : s + batch] = logits.argmax(dim=1).numpy()
    return out


class NetPolicy:
    """A network as a :class:`~pe_game.policies.Policy`: :func:`greedy_actions` on the thesis
    input of its agent. Memoryless and deterministic, so exact analyses read it as a table."""

    def __init__(self, net: nn.Module, agent: str, name: str | None = None, masked: bool = True,
                 n_actions: int | None = None):
        if agent not in AGENTS:
            raise PolicyError(f"agent {agent!r}: must be one of {', '.join(AGENTS)}")
        n_out = getattr(net, "n_actions", None)
        wanted = N_ACTIONS[agent] if n_actions is None else int(n_actions)
        if n_out is not None and n_out != wanted:
            raise PolicyError(
                f"a network with {n_out} outputs cannot play the {agent} ({wanted} actions)"
            )
        self.net = net.eval()
        self.agent = agent
        self.name = name or f"net-{agent}"
        self.masked = bool(masked)

    def reset(self, n_games: int, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return greedy_actions(self.net, obs, mask, self.masked)


#: What distinguishes the learned kinds: who they play, whether they take the argmax over the
#: legal moves by default (the thesis' SMPs take it over all outputs), and how to make one.
KINDS = {
    "smp": {
        "agents": AGENTS,
        "masked": False,
        "train": "pe-game train smp {map} --agent {agent} --res {res}",
    },
    "rl": {
        "agents": ("pursuer",),
        "masked": True,
        "train": "pe-game train rl {map} --algo rmp",
    },
    "distill": {
        "agents": AGENTS,
        "masked": True,
        "train": "pe-game train distill {map} --res {res}",
    },
    "minimax": {
        "agents": AGENTS,
        "masked": True,
        "train": "pe-game train minimax {map} --res {res}",
    },
    # map-conditioned: its own checkpoint format and factory (learners.generalist.policy)
    "generalist": {"agents": AGENTS, "masked": True, "train": "pe-game train generalist DATA --val MAPS"},
}
PARAMS = ("checkpoint", "mask_illegal", "name", "search", "rollout")


def _default_name(kind: str, agent: str, meta: Mapping, masked: bool) -> str:
    if kind == "rl":
        return f"{str(meta.get('algo', 'rl')).upper()}-pursuer"
    return f"SMP-{agent}" + ("-masked" if masked else "") if kind == "smp" else f"{kind}-{agent}"


def network_policy(kind: str, params: Mapping, ctx: PolicyContext) -> NetPolicy:
    """The policy kind ``kind`` (:data:`KINDS`) from a spec's ``params``.

    ``checkpoint``: a ``.safetensors`` file, or a folder holding ``AGENT.safetensors`` (e.g. a
    distillation run's ``best/``); ``mask_illegal``: argmax over the legal moves only (default: true
    for ``rl`` and ``distill``, false for ``smp``, as the thesis plays its SMPs); ``name``;
    ``search`` / ``rollout``: play the search of :mod:`learners.search` (depth, default 0 = the
    network alone; play-out steps, default 20) over both players' networks, the other player's
    being ``OTHER.safetensors`` in the folder or beside the file.
    The checkpoints must belong to the context's game (:func:`game_fields`).
    """
    spec = KINDS[kind]
    extra = sorted(set(params) - set(PARAMS))
    if extra:
        raise PolicyError(
            f"{ctx.source}: policy kind {kind!r} has no parameter {extra[0]!r} (allowed: {', '.join(PARAMS)})"
        )
    if ctx.agent not in spec["agents"]:
        raise PolicyError(f"{ctx.source}: policy kind {kind!r} plays the {' or '.join(spec['agents'])} only, not the {ctx.agent}")
    given = params.get("checkpoint")
    if not isinstance(given, str | Path):
        raise PolicyError(f"{ctx.source}: policy kind {kind!r} needs checkpoint = PATH (a .safetensors file or a folder)")
    masked = params.get("mask_illegal", spec["masked"])
    if not isinstance(masked, bool):
        raise PolicyError(f"{ctx.source}: field 'mask_illegal' = {masked!r}: must be true or false")
    try:
        search = search_settings(params, ctx.source)
    except ValueError as exc:
        raise PolicyError(str(exc)) from None
    if search.depth and spec["agents"] != AGENTS:
        raise PolicyError(f"{ctx.source}: field 'search' = {search.depth}: kind {kind!r} has no network for both players")
    files = checkpoint_files(ctx.resolve(given), ctx.agent, bool(search.depth))
    loaded = {a: _load_network(kind, path, given, ctx, a) for a, path in files.items()}
    net, meta = loaded[ctx.agent]
    name = params.get("name") or _default_name(kind, ctx.agent, meta, masked) + (f"-search{search.depth}" if search.depth else "")
    n_actions = len(encoding(ctx.agent, ctx.game_rules.moves))
    if not search.depth:
        return NetPolicy(net, ctx.agent, name, masked, n_actions)
    key = tuple(loaded[a][1].get("sha256", str(files[a])) for a in AGENTS)
    try:
        pair = shared_pair({a: v[0] for a, v in loaded.items()}, key, ctx.grid, game_visibility(ctx), ctx.game_rules,
                           ctx.pursuer_stay, search)
    except ValueError as exc:
        raise PolicyError(f"{ctx.source}: field 'search' = {search.depth}: {exc}") from None
    return NetPolicy(SearchNet(pair, ctx.agent), ctx.agent, name, masked, n_actions)


def game_visibility(ctx: PolicyContext) -> np.ndarray:
    """The ``(n, n)`` cell visibility of the context's game: its solution's when it plays one, else
    computed under its rules (rule and sight range)."""
    if ctx.game is not None:
        return ctx.game.solution.visible
    rules = ctx.game_rules
    return visibility_table(ctx.grid, rules.rule, rules.sight_range).visible


def _load_network(kind: str, path: Path, given, ctx: PolicyContext, agent: str) -> tuple[nn.Module, dict]:
    """``(net, metadata)`` of ``agent``'s checkpoint of ``kind`` at ``path``, checked against the game."""
    spec = KINDS[kind]
    if not path.exists():
        how = spec["train"].format(map=ctx.grid.map.name, agent=agent, res=ctx.res)
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: {path} not found"
                          f"{partner_hint(agent, ctx.agent)}; train it with '{how}'")
    try:
        expect = game_fields(ctx.game_map, ctx.res, agent=agent, rules=ctx.game_rules)
        if "pursuer_stay" not in read_metadata(path):
            del expect["pursuer_stay"]
        net, meta = load_checkpoint(path, expect=expect)
    except ValueError as exc:
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: {exc}") from None
    if meta.get("settings", {}).get("actions", "legal") != "legal":
        raise PolicyError(
            f"{ctx.source}: {path} was trained with the removed option actions = "
            f"{meta['settings']['actions']!r}; retrain it with 'pe-game train rl'"
        )
    return net, meta


def make_smp_policy(params: dict, ctx: PolicyContext) -> NetPolicy:
    """A supervised motion policy (``checkpoint``, ``mask_illegal`` = false, ``name``, ``search``, ``rollout``)."""
    return network_policy("smp", params, ctx)


def make_rl_policy(params: dict, ctx: PolicyContext) -> NetPolicy:
    """A pursuer trained by deep RL (``checkpoint``, ``mask_illegal`` = true, ``name``)."""
    return network_policy("rl", params, ctx)


def make_distill_policy(params: dict, ctx: PolicyContext) -> NetPolicy:
    """A player distilled from the exact solution: a file or a run's ``best/`` folder (``checkpoint``, ``name``,
    ``search``, ``rollout``)."""
    return network_policy("distill", params, ctx)


def removed_selfplay_policy(params: dict, ctx: PolicyContext) -> NetPolicy:
    """The removed ``selfplay`` kind: a one-line :class:`PolicyError` naming what replaces it."""
    raise PolicyError(
        f"{ctx.source}: policy kind 'selfplay' was removed (min-max self-play is gone); its replacement is "
        f"kind = \"distill\" with a checkpoint of 'pe-game train distill {ctx.game_map.name} --res {ctx.res}'"
    )


def make_minimax_policy(params: dict, ctx: PolicyContext) -> NetPolicy:
    """A min-max RL player (``pe-game train minimax``): a file or a run's ``best/`` or ``final/``
    folder (``checkpoint``, ``mask_illegal`` = true, ``name``, ``search``, ``rollout``)."""
    return network_policy("minimax", params, ctx)
