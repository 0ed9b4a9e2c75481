"""Run folders: one story for every trainer (claim, resume, overwrite, training state, curve).

A run folder holds

==========================  ===================================================================
``run.json``                what the run is: ``{"format", "version", "kind", "identity"}``
``state.safetensors``       the training state to resume from: tensors (weights, optimiser
                            moments) and, in the header, a JSON object (counters, RNG state,
                            curve, best so far); written atomically, loaded without executing code
``curve.csv``, ``curve.png`` one row per update or iteration, and its plot
(the trainer's products)    checkpoints, ``summary.json``, ...
==========================  ===================================================================

A trainer checks what :meth:`RunFolder.load_state` returns before using it: counters and curve
with :func:`state_value` / :func:`state_rows`, tensors with :func:`load_module` (names, shapes,
dtypes, finite values), optimiser and random state with :func:`load_optimizer` /
:func:`set_rng_state`; a tampered or foreign state is one :class:`RunDirError`.

:meth:`RunFolder.claim` decides whether a folder may be used: a different run is refused with
the fields that differ, the same run needs ``resume`` (continue) or ``overwrite`` (start again).
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import signal
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from learners.nets import non_finite_tensor
from pe_game.atomic import atomic_file, write_bytes_atomic, write_json_atomic
from pe_game.resources import RUNS_ROOT

FORMAT = "pe-game-run"
#: Bump when the layout of a run folder or of its state changes.
RUNS_VERSION = "2"
STATE_FILE = "state.safetensors"
_STATE_KEY = "pe_game_state"
#: Files of run folders written by older versions; their runs cannot be resumed.
OLD_STATE_FILES = ("resume.pt", "latest.json")


#: Where ``pe-game train smp`` writes its networks, relative to the working folder; the built-in
#: SMP scenarios, ``train rl --algo irmp|mrmp`` and ``reproduce`` (which
#: publishes its SMPs there) use the same place.
SMP_ROOT = RUNS_ROOT / "smp"


def smp_checkpoint(map_name: str, res: int, agent: str, root: str | Path = SMP_ROOT) -> Path:
    """``ROOT/MAP/resR/AGENT.safetensors``: the SMP of one agent of one game."""
    return Path(root) / map_name / f"res{res}" / f"{agent}.safetensors"


class RunDirError(ValueError):
    """A run folder cannot be used (another run, nothing to resume, unreadable state, ...)."""


def identity_diff(here: Mapping, there: Mapping, prefix: str = "") -> list[str]:
    """``key (there value there, here value here)`` for every leaf where two identities differ."""
    out: list[str] = []
    for key in sorted(set(here) | set(there)):
        a, b = here.get(key), there.get(key)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += identity_diff(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key} ({json.dumps(b, default=str)} there, {json.dumps(a, default=str)} here)")
    return out


class RunFolder:
    """The folder of one training run of ``kind`` (e.g. ``"pe-game/rl-pursuer"``)."""

    def __init__(self, path: str | Path, kind: str):
        self.path = Path(path)
        self.kind = kind

    def file(self, name: str) -> Path:
        return self.path / name

    # -- claiming ------------------------------------------------------------------------------

    def claim(self, identity: Mapping, *, resume: bool, overwrite: bool, resumable: bool = True) -> bool:
        """Make the folder this run's; True when ``resume`` finds saved state to continue from.

        Refused (:class:`RunDirError`, one line): a folder that holds another run (unless
        ``overwrite``), the same run without ``resume`` or ``overwrite``, ``resume`` with nothing
        saved, a run of an older pe-game, a non-empty folder that is not a run. A trainer whose
        runs cannot resume passes ``resumable=False``, and its messages offer ``--overwrite`` only.
        """
        run_file = self.file("run.json")
        if overwrite:
            self._empty()
        elif run_file.exists():
            held = self._held(run_file)
            diffs = identity_diff(dict(identity), held)
            if diffs:
                raise RunDirError(
                    f"{self.path} already holds a different run (differs in: {'; '.join(diffs[:4])}); "
                    "choose another --out, or pass --overwrite to replace it"
                )
            if not resume:
                how = "pass --resume to continue it or --overwrite to restart it" if resumable else (
                    "pass --overwrite to run it again")
                raise RunDirError(f"{self.path} already holds this run; {how}")
            if not self.file(STATE_FILE).exists():
                raise RunDirError(
                    f"{self.path}: no saved training state to resume from; pass --overwrite to start again"
                )
            return True
        elif resume:
            raise RunDirError(f"{self.path}: nothing to resume (no run.json); run without --resume to start it")
        elif self.path.exists() and any(self.path.iterdir()):
            raise RunDirError(
                f"{self.path} exists and is not a run folder; choose another --out or pass --overwrite"
            )
        self.path.mkdir(parents=True, exist_ok=True)
        write_json_atomic(
            run_file, {"format": FORMAT, "version": RUNS_VERSION, "kind": self.kind, "identity": dict(identity)}
        )
        return False

    def held_identity(self) -> dict:
        """The identity of the run this folder holds; :class:`RunDirError` (one line) when it holds none."""
        run_file = self.file("run.json")
        if not run_file.exists():
            raise RunDirError(f"{self.path}: no run.json, so it holds no run; train one there first")
        return self._held(run_file)

    def _held(self, run_file: Path) -> dict:
        """The identity in ``run.json``; older or foreign folders are refused."""
        try:
            held = json.loads(run_file.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise RunDirError(f"{run_file}: unreadable ({exc}); choose another --out or pass --overwrite") from None
        old = [n for n in OLD_STATE_FILES if self.file(n).exists()]
        if not isinstance(held, dict) or held.get("format") != FORMAT or old:
            what = f"it holds {old[0]}" if old else "run.json is not a pe-game run"
            raise RunDirError(
                f"{self.path}: written by an older pe-game or another program ({what}); "
                "start again with --overwrite or choose another --out"
            )
        if held.get("version") != RUNS_VERSION or held.get("kind") != self.kind:
            raise RunDirError(
                f"{run_file}: a {held.get('kind')!r} run of format version {held.get('version')!r}, not a "
                f"{self.kind!r} run of version {RUNS_VERSION!r}; start again with --overwrite or choose another --out"
            )
        return held.get("identity") or {}

    def _empty(self) -> None:
        if not self.path.exists():
            return
        for child in self.path.iterdir():
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()

    # -- training state ------------------------------------------------------------------------

    def save_state(self, tensors: Mapping[str, torch.Tensor], state: Mapping) -> Path:
        """Write the training state (tensors + a JSON-able ``state``) atomically."""
        return write_state_file(self.file(STATE_FILE), tensors, state)

    def load_state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """The saved ``(tensors, state)``; a missing or corrupt file is one :class:`RunDirError`."""
        return read_state_file(self.file(STATE_FILE))

    # -- curve ---------------------------------------------------------------------------------

    def write_curve(
        self,
        rows: Sequence[Mapping],
        fields: Sequence[str],
        title: str,
        series: Mapping[str, str],
        x: str,
        ylabel: str,
        styles: Mapping[str, dict] | None = None,
    ) -> tuple[Path, Path | None]:
        """``curve.csv`` (``fields`` of every row) and, when there are rows, ``curve.png``:
        ``series`` maps a legend label to the field it plots against field ``x``."""
        from pe_game.analysis.plots import curve_plot

        csv_path = self.file("curve.csv")
        write_csv(csv_path, rows, fields)
        if not rows:
            return csv_path, None
        xs = [r[x] for r in rows]
        lines = {label: [r[f] for r in rows] for label, f in series.items()}
        png = curve_plot(self.file("curve.png"), xs, lines, x, ylabel, title, dict(styles or {}))
        return csv_path, png


def write_state_file(path: Path, tensors: Mapping[str, torch.Tensor], state: Mapping) -> Path:
    """A training state as one safetensors file (the JSON ``state`` in its header), written atomically."""
    flat = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
    blob = st_save(flat, metadata={_STATE_KEY: json.dumps(state)})
    return write_bytes_atomic(path, blob)


def read_state_file(path: Path) -> tuple[dict[str, torch.Tensor], dict]:
    """Inverse of :func:`write_state_file`; a missing or corrupt file is one :class:`RunDirError`."""
    try:
        blob = path.read_bytes()
        tensors = st_load(blob)
        size = int.from_bytes(blob[:8], "little")
        header = json.loads(blob[8 : 8 + size])
        state = json.loads(header["__metadata__"][_STATE_KEY])
    except FileNotFoundError:
        raise RunDirError(f"{path}: no saved training state; pass --overwrite to start again") from None
    except (OSError, SafetensorError, ValueError, KeyError, TypeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RunDirError(f"{path}: unreadable training state ({first}); pass --overwrite to start again") from None
    if not isinstance(state, dict):
        raise RunDirError(f"{path}: training state is not a JSON object; pass --overwrite to start again")
    return tensors, state


def write_csv(path: Path, rows: Sequence[Mapping], fields: Sequence[str]) -> None:
    """The ``fields`` of ``rows`` as CSV, written atomically."""
    with atomic_file(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(fields))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row[k] for k in fields})


# -- pieces of a training state ----------------------------------------------------------------


def module_tensors(prefix: str, module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """A module's ``state_dict`` under ``prefix/``."""
    return {f"{prefix}/{k}": v for k, v in module.state_dict().items()}


def bad_state(source: str | Path, what: str) -> RunDirError:
    """The one-line refusal of a training state that is tampered with or made by another program."""
    return RunDirError(f"{source}: {what}; the training state is damaged or foreign, pass --overwrite to start again")


def state_value(source: str | Path, state: Mapping, key: str, kind: type, low: float | None = None,
                high: float | None = None, optional: bool = False, within: str = ""):
    """``state[key]`` when it is a ``kind`` (``int``, ``float``: finite, ``list``, ``dict``, ``str``)
    in ``[low, high]`` (None allowed with ``optional``); else :func:`bad_state` naming the field
    (``within`` + ``key``, e.g. ``within="best.pursuer."`` for a nested one)."""
    if key not in state:
        raise bad_state(source, f"field {within + key!r} is missing")
    value = state[key]
    if value is None and optional:
        return None
    number = isinstance(value, int | float) and not isinstance(value, bool)
    ok = {int: isinstance(value, int) and number, float: number and math.isfinite(value)}.get(kind, isinstance(value, kind))
    if ok and low is not None and value < low:
        ok = False
    if ok and high is not None and value > high:
        ok = False
    if not ok:
        where = "" if low is None and high is None else f" in [{low}, {high}]"
        shown = json.dumps(value, default=str)[:60]
        raise bad_state(source, f"field {within + key!r} = {shown}: expected {kind.__name__}{where}")
    return value


def state_rows(source: str | Path, state: Mapping, key: str, fields: Sequence[str], count: int | None = None) -> list[dict]:
    """``state[key]`` as a list of rows (objects) holding every one of ``fields``, ``count`` of them if given."""
    rows = state_value(source, state, key, list)
    for i, row in enumerate(rows):
        missing = [f for f in fields if f not in row] if isinstance(row, dict) else list(fields)
        if missing:
            raise bad_state(source, f"field {key!r}: row {i} is not a curve row (no {missing[0]!r})")
    if count is not None and len(rows) != count:
        raise bad_state(source, f"field {key!r} holds {len(rows)} rows, expected {count}")
    return [dict(r) for r in rows]


def load_module(module: torch.nn.Module, prefix: str, tensors: Mapping[str, torch.Tensor],
                source: str | Path = "training state") -> None:
    """Inverse of :func:`module_tensors`; names, shapes and dtypes must match the module's and the
    values be finite, else :func:`bad_state` naming the tensor."""
    cut = len(prefix) + 1
    given = {k[cut:]: v for k, v in tensors.items() if k.startswith(prefix + "/")}
    own = module.state_dict()
    for name in sorted(set(own) | set(given)):
        if name not in given:
            raise bad_state(source, f"tensor {prefix}/{name} is missing")
        if name not in own:
            raise bad_state(source, f"tensor {prefix}/{name} is not part of the network")
        a, b = given[name], own[name]
        if a.shape != b.shape or a.dtype != b.dtype:
            raise bad_state(source, f"tensor {prefix}/{name} has shape {list(a.shape)} {a.dtype}, "
                                    f"the network's is {list(b.shape)} {b.dtype}")
    bad = non_finite_tensor(given)
    if bad is not None:
        raise bad_state(source, f"tensor {prefix}/{bad} holds NaN or infinite values")
    module.load_state_dict(given)


def optimizer_state(prefix: str, opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    """An optimiser's per-parameter state as tensors under ``prefix/`` plus its JSON-able param
    groups; :func:`load_optimizer` restores it."""
    sd = opt.state_dict()
    tensors = {}
    for idx, st in sd["state"].items():
        for key, val in st.items():
            t = val if torch.is_tensor(val) else torch.tensor(val)
            tensors[f"{prefix}/{idx}/{key}"] = t
    return tensors, {"param_groups": sd["param_groups"]}


def load_optimizer(opt: torch.optim.Optimizer, prefix: str, tensors: Mapping[str, torch.Tensor], groups: Mapping,
                   source: str | Path = "training state") -> None:
    """Inverse of :func:`optimizer_state`; a state that does not fit ``opt`` (its parameters'
    shapes, the groups) is :func:`bad_state`."""
    params = [p for g in opt.param_groups for p in g["params"]]
    state: dict = {}
    try:
        for name, t in tensors.items():
            if name.startswith(prefix + "/"):
                _, idx, key = name.rsplit("/", 2)
                i = int(idx)
                if not 0 <= i < len(params) or (t.dim() and t.shape != params[i].shape):
                    raise ValueError(f"tensor {name} does not fit the optimiser's parameter {idx}")
                state.setdefault(i, {})[key] = t.clone()
        opt.load_state_dict({"state": state, "param_groups": groups["param_groups"]})
    except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise bad_state(source, f"optimiser state {prefix!r} does not fit ({first[:120]})") from None


def rng_state(rng: np.random.Generator) -> dict:
    """A numpy generator's state, JSON-able."""
    return rng.bit_generator.state


def set_rng_state(rng: np.random.Generator, state: Mapping, source: str | Path = "training state") -> None:
    """Inverse of :func:`rng_state`; a state of another generator is :func:`bad_state`."""
    try:
        rng.bit_generator.state = dict(state)
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise bad_state(source, f"random state unusable ({str(exc)[:80] or type(exc).__name__})") from None


class StopFlag:
    """Ctrl-C handling for a training loop: the first Ctrl-C sets :attr:`stop` (the loop finishes
    its current update and saves), a second one aborts at once. Only installed on the main thread."""

    def __init__(self, unit: str = "update"):
        self.stop = False
        self.unit = unit
        self._old = None

    def __enter__(self) -> StopFlag:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        if self.stop:
            raise KeyboardInterrupt
        self.stop = True
        print(f"\ninterrupt: stopping after this {self.unit} (Ctrl-C again to abort; the best checkpoint is kept)", flush=True)

    def __exit__(self, *exc) -> bool:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False
