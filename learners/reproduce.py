"""``pe-game reproduce``: the thesis pipeline end to end, beside the thesis' own numbers.

Steps (each cached by a content digest, see :mod:`learners.pipeline`):

1. ``solve/{map}/res{r}`` -- visibility and ``E`` (recomputed, so times are true): data-set sizes
   (Table 4.4 / C.1) and E-table times (Tables 3.1 / 4.3);
2. ``smp/{map}/res{r}/{agent}`` -- the SMP networks (Table 4.5 / C.1), thesis architecture;
3. ``scenarios/{map}/res{r}`` -- the four evaluation scenarios (Tables 4.7-4.10 / C.2);
4. ``exploit/{map}/res{r}`` -- exact exploitability of the DMPs and the SMPs (new);
5. ``rl/{map}/{algo}`` -- pursuer deep RL, Algorithms 3-5 (Tables 5.2-5.6, Figs. 5.15, 5.25);
6. ``selfplay/{map}`` -- a short min-max self-play run with exact exploitability (new).

Budgets: ``--quick`` (the README's main job) runs env1 at resolution 1 with reduced budgets that
are stated in the report; ``--full`` runs every thesis map and resolution with thesis budgets.
"""

from __future__ import annotations

import base64
import json
import math
import platform
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from learners.pipeline import Pipeline, Step
from pe_game.analysis.report import environment_info
from pe_game.atomic import write_json_atomic, write_text_atomic

THESIS_PAIRS = [("env1", 1), ("env1", 2), ("env1", 3), ("env2", 1), ("env2", 2), ("env2", 3),
                ("env3", 1), ("env3", 2), ("env4", 1), ("env4", 2)]
SCENARIO_KINDS = ("evader", "pursuer", "simultaneous", "generalization")
RL_MAPS = ("env1", "env3")
RL_ALGOS = ("rmp", "irmp", "mrmp")


@dataclass(frozen=True)
class Budget:
    """How much work each step gets; ``--quick`` and ``--full`` are two instances."""

    name: str
    pairs: tuple[tuple[str, int], ...]
    smp_epochs: int
    smp_patience: int | str | None
    smp_batch: int
    smp_max_steps: dict = field(default_factory=dict)  # res -> most gradient steps (None = no cap)
    #: resolutions whose thesis-protocol SMPs run the whole step budget without early stopping
    #: (the thesis' fixed-epoch protocol; the best validation epoch is kept)
    smp_full_budget_res: tuple[int, ...] = ()
    smp_thesis_optimizer: bool = False  # each network's optimiser from thesis Table 4.5 / C.1
    rl_episodes: dict = field(default_factory=dict)  # map -> episodes (None = thesis)
    rl_maps: tuple[str, ...] = RL_MAPS
    rl_best_variant: bool = False  # also train and evaluate our best variant (the rl preset 'best')
    #: training seeds of the thesis algorithms (seed 0 is step ``rl/MAP/ALGO``, others ``.../sSEED``);
    #: with more than one, the report adds the mean and range over seeds next to the thesis' single run
    rl_seeds: tuple[int, ...] = (0,)
    smp_deploy_pairs: tuple[tuple[str, int], ...] = ()  # also the fit=all SMPs and their scenarios
    optimal_pair_max_cells: int = 0  # exact-pair generalization reference where n <= this
    #: (map, res) -> (offset games, epochs, optimizer): pursuer SMPs trained on exact shifted-lattice data,
    #: evaluated with the deployment evader (needs the pair in ``smp_deploy_pairs``)
    smp_offset_pursuers: dict = field(default_factory=dict)
    selfplay_iterations: int = 0
    selfplay_maps: tuple[str, ...] = ()
    note: str = ""


QUICK = Budget(
    name="quick",
    pairs=(("env1", 1),),
    smp_epochs=1000,
    smp_patience=100,
    smp_batch=256,
    rl_episodes={},
    rl_maps=("env1",),
    smp_deploy_pairs=(("env1", 1),),
    optimal_pair_max_cells=250,
    smp_offset_pursuers={("env1", 1): (64, 60, "adam")},
    selfplay_iterations=20,
    selfplay_maps=("env1",),
    note="env1 at resolution 1 only (the other maps and resolutions are --full); SMPs: thesis "
    "architecture and optimiser (Adam, lr 1e-3, batch 256), up to 1000 epochs with early stopping after "
    "100 epochs without a better validation accuracy; pursuer RL on env1: thesis episodes (12000) and "
    "hyperparameters (Table 5.1), generalized training states, one seed; deployment SMPs (fit on every "
    "state, cosine learning rate, until every DMP decision is reproduced, at most 1000 epochs) and a "
    "pursuer SMP trained on the cell set plus 64 exactly labelled shifted-lattice games (60 epochs, cosine); "
    "self-play: 20 iterations (the default run is 40).",
)
FULL = Budget(
    name="full",
    pairs=tuple(THESIS_PAIRS),
    smp_epochs=1000,
    smp_patience="auto",
    smp_batch=256,
    smp_max_steps={1: 15000, 2: 40000, 3: 40000},
    smp_full_budget_res=(1,),
    smp_thesis_optimizer=True,
    rl_episodes={},
    rl_maps=RL_MAPS,
    rl_best_variant=True,
    rl_seeds=tuple(range(10)),
    smp_deploy_pairs=(("env1", 1), ("env2", 1), ("env3", 1), ("env4", 1), ("env1", 2)),
    optimal_pair_max_cells=250,
    smp_offset_pursuers={("env1", 1): (64, 60, "adam"), ("env2", 1): (32, 40, "adamw"),
                         ("env3", 1): (32, 15, "adamw"), ("env4", 1): (96, 60, "adam"),
                         ("env1", 2): (32, 15, "adam")},
    selfplay_iterations=20,
    selfplay_maps=("env1", "env3"),
    note="every thesis map and resolution; SMPs: thesis architecture, batch 256, lr 1e-3 and each "
    "network's thesis optimiser (Table 4.5 / C.1; Adam where the thesis gives none), up to 1000 epochs "
    "and at most 15000 gradient steps at resolution 1 (about 2 minutes on one core), all of them run "
    "as the thesis runs a fixed number of epochs, or 40000 above (about 5 minutes; the thesis' own "
    "epoch counts would take up to 40 minutes per large network here) with early stopping after 100 "
    "epochs or 25000 steps without a better validation accuracy; the best validation epoch is kept; "
    "pursuer RL: thesis episodes and hyperparameters (Tables 5.1, 5.5), ten training seeds (seed 0 in "
    "the main table), plus our best "
    "variant (PPO + entropy, 32000 episodes); deployment SMPs (fit all, cosine) and pursuer SMPs "
    "trained with exactly labelled shifted-lattice games on env1-4 res 1 and env1 res 2; self-play: 20 "
    "iterations on env1 and env3.",
)


# -- step functions (module level: they may run in worker processes) -------------------------


def step_solve(out: Path, map: str, res: int) -> dict:
    from pe_game.solver import solve

    sol = solve(map, res, cache=False)
    solve(map, res)  # leave the table in the user cache for the later steps
    return sol.summary()


def step_smp(out: Path, map: str, res: int, agent: str, epochs: int, patience: int | str | None, batch: int,
             seed: int = 0, max_steps: int | None = None, optimizer: str = "adam", fit: str = "train",
             lr_schedule: str = "constant", offset_games: int = 0) -> dict:
    """One SMP network; ``max_steps`` caps the epochs so that at most that many gradient steps run
    (deterministic, unlike a wall-clock budget). ``fit="all"`` is the deployment variant (every
    state, until every DMP decision is reproduced); ``lr_schedule="cosine"`` anneals the learning
    rate; ``offset_games`` adds that many exactly
    labelled shifted-lattice sets (:func:`learners.datasets.build_offset_dataset`)."""
    import torch

    from learners.datasets import training_dataset
    from learners.smp import TrainConfig, train_smp, write_outputs
    from pe_game.solver import solve

    torch.set_num_threads(1)
    sol = solve(map, res)
    ds = training_dataset(sol, agent, offset_games)
    if max_steps is not None:
        n_train = len(ds.labels) - (0 if fit == "all" else math.ceil(0.2 * len(ds.labels)))
        epochs = max(1, min(epochs, max_steps // math.ceil(n_train / batch)))
    cfg = TrainConfig(epochs=epochs, patience=patience, batch_size=batch, seed=seed, optimizer=optimizer,
                      fit=fit, lr_schedule=lr_schedule)
    result = train_smp(ds, cfg)
    paths = write_outputs(result, out)
    summary = {k: v for k, v in result.summary.items() if k != "thesis"}
    summary["thesis"] = result.summary.get("thesis")
    summary["checkpoint"] = str(paths["checkpoint"].resolve())
    summary["curves_png"] = str(paths["png"].resolve())
    return summary


def step_scenarios(out: Path, map: str, res: int, evader_checkpoint: str, pursuer_checkpoint: str,
                   optimal_pair: bool = False, variant: str = "thesis SMPs", exact_truth: bool = False) -> dict:
    """The four thesis scenarios with these SMPs. ``exact_truth`` also scores the generalization
    games against the exact value of each perturbed start (``[output] exact_truth``).
    ``optimal_pair`` adds the confusion of the offset-exact DMP pair (:mod:`pe_game.offset_game`)
    against the cell reference: the Y+Z that optimal play in the continuous game shows there. That
    pair escapes after exactly the exact value (Theorem 1 off the centres, tested in
    ``tests/test_offset_game.py``), so it is read off the same exact values, not played again."""
    from pe_game.analysis.evaluate import confusion_matrix, run_scenario
    from pe_game.analysis.report import comparison_markdown, write_scenario_report
    from pe_game.analysis.scenario import load_scenario
    from pe_game.resources import scenarios_dir

    summaries = {}
    for kind in SCENARIO_KINDS:
        path = scenarios_dir() / map / f"res{res}" / f"{kind}.toml"
        plain = load_scenario(path)
        overrides = {}
        for agent, ckpt in (("evader", evader_checkpoint), ("pursuer", pursuer_checkpoint)):
            if getattr(plain, agent)["kind"] == "smp":
                overrides[f"{agent}.checkpoint"] = ckpt
        perturbed = plain.initial.get("mode") == "perturbed"
        if perturbed and (exact_truth or optimal_pair):
            overrides["output.exact_truth"] = True
        scn = load_scenario(path, overrides)
        result = run_scenario(scn)
        s = write_scenario_report(result, out / kind)
        s.pop("per_game", None)
        s["figures"] = {name: str((out / kind / f"{name}.png").resolve()) for name in ("confusion", "difference")}
        if optimal_pair and perturbed:
            c = confusion_matrix(result.truth, result.exact_truth)
            s["optimal_pair"] = {"confusion": c, "off_diagonal": c["Y"] + c["Z"]}
        summaries[kind] = s
    write_text_atomic(out / "comparison.md", comparison_markdown(list(summaries.values())))
    return {"map": map, "res": res, "variant": variant, "scenarios": summaries}


def step_exploit(out: Path, map: str, res: int, evader_checkpoint: str, pursuer_checkpoint: str) -> dict:
    from pe_game.analysis.exploit import exploitability
    from pe_game.maps import load_map
    from pe_game.policies import PolicyContext, make_policy
    from pe_game.solver import solve

    sol = solve(map, res)
    game_map = load_map(map)
    rows = {}
    pairs = {
        "DMP": ({"kind": "dmp"}, {"kind": "dmp"}),
        "SMP": ({"kind": "smp", "checkpoint": evader_checkpoint}, {"kind": "smp", "checkpoint": pursuer_checkpoint}),
        "random": ({"kind": "random", "seed": 0}, {"kind": "random", "seed": 0}),
    }
    for label, (ev, pu) in pairs.items():
        e = make_policy(ev, PolicyContext("evader", game_map, res))
        p = make_policy(pu, PolicyContext("pursuer", game_map, res))
        rep = exploitability(sol, e, p)
        summary = rep.summary(worst=3)
        rows[label] = {"metrics": rep.metrics(), "summary": summary}
    write_json_atomic(out / "exploit.json", rows)
    return {"map": map, "res": res, "pairs": {k: v["metrics"] for k, v in rows.items()}}


def step_rl(out: Path, map: str, algo: str, episodes: int | None, smp_checkpoint: str, seed: int = 0,
            preset: str = "thesis") -> dict:
    """One pursuer-RL algorithm on the thesis task (generalized states), then the thesis'
    complementary evaluation of SMP / this policy / DMP / the exact ceiling. ``preset="best"``
    trains our best variant (the ``best`` preset of ``learners/presets/rl.toml``) instead."""
    import torch

    from learners.rl.cli import preset_config
    from learners.rl.config import HyperOverrides, RLConfig
    from learners.rl.evaluate import evaluate, pursuer_from_checkpoint
    from learners.rl.task import evaluation_states, load_task
    from learners.rl.train import train
    from pe_game import thesis

    torch.set_num_threads(1)
    task = load_task(map)
    if preset == "best":
        cfg, name = preset_config("best", seed=seed), "best"
    else:
        cfg = RLConfig(algo=algo, states="generalized", seed=seed, smp=smp_checkpoint,
                       hyper=HyperOverrides(episodes=episodes))
        name = algo.upper()
    result = train(task, cfg, out / "run", overwrite=True, progress=False)
    hyper = result.config.hyper
    best = out / "run" / "best.safetensors"
    pursuers = {"SMP": pursuer_from_checkpoint(task, smp_checkpoint, "smp"),
                name: pursuer_from_checkpoint(task, best, "rl", name)}
    states = evaluation_states(task, positions="continuous")
    scores = evaluate(task, pursuers, states)
    means = {k: float(v.mean()) for k, v in scores.items()}
    numbers = thesis.rl(map)
    return {"map": map, "algo": algo, "name": name, "seed": seed, "label": cfg.label, "episodes": hyper.episodes,
            "batch_size": hyper.batch_size, "train_seconds": round(result.seconds, 1),
            "best_test_reward": result.best_test, "evaluation_states": len(states), "cap": task.cap,
            "means": means, "thesis_means": dict(numbers.get("mean_escape", {})),
            "thesis_hours": numbers.get("training_hours", {}).get("generalized", {}).get(algo),
            "curve_png": str((out / "run" / "curve.png").resolve())}


def step_selfplay(out: Path, map: str, iterations: int, evader_checkpoint: str, pursuer_checkpoint: str,
                  seed: int = 0) -> dict:
    """A short min-max self-play run from the SMPs, exploitability measured exactly per iteration."""
    from learners.selfplay import SelfPlayConfig, train

    cfg = SelfPlayConfig(map=map, iterations=iterations, seed=seed, evader_init=evader_checkpoint,
                         pursuer_init=pursuer_checkpoint)
    result = train(cfg, out / "run", overwrite=True, progress=False)
    first, last = result.curve[0], result.curve[-1]
    return {"map": map, "iterations": iterations, "seconds": round(result.seconds, 1),
            "start": {k: v for k, v in first.items() if "gap" in k or k == "nash_conv"},
            "final": {k: v for k, v in last.items() if "gap" in k or k == "nash_conv"},
            "curve_png": str((out / "run" / "curve.png").resolve())}


def _free_cells(map: str, res: int) -> int:
    from pe_game.grid import Grid
    from pe_game.maps import load_map

    return Grid(load_map(map), res).n


def _thesis_optimizer(map: str, res: int, agent: str) -> str:
    """The optimiser of thesis Table 4.5 / C.1 for this network (Adam where the thesis gives none)."""
    from pe_game import thesis

    return thesis.smp_training().get((map, res, agent), {}).get("optimizer", "adam")


# -- the plan ------------------------------------------------------------------------------


def plan(budget: Budget, maps: list[str] | None) -> list[Step]:
    """The steps of a run, in order."""
    pairs = [(m, r) for m, r in budget.pairs if maps is None or m in maps]
    steps: list[Step] = []
    for m, r in pairs:
        steps.append(Step(f"solve/{m}/res{r}", "learners.reproduce:step_solve", {"map": m, "res": r}))
    for m, r in pairs:
        for agent in ("evader", "pursuer"):
            patience = None if r in budget.smp_full_budget_res else budget.smp_patience
            kwargs = {"map": m, "res": r, "agent": agent, "epochs": budget.smp_epochs,
                      "patience": patience, "batch": budget.smp_batch}
            if budget.smp_max_steps.get(r) is not None:
                kwargs["max_steps"] = budget.smp_max_steps[r]
            if budget.smp_thesis_optimizer:
                kwargs["optimizer"] = _thesis_optimizer(m, r, agent)
            steps.append(Step(f"smp/{m}/res{r}/{agent}", "learners.reproduce:step_smp", kwargs,
                              deps=(f"solve/{m}/res{r}",)))
    for m, r in pairs:
        if (m, r) not in budget.smp_deploy_pairs:
            continue
        for agent in ("evader", "pursuer"):
            kwargs = {"map": m, "res": r, "agent": agent, "epochs": budget.smp_epochs,
                      "patience": budget.smp_patience, "batch": budget.smp_batch, "fit": "all",
                      "lr_schedule": "cosine"}
            if budget.smp_max_steps.get(r) is not None:
                kwargs["max_steps"] = budget.smp_max_steps[r]
            steps.append(Step(f"smp-all/{m}/res{r}/{agent}", "learners.reproduce:step_smp", kwargs,
                              deps=(f"solve/{m}/res{r}",)))
        if (m, r) in budget.smp_offset_pursuers:
            games, epochs, optimizer = budget.smp_offset_pursuers[(m, r)]
            kwargs = {"map": m, "res": r, "agent": "pursuer", "epochs": epochs, "patience": None,
                      "batch": budget.smp_batch, "lr_schedule": "cosine", "offset_games": games,
                      "optimizer": optimizer}
            steps.append(Step(f"smp-offsets/{m}/res{r}/pursuer", "learners.reproduce:step_smp", kwargs,
                              deps=(f"solve/{m}/res{r}",)))
    return steps


def _checkpoint_steps(steps: list[Step], results: dict, budget: Budget, maps) -> list[Step]:
    """Steps that need the SMP checkpoints' paths (known once the SMP steps ran)."""
    pairs = [(m, r) for m, r in budget.pairs if maps is None or m in maps]
    out = []
    for m, r in pairs:
        ev = results[f"smp/{m}/res{r}/evader"]["checkpoint"]
        pu = results[f"smp/{m}/res{r}/pursuer"]["checkpoint"]
        deps = (f"smp/{m}/res{r}/evader", f"smp/{m}/res{r}/pursuer")
        kwargs = {"map": m, "res": r, "evader_checkpoint": ev, "pursuer_checkpoint": pu}
        scenario_kwargs = dict(kwargs)
        exact = {}  # the exact references (optimal pair, exact truth) where the map is small enough
        if _free_cells(m, r) <= budget.optimal_pair_max_cells:
            scenario_kwargs["optimal_pair"] = True
            exact = {"exact_truth": True}
        scenario_kwargs |= exact
        out.append(Step(f"scenarios/{m}/res{r}", "learners.reproduce:step_scenarios", scenario_kwargs, deps))
        if (m, r) in budget.smp_deploy_pairs:
            dev = results[f"smp-all/{m}/res{r}/evader"]["checkpoint"]
            dpu = results[f"smp-all/{m}/res{r}/pursuer"]["checkpoint"]
            out.append(Step(f"scenarios-all/{m}/res{r}", "learners.reproduce:step_scenarios",
                            {"map": m, "res": r, "evader_checkpoint": dev, "pursuer_checkpoint": dpu,
                             "variant": "deployment SMPs (fit all, cosine)"} | exact,
                            (f"smp-all/{m}/res{r}/evader", f"smp-all/{m}/res{r}/pursuer")))
            if (m, r) in budget.smp_offset_pursuers:
                opu = results[f"smp-offsets/{m}/res{r}/pursuer"]["checkpoint"]
                out.append(Step(f"scenarios-offsets/{m}/res{r}", "learners.reproduce:step_scenarios",
                                {"map": m, "res": r, "evader_checkpoint": dev, "pursuer_checkpoint": opu,
                                 "variant": "deployment evader + offset-trained pursuer"} | exact,
                                (f"smp-all/{m}/res{r}/evader", f"smp-offsets/{m}/res{r}/pursuer")))
        if r == 1:
            out.append(Step(f"exploit/{m}/res{r}", "learners.reproduce:step_exploit", kwargs, deps))
            if m in budget.rl_maps:
                for algo in RL_ALGOS:
                    for seed in budget.rl_seeds:
                        kw = {"map": m, "algo": algo, "episodes": budget.rl_episodes.get(m), "smp_checkpoint": pu}
                        if seed:  # seed 0 leaves it out: its step digest (cache) predates rl_seeds
                            kw["seed"] = seed
                        out.append(Step(f"rl/{m}/{algo}" + (f"/s{seed}" if seed else ""),
                                        "learners.reproduce:step_rl", kw, (f"smp/{m}/res{r}/pursuer",)))
                if budget.rl_best_variant:
                    out.append(Step(f"rl/{m}/best", "learners.reproduce:step_rl",
                                    {"map": m, "algo": "rmp", "episodes": None, "smp_checkpoint": pu,
                                     "preset": "best"}, (f"smp/{m}/res{r}/pursuer",)))
            if m in budget.selfplay_maps and budget.selfplay_iterations:
                out.append(Step(f"selfplay/{m}", "learners.reproduce:step_selfplay",
                                {"map": m, "iterations": budget.selfplay_iterations,
                                 "evader_checkpoint": ev, "pursuer_checkpoint": pu}, deps))
    return out


def reproduce(budget: Budget, out: Path, maps: list[str] | None = None, force: tuple[str, ...] = (),
              jobs: int = 1, log=print) -> dict:
    """Run the pipeline and write ``report.md``, ``report.html`` and ``report.json`` into ``out``."""
    t0 = time.perf_counter()
    pipe = Pipeline(out, force=force, jobs=jobs, log=log)
    pipe.log(f"reproduce --{budget.name}: {budget.note}")
    first = plan(budget, maps)
    results = pipe.run(first)
    second = _checkpoint_steps(first, results, budget, maps)
    results = pipe.run(first + second)
    report = build_report(budget, results, pipe.status, time.perf_counter() - t0)
    write_json_atomic(out / "report.json", report)
    write_text_atomic(out / "report.md", render_markdown(report, out))
    write_text_atomic(out / "report.html", render_html(report))
    pipe.log(f"report: {out / 'report.md'} and report.html ({time.perf_counter() - t0:.1f} s)")
    return report


# -- the report ----------------------------------------------------------------------------

THESIS_SIZES = {
    ("env1", 1): (1209, 1425), ("env1", 2): (19232, 21052), ("env1", 3): (97237, 103497),
    ("env2", 1): (4200, 4744), ("env2", 2): (67480, 72084), ("env2", 3): (342684, 358556),
    ("env3", 1): (27195, 31027), ("env3", 2): (429806, 464801),
    ("env4", 1): (3692, 5028), ("env4", 2): (55994, 69620),
}
THESIS_E_SECONDS = {
    ("env1", 1): 0.17, ("env1", 2): 37.34, ("env1", 3): 2371.34,
    ("env2", 1): 1.49, ("env2", 2): 693.99, ("env2", 3): 34136.2,
    ("env3", 1): 54.26, ("env3", 2): 35795.43,
    ("env4", 1): 6.38, ("env4", 2): 4510.03,
}


def label(ours, thesis, higher_is_better: bool = True, tol: float = 0.0) -> str:
    """``exact match`` / ``better`` / ``worse`` of one number against the thesis'."""
    if thesis is None or ours is None:
        return "n/a"
    if abs(ours - thesis) <= tol:
        return "exact match"
    return "better" if (ours > thesis) == higher_is_better else "worse"


def _half_target(off_diagonal: int | None, thesis_off_diagonal: int | None) -> str | None:
    """Issue 5's target on one scenario: ``met`` when Y+Z is at most half the thesis' Y+Z."""
    if off_diagonal is None or thesis_off_diagonal is None:
        return None
    return "met" if off_diagonal <= thesis_off_diagonal / 2 else "missed"


def build_report(budget: Budget, results: dict, status: dict, seconds: float) -> dict:
    sections = {}
    rows = []
    for name, r in results.items():
        if not name.startswith("solve/"):
            continue
        key = (r["map"], r["res"])
        tv, tp = THESIS_SIZES.get(key, (None, None))
        ts = THESIS_E_SECONDS.get(key)
        rows.append({"map": r["map"], "res": r["res"], "free_cells": r["free_cells"],
                     "evader_set": r["visible_states"], "thesis_evader_set": tv,
                     "evader_label": label(r["visible_states"], tv),
                     "pursuer_set": r["pursuer_states"], "thesis_pursuer_set": tp,
                     "pursuer_label": label(r["pursuer_states"], tp),
                     "E_seconds": round(r["visibility_seconds"] + r["solve_seconds"], 4), "thesis_E_seconds": ts,
                     "E_label": label(r["visibility_seconds"] + r["solve_seconds"], ts, higher_is_better=False),
                     "speedup": round(ts / max(r["visibility_seconds"] + r["solve_seconds"], 1e-9), 1) if ts else None,
                     "infinite_states": r["infinite_states"], "max_finite": r["max_finite"]})
    sections["datasets_and_E"] = rows
    rows = []
    for name, r in results.items():
        if not name.startswith(("smp/", "smp-all/", "smp-offsets/")):
            continue
        t = r.get("thesis") or {}
        val = round(100 * r["val_acc"], 2) if r.get("fit") != "all" else None
        rows.append({"map": r["map"], "res": r["res"], "agent": r["agent"],
                     "fit": "all + cosine (deployment)" if r.get("fit") == "all" else
                     (f"80/20, cells + {r['offset_games']} offset games, cosine" if r.get("offset_games")
                      else "80/20 (thesis)"),
                     "optimizer": r["optimizer"],
                     "epochs": r["epochs_run"], "best_epoch": r["best_epoch"], "seconds": r["seconds"],
                     "train_acc": round(100 * r["train_acc"], 2), "val_acc": val,
                     "thesis_epochs": t.get("epochs"), "thesis_seconds": t.get("seconds"),
                     "thesis_val_acc": t.get("val_acc"),
                     "val_label": label(val, t.get("val_acc")) if val is not None else "n/a",
                     "time_label": label(r["seconds"], t.get("seconds"), higher_is_better=False),
                     "curves_png": r.get("curves_png")})
    sections["smp"] = rows
    rows = []
    for name, r in results.items():
        if not name.startswith(("scenarios/", "scenarios-all/", "scenarios-offsets/")):
            continue
        for kind, s in r["scenarios"].items():
            c = s["confusion"]
            t = (s.get("thesis") or {}).get("confusion")
            t_off = (s.get("thesis") or {}).get("off_diagonal")
            opt = s.get("optimal_pair") or {}
            ex = s.get("exact_truth") or {}
            rows.append({"map": r["map"], "res": r["res"], "policies": r.get("variant", "thesis SMPs"),
                         "scenario": kind, "games": s["games"],
                         "X": c["X"], "Y": c["Y"], "Z": c["Z"], "W": c["W"], "off_diagonal": s["off_diagonal"],
                         "thesis": [t["X"], t["Y"], t["Z"], t["W"]] if t else None, "thesis_off_diagonal": t_off,
                         "half_target": _half_target(s["off_diagonal"], t_off),
                         "optimal_pair_off_diagonal": opt.get("off_diagonal"),
                         "exact_off_diagonal": ex.get("off_diagonal"),
                         "half_target_exact": _half_target(ex.get("off_diagonal"), t_off),
                         "label": label(s["off_diagonal"], t_off, higher_is_better=False),
                         "figures": s.get("figures", {})})
    sections["scenarios"] = rows
    rows = []
    for name, r in results.items():
        if not name.startswith("exploit/"):
            continue
        for pair, m in r["pairs"].items():
            rows.append({"map": r["map"], "res": r["res"], "policies": pair,
                         "evader_mean_gap": m.get("exploit/evader_mean_gap"),
                         "evader_exploitable_share": m.get("exploit/evader_exploitable_share"),
                         "pursuer_mean_gap": m.get("exploit/pursuer_mean_gap"),
                         "pursuer_exploitable_share": m.get("exploit/pursuer_exploitable_share"),
                         "nash_conv": m.get("exploit/nash_conv")})
    sections["exploitability"] = rows
    rows = []
    by_algo: dict[tuple[str, str], list[dict]] = {}
    for name, r in results.items():
        if not name.startswith("rl/"):
            continue
        a = r.get("name", r["algo"].upper())
        if a != "best":
            by_algo.setdefault((r["map"], a), []).append(r)
        if r.get("seed", 0):
            continue  # other seeds: only in the "rl_seeds" section
        ours = r["means"].get(a)
        thesis = r["thesis_means"].get(a)
        hours = r.get("thesis_hours")
        shown = a if a != "best" else f"best variant ({r.get('label', 'rmp')})"
        rows.append({"map": r["map"], "algo": shown, "episodes": r["episodes"], "train_s": r["train_seconds"],
                     "thesis_hours": hours,
                     "time_label": label(r["train_seconds"], hours * 3600 if hours else None, higher_is_better=False),
                     "mean": round(ours, 2) if ours is not None else None, "thesis_mean": thesis,
                     "mean_label": label(round(ours, 2) if ours is not None else None, thesis),
                     "SMP": round(r["means"].get("SMP", float("nan")), 2),
                     "DMP": round(r["means"].get("DMP", float("nan")), 2),
                     "ceiling": round(r["means"].get("ceiling", float("nan")), 2),
                     "cap": r["cap"], "curves_png": r.get("curve_png")})
    order = {"RMP": 0, "IRMP": 1, "MRMP": 2}

    def by_map_then_algo(row: dict) -> tuple:
        return row["map"], order.get(row["algo"], 3)

    sections["rl"] = sorted(rows, key=by_map_then_algo)
    sections["rl_seeds"] = sorted(rl_seed_rows(by_algo), key=by_map_then_algo)
    rows = []
    for name, r in results.items():
        if not name.startswith("selfplay/"):
            continue
        row = {"map": r["map"], "iterations": r["iterations"], "seconds": r["seconds"]}
        for when in ("start", "final"):
            for k, v in r[when].items():
                row[f"{when} {k}"] = round(v, 4) if isinstance(v, float) else v
        row["curves_png"] = r.get("curve_png")
        rows.append(row)
    sections["selfplay"] = rows
    return {
        "title": "pe-game reproduction of the thesis 'Game based deep reinforcement learning for target tracking'",
        "budget": budget.name,
        "budget_note": budget.note,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()}, {environment_info().get('cpus')} CPUs, {platform.platform()}",
        "seconds": round(seconds, 1),
        "steps": status,
        "sections": sections,
    }


def rl_seed_rows(by_algo: dict[tuple[str, str], list[dict]]) -> list[dict]:
    """Per (map, algorithm) with more than one seed: the seeds' mean time in view, its spread and range,
    and how the thesis' single run compares (``within range`` when it lies between our worst and best
    seed)."""
    rows = []
    for (m, a), runs in by_algo.items():
        if len(runs) < 2:
            continue
        runs = sorted(runs, key=lambda r: r.get("seed", 0))
        v = np.array([r["means"][a] for r in runs], dtype=np.float64)
        thesis = runs[0]["thesis_means"].get(a)
        if thesis is None:
            where = None
        elif v.mean() >= thesis:
            where = "seed mean better"
        elif v.max() >= thesis:
            where = f"within range ({int((v >= thesis).sum())} of {len(v)} seeds better)"
        else:
            where = "every seed worse"
        rows.append({"map": m, "algo": a, "seeds": len(v), "per_seed": [round(x, 2) for x in v],
                     "mean": round(float(v.mean()), 2), "sd": round(float(v.std(ddof=1)), 2),
                     "min": round(float(v.min()), 2), "max": round(float(v.max()), 2),
                     "train_s_mean": round(float(np.mean([r["train_seconds"] for r in runs])), 1),
                     "thesis_mean": thesis, "thesis_vs_seeds": where})
    return rows


def _table(rows: list[dict], cols: list[tuple[str, str]]) -> list[str]:
    if not rows:
        return ["(no results in this run)", ""]
    head = "| " + " | ".join(title for _, title in cols) + " |"
    out = [head, "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(_cell(r.get(k)) for k, _ in cols) + " |")
    return out + [""]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "/".join(str(x) for x in v)
    return str(v)


SECTION_TITLES = {
    "datasets_and_E": "Data-set sizes (Table 4.4, C.1) and E-table times (Tables 3.1, 4.3)",
    "smp": "SMP training (Table 4.5, C.1)",
    "scenarios": "SMP evaluation scenarios: confusion matrices (Tables 4.7-4.10, C.2)",
    "exploitability": "Exact exploitability (beyond the thesis)",
    "rl": "Pursuer deep RL (Tables 5.2-5.6, Figs. 5.15, 5.25)",
    "rl_seeds": "Pursuer deep RL over training seeds (the thesis reports one run)",
    "selfplay": "Min-max self-play (beyond the thesis)",
}
#: A paragraph under a section's title: what its less obvious columns mean.
SECTION_NOTES = {
    "scenarios": "Ground truth is `E` of the cells each start was drawn from (thesis 4.3). For the "
                 "generalization scenario on maps with few free cells, *exact-DMP pair Y+Z* is how often "
                 "optimal play from the perturbed starts itself disagrees with that reference, and "
                 "*Y+Z vs exact value* scores the same games against the exact escape length of the "
                 "continuous game from each perturbed start (`pe_game.offset_game`, beyond the thesis).",
}
SECTION_COLUMNS = {
    "datasets_and_E": [("map", "map"), ("res", "res"), ("free_cells", "free cells"), ("evader_set", "evader set"),
                       ("thesis_evader_set", "thesis"), ("evader_label", ""), ("pursuer_set", "pursuer set"),
                       ("thesis_pursuer_set", "thesis"), ("pursuer_label", ""), ("E_seconds", "E time (s)"),
                       ("thesis_E_seconds", "thesis (s)"), ("speedup", "speed-up"), ("E_label", "")],
    "smp": [("map", "map"), ("res", "res"), ("agent", "agent"), ("fit", "fit"), ("optimizer", "optimizer"),
            ("epochs", "epochs"),
            ("seconds", "time (s)"), ("thesis_seconds", "thesis (s)"), ("time_label", ""),
            ("train_acc", "train acc %"), ("val_acc", "val acc %"), ("thesis_val_acc", "thesis val %"),
            ("val_label", "")],
    "scenarios": [("map", "map"), ("res", "res"), ("policies", "policies"), ("scenario", "scenario"),
                  ("games", "games"), ("X", "X"), ("Y", "Y"), ("Z", "Z"), ("W", "W"), ("thesis", "thesis X/Y/Z/W"),
                  ("off_diagonal", "Y+Z"), ("thesis_off_diagonal", "thesis Y+Z"), ("label", ""),
                  ("half_target", "<= half thesis"), ("optimal_pair_off_diagonal", "exact-DMP pair Y+Z"),
                  ("exact_off_diagonal", "Y+Z vs exact value"), ("half_target_exact", "<= half (exact value)")],
    "rl": [("map", "map"), ("algo", "algorithm"), ("episodes", "episodes"), ("train_s", "train (s)"),
           ("thesis_hours", "thesis (h)"), ("time_label", ""), ("mean", "mean time in view"),
           ("thesis_mean", "thesis"), ("mean_label", ""), ("SMP", "SMP"), ("DMP", "DMP"),
           ("ceiling", "exact ceiling"), ("cap", "cap")],
    "rl_seeds": [("map", "map"), ("algo", "algorithm"), ("seeds", "seeds"), ("per_seed", "per seed"),
                 ("mean", "mean"), ("sd", "sd"), ("min", "min"), ("max", "max"), ("train_s_mean", "train (s)"),
                 ("thesis_mean", "thesis"), ("thesis_vs_seeds", "thesis vs our seeds")],
    "selfplay": [("map", "map"), ("iterations", "iterations"), ("seconds", "time (s)"),
                 ("start evader_mean_gap", "SMP evader gap"), ("final evader_mean_gap", "self-play evader gap"),
                 ("start pursuer_mean_gap", "SMP pursuer gap"), ("final pursuer_mean_gap", "self-play pursuer gap"),
                 ("start nash_conv", "SMP NashConv"), ("final nash_conv", "self-play NashConv")],
    "exploitability": [("map", "map"), ("res", "res"), ("policies", "policies"),
                       ("evader_mean_gap", "evader mean gap"), ("evader_exploitable_share", "evader exploitable"),
                       ("pursuer_mean_gap", "pursuer mean gap"),
                       ("pursuer_exploitable_share", "pursuer exploitable"), ("nash_conv", "NashConv")],
}


def _relative(path: str, root: Path | None) -> str:
    if root is None:
        return path
    try:
        return str(Path(path).resolve().relative_to(Path(root).resolve()))
    except ValueError:
        return path


def render_markdown(report: dict, root: Path | None = None) -> str:
    """The report as Markdown; figure links relative to ``root`` (the report's folder)."""
    lines = [f"# {report['title']}", "",
             f"Run: `--{report['budget']}`, {report['date']}, {report['machine']}, {report['seconds']} s.", "",
             f"Budget: {report['budget_note']}", "",
             "Labels compare each number with the thesis: *exact match*, *better* or *worse* "
             "(times: lower is better; off-diagonal Y+Z: lower is better).", ""]
    for key, title in SECTION_TITLES.items():
        lines += [f"## {title}", ""]
        if key in SECTION_NOTES:
            lines += [SECTION_NOTES[key], ""]
        rows = report["sections"].get(key, [])
        if key in SECTION_COLUMNS:
            lines += _table(rows, SECTION_COLUMNS[key])
        else:
            lines += [f"```json\n{json.dumps(rows, indent=1)[:4000]}\n```", ""] if rows else ["(not run)", ""]
        for r in rows:
            for fig in (r.get("figures") or {}).values():
                lines.append(f"![{Path(fig).stem}]({_relative(fig, root)})")
            if r.get("curves_png"):
                lines.append(f"![curves]({_relative(r['curves_png'], root)})")
        lines.append("")
    lines += ["## Steps", ""] + [f"- `{k}`: {v}" for k, v in report["steps"].items()]
    return "\n".join(lines) + "\n"


def render_html(report: dict) -> str:
    """A self-contained HTML page (PNG figures embedded as data URIs)."""
    import html

    def img(path: str) -> str:
        p = Path(path)
        if not p.exists():
            return ""
        data = base64.b64encode(p.read_bytes()).decode()
        return f'<img alt="{html.escape(p.stem)}" src="data:image/png;base64,{data}" style="max-width:480px">'

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>pe-game reproduction</title>",
             "<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}.better{color:#070}.worse{color:#a00}"
             ".exact{color:#007}</style></head><body>",
             f"<h1>{html.escape(report['title'])}</h1>",
             f"<p>Run <code>--{report['budget']}</code>, {report['date']}, {html.escape(report['machine'])}, "
             f"{report['seconds']} s.</p><p>Budget: {html.escape(report['budget_note'])}</p>"]
    for key, title in SECTION_TITLES.items():
        parts.append(f"<h2>{html.escape(title)}</h2>")
        if key in SECTION_NOTES:
            parts.append(f"<p>{html.escape(SECTION_NOTES[key])}</p>")
        rows = report["sections"].get(key, [])
        if not rows:
            parts.append("<p>(not run)</p>")
            continue
        if key in SECTION_COLUMNS:
            cols = SECTION_COLUMNS[key]
            parts.append("<table><tr>" + "".join(f"<th>{html.escape(t)}</th>" for _, t in cols) + "</tr>")
            for r in rows:
                cells = []
                for k, _ in cols:
                    text = _cell(r.get(k))
                    cls = {"better": "better", "worse": "worse", "exact match": "exact"}.get(text, "")
                    cells.append(f"<td class='{cls}'>{html.escape(text)}</td>")
                parts.append("<tr>" + "".join(cells) + "</tr>")
            parts.append("</table>")
        else:
            parts.append(f"<pre>{html.escape(json.dumps(rows, indent=1)[:4000])}</pre>")
        for r in rows:
            for fig in (r.get("figures") or {}).values():
                parts.append(img(fig))
            if r.get("curves_png"):
                parts.append(img(r["curves_png"]))
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
