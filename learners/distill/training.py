"""The training loop: one pass over the weighted states, reweight and aggregate, measure exactly, keep the best.

Epoch ``k`` draws all its random numbers from ``numpy.random.default_rng([seed, k])`` (torch is
seeded from it too), so the same seed gives the same curve, and a run resumed after epoch ``k``
(weights, Adam states, state weights, aggregated states, curve) continues exactly as an
uninterrupted one; the wall-clock ``seconds`` column is the only thing that differs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from learners.distill.config import DistillConfig, DistillError
from learners.distill.measure import mean_figures, measure
from learners.distill.targets import (
    Targets,
    cell_game,
    draw_offsets,
    set_loss,
    shifted_games,
    targets,
)
from learners.nets import ThesisMLP, game_fields, greedy_actions, save_checkpoint
from learners.runs import (
    STATE_FILE,
    RunFolder,
    StopFlag,
    bad_state,
    load_module,
    load_optimizer,
    module_tensors,
    optimizer_state,
    state_rows,
    state_value,
)
from pe_game.atomic import write_json_atomic
from pe_game.maps import load_map
from pe_game.policies.base import AGENTS, N_ACTIONS
from pe_game.solver import Solution, solve

#: ``kind`` of the run folder and of the published checkpoints' metadata.
CHECKPOINT_KIND = "pe-game/distill"
TARGET_FIELDS = ("states", "obs", "mask", "optimal", "regret")
#: Random streams: ``default_rng([seed, stream])`` draws the training and the validation offsets.
TRAIN_STREAM, VAL_STREAM, DAGGER_STREAM = 0, 1, 3
CURVE_FIELDS = [
    "epoch", "seconds", "score", "nash_conv", "evader_gap", "pursuer_gap", "hold", "leaks",
    "val_nash_conv", "val_hold", "val_leaks", "evader_wrong", "pursuer_wrong",
    "evader_states", "pursuer_states", "evader_loss", "pursuer_loss",
]
CURVE_SERIES = {"centre NashConv": "nash_conv", "validation mean NashConv": "val_nash_conv"}
CURVE_STYLES = {"centre NashConv": {"color": "black", "marker": "."},
                "validation mean NashConv": {"color": "tab:orange", "marker": "."}}


@dataclass
class Pool:
    """One agent's training states: the fixed ``base`` states (cell game + training offset games)
    and the aggregated states, each with its growth factor (``weight``, ``extra_weight``: 1 at the
    start, times ``growth`` per epoch played wrongly, at most ``max_weight``). A state is drawn with
    probability proportional to ``(1 + regret_weight * regret / H) * factor``, times
    ``cell_weight`` for the ``cells`` first base states (the cell game's)."""

    base: Targets
    weight: np.ndarray  # (N,) float64
    extra: Targets
    extra_weight: np.ndarray
    cells: int = 0
    _regret_factor: tuple = field(default=(), repr=False)  # ((regret_weight, horizon), base factors)

    def sampling_weights(self, cfg: DistillConfig) -> np.ndarray:
        """``(N,)`` float64 sampling weights of the base states, then the aggregated ones. The base
        states' regret factors are computed once: the arrays have tens of millions of states, and
        each fresh one costs a page fault per 4 kB."""
        key = (cfg.regret_weight, cfg.horizon)
        if not self._regret_factor or self._regret_factor[0] != key:
            self._regret_factor = (key, _regret_factor(self.base.regret, cfg))
        nb = len(self.weight)
        weight = np.empty(nb + len(self.extra_weight))
        np.multiply(self._regret_factor[1], self.weight, out=weight[:nb])
        weight[nb:] = _regret_factor(self.extra.regret, cfg) * self.extra_weight
        weight[: self.cells] *= cfg.cell_weight
        return weight

    def rows(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(obs, mask, optimal)`` of the states ``idx`` (int64, in :meth:`sampling_weights`'
        order), gathered from the base and the aggregated arrays without joining them."""
        n = len(self.base.obs)
        in_base = idx < n
        whole = bool(in_base.all())
        out = []
        for f in ("obs", "mask", "optimal"):
            base = torch.from_numpy(getattr(self.base, f))
            if whole:
                out.append(base[idx])
                continue
            rows = base.new_empty((len(idx),) + base.shape[1:])
            rows[in_base] = base[idx[in_base]]
            rows[~in_base] = torch.from_numpy(getattr(self.extra, f))[idx[~in_base] - n]
            out.append(rows)
        return out[0], out[1], out[2]

    def add(self, t: Targets, w: float) -> None:
        self.extra = merge([self.extra, t])
        self.extra_weight = np.concatenate([self.extra_weight, np.full(len(t.obs), w)])


def _regret_factor(regret: np.ndarray, cfg: DistillConfig) -> np.ndarray:
    """``1 + regret_weight * regret / H`` float64, the factor of each state's sampling weight."""
    return 1.0 + cfg.regret_weight * regret.astype(np.float64) / cfg.horizon


def merge(parts: list[Targets]) -> Targets:
    """One :class:`Targets` of several games' states."""
    return Targets(*(np.concatenate([getattr(p, f) for p in parts]) for f in TARGET_FIELDS))


def wrong(net: nn.Module, t: Targets, bfloat16: bool = False) -> np.ndarray:
    """``(N,)`` bool: the greedy action of ``net`` is not optimal (``bfloat16``: read with
    :meth:`~learners.nets.ThesisMLP.forward_bfloat16`, :func:`~learners.nets.greedy_actions`)."""
    if not len(t.obs):
        return np.zeros(0, dtype=bool)
    g = greedy_actions(net, t.obs, t.mask, bfloat16=bfloat16)
    return ~t.optimal[np.arange(len(g)), g]


@dataclass
class _Run:
    """A run in progress: its game, data, networks, optimisers, folder and the state it saves."""

    cfg: DistillConfig
    sol: Solution
    pools: dict[str, Pool]
    val: list
    nets: dict[str, nn.Module]
    opts: dict[str, torch.optim.Optimizer]
    folder: RunFolder | None
    curve: list[dict] = field(default_factory=list)
    best: dict = field(default_factory=dict)
    seconds: float = 0.0

    def save(self) -> None:
        """The curve, then the training state (the best players are written when they improve)."""
        if self.folder is None:
            return
        title = f"distillation, {self.sol.grid.map.name} res {self.cfg.res} (H = {self.cfg.horizon})"
        self.folder.write_curve(self.curve, CURVE_FIELDS, title, CURVE_SERIES, "seconds",
                                "exact NashConv (time steps)", CURVE_STYLES)
        tensors, groups = {}, {}
        for a in AGENTS:
            tensors.update(module_tensors(f"net/{a}", self.nets[a]))
            t, groups[a] = optimizer_state(f"opt/{a}", self.opts[a])
            tensors.update(t)
            p = self.pools[a]
            tensors[f"weight/{a}"] = torch.from_numpy(p.weight)
            tensors[f"extra_weight/{a}"] = torch.from_numpy(p.extra_weight)
            for f in TARGET_FIELDS:
                tensors[f"extra/{a}/{f}"] = torch.from_numpy(np.ascontiguousarray(getattr(p.extra, f)))
        self.folder.save_state(tensors, {"epoch": self.curve[-1]["epoch"], "seconds": self.seconds,
                                         "curve": self.curve, "best": self.best, "optimizers": groups})

    def restore(self) -> None:
        """Load the saved training state; a state that does not fit this run is one
        :class:`~learners.runs.RunDirError`."""
        tensors, state = self.folder.load_state()
        src = self.folder.file(STATE_FILE)
        k = state_value(src, state, "epoch", int, 0)
        self.curve = state_rows(src, state, "curve", CURVE_FIELDS, k + 1)
        self.best = state_value(src, state, "best", dict)
        state_value(src, self.best, "epoch", int, 0, k, within="best.")
        state_value(src, self.best, "score", float, 0, within="best.")
        groups = state_value(src, state, "optimizers", dict)
        for a in AGENTS:
            load_module(self.nets[a], f"net/{a}", tensors, src)
            load_optimizer(self.opts[a], f"opt/{a}", tensors, state_value(src, groups, a, dict, within="optimizers."), src)
            self.pools[a] = _restored_pool(self.pools[a], a, tensors, src)
        self.seconds = state_value(src, state, "seconds", float, 0)


def _restored_pool(pool: Pool, agent: str, tensors: dict, src) -> Pool:
    names = [f"weight/{agent}", f"extra_weight/{agent}"] + [f"extra/{agent}/{f}" for f in TARGET_FIELDS]
    for name in names:
        if name not in tensors:
            raise bad_state(src, f"tensor {name} is missing")
    w, ew = tensors[names[0]].numpy().astype(np.float64), tensors[names[1]].numpy().astype(np.float64)
    extra = Targets(*(tensors[n].numpy().copy() for n in names[2:]))
    A = N_ACTIONS[agent]
    if w.shape != pool.weight.shape or not np.isfinite(w).all() or (w <= 0).any():
        raise bad_state(src, f"tensor {names[0]} does not fit the run's {len(pool.weight)} states")
    n = len(ew)
    shapes = [(n, 2), (n, 4), (n, A), (n, A), (n,)]
    if any(getattr(extra, f).shape != s for f, s in zip(TARGET_FIELDS, shapes, strict=True)):
        raise bad_state(src, f"the aggregated {agent} states do not fit together")
    return Pool(pool.base, w, extra, ew, pool.cells)


def _networks(cfg: DistillConfig, sol: Solution, folder: Path | None = None) -> dict[str, nn.Module]:
    """Fresh ThesisMLPs (seeded), or with ``cfg.init`` the generalist networks of that folder
    (``folder``: of that one instead) bound to the map; a checkpoint of another game or a map
    larger than its raster is one line."""
    torch.manual_seed(cfg.seed)
    if cfg.init is None and folder is None:
        extent = (float(sol.grid.map.height), float(sol.grid.map.width))
        return {a: ThesisMLP(N_ACTIONS[a], cfg.hidden, 4, inputs=cfg.inputs, extent=extent, res=cfg.res).eval() for a in AGENTS}
    from learners.generalist.model import BoundNet, RasterError, check_fits, load_generalist

    root = Path(cfg.init if folder is None else folder)
    nets = {}
    for a in AGENTS:
        expect = {"res": sol.grid.res, "rule": sol.rule, "pursuer_stay": bool(sol.pursuer_stay), "agent": a}
        try:
            net, _ = load_generalist(root / f"{a}.safetensors", expect)
            check_fits(sol.grid, net.raster, f"init {str(root)!r}")
        except (ValueError, RasterError) as exc:
            raise DistillError(f"init {str(root)!r}: {exc}") from None
        nets[a] = BoundNet(net, sol.grid, sol.visible, sol.pursuer_stay).eval()
    return nets


def _open(cfg: DistillConfig, out, resume: bool, overwrite: bool, progress: bool) -> _Run:
    """Solve the game, build the data and the networks, claim the folder; resume or measure epoch 0."""
    sol = solve(load_map(cfg.map), cfg.res, rule=cfg.rule, pursuer_stay=cfg.pursuer_stay, progress=progress)
    train = [cell_game(sol)] + shifted_games(sol, draw_offsets(cfg.res, cfg.offset_games, np.random.default_rng([cfg.seed, TRAIN_STREAM]), cfg.offset_sd))
    val = shifted_games(sol, draw_offsets(cfg.res, cfg.val_games, np.random.default_rng([cfg.seed, VAL_STREAM]), cfg.offset_sd))
    pools = {}
    for a in AGENTS:
        parts = [targets(g, a, cfg.horizon) for g in train]
        base = merge(parts)
        empty = Targets(np.zeros((0, 2), np.int64), np.zeros((0, 4), np.float32), np.zeros((0, N_ACTIONS[a]), bool),
                        np.zeros((0, N_ACTIONS[a]), bool), np.zeros(0, np.float32))
        pools[a] = Pool(base, np.ones(len(base.obs)), empty, np.zeros(0), len(parts[0].obs))
    nets = _networks(cfg, sol)
    opts = {a: torch.optim.Adam(nets[a].parameters(), lr=cfg.lr) for a in AGENTS}
    folder = None if out is None else RunFolder(Path(out), CHECKPOINT_KIND)
    run = _Run(cfg, sol, pools, val, nets, opts, folder)
    if folder is not None and folder.claim({"settings": cfg.identity()}, resume=resume, overwrite=overwrite):
        run.restore()
        return run
    t0 = time.perf_counter()
    counts = {}
    for a in AGENTS:
        base = pools[a].base
        sub = base.subset(screened(0, cfg.screen_every))
        counts[a] = int(wrong(nets[a], sub, cfg.bfloat16).sum())
    row = _measure_row(run, 0, {a: 0.0 for a in AGENTS}, counts)
    run.seconds = time.perf_counter() - t0
    row["seconds"] = round(run.seconds, 3)
    run.curve = [row]
    _keep_best(run, row)
    run.save()
    return run


def _pass(net: nn.Module, opt: torch.optim.Optimizer, pool: Pool, cfg: DistillConfig, rng: np.random.Generator) -> float:
    """``cfg.steps`` Adam steps on minibatches drawn from ``pool`` with probability proportional
    to the states' weights; the mean loss."""
    p = pool.sampling_weights(cfg)
    if not len(p):
        return 0.0
    p /= p.sum()
    draws = torch.from_numpy(rng.choice(len(p), size=(cfg.steps, cfg.minibatch), p=p))
    ones = torch.ones(cfg.minibatch)
    losses = []
    net.train()
    for b in draws:
        obs, mask, optimal = pool.rows(b)
        logits = net.forward_bfloat16(obs) if cfg.bfloat16 else net(obs)
        loss = set_loss(logits, mask, optimal, ones)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    net.eval()
    return float(np.mean(losses))


def screened(k: int, every: int) -> slice:
    """The base states epoch ``k`` screens: those of index ``i = k (mod every)`` (``every = 1``:
    all), so each is screened once in ``every`` epochs; a slice, so the arrays it selects are views."""
    return slice(k % every, None, every)


def _aggregate(run: _Run, k: int) -> dict[str, int]:
    """Reweight the wrongly played states (the base states :func:`screened` this epoch, all
    aggregated ones) by ``growth``; add the wrongly played states of ``dagger_games`` fresh
    shifted-lattice games with weight ``growth ** k``. Returns each agent's count of wrongly played
    states among those screened, the added ones included."""
    cfg = run.cfg
    fresh = shifted_games(run.sol, draw_offsets(cfg.res, cfg.dagger_games, np.random.default_rng([cfg.seed, DAGGER_STREAM, k]), cfg.offset_sd))
    counts = {}
    for a in AGENTS:
        pool, net = run.pools[a], run.nets[a]
        cap = cfg.max_weight
        sel = screened(k, cfg.screen_every)
        bad = sel.start + sel.step * np.flatnonzero(wrong(net, pool.base.subset(sel), cfg.bfloat16))
        pool.weight[bad] = np.minimum(pool.weight[bad] * cfg.growth, cap)
        bad_extra = wrong(net, pool.extra, cfg.bfloat16)
        pool.extra_weight = np.where(bad_extra, np.minimum(pool.extra_weight * cfg.growth, cap), pool.extra_weight)
        counts[a] = int(len(bad) + bad_extra.sum())
        for g in fresh:
            t = targets(g, a, cfg.horizon)
            bad = wrong(net, t, cfg.bfloat16)
            if bad.any():
                pool.add(t.subset(bad), min(float(cfg.growth) ** k, cap))
                counts[a] += int(bad.sum())
    return counts


def _measure_row(run: _Run, k: int, losses: dict, wrong_counts: dict[str, int]) -> dict:
    centre = measure(cell_game(run.sol), run.nets, run.cfg.horizon)
    val = mean_figures(run.val, run.nets, run.cfg.horizon)
    row = dict.fromkeys(CURVE_FIELDS)
    row.update(epoch=k, seconds=round(run.seconds, 3), **centre, val_nash_conv=val["nash_conv"], val_hold=val["hold"],
               val_leaks=val["leaks"], score=centre["nash_conv"] + val["nash_conv"])
    for a in AGENTS:
        pool = run.pools[a]
        row[f"{a}_wrong"] = wrong_counts[a]
        row[f"{a}_states"] = len(pool.base.obs) + len(pool.extra.obs)
        row[f"{a}_loss"] = losses[a]
    return row


def _keep_best(run: _Run, row: dict) -> None:
    """Publish ``best/`` when ``row``'s selection score (centre NashConv + validation mean) is the lowest so far."""
    if run.best and row["score"] >= run.best["score"] - 1e-12:
        return
    run.best = {"epoch": row["epoch"], "score": row["score"], "nash_conv": row["nash_conv"], "val_nash_conv": row["val_nash_conv"]}
    if run.folder is None:
        run.best_nets = {a: {k: v.clone() for k, v in run.nets[a].state_dict().items()} for a in AGENTS}
        return
    for a in AGENTS:
        path = run.folder.path / "best" / f"{a}.safetensors"
        if run.cfg.init is None:
            save_checkpoint(path, run.nets[a], player_metadata(run, a))
            continue
        from learners.generalist.model import save_generalist

        sol = run.sol
        meta = {k: v for k, v in player_metadata(run, a).items() if k in ("epoch", "nash_conv", "val_nash_conv", "horizon", "settings")}
        save_generalist(path, run.nets[a].net, a, {"res": sol.grid.res, "rule": sol.rule, "pursuer_stay": sol.pursuer_stay},
                        meta | {"fine_tuned_on": sol.grid.map.name, "map_digest": sol.grid.map.digest()})


def player_metadata(run: _Run, agent: str) -> dict:
    """The metadata of a published player file (the game's fields, the epoch and its figures)."""
    sol = run.sol
    return {"kind": CHECKPOINT_KIND, "map": sol.grid.map.name,
            **game_fields(sol.grid.map, sol.grid.res, sol.rule, sol.pursuer_stay, agent),
            "epoch": run.best["epoch"], "nash_conv": run.best["nash_conv"], "val_nash_conv": run.best["val_nash_conv"],
            "horizon": run.cfg.horizon, "settings": run.cfg.identity(),
            "acting": "argmax of the logits over the legal moves (lowest index on ties)"}


@dataclass
class DistillResult:
    """What :func:`train` returns: the curve (:data:`CURVE_FIELDS` per epoch), the best epoch's
    figures, the networks of the best epoch, the solved game, the run folder."""

    curve: list[dict]
    best: dict
    nets: dict[str, nn.Module]
    solution: Solution
    seconds: float
    out_dir: Path | None
    interrupted: bool = False
    summary: dict = field(default_factory=dict)


def train(cfg: DistillConfig, out: str | Path | None = None, *, resume: bool = False, overwrite: bool = False,
          progress: bool = False) -> DistillResult:
    """Run (or resume) a distillation (:mod:`learners.distill`); ``out`` None trains in memory.

    A first Ctrl-C stops after the current epoch, which is saved, with ``interrupted=True``. A
    run folder that cannot be used raises :class:`~learners.runs.RunDirError`.
    """
    from tqdm.auto import tqdm

    cfg = cfg.validate()
    if resume and out is None:
        raise DistillError("resume needs a run folder (out)")
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        run = _open(cfg, out, resume, overwrite, progress)
        start, interrupted = run.curve[-1]["epoch"], False
        with StopFlag("epoch") as flag, tqdm(total=cfg.epochs, initial=min(start, cfg.epochs), desc="distill",
                                             unit="epoch", disable=not progress) as bar:
            for k in range(start + 1, cfg.epochs + 1):
                if run.best["score"] <= 1e-12:
                    break
                t0 = time.perf_counter()
                rng = np.random.default_rng([cfg.seed, k])
                torch.manual_seed(int(rng.integers(2**31)))
                for a in AGENTS:
                    for group in run.opts[a].param_groups:
                        group["lr"] = cfg.learning_rate(k)
                losses = {a: _pass(run.nets[a], run.opts[a], run.pools[a], cfg, rng) for a in AGENTS}
                counts = _aggregate(run, k)
                row = _measure_row(run, k, losses, counts)
                run.seconds += time.perf_counter() - t0
                row["seconds"] = round(run.seconds, 3)
                run.curve.append(row)
                _keep_best(run, row)
                run.save()
                bar.update(1)
                bar.set_postfix(nash_conv=f"{row['nash_conv']:.3f}", val=f"{row['val_nash_conv']:.3f}", refresh=False)
                if flag.stop and k < cfg.epochs:
                    interrupted = True
                    break
        return _result(run, interrupted)
    finally:
        torch.set_num_threads(threads)


def _result(run: _Run, interrupted: bool) -> DistillResult:
    if run.folder is None:
        nets = _networks(run.cfg, run.sol)
        for a in AGENTS:
            nets[a].load_state_dict(run.best_nets[a])
    elif run.cfg.init is not None:
        nets = _networks(run.cfg, run.sol, run.folder.path / "best")
    else:
        from learners.nets import load_checkpoint

        nets = {a: load_checkpoint(run.folder.path / "best" / f"{a}.safetensors")[0] for a in AGENTS}
    out_dir = None if run.folder is None else run.folder.path
    res = DistillResult(run.curve, run.best, nets, run.sol, run.seconds, out_dir, interrupted)
    res.summary = {"map": run.sol.grid.map.name, "res": run.cfg.res, "rule": run.cfg.rule, "horizon": run.cfg.horizon,
                   "epochs": run.curve[-1]["epoch"], "seconds": round(run.seconds, 2), "interrupted": interrupted,
                   "best": dict(run.best), "best_row": run.curve[run.best["epoch"]],
                   "out": None if out_dir is None else str(out_dir)}
    if run.folder is not None:
        write_json_atomic(run.folder.path / "summary.json", res.summary)
    return res
