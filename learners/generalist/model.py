"""The map-conditioned network, its input planes, and its checkpoints.

**Input.** A map at resolution ``r`` is a raster of ``(height * r, width * r)`` subcells placed at
the top-left of a fixed ``raster = (H, W)`` canvas (a map larger than the canvas is refused). A
decision state gives :data:`N_PLANES` planes of ``(H, W)`` float32:

====  =========================================================================================
0     blocked: 1 on obstacles and on the padding outside the map
1     seen from the pursuer's subcell (cell-centre visibility of the game's rule)
2     seen from the evader's subcell
3, 4  one-hot of the evader's / the pursuer's subcell
5, 6  the evader's offset from its subcell's centre ``(dy, dx)`` in subcells, at its subcell
7, 8  the same for the pursuer
9     seen from at least one of the pursuer's replies (stay included where the game allows it): a
      cell the evader can step to outside this plane escapes at once
10    the cells that see every move of the evader (from where the pursuer keeps sight whatever
      the evader's next step)
====  =========================================================================================

plus the vector ``(e - p) / (H, W)`` (subcells). The observation the network acts on is always
the thesis input ``[e_y, e_x, p_y, p_x]`` (unit coordinates, the evader's new position for the
pursuer); :class:`BoundNet` turns it into these planes for one map.

**Network** (:class:`MapNet`). Two 3 x 3 convolutions at full resolution give a feature map
``f``; two more after 2 x 2 max pools, then a global max, give a map-wide vector ``g``. The head
(one hidden layer, ReLU) reads ``g``, the features of ``f`` in the 3 x 3 windows around the
evader's and the pursuer's subcells (the moves of both players lead there), and ``(e - p)``; it
returns the action logits (4 evader, 5 pursuer). A convolutional trunk with a read-out at the
players' subcells is translation-equivariant: the same obstacle corner plays the same wherever
it lies on the canvas, which is what a policy for unseen maps needs.

**Checkpoint**: one safetensors file as every pe-game network (:mod:`learners.nets`): the tensors
and, in the header, ``format``, ``version``, ``kind`` = :data:`CHECKPOINT_KIND`, ``agent``,
``res``, ``rule``, ``pursuer_stay``, ``raster``, ``architecture``, ``encoding`` and ``sha256``.
It names no map: its identity is the rule, ``pursuer_stay``, the resolution and the raster.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import nn

from learners.nets import (
    ENCODING,
    FORMAT,
    META_KEY,
    CheckpointError,
    _parse_header,
    _read_bytes,
    check_fields,
    non_finite_tensor,
    tensors_digest,
)
from pe_game.atomic import write_bytes_atomic
from pe_game.grid import Grid
from pe_game.policies.base import AGENTS, N_ACTIONS
from pe_game.solver import pursuer_replies

CHECKPOINT_KIND = "pe-game/generalist"
#: Bump when the planes, the network or the checkpoint fields change meaning.
GENERALIST_VERSION = "2"
N_PLANES = 11
#: Rows per forward pass of :class:`BoundNet` (bounds the planes' memory: 11 x H x W floats a row).
CHUNK = 2048
#: The 3 x 3 window read around each player's subcell.
WINDOW = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]


class RasterError(ValueError):
    """A map does not fit a network's raster, or a generalist checkpoint does not fit the game."""


class MapNet(nn.Module):
    """The map-conditioned policy network (see the module docstring).

    ``forward(planes (B, 11, H, W), at (B, 2) int64 flat raster indices of the evader's and the
    pursuer's subcells, rel (B, 2) float32)`` -> logits ``(B, n_actions)``.
    """

    def __init__(self, n_actions: int, raster: Sequence[int] = (16, 24), channels: int = 16, hidden: int = 128):
        super().__init__()
        self.n_actions, self.raster = int(n_actions), (int(raster[0]), int(raster[1]))
        self.channels, self.hidden = int(channels), int(hidden)
        c = self.channels
        self.local = nn.Sequential(nn.Conv2d(N_PLANES, c, 3, padding=1), nn.ReLU(),
                                   nn.Conv2d(c, c, 3, padding=1), nn.ReLU())
        self.wide = nn.Sequential(nn.MaxPool2d(2, ceil_mode=True), nn.Conv2d(c, 2 * c, 3, padding=1), nn.ReLU(),
                                  nn.MaxPool2d(2, ceil_mode=True), nn.Conv2d(2 * c, 2 * c, 3, padding=1), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(2 * c + 2 * len(WINDOW) * c + 2, self.hidden), nn.ReLU(),
                                  nn.Linear(self.hidden, self.n_actions))
        H, W = self.raster
        # flat index in the 1-padded raster of each window cell, relative to the centre subcell
        self.register_buffer("window", torch.tensor([(dy + 1) * (W + 2) + dx + 1 for dy, dx in WINDOW]), persistent=False)

    def forward(self, planes: torch.Tensor, at: torch.Tensor, rel: torch.Tensor) -> torch.Tensor:
        f = self.local(planes)
        g = self.wide(f).amax(dim=(2, 3))
        H, W = self.raster
        flat = nn.functional.pad(f, (1, 1, 1, 1)).flatten(2)  # (B, c, (H + 2) (W + 2))
        y, x = at // W, at % W
        base = y * (W + 2) + x  # (B, 2): top-left of each window in the padded raster
        idx = (base[:, :, None] + self.window[None, None, :]).reshape(len(at), 1, -1)
        win = torch.gather(flat, 2, idx.expand(-1, f.shape[1], -1)).flatten(1)
        return self.head(torch.cat([g, win, rel], dim=1))

    def architecture(self) -> dict:
        """JSON-able; :func:`build_mapnet` rebuilds the same module from it."""
        return {"class": "MapNet", "n_actions": self.n_actions, "raster": list(self.raster),
                "channels": self.channels, "hidden": self.hidden}


def build_mapnet(arch: Mapping) -> MapNet:
    """The module an :meth:`MapNet.architecture` dict describes (fresh weights)."""
    if arch.get("class") != "MapNet":
        raise ValueError(f"architecture class {arch.get('class')!r}: expected 'MapNet'")
    return MapNet(int(arch["n_actions"]), tuple(arch["raster"]), int(arch["channels"]), int(arch["hidden"]))


@dataclass
class MapTables:
    """The per-map rasters of one or more maps, stacked (map ``m``'s cell ``i`` has global number
    ``base[m] + i``): ``blocked`` ``(M, H, W)`` float32, ``flat`` ``(cells,)`` int64 flat raster
    index of each cell, ``sees`` ``(cells, H * W)`` bool the raster cells each cell sees, ``reach``
    the same seen from at least one of a pursuer's replies at that cell, ``cover`` the raster cells
    that see every move of an evader at that cell."""

    blocked: torch.Tensor
    flat: torch.Tensor
    sees: torch.Tensor
    reach: torch.Tensor
    cover: torch.Tensor
    base: torch.Tensor
    raster: tuple[int, int]
    res: int


def check_fits(grid: Grid, raster: Sequence[int], source: str = "map") -> None:
    """:class:`RasterError` (one line) when ``grid`` is larger than ``raster`` (subcells)."""
    (h, w), (H, W) = grid.shape, raster
    if h > H or w > W:
        raise RasterError(f"{source}: map {grid.map.name!r} at res {grid.res} is {h} x {w} subcells, larger than "
                          f"the network's raster {H} x {W}; train a generalist with a larger raster")


def _lookahead(grid: Grid, vis: np.ndarray, pursuer_stay: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(reach, cover)`` ``(n, n)`` bool over cells: ``reach[p, x]`` some reply of a pursuer at ``p``
    sees ``x``; ``cover[e, x]`` a pursuer at ``x`` sees every move of an evader at ``e``."""
    sees = vis.T  # sees[p, x]: a pursuer at p sees x
    reach = np.zeros_like(sees)
    for col in pursuer_replies(grid, pursuer_stay).T:
        ok = col >= 0
        reach[ok] |= sees[col[ok]]
    cover = np.ones_like(sees)
    for col in grid.evader_next.T:
        ok = col >= 0
        cover[ok] &= vis[col[ok]]
    return reach, cover


def map_tables(grids: Sequence[Grid], visibles: Sequence[np.ndarray], raster: Sequence[int],
               pursuer_stay: bool = True) -> MapTables:
    """:class:`MapTables` of ``grids`` with their ``(n, n)`` visibility tables (``vis[e, p]``: a
    pursuer at ``p`` sees an evader at ``e``) in a game with or without the pursuer's stay."""
    H, W = int(raster[0]), int(raster[1])
    blocked = np.ones((len(grids), H, W), dtype=np.float32)
    flats, tabs, base = [], {"sees": [], "reach": [], "cover": []}, [0]
    for m, (grid, vis) in enumerate(zip(grids, visibles, strict=True)):
        check_fits(grid, (H, W))
        h, w = grid.shape
        blocked[m, :h, :w] = ~grid.free
        flat = grid.cells[:, 0] * W + grid.cells[:, 1]
        vis = np.asarray(vis, dtype=bool)
        for name, cells in zip(tabs, (vis.T, *_lookahead(grid, vis, pursuer_stay)), strict=True):
            s = np.zeros((grid.n, H * W), dtype=bool)
            s[:, flat] = cells
            tabs[name].append(s)
        flats.append(flat)
        base.append(base[-1] + grid.n)
    return MapTables(torch.from_numpy(blocked), torch.from_numpy(np.concatenate(flats)),
                     *(torch.from_numpy(np.concatenate(v)) for v in tabs.values()), torch.tensor(base[:-1]),
                     (H, W), grids[0].res)


def planes(t: MapTables, m: torch.Tensor, e: torch.Tensor, p: torch.Tensor, d: torch.Tensor) -> tuple:
    """The network's inputs ``(planes, at, rel)`` for rows of map ``m`` (``(B,)``), evader cell
    ``e`` and pursuer cell ``p`` (cell numbers of their maps) and offsets ``d`` ``(B, 4)`` from the
    subcell centres in unit coordinates."""
    H, W = t.raster
    B = len(m)
    ge, gp = t.base[m] + e, t.base[m] + p
    at = torch.stack([t.flat[ge], t.flat[gp]], dim=1)
    x = torch.zeros(B, N_PLANES, H * W)
    x[:, 0] = t.blocked[m].reshape(B, -1)
    x[:, 1] = t.sees[gp].float()
    x[:, 2] = t.sees[ge].float()
    x[:, 9] = t.reach[gp].float()
    x[:, 10] = t.cover[ge].float()
    rows = torch.arange(B)
    x[rows, 3, at[:, 0]] = 1.0
    x[rows, 4, at[:, 1]] = 1.0
    dd = d.float() * t.res
    for k in range(2):
        x[rows, 5 + k, at[:, 0]] = dd[:, k]
        x[rows, 7 + k, at[:, 1]] = dd[:, 2 + k]
    rel = torch.stack([(at[:, 0] // W - at[:, 1] // W) / H, (at[:, 0] % W - at[:, 1] % W) / W], dim=1).float()
    return x.reshape(B, N_PLANES, H, W), at, rel


class BoundNet(nn.Module):
    """A :class:`MapNet` bound to one map: ``forward(obs (N, 4))`` -> logits, on the thesis input,
    so :class:`~learners.nets.NetPolicy` and the exact measurements read it as any network."""

    def __init__(self, net: MapNet, grid: Grid, visible: np.ndarray, pursuer_stay: bool = True):
        super().__init__()
        self.net, self.grid = net.eval(), grid
        self.n_actions = net.n_actions
        self.tables = map_tables([grid], [visible], net.raster, pursuer_stay)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        pts = obs.detach().double().numpy().reshape(-1, 2)
        cells = self.grid.points_to_cells(pts).reshape(-1, 2)
        if (cells < 0).any():
            raise RasterError("an observation lies outside the free space of the map")
        centres = self.grid.centres[cells].reshape(-1, 4)
        d = torch.from_numpy(pts.reshape(-1, 4) - centres)
        c = torch.from_numpy(cells)
        m = torch.zeros(len(c), dtype=torch.int64)
        out = [self.net(*planes(self.tables, m[s:s + CHUNK], c[s:s + CHUNK, 0], c[s:s + CHUNK, 1], d[s:s + CHUNK]))
               for s in range(0, len(c), CHUNK)]
        return torch.cat(out) if out else torch.zeros(0, self.n_actions)


# -- checkpoints ---------------------------------------------------------------------------------


def save_generalist(path: str | Path, net: MapNet, agent: str, game: Mapping, extra: Mapping | None = None) -> Path:
    """Write ``net`` for ``agent`` with the game's ``res``, ``rule`` and ``pursuer_stay`` atomically."""
    tensors = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    bad = non_finite_tensor(tensors)
    if bad is not None:
        raise CheckpointError(f"{path}: tensor {bad!r} holds NaN or infinite values; refused to write it")
    meta = dict(extra or {}) | {
        "format": FORMAT, "version": GENERALIST_VERSION, "kind": CHECKPOINT_KIND, "agent": agent,
        "res": int(game["res"]), "rule": str(game["rule"]), "pursuer_stay": bool(game["pursuer_stay"]),
        "raster": list(net.raster), "architecture": net.architecture(), "encoding": ENCODING[agent],
        "sha256": tensors_digest(tensors)}
    return write_bytes_atomic(Path(path), st_save(tensors, metadata={META_KEY: json.dumps(meta, sort_keys=True)}))


def load_generalist(path: str | Path, expect: Mapping | None = None) -> tuple[MapNet, dict]:
    """``(net, metadata)`` of a generalist checkpoint; every key of ``expect`` (e.g. ``rule``,
    ``pursuer_stay``, ``res``, ``agent``) must equal the metadata's. Foreign, pickled, corrupt or
    edited files and mismatches are one-line :class:`~learners.nets.CheckpointError`."""
    path = Path(path)
    blob = _read_bytes(path)
    raw = (_parse_header(path, blob).get("__metadata__") or {}).get(META_KEY)
    try:
        meta = json.loads(raw) if raw is not None else None
    except json.JSONDecodeError:
        meta = None
    if not isinstance(meta, dict) or meta.get("kind") != CHECKPOINT_KIND:
        raise CheckpointError(f"{path}: not a generalist checkpoint (train one with 'pe-game train generalist')")
    if meta.get("version") != GENERALIST_VERSION:
        raise CheckpointError(f"{path}: field 'version' = {meta.get('version')!r}, this pe-game reads "
                              f"{GENERALIST_VERSION!r}; retrain it")
    check_fields(meta, expect, str(path), CheckpointError)
    tensors = st_load(blob)
    if tensors_digest(tensors) != meta.get("sha256"):
        raise CheckpointError(f"{path}: checksum mismatch (weights corrupted or edited)")
    try:
        if meta["agent"] not in AGENTS or meta["architecture"]["n_actions"] != N_ACTIONS[meta["agent"]]:
            raise ValueError("the outputs do not fit the agent")
        net = build_mapnet(meta["architecture"])
        net.load_state_dict(tensors, strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise CheckpointError(f"{path}: weights do not fit field 'architecture' ({first})") from None
    return net.eval(), meta
