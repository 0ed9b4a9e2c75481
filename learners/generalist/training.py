"""The training loop: the distillation loss over many maps, exact NashConv on validation maps, keep the best.

Epoch ``k`` draws all its random numbers from ``numpy.random.default_rng([seed, k])`` (torch is
seeded from it too), so the same seed, data and settings give the same curve and the same
checkpoints. A run is not resumable: it is a few minutes long, and a second run on the same
folder needs ``overwrite``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from learners.distill.measure import measure
from learners.distill.targets import cell_game, set_loss
from learners.generalist.config import GeneralistConfig, GeneralistError
from learners.generalist.model import (
    BoundNet,
    MapNet,
    MapTables,
    check_fits,
    map_tables,
    planes,
    save_generalist,
)
from learners.multimap import MULTIMAP_VERSION, MultimapError, collect_maps, read_shard
from learners.runs import RunFolder, StopFlag
from pe_game.grid import Grid
from pe_game.maps import parse_map
from pe_game.policies.base import AGENTS, N_ACTIONS
from pe_game.solver import Solution, solve
from pe_game.visibility import visibility_table

RUN_KIND = "pe-game/generalist-run"
CURVE_FIELDS = ["epoch", "seconds", "val_nash_conv", "val_nash_conv_max", "val_hold", "evader_loss", "pursuer_loss"]


@dataclass
class Rows:
    """One agent's non-trivial training rows (every legal action optimal, or none: left out):
    map ``m``, cells ``e``, ``p`` (int64), offsets ``d`` ``(N, 4)`` unit coordinates, ``legal``
    and ``optimal`` ``(N, A)`` bool."""

    m: torch.Tensor
    e: torch.Tensor
    p: torch.Tensor
    d: torch.Tensor
    legal: torch.Tensor
    optimal: torch.Tensor


@dataclass
class TrainData:
    """The training maps (grids, their tables) and each agent's rows; ``game`` = res, rule, pursuer_stay."""

    grids: list[Grid]
    digests: list[str]
    tables: MapTables
    rows: dict[str, Rows]
    game: dict


def _unbits(bits: np.ndarray, n: int) -> np.ndarray:
    return ((bits[:, None].astype(np.int64) >> np.arange(n)) & 1).astype(bool)


def _shard_rows(arrays: dict, agent: str, n_maps: int) -> dict[str, np.ndarray]:
    A = N_ACTIONS[agent]
    segs = arrays[f"{agent}_segments"]
    first = int(segs[0, 0]) if len(segs) else 0
    take = np.zeros(len(arrays[f"{agent}_E"]), dtype=bool)
    m = np.zeros(len(take), dtype=np.int64)
    d = np.zeros((len(take), 4), dtype=np.float32)
    for mi, g, lo, hi in segs.tolist():
        if mi < n_maps:
            take[lo:hi], m[lo:hi], d[lo:hi] = True, mi, arrays["offsets"][mi - first, g]
    legal, optimal = _unbits(arrays[f"{agent}_legal"], A), _unbits(arrays[f"{agent}_optimal"], A)
    take &= (optimal != legal).any(axis=1) & optimal.any(axis=1)
    s = arrays[f"{agent}_states"]
    return {"m": m[take], "e": s[take, 0].astype(np.int64), "p": s[take, 1].astype(np.int64), "d": d[take],
            "legal": legal[take], "optimal": optimal[take]}


def load_data(cfg: GeneralistConfig) -> TrainData:
    """The first ``train_maps`` maps of the data set in ``cfg.data`` (every shard's digest checked)."""
    folder = Path(cfg.data)
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
    except (OSError, ValueError) as exc:
        raise GeneralistError(f"data {cfg.data!r}: not a multimap data set ({exc}); build one with "
                              "'pe-game dataset multimap'") from None
    if manifest.get("version") != MULTIMAP_VERSION:
        raise GeneralistError(f"data {cfg.data!r}: field 'version' = {manifest.get('version')!r}, this pe-game reads "
                              f"{MULTIMAP_VERSION!r}; rebuild it with 'pe-game dataset multimap --overwrite'")
    if not manifest.get("complete"):
        raise GeneralistError(f"data {cfg.data!r}: the data set is incomplete; run 'pe-game dataset multimap' again")
    n = len(manifest["maps"]) if cfg.train_maps == 0 else min(cfg.train_maps, len(manifest["maps"]))
    settings = manifest["settings"]
    grids = [Grid(parse_map(m["geometry"]), settings["res"]) for m in manifest["maps"][:n]]
    for k, g in enumerate(grids):
        check_fits(g, cfg.raster, f"data {cfg.data!r}, map {k}")
    parts = {a: [] for a in AGENTS}
    for name in manifest["shard_names"]:
        entry = manifest["shards"][name]
        if entry["maps"][0] >= n:
            break
        try:
            arrays = read_shard(folder / entry["file"], entry["sha256"])
        except MultimapError as exc:
            raise GeneralistError(str(exc)) from None
        for a in AGENTS:
            parts[a].append(_shard_rows(arrays, a, n))
    rows = {a: Rows(*(torch.from_numpy(np.concatenate([p[k] for p in parts[a]]))
                      for k in ("m", "e", "p", "d", "legal", "optimal"))) for a in AGENTS}
    vis = [visibility_table(g, settings["rule"]).visible for g in grids]
    game = {k: settings[k] for k in ("res", "rule", "pursuer_stay")}
    tables = map_tables(grids, vis, cfg.raster, game["pursuer_stay"])
    return TrainData(grids, [m["digest"] for m in manifest["maps"][:n]], tables, rows, game)


def solved_maps(spec: str, game: dict, raster, what: str, exclude: list[str] = ()) -> list[Solution]:
    """The maps of ``spec`` (a folder or comma-separated specs), solved; a map of the training
    data (digest in ``exclude``) or one larger than the raster is a one-line error."""
    specs = [s.strip() for s in str(spec).split(",") if s.strip()]
    if not specs:
        return []
    try:
        maps = collect_maps(specs)
    except ValueError as exc:
        raise GeneralistError(f"{what}: {exc}") from None
    out = []
    for gm in maps:
        if gm.digest() in set(exclude):
            raise GeneralistError(f"{what}: map {gm.name!r} is one of the training maps")
        sol = solve(gm, game["res"], rule=game["rule"], pursuer_stay=game["pursuer_stay"])
        check_fits(sol.grid, raster, what)
        out.append(sol)
    return out


def bound(nets: dict[str, MapNet], sol: Solution) -> dict[str, BoundNet]:
    """Both networks bound to the map of ``sol``."""
    return {a: BoundNet(nets[a], sol.grid, sol.visible, sol.pursuer_stay) for a in AGENTS}


def _pass(net: MapNet, opt, rows: Rows, tables: MapTables, cfg: GeneralistConfig, rng) -> float:
    """``cfg.steps`` Adam steps on uniform minibatches of ``rows``; the mean loss."""
    draws = torch.from_numpy(rng.integers(0, len(rows.m), size=(cfg.steps, cfg.minibatch)))
    ones = torch.ones(cfg.minibatch)
    losses = []
    net.train()
    for b in draws:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bfloat16):
            logits = net(*planes(tables, rows.m[b], rows.e[b], rows.p[b], rows.d[b]))
        loss = set_loss(logits.float(), rows.legal[b], rows.optimal[b], ones)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    net.eval()
    return float(np.mean(losses))


def validate(nets: dict[str, MapNet], val: list[Solution], horizon: int) -> dict:
    """Mean and max exact NashConv at the cell centres over ``val``, and the mean held share."""
    rows = [measure(cell_game(sol), bound(nets, sol), horizon) for sol in val]
    nc = [r["nash_conv"] for r in rows]
    return {"val_nash_conv": float(np.mean(nc)), "val_nash_conv_max": float(np.max(nc)),
            "val_hold": float(np.mean([r["hold"] for r in rows]))}


@dataclass
class GeneralistResult:
    """What :func:`train` returns: the curve, the best epoch's row, the best networks, the data's game."""

    curve: list[dict]
    best: dict
    nets: dict[str, MapNet]
    data: TrainData
    val: list[Solution]
    seconds: float
    out_dir: Path | None
    interrupted: bool = False
    summary: dict = field(default_factory=dict)


def _networks(cfg: GeneralistConfig) -> dict[str, MapNet]:
    torch.manual_seed(cfg.seed)
    return {a: MapNet(N_ACTIONS[a], cfg.raster, cfg.channels, cfg.hidden).eval() for a in AGENTS}


def _publish(folder: RunFolder | None, nets, data: TrainData, row: dict, cfg: GeneralistConfig) -> None:
    if folder is None:
        return
    for a in AGENTS:
        save_generalist(folder.path / "best" / f"{a}.safetensors", nets[a], a, data.game,
                        {"epoch": row["epoch"], "val_nash_conv": row["val_nash_conv"], "train_maps": len(data.grids),
                         "settings": cfg.identity(),
                         "acting": "argmax of the logits over the legal moves (lowest index on ties)"})


def train(cfg: GeneralistConfig, out: str | Path | None = None, *, overwrite: bool = False,
          progress: bool = False) -> GeneralistResult:
    """Train both players' networks (:mod:`learners.generalist`); ``out`` None trains in memory."""
    from tqdm.auto import tqdm

    cfg = cfg.validate()
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        data = load_data(cfg)
        val = solved_maps(cfg.val, data.game, cfg.raster, "val", data.digests)
        folder = None if out is None else RunFolder(Path(out), RUN_KIND)
        if folder is not None:
            folder.claim({"settings": cfg.identity()}, resume=False, overwrite=overwrite)
        nets = _networks(cfg)
        opts = {a: torch.optim.Adam(nets[a].parameters(), lr=cfg.lr) for a in AGENTS}
        curve = [{"epoch": 0, "seconds": 0.0, **validate(nets, val, cfg.horizon), "evader_loss": 0.0, "pursuer_loss": 0.0}]
        best, best_state, seconds, interrupted = dict(curve[0]), _state(nets), 0.0, False
        _publish(folder, nets, data, best, cfg)
        with StopFlag("epoch") as flag, tqdm(total=cfg.epochs, desc="generalist", unit="epoch", disable=not progress) as bar:
            for k in range(1, cfg.epochs + 1):
                t0 = time.perf_counter()
                rng = np.random.default_rng([cfg.seed, k])
                torch.manual_seed(int(rng.integers(2**31)))
                losses = {}
                for a in AGENTS:
                    for group in opts[a].param_groups:
                        group["lr"] = cfg.learning_rate(k)
                    losses[a] = _pass(nets[a], opts[a], data.rows[a], data.tables, cfg, rng)
                row = {"epoch": k, **validate(nets, val, cfg.horizon), "evader_loss": losses["evader"],
                       "pursuer_loss": losses["pursuer"]}
                seconds += time.perf_counter() - t0
                row["seconds"] = round(seconds, 3)
                curve.append(row)
                if row["val_nash_conv"] < best["val_nash_conv"] - 1e-12:
                    best, best_state = dict(row), _state(nets)
                    _publish(folder, nets, data, best, cfg)
                if folder is not None:
                    folder.write_curve(curve, CURVE_FIELDS, f"generalist, {len(data.grids)} training maps (H = {cfg.horizon})",
                                       {"validation mean NashConv": "val_nash_conv"}, "seconds", "exact NashConv (time steps)")
                bar.update(1)
                bar.set_postfix(val=f"{row['val_nash_conv']:.3f}", refresh=False)
                if flag.stop and k < cfg.epochs:
                    interrupted = True
                    break
        for a in AGENTS:
            nets[a].load_state_dict(best_state[a])
        return GeneralistResult(curve, best, nets, data, val, seconds, None if folder is None else folder.path, interrupted)
    finally:
        torch.set_num_threads(threads)


def _state(nets: dict[str, nn.Module]) -> dict:
    return {a: {k: v.clone() for k, v in nets[a].state_dict().items()} for a in AGENTS}
