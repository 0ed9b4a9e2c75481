"""The training loop: play, build the minimax targets, fit both networks; measure every few rounds.

Round ``k`` draws all its random numbers from ``numpy.random.default_rng([seed, k])`` (torch's
minibatch sampler is seeded from it), so the same seed gives the same curve, and a run resumed
from its state (saved at every measured round) continues exactly as an uninterrupted one; the
wall-clock and CPU-time columns are the only things that differ.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from learners.minimax.config import MinimaxConfig, MinimaxError
from learners.minimax.folder import CHECKPOINT_KIND, new_networks, publish
from learners.minimax.measure import centre_exploitability, held_share, offset_figures
from learners.minimax.model import CellModel, Greedy, play, rollout_values, targets, train_offsets
from learners.minimax.population import Population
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
from pe_game.policies.base import AGENTS
from pe_game.solver import Solution, solve

CURVE_FIELDS = [
    "round", "seconds", "cpu_seconds", "nash_conv", "evader_mean_gap", "pursuer_mean_gap",
    "evader_exploitable_share", "pursuer_exploitable_share", "evader_loss", "pursuer_loss",
    "evader_states_seen", "pursuer_states_seen", "held_share",
    "offset_nash_conv", "offset_held_share", "offset_held_enough_share", "population_gap",
]
CURVE_SERIES = {"NashConv": "nash_conv", "evader": "evader_mean_gap", "pursuer": "pursuer_mean_gap",
                "NashConv off-centre": "offset_nash_conv"}
CURVE_STYLES = {"evader": {"color": "tab:red", "marker": "."}, "pursuer": {"color": "tab:blue", "marker": "."},
                "NashConv": {"color": "black", "lw": 1.2},
                "NashConv off-centre": {"color": "tab:green", "marker": "o", "ls": "none"}}


@dataclass
class MinimaxResult:
    """What :func:`train` returns: the curve (one dict per measured round, :data:`CURVE_FIELDS`;
    ``seconds`` = training wall time without the measurements, ``cpu_seconds`` = the process's
    CPU time in the same rounds, the population's games included), the final networks, ``best``
    (the measured round of least population gap, :mod:`~learners.minimax.population`, chosen
    without the oracle: ``{"round", "nash_conv", "population_gap"}``, ``nash_conv`` its exact
    NashConv as measured) and its networks, ``oracle_best`` (the measured round of least exact
    NashConv, for comparison only), the run folder and, with a folder, the checkpoint folders ``final`` / ``best``
    (each holding ``evader.safetensors`` and ``pursuer.safetensors``)."""

    curve: list[dict]
    nets: dict[str, nn.Module]
    best: dict
    best_nets: dict[str, nn.Module]
    seconds: float
    out_dir: Path | None
    interrupted: bool = False
    oracle_best: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)

    @property
    def final_dir(self) -> Path | None:
        return None if self.out_dir is None else self.out_dir / "final"

    @property
    def best_dir(self) -> Path | None:
        return None if self.out_dir is None else self.out_dir / "best"


@dataclass
class _Run:
    """A run in progress: game, simulators (the cell game, then the shifted-lattice games trained
    on), networks, optimisers, visited states (one flag per decision state of all the
    simulators, in that order), curve."""

    cfg: MinimaxConfig
    sol: Solution
    models: list[CellModel]
    nets: dict[str, nn.Module]
    opts: dict[str, torch.optim.Optimizer]
    folder: RunFolder | None
    seen: dict[str, np.ndarray]
    population: Population
    curve: list[dict] = field(default_factory=list)
    best: dict = field(default_factory=dict)
    best_nets: dict[str, nn.Module] = field(default_factory=dict)
    oracle_best: dict = field(default_factory=dict)
    #: each measured round's networks (state dicts), in the order of ``population.rounds``
    round_nets: list[dict[str, dict]] = field(default_factory=list)
    #: the round whose players ``best/`` holds (None: not written by this process yet)
    published: int | None = None
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    round: int = 0
    losses: dict[str, float] = field(default_factory=lambda: dict.fromkeys(AGENTS, math.nan))

    @property
    def title(self) -> str:
        return f"min-max RL, {self.sol.grid.map.name} res {self.cfg.res} (exact, cell states, H = {self.cfg.horizon})"

    def measure(self, final: bool = False) -> dict:
        """Measure the greedy networks with the oracle (off the centres too at every
        ``offset_every``-th measurement and at the ``final`` one); append the curve row, update ``best``."""
        cfg = self.cfg
        res = centre_exploitability(self.sol, self.nets, cfg.horizon)
        s = res.summary(worst=0)
        row = dict.fromkeys(CURVE_FIELDS)
        row.update(round=self.round, seconds=round(self.seconds, 3), cpu_seconds=round(self.cpu_seconds, 3),
                   nash_conv=s["nash_conv"], held_share=held_share(res))
        if cfg.offset_games and (len(self.curve) % cfg.offset_every == 0 or final):
            row.update(offset_figures(self.sol, self.nets, cfg.horizon, cfg.offset_games, cfg.offset_seed))
        for a in AGENTS:
            row[f"{a}_mean_gap"] = s[a]["mean_gap"]
            row[f"{a}_exploitable_share"] = s[a]["exploitable_share"]
            row[f"{a}_loss"] = None if math.isnan(self.losses[a]) else self.losses[a]
            row[f"{a}_states_seen"] = int(self.seen[a].sum())
        t0, c0 = time.perf_counter(), time.process_time()
        self.population.add(self.round, Greedy.read(self.models[0], self.nets["evader"], self.nets["pursuer"]))
        self.round_nets.append({a: copy.deepcopy(self.nets[a].state_dict()) for a in AGENTS})
        row["population_gap"] = float(self.population.gaps()[-1])
        self.curve.append(row)
        self._choose()
        self.seconds += time.perf_counter() - t0
        self.cpu_seconds += time.process_time() - c0
        if not self.oracle_best or row["nash_conv"] < self.oracle_best["nash_conv"] - 1e-12:
            self.oracle_best = {"round": self.round, "nash_conv": row["nash_conv"]}
        return row

    def _choose(self) -> None:
        """``best``: the round of least population gap (re-chosen over the whole population)."""
        i = self.population.choice()
        k = self.population.rounds[i]
        nash_conv = next(r["nash_conv"] for r in self.curve if r["round"] == k)
        changed = self.best.get("round") != k
        self.best = {"round": k, "nash_conv": nash_conv, "population_gap": float(self.population.gaps()[i])}
        if changed:
            self.best_nets = {a: copy.deepcopy(self.nets[a]) for a in AGENTS}
            for a in AGENTS:
                self.best_nets[a].load_state_dict(self.round_nets[i][a])

    def save(self) -> None:
        """``final/`` (and ``best/`` when the chosen round changed), the curve, then the training state."""
        if self.folder is None:
            return
        row = self.curve[-1]
        publish(self.folder.path / "final", self.cfg, self.sol, self.nets, row)
        if self.published != self.best["round"]:
            publish(self.folder.path / "best", self.cfg, self.sol, self.best_nets,
                    next(r for r in self.curve if r["round"] == self.best["round"]))
            self.published = self.best["round"]
        self.folder.write_curve(self.curve, CURVE_FIELDS, self.title, CURVE_SERIES, "seconds",
                                "exact exploitability (time steps)", CURVE_STYLES)
        tensors, groups = {}, {}
        for a in AGENTS:
            tensors.update(module_tensors(f"net/{a}", self.nets[a]))
            t, groups[a] = optimizer_state(f"opt/{a}", self.opts[a])
            tensors.update(t)
            tensors[f"seen/{a}"] = torch.from_numpy(self.seen[a].astype(np.uint8))
            for k, sd in zip(self.population.rounds, self.round_nets, strict=True):
                tensors.update({f"population/{k}/{a}/{name}": t for name, t in sd[a].items()})
        tensors["population/matrix"] = torch.from_numpy(self.population.matrix.copy())
        self.folder.save_state(tensors, {"round": self.round, "seconds": self.seconds, "cpu_seconds": self.cpu_seconds,
                                         "curve": self.curve, "best": self.best, "oracle_best": self.oracle_best,
                                         "population": self.population.rounds, "optimizers": groups})

    def restore(self) -> None:
        """Load the saved state; one that does not fit this run is one :class:`~learners.runs.RunDirError`."""
        tensors, state = self.folder.load_state()
        src = self.folder.file(STATE_FILE)
        k = state_value(src, state, "round", int, 0)
        curve = state_rows(src, state, "curve", CURVE_FIELDS)
        if not curve or curve[-1]["round"] != k:
            raise bad_state(src, f"field 'curve' does not end at round {k}")
        oracle_best = state_value(src, state, "oracle_best", dict)
        state_value(src, oracle_best, "round", int, 0, k, within="oracle_best.")
        state_value(src, oracle_best, "nash_conv", float, within="oracle_best.")
        groups = state_value(src, state, "optimizers", dict)
        for a in AGENTS:
            load_module(self.nets[a], f"net/{a}", tensors, src)
            load_optimizer(self.opts[a], f"opt/{a}", tensors, state_value(src, groups, a, dict, within="optimizers."), src)
            seen = tensors.get(f"seen/{a}")
            if seen is None or tuple(seen.shape) != self.seen[a].shape:
                raise bad_state(src, f"tensor 'seen/{a}' is missing or has the wrong shape")
            self.seen[a] = seen.numpy().astype(bool)
        self.curve, self.oracle_best, self.round = curve, oracle_best, k
        self._restore_population(state, tensors, src)
        self.seconds = state_value(src, state, "seconds", float, 0)
        self.cpu_seconds = state_value(src, state, "cpu_seconds", float, 0)


    def _restore_population(self, state: dict, tensors: dict, src) -> None:
        rounds = state_value(src, state, "population", list)
        if rounds != [r["round"] for r in self.curve]:
            raise bad_state(src, "field 'population' does not list the curve's rounds")
        matrix = tensors.get("population/matrix")
        if matrix is None or tuple(matrix.shape) != (len(rounds),) * 2:
            raise bad_state(src, "tensor 'population/matrix' is missing or has the wrong shape")
        net = {a: copy.deepcopy(self.nets[a]) for a in AGENTS}
        self.population = Population(self.population.model, self.population.horizon)
        self.round_nets = []
        for k in rounds:
            for a in AGENTS:
                load_module(net[a], f"population/{k}/{a}", tensors, src)
            self.round_nets.append({a: copy.deepcopy(net[a].state_dict()) for a in AGENTS})
            g = Greedy.read(self.models[0], net["evader"], net["pursuer"])
            self.population.rounds.append(k)
            self.population.tables.append((g.evader, g.pursuer))
        self.population.matrix = matrix.numpy().astype(np.float64)
        self._choose()


def _open(cfg: MinimaxConfig, out, resume: bool, overwrite: bool, progress: bool) -> _Run:
    """Solve the game (for measuring), build the simulator and networks, claim the folder;
    resume, or measure round 0."""
    game_map = load_map(cfg.map)
    rules = cfg.rules(game_map)
    if rules.moves != 4 and cfg.train_offsets:
        raise MinimaxError(f"train_offsets {cfg.train_offsets}: shifted-lattice games are exact for 4 moves only "
                           f"(moves = {rules.moves}); set train_offsets=0")
    if rules.moves != 4:  # nor are they measured: the oracle measures the cell game only
        cfg = replace(cfg, offset_games=0)
    sol = solve(game_map, cfg.res, rules=rules, progress=progress)
    models = [CellModel.of(sol.grid, cfg.rule, cfg.pursuer_stay)]
    models += [CellModel.of(sol.grid, cfg.rule, cfg.pursuer_stay, d) for d in train_offsets(cfg.res, cfg.train_offsets, cfg.seed)]
    nets = new_networks(cfg, game_map, rules.moves)
    opts = {a: torch.optim.Adam(nets[a].parameters(), lr=cfg.lr) for a in AGENTS}
    seen = {"evader": np.zeros(sum(len(m.evader_states) for m in models), dtype=bool),
            "pursuer": np.zeros(sum(len(m.pursuer_states) for m in models), dtype=bool)}
    folder = None if out is None else RunFolder(Path(out), CHECKPOINT_KIND)
    run = _Run(cfg, sol, models, nets, opts, folder, seen, Population(models[0], cfg.horizon))
    if folder is not None and folder.claim({"settings": cfg.identity()}, resume=resume, overwrite=overwrite):
        run.restore()
        return run
    run.measure()
    run.save()
    return run


def fit(net: nn.Module, opt: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor, pool: np.ndarray,
        cfg: MinimaxConfig, gen: torch.Generator) -> float:
    """``cfg.steps`` Adam steps of mean squared error on minibatches drawn from the states ``pool``;
    the mean loss of the steps."""
    pool_t = torch.from_numpy(pool)
    net.train()
    total = 0.0
    for _ in range(cfg.steps):
        j = pool_t[torch.randint(len(pool_t), (cfg.minibatch,), generator=gen)]
        loss = ((net(x[j]) - y[j]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        total += loss.item()
    net.eval()
    return total / cfg.steps


def one_round(run: _Run, inputs: dict[str, torch.Tensor], k: int) -> None:
    """Round ``k``: self-play games in each simulator add visited states, then both networks fit
    the targets of all simulators."""
    cfg = run.cfg
    t0, c0 = time.perf_counter(), time.process_time()
    rng = np.random.default_rng([cfg.seed, k])
    gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
    ys: dict[str, list] = {a: [] for a in AGENTS}
    start = dict.fromkeys(AGENTS, 0)
    for model in run.models:
        greedy = Greedy.read(model, run.nets["evader"], run.nets["pursuer"])
        visited = play(model, greedy, cfg.games, cfg.game_steps, cfg.explore, rng)
        for a, idx, size in zip(AGENTS, visited, (len(model.evader_states), len(model.pursuer_states)), strict=True):
            run.seen[a][start[a] + idx] = True
            start[a] += size
        G = rollout_values(model, greedy, cfg.gamma, cfg.nstep)
        for a, y in zip(AGENTS, targets(model, G, cfg.gamma), strict=True):
            ys[a].append(torch.from_numpy(y))
    for a in AGENTS:
        run.losses[a] = fit(run.nets[a], run.opts[a], inputs[a], torch.cat(ys[a]), np.flatnonzero(run.seen[a]), cfg, gen)
        if not (math.isfinite(run.losses[a]) and all(bool(torch.isfinite(p).all()) for p in run.nets[a].parameters())):
            raise MinimaxError(f"round {k}: the {a}'s loss or weights became NaN or infinite; training stopped, "
                               f"best/ keeps round {run.best['round']} (NashConv {run.best['nash_conv']:.4g}); lower lr")
    run.round = k
    run.seconds += time.perf_counter() - t0
    run.cpu_seconds += time.process_time() - c0


def train(cfg: MinimaxConfig, out: str | Path | None = None, *, resume: bool = False, overwrite: bool = False,
          progress: bool = False) -> MinimaxResult:
    """Run (or resume) min-max RL of both players (:mod:`learners.minimax`).

    ``out`` None trains in memory (no files, no resume). A first Ctrl-C stops after the current
    round, which is measured and saved, with ``interrupted=True``; so does ``cfg.max_seconds``
    (without ``interrupted``). A run folder that cannot be used raises
    :class:`~learners.runs.RunDirError`; bad settings :class:`MinimaxError`.
    """
    from tqdm.auto import tqdm

    cfg = cfg.validate()
    if resume and out is None:
        raise MinimaxError("resume needs a run folder (out)")
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        run = _open(cfg, out, resume, overwrite, progress)
        inputs = {"evader": torch.cat([m.obs(m.evader_states) for m in run.models]),
                  "pursuer": torch.cat([m.obs(m.pursuer_states) for m in run.models])}
        interrupted = False
        with StopFlag("round") as flag, tqdm(total=cfg.rounds, initial=min(run.round, cfg.rounds), desc="minimax",
                                             unit="round", disable=not progress) as bar:
            for k in range(run.round + 1, cfg.rounds + 1):
                one_round(run, inputs, k)
                bar.update(1)
                timed_out = cfg.max_seconds is not None and run.seconds >= cfg.max_seconds
                interrupted = flag.stop and k < cfg.rounds
                last = k == cfg.rounds or timed_out or interrupted
                if k % cfg.measure_every == 0 or last:
                    row = run.measure(final=last)
                    run.save()
                    bar.set_postfix(nash_conv=f"{row['nash_conv']:.3f}", best=f"{run.best['nash_conv']:.3f}", refresh=False)
                if timed_out or interrupted:
                    break
        out_dir = None if run.folder is None else run.folder.path
        result = MinimaxResult(run.curve, run.nets, run.best, run.best_nets, run.seconds, out_dir, interrupted,
                               run.oracle_best)
        result.summary = summarize(run.cfg, run.sol, result, _best_offsets(run))
        if run.folder is not None:
            write_json_atomic(run.folder.path / "summary.json", result.summary)
        return result
    finally:
        torch.set_num_threads(threads)


def _best_offsets(run: _Run) -> dict:
    """The best round's off-centre figures: from its curve row, or measured now on the best networks."""
    cfg = run.cfg
    row = next(r for r in run.curve if r["round"] == run.best["round"])
    if not cfg.offset_games:
        return {}
    if row["offset_nash_conv"] is not None:
        return {k: row[k] for k in ("offset_nash_conv", "offset_held_share", "offset_held_enough_share")}
    return offset_figures(run.sol, run.best_nets, cfg.horizon, cfg.offset_games, cfg.offset_seed)


def summarize(cfg: MinimaxConfig, sol: Solution, res: MinimaxResult, best_offsets: dict | None = None) -> dict:
    """JSON-able summary: rounds, time, the exact NashConv of the final round, of the chosen one
    (``best``, chosen without the oracle) and of the oracle's pick (``oracle_best``)."""
    last = res.curve[-1]
    best_row = next(r for r in res.curve if r["round"] == res.best["round"])
    return {
        "map": sol.grid.map.name, "res": cfg.res, "rule": cfg.rule, **sol.rules.variant(), "horizon": cfg.horizon,
        "visible_states": sol.visible_states, "rounds": last["round"], "seconds": round(res.seconds, 2),
        "cpu_seconds": last["cpu_seconds"],
        "interrupted": res.interrupted,
        "final": {k: last[k] for k in ("round", "nash_conv", "evader_mean_gap", "pursuer_mean_gap", "held_share",
                                       "offset_nash_conv", "offset_held_share", "offset_held_enough_share")},
        "offset_games": cfg.offset_games, "offset_seed": cfg.offset_seed,
        "best": {**res.best, "held_share": best_row["held_share"], **(best_offsets or {})},
        "oracle_best": res.oracle_best,
        "selection": "best = the measured round of least population gap (every measured round's players against "
        "each other in the simulator; no oracle); oracle_best = the round of least exact NashConv, for comparison only",
        "out": None if res.out_dir is None else str(res.out_dir),
        "gap_note": "NashConv = evader + pursuer mean exact best-response gain over the visible cell states, "
        f"time steps, H-step game (H = {cfg.horizon}); held_share = share of the infinite-E states the pursuer keeps in "
        "sight forever; offset_* = the same over shifted-lattice games from perturbed starts (never trained on): "
        "mean NashConv, mean held share, share of games held at >= 99 %",
    }
