"""On-disk cache of solved tables, keyed by content.

A cache file is an ``.npz`` (no pickles) named after a digest of everything the table depends on:
the map geometry, the resolution, the visibility rule, ``pursuer_stay``, :data:`SOLVER_VERSION`,
and, only where they differ from the default game, ``moves`` (the grid's) and the sight ``range``
(so the keys of default-rules tables are those they always were).
It stores that key and a SHA-256 of its arrays; on load both are checked, and a file that is
truncated, tampered with or written for other inputs is reported with a warning and rebuilt,
never used. Files are written to a temporary name and renamed, so a crash leaves no half file.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pe_game.atomic import atomic_file
from pe_game.grid import Grid
from pe_game.resources import cache_dir

#: Bump when the visibility or solver code changes what it computes.
SOLVER_VERSION = "1"


class CacheWarning(UserWarning):
    """A cache file was unusable and is being rebuilt."""


def _variant(grid: Grid, sight_range) -> dict:
    out: dict = {}
    if getattr(grid, "moves", 4) != 4:
        out["moves"] = grid.moves
    if sight_range is not None:
        out["range"] = sight_range
    return out


def table_key(grid: Grid, rule: str, pursuer_stay: bool, sight_range=None) -> str:
    """Content digest of the inputs of a solved table."""
    payload = {
        "geometry": grid.map.geometry(),
        "res": grid.res,
        "rule": rule,
        "pursuer_stay": bool(pursuer_stay),
        "solver_version": SOLVER_VERSION,
        **_variant(grid, sight_range),
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def cache_path(grid: Grid, rule: str, pursuer_stay: bool, sight_range=None) -> Path:
    key = table_key(grid, rule, pursuer_stay, sight_range)
    stay = "stay" if pursuer_stay else "nostay"
    extra = "".join(f"-{'m' if k == 'moves' else 'R'}{v}" for k, v in _variant(grid, sight_range).items())
    return cache_dir() / f"{grid.map.name}-r{grid.res}-{rule}-{stay}{extra}-{key[:20]}.npz"


class CachedTables(NamedTuple):
    """What a cache file holds: the visibility table, ``E`` as exported (``-1`` = infinite), and
    the seconds its visibility table and ``E`` took when they were computed."""

    visible: np.ndarray
    E: np.ndarray
    visibility_seconds: float
    solve_seconds: float


def _arrays_digest(E: np.ndarray, visible_bits: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(E).tobytes())
    h.update(np.ascontiguousarray(visible_bits).tobytes())
    return h.hexdigest()


def load(grid: Grid, rule: str, pursuer_stay: bool, sight_range=None) -> CachedTables | None:
    """The cached tables of a game, or None (missing, stale or corrupt)."""
    path = cache_path(grid, rule, pursuer_stay, sight_range)
    if not path.exists():
        return None
    n = grid.n
    try:
        with np.load(path, allow_pickle=False) as data:
            key = str(data["key"])
            E = data["E"]
            bits = data["visible_bits"]
            digest = str(data["digest"])
            times = data["seconds"]
        if key != table_key(grid, rule, pursuer_stay, sight_range):
            raise ValueError("key does not match its inputs")
        if E.shape != (n, n) or E.dtype != np.int32:
            raise ValueError(f"E has shape {E.shape} {E.dtype}, expected ({n}, {n}) int32")
        if digest != _arrays_digest(E, bits):
            raise ValueError("checksum mismatch")
        visible = np.unpackbits(bits, count=n * n).astype(bool).reshape(n, n)
    except Exception as exc:  # any unreadable file is rebuilt
        warnings.warn(f"cache file {path} is unusable ({exc}); rebuilding it", CacheWarning, stacklevel=3)
        return None
    return CachedTables(visible, E, float(times[0]), float(times[1]))


def store(solution) -> Path:  # a pe_game.solver.Solution
    """Write a solution to its cache file atomically; returns the path."""
    sight = getattr(solution, "sight_range", None)
    path = cache_path(solution.grid, solution.rule, solution.pursuer_stay, sight)
    path.parent.mkdir(parents=True, exist_ok=True)
    E = solution.exported_E()
    bits = np.packbits(solution.visible.ravel())
    arrays = {
        "key": np.array(table_key(solution.grid, solution.rule, solution.pursuer_stay, sight)),
        "E": E,
        "visible_bits": bits,
        "digest": np.array(_arrays_digest(E, bits)),
        "seconds": np.array([solution.visibility_seconds, solution.solve_seconds]),
        "cells": solution.grid.cells,
    }
    atomic_savez(path, compressed=True, **arrays)
    return path


def store_or_warn(solution) -> Path | None:
    """:func:`store`, or a :class:`CacheWarning` naming ``PE_GAME_CACHE`` when the cache folder
    cannot be written (the table is still returned to the caller, just not kept)."""
    try:
        return store(solution)
    except OSError as exc:
        warnings.warn(
            f"cannot write the table cache {cache_dir()} ({exc.strerror or exc}); going on without caching "
            "(set PE_GAME_CACHE to a writable folder)",
            CacheWarning,
            stacklevel=3,
        )
        return None


def atomic_savez(path: Path, compressed: bool = False, **arrays) -> None:
    """``np.savez`` to ``path`` through a temporary file in the same folder, then rename."""
    with atomic_file(path, "wb") as fh:
        (np.savez_compressed if compressed else np.savez)(fh, **arrays)
