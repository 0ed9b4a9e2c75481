"""The training loop: measure, play, update, measure again; the curve and the run's summary.

Iteration ``k`` draws all its random numbers from ``numpy.random.default_rng([seed, k])`` (torch
is seeded from it too), so the same seed gives the same curve, and a run resumed after
iteration ``k`` (weights, Adam states, curve) continues exactly as an uninterrupted one; the
wall-clock ``seconds`` column is the only thing that differs.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from learners.nets import tensors_digest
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
from learners.selfplay.config import SelfPlayConfig, SelfPlayError
from learners.selfplay.episodes import collect, make_env
from learners.selfplay.folder import CHECKPOINT_KIND, initial_networks, publish
from learners.selfplay.oracle import Tables, measure, unmasked_exploitability
from learners.selfplay.update import AnchorStates, update
from pe_game.analysis.exploit import Exploitability
from pe_game.atomic import write_json_atomic
from pe_game.game import Game
from pe_game.maps import load_map
from pe_game.policies.base import AGENTS, N_ACTIONS
from pe_game.solver import Solution, solve

CURVE_FIELDS = [
    "iteration", "seconds",
    "evader_mean_gap", "pursuer_mean_gap", "nash_conv",
    "evader_exploitable_share", "pursuer_exploitable_share",
    "evader_max_gap", "pursuer_max_gap",
    "evader_loss", "pursuer_loss",
    "evader_improving_share", "pursuer_improving_share",
    "evader_changed_states", "pursuer_changed_states",
]


@dataclass
class SelfPlayResult:
    """What :func:`train` returns: the curve (one dict per iteration, :data:`CURVE_FIELDS`), the
    best iteration per player, the networks, the run folder, and ``baseline``: the initial
    networks' mean gaps when they act by the argmax over all actions (the ``smp`` kind's default;
    iteration 0 of the curve takes the argmax over the legal actions, as self-play acts)."""

    curve: list[dict]
    nets: dict[str, nn.Module]
    best: dict[str, dict]
    seconds: float
    out_dir: Path | None
    interrupted: bool = False
    baseline: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)


def curve_row(k: int, seconds: float, res: Exploitability, extra: dict | None = None) -> dict:
    """One curve point from an exploitability result (gaps in time steps, shares in [0, 1])."""
    s = res.summary(worst=0)
    row = dict.fromkeys(CURVE_FIELDS)
    row.update(iteration=k, seconds=round(seconds, 3), nash_conv=s["nash_conv"])
    for agent in AGENTS:
        for key in ("mean_gap", "exploitable_share", "max_gap"):
            row[f"{agent}_{key}"] = s[agent][key]
    row.update(extra or {})
    return row


@dataclass
class _Run:
    """A run in progress: its game, networks, optimisers, folder and the state it saves."""

    cfg: SelfPlayConfig
    sol: Solution
    nets: dict[str, nn.Module]
    opts: dict[str, torch.optim.Optimizer]
    init: dict
    folder: RunFolder | None
    tables: Tables | None = None
    curve: list[dict] = field(default_factory=list)
    best: dict = field(default_factory=dict)
    baseline: dict = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def title(self) -> str:
        return f"min-max self-play, {self.sol.grid.map.name} res {self.cfg.res} (H = {self.cfg.horizon})"

    def save(self) -> None:
        """The player files (``final/`` always, ``best/`` for each player whose least exploitable
        iteration is this one), the curve, then the training state: a run resumed after a crash
        in between repeats this iteration and writes them all again."""
        if self.folder is None:
            return
        row = self.curve[-1]
        k = row["iteration"]
        publish(self.folder.path / "final", self.cfg, self.sol, self.nets, k, row, self.init)
        best = tuple(a for a in AGENTS if self.best[a]["iteration"] == k)
        if best:
            publish(self.folder.path / "best", self.cfg, self.sol, self.nets, k, row, self.init, best)
        self.folder.write_curve(self.curve, CURVE_FIELDS, self.title, CURVE_SERIES, "seconds",
                                "mean gap (time steps)", CURVE_STYLES)
        tensors, groups = {}, {}
        for a in AGENTS:
            tensors.update(module_tensors(f"net/{a}", self.nets[a]))
            t, groups[a] = optimizer_state(f"opt/{a}", self.opts[a])
            tensors.update(t)
        self.folder.save_state(tensors, {"iteration": k, "seconds": self.seconds, "curve": self.curve,
                                         "best": self.best, "baseline": self.baseline, "optimizers": groups})

    def restore(self) -> None:
        """Load the saved training state into the networks and optimisers; a state whose fields,
        tensors or counters do not fit this run is one :class:`~learners.runs.RunDirError`."""
        tensors, state = self.folder.load_state()
        src = self.folder.file(STATE_FILE)
        k = state_value(src, state, "iteration", int, 0)
        curve = state_rows(src, state, "curve", CURVE_FIELDS, k + 1)
        if [r["iteration"] for r in curve] != list(range(k + 1)):
            raise bad_state(src, f"field 'curve' does not hold iterations 0 to {k}")
        best = state_value(src, state, "best", dict)
        for a in AGENTS:
            state_value(src, best, a, dict, within="best.")
            state_value(src, best[a], "iteration", int, 0, k, within=f"best.{a}.")
            state_value(src, best[a], "mean_gap", float, within=f"best.{a}.")
        groups = state_value(src, state, "optimizers", dict)
        for a in AGENTS:
            load_module(self.nets[a], f"net/{a}", tensors, src)
            load_optimizer(self.opts[a], f"opt/{a}", tensors, state_value(src, groups, a, dict, within="optimizers."), src)
        self.curve, self.best, self.baseline = curve, best, state_value(src, state, "baseline", dict)
        self.seconds = state_value(src, state, "seconds", float, 0)


#: The curve plot: both players' exploitability (mean gap) and their sum against training time.
CURVE_SERIES = {"evader": "evader_mean_gap", "pursuer": "pursuer_mean_gap", "NashConv": "nash_conv"}
CURVE_STYLES = {"evader": {"color": "tab:red", "marker": "."}, "pursuer": {"color": "tab:blue", "marker": "."},
                "NashConv": {"color": "black", "lw": 0.8, "ls": "--"}}


def _networks(cfg: SelfPlayConfig, init: dict[str, nn.Module] | None) -> tuple[dict, dict]:
    """The networks to train (copies) and where they came from (path, digest)."""
    if init is None:
        loaded = initial_networks(cfg)
        nets = {a: copy.deepcopy(loaded[a][0]) for a in AGENTS}
        return nets, {a: {"path": loaded[a][1], "sha256": loaded[a][2].get("sha256")} for a in AGENTS}
    nets = {}
    for a in AGENTS:
        if a not in init:
            raise SelfPlayError(f"init lacks the {a} network")
        if getattr(init[a], "n_actions", N_ACTIONS[a]) != N_ACTIONS[a]:
            raise SelfPlayError(f"init {a} network has {init[a].n_actions} outputs, the {a} has {N_ACTIONS[a]} actions")
        nets[a] = copy.deepcopy(init[a]).eval()
    return nets, {a: {"path": "<in memory>", "sha256": tensors_digest(nets[a].state_dict())} for a in AGENTS}


def _open(cfg: SelfPlayConfig, out, resume: bool, overwrite: bool, init, progress: bool) -> _Run:
    """Solve the game, load the networks, claim the folder; resume or measure iteration 0."""
    sol = solve(load_map(cfg.map), cfg.res, rule=cfg.rule, pursuer_stay=cfg.pursuer_stay, progress=progress)
    nets, init_info = _networks(cfg, init)
    opts = {a: torch.optim.Adam(nets[a].parameters(), lr=cfg.lr) for a in AGENTS}
    folder = None if out is None else RunFolder(Path(out), CHECKPOINT_KIND)
    run = _Run(cfg, sol, nets, opts, init_info, folder)
    if folder is not None:
        identity = {"settings": cfg.identity(), "init": init_info}
        if folder.claim(identity, resume=resume, overwrite=overwrite):
            run.restore()
            run.tables = measure(sol, nets["evader"], nets["pursuer"], cfg.horizon)
            return run
    t0 = time.perf_counter()
    run.tables = measure(sol, nets["evader"], nets["pursuer"], cfg.horizon)
    run.seconds = time.perf_counter() - t0
    run.curve = [curve_row(0, run.seconds, run.tables.result)]
    run.best = {a: {"iteration": 0, "mean_gap": run.curve[0][f"{a}_mean_gap"]} for a in AGENTS}
    raw = unmasked_exploitability(sol, nets["evader"], nets["pursuer"], cfg.horizon).summary(worst=0)
    run.baseline = {f"{a}_unmasked_mean_gap": raw[a]["mean_gap"] for a in AGENTS}
    run.save()
    return run


def check_finite(run: _Run, losses: dict[str, float], k: int) -> None:
    """:class:`SelfPlayError` (one line) when iteration ``k`` left a player's loss or weights NaN or
    infinite; nothing of the iteration is saved, so ``best/`` and the training state stay finite."""
    for a in AGENTS:
        if not (math.isfinite(losses[a]) and all(bool(torch.isfinite(p).all()) for p in run.nets[a].parameters())):
            b = run.best[a]
            raise SelfPlayError(f"iteration {k}: the {a}'s loss or weights became NaN or infinite; training stopped, "
                                f"best/ keeps its iteration {b['iteration']} (mean gap {b['mean_gap']:.4g}); lower lr")


def _iteration(run: _Run, env, anchor: AnchorStates, k: int) -> tuple[dict, dict]:
    """Iteration ``k``: play, update both players, measure; appends and returns the curve row."""
    cfg, sol = run.cfg, run.sol
    t0 = time.perf_counter()
    rng = np.random.default_rng([cfg.seed, k])
    torch.manual_seed(int(rng.integers(2**62)))
    decisions = collect(env, sol, run.tables, rng, focus=cfg.pursuer_focus)
    for opt in run.opts.values():
        for group in opt.param_groups:
            group["lr"] = cfg.learning_rate(k)
    old = run.tables
    greedy = {"evader": old.greedy_e, "pursuer": old.greedy_p}
    losses = {a: update(run.nets[a], run.opts[a], decisions[a], a, cfg, rng, greedy[a], anchor) for a in AGENTS}
    check_finite(run, losses, k)
    run.tables = new = measure(sol, run.nets["evader"], run.nets["pursuer"], cfg.horizon)
    run.seconds += time.perf_counter() - t0
    extra = {}
    for a, g_old, g_new, where in (("evader", old.greedy_e, new.greedy_e, sol.visible),
                                   ("pursuer", old.greedy_p, new.greedy_p, sol.pursuer_set)):
        extra[f"{a}_loss"] = losses[a]
        extra[f"{a}_improving_share"] = float((decisions[a].advantages(a, cfg.horizon) > 0).mean())
        extra[f"{a}_changed_states"] = int(((g_old != g_new) & where).sum())
    row = curve_row(k, run.seconds, new.result, extra)
    run.curve.append(row)
    for a in AGENTS:
        if row[f"{a}_mean_gap"] < run.best[a]["mean_gap"] - 1e-12:
            run.best[a] = {"iteration": k, "mean_gap": row[f"{a}_mean_gap"]}
    return row, losses


def train(
    cfg: SelfPlayConfig,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
    init: dict[str, nn.Module] | None = None,
) -> SelfPlayResult:
    """Run (or resume) min-max self-play (:mod:`learners.selfplay`).

    ``out`` None trains in memory (no files, no resume). ``init`` (``agent -> network``) replaces
    the initial checkpoints (the networks are copied, not modified). A first Ctrl-C stops after
    the current iteration, which is saved, with ``interrupted=True``. A run folder that cannot be
    used (another run, nothing to resume, an older layout) raises
    :class:`~learners.runs.RunDirError`.
    """
    from tqdm.auto import tqdm

    cfg = cfg.validate()
    if resume and out is None:
        raise SelfPlayError("resume needs a run folder (out)")
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        run = _open(cfg, out, resume, overwrite, init, progress)
        env = make_env(Game(run.sol.grid.map, cfg.res, cfg.rule, cfg.pursuer_stay, solution=run.sol),
                       cfg.episodes, cfg.horizon)
        anchor = AnchorStates.of(run.sol)
        start = run.curve[-1]["iteration"]
        interrupted = False
        with StopFlag("iteration") as flag, tqdm(total=cfg.iterations, initial=min(start, cfg.iterations), desc="self-play",
                                      unit="it", disable=not progress) as bar:
            for k in range(start + 1, cfg.iterations + 1):
                row, losses = _iteration(run, env, anchor, k)
                run.save()
                bar.update(1)
                bar.set_postfix(gap_e=f"{row['evader_mean_gap']:.3f}", gap_p=f"{row['pursuer_mean_gap']:.3f}",
                                loss_e=f"{losses['evader']:.2e}", loss_p=f"{losses['pursuer']:.2e}", refresh=False)
                if flag.stop and k < cfg.iterations:
                    interrupted = True
                    break
        out_dir = None if run.folder is None else run.folder.path
        result = SelfPlayResult(run.curve, run.nets, run.best, run.seconds, out_dir, interrupted, run.baseline)
        result.summary = summarize(cfg, run.sol, result)
        if run.folder is not None:
            write_json_atomic(run.folder.path / "summary.json", result.summary)
        return result
    finally:
        torch.set_num_threads(threads)


def summarize(cfg: SelfPlayConfig, sol: Solution, res: SelfPlayResult) -> dict:
    """JSON-able summary: per player the SMP (iteration 0), final and best mean gaps."""
    first, last = res.curve[0], res.curve[-1]
    players = {}
    for a in AGENTS:
        b = res.best[a]
        players[a] = {
            "smp_mean_gap": first[f"{a}_mean_gap"],
            "smp_unmasked_mean_gap": res.baseline.get(f"{a}_unmasked_mean_gap"),
            "final_mean_gap": last[f"{a}_mean_gap"],
            "best_mean_gap": b["mean_gap"],
            "best_iteration": b["iteration"],
            "smp_exploitable_share": first[f"{a}_exploitable_share"],
            "final_exploitable_share": last[f"{a}_exploitable_share"],
            "final_below_smp": last[f"{a}_mean_gap"] < first[f"{a}_mean_gap"],
        }
    return {
        "map": sol.grid.map.name, "res": cfg.res, "rule": cfg.rule, "horizon": cfg.horizon,
        "visible_states": sol.visible_states, "iterations": last["iteration"], "seconds": round(res.seconds, 2),
        "interrupted": res.interrupted, "players": players,
        "nash_conv": {"smp": first["nash_conv"], "final": last["nash_conv"]},
        "out": None if res.out_dir is None else str(res.out_dir),
        "gap_note": "mean gap = mean over visible cell states of the exact best-response gain, time steps, "
        f"H-step game (H = {cfg.horizon}); iteration 0 = the initial networks (SMPs)",
    }
