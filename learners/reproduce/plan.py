"""``pe-game reproduce``: the thesis pipeline end to end, beside the thesis' own numbers.

Steps (each cached by a content digest, see :mod:`learners.reproduce.pipeline`):

1. ``solve/{map}/res{r}`` -- visibility and ``E`` (recomputed, so times are true): data-set sizes
   (Table 4.4 / C.1) and E-table times (Tables 3.1 / 4.3);
2. ``smp/{map}/res{r}/{agent}`` -- the SMP networks (Table 4.5 / C.1), thesis architecture;
   ``smp-all/...`` the deployment SMPs and ``smp-offsets/...`` the offset-trained pursuers;
3. ``scenarios/{map}/res{r}`` -- the four evaluation scenarios (Tables 4.7-4.10 / C.2), also
   ``scenarios-all/...`` and ``scenarios-offsets/...`` with the other SMPs;
4. ``exploit/{map}/res{r}`` -- exact exploitability of the DMPs and the SMPs (beyond the thesis);
5. ``rl/{map}/{algo}`` -- pursuer deep RL, Algorithms 3-5 (Tables 5.2-5.6, Figs. 5.15, 5.25);
6. ``distill/{map}/res{r}`` -- both players distilled from the exact solution, measured on the cell
   game and on held-out offset games beside the SMP pair (the two-sided section, beyond the thesis);
7. ``league/{map}/res1`` -- the map's built-in league with the run's networks
   (:mod:`learners.reproduce.league`), planned once the networks' steps ran;
8. ``generalist`` -- one map-conditioned network per player trained on generated maps, measured on
   held-out generated maps and the thesis maps (:func:`generalist_steps`, beyond the thesis).

Steps 1-2 and 8 are planned up front (:func:`plan`, :func:`generalist_steps`); steps 3-6 take the SMP checkpoints' paths from the
results of step 2 (:func:`checkpoint_steps`), so they are planned once those ran.
The training steps (2, 5, 6) are made by :func:`learners.reproduce.trainers.training_step`, the
builder of ``pe-game sweep``'s runs, from its table of trainers.
"""

from __future__ import annotations

import time
from pathlib import Path

from learners.reproduce.budget import RL_ALGOS, Budget
from learners.reproduce.league import league_step_names, league_steps
from learners.reproduce.pipeline import Pipeline, Step
from learners.reproduce.publish import PUBLISH_ROOT, publish_message, publish_smps
from learners.reproduce.report import build_report, write_report_folder
from learners.reproduce.trainers import training_step

STEPS = "learners.reproduce.steps"


def _thesis_optimizer(map: str, res: int, agent: str) -> str:
    """The optimiser of thesis Table 4.5 / C.1 for this network (Adam where the thesis gives none)."""
    from pe_game import thesis

    return thesis.smp_training().get((map, res, agent), {}).get("optimizer", "adam")


def _pairs(budget: Budget, maps: list[str] | None) -> list[tuple[str, int]]:
    return [(m, r) for m, r in budget.pairs if maps is None or m in maps]


def _smp_kwargs(budget: Budget, m: str, r: int, agent: str, **extra) -> dict:
    kwargs = {"map": m, "res": r, "agent": agent, "epochs": budget.smp_epochs,
              "patience": budget.smp_patience, "batch": budget.smp_batch} | extra
    if budget.smp_max_steps.get(r) is not None:
        kwargs["max_steps"] = budget.smp_max_steps[r]
    return kwargs


def plan(budget: Budget, maps: list[str] | None) -> list[Step]:
    """The steps that need no earlier result (solve, SMP training), in order."""
    pairs = _pairs(budget, maps)
    steps = [Step(f"solve/{m}/res{r}", f"{STEPS}:step_solve", {"map": m, "res": r}) for m, r in pairs]
    for m, r in pairs:
        for agent in ("evader", "pursuer"):
            extra = {"patience": None} if r in budget.smp_full_budget_res else {}
            kwargs = _smp_kwargs(budget, m, r, agent, **extra)
            if budget.smp_thesis_optimizer:
                kwargs["optimizer"] = _thesis_optimizer(m, r, agent)
            steps.append(training_step("smp", f"smp/{m}/res{r}/{agent}", kwargs, (f"solve/{m}/res{r}",)))
    for m, r in pairs:
        if (m, r) not in budget.smp_deploy_pairs:
            continue
        for agent in ("evader", "pursuer"):
            kwargs = _smp_kwargs(budget, m, r, agent, fit="all", lr_schedule="cosine")
            steps.append(training_step("smp", f"smp-all/{m}/res{r}/{agent}", kwargs, (f"solve/{m}/res{r}",)))
        if (m, r) in budget.smp_offset_pursuers:
            games, epochs, optimizer = budget.smp_offset_pursuers[(m, r)]
            kwargs = {"map": m, "res": r, "agent": "pursuer", "epochs": epochs, "patience": None,
                      "batch": budget.smp_batch, "lr_schedule": "cosine", "offset_games": games,
                      "optimizer": optimizer}
            steps.append(training_step("smp", f"smp-offsets/{m}/res{r}/pursuer", kwargs, (f"solve/{m}/res{r}",)))
    return steps


def _scenario_steps(results: dict, budget: Budget, m: str, r: int) -> list[Step]:
    """The scenario steps of one (map, res): thesis SMPs, and where planned the deployment SMPs and
    the deployment evader with the offset-trained pursuer. Maps with few free cells also get the
    exact references (the exact-DMP pair, the exact value of each perturbed start)."""
    def ckpt(step: str, agent: str) -> str:
        return results[f"{step}/{m}/res{r}/{agent}"]["checkpoint"]

    exact = {"exact_truth": True} if results[f"solve/{m}/res{r}"]["free_cells"] <= budget.optimal_pair_max_cells else {}
    kwargs = {"map": m, "res": r, "evader_checkpoint": ckpt("smp", "evader"),
              "pursuer_checkpoint": ckpt("smp", "pursuer")}
    optimal = {"optimal_pair": True} if exact else {}
    steps = [Step(f"scenarios/{m}/res{r}", f"{STEPS}:step_scenarios", kwargs | optimal | exact,
                  (f"smp/{m}/res{r}/evader", f"smp/{m}/res{r}/pursuer"))]
    if (m, r) not in budget.smp_deploy_pairs:
        return steps
    dev, dpu = ckpt("smp-all", "evader"), ckpt("smp-all", "pursuer")
    steps.append(Step(f"scenarios-all/{m}/res{r}", f"{STEPS}:step_scenarios",
                      {"map": m, "res": r, "evader_checkpoint": dev, "pursuer_checkpoint": dpu,
                       "variant": "deployment SMPs (fit all, cosine)"} | exact,
                      (f"smp-all/{m}/res{r}/evader", f"smp-all/{m}/res{r}/pursuer")))
    if (m, r) in budget.smp_offset_pursuers:
        steps.append(Step(f"scenarios-offsets/{m}/res{r}", f"{STEPS}:step_scenarios",
                          {"map": m, "res": r, "evader_checkpoint": dev,
                           "pursuer_checkpoint": ckpt("smp-offsets", "pursuer"),
                           "variant": "deployment evader + offset-trained pursuer"} | exact,
                          (f"smp-all/{m}/res{r}/evader", f"smp-offsets/{m}/res{r}/pursuer")))
    return steps


def _policy_steps(results: dict, budget: Budget, m: str) -> list[Step]:
    """The resolution-1 steps that start from the thesis SMPs: exploitability, pursuer RL."""
    ev = results[f"smp/{m}/res1/evader"]["checkpoint"]
    pu = results[f"smp/{m}/res1/pursuer"]["checkpoint"]
    deps = (f"smp/{m}/res1/evader", f"smp/{m}/res1/pursuer")
    steps = [Step(f"exploit/{m}/res1", f"{STEPS}:step_exploit",
                  {"map": m, "res": 1, "evader_checkpoint": ev, "pursuer_checkpoint": pu}, deps)]
    if m in budget.rl_maps:
        for algo in RL_ALGOS:
            for seed in budget.rl_seeds:
                kw = {"map": m, "algo": algo, "episodes": budget.rl_episodes.get(m), "smp_checkpoint": pu}
                if seed:  # seed 0 is the configuration's default, left out as plans always did
                    kw["seed"] = seed
                steps.append(training_step("rl", f"rl/{m}/{algo}" + (f"/s{seed}" if seed else ""), kw,
                                           (f"smp/{m}/res1/pursuer",)))
        if budget.rl_best_variant:
            steps.append(training_step("rl", f"rl/{m}/best", {"map": m, "algo": "rmp", "episodes": None,
                                                              "smp_checkpoint": pu, "preset": "best"},
                                       (f"smp/{m}/res1/pursuer",)))
    return steps


def _two_sided_steps(results: dict, budget: Budget, m: str, r: int) -> list[Step]:
    """The two-sided section's steps of one (map, res): each trainer of both players beside the SMP
    pair, measured as networks and playing the search (:func:`learners.search.default_depth`)."""
    from learners.search import default_depth

    if (m, r) not in set(budget.distill_pairs) | {(mm, rr) for mm, rr, _ in budget.minimax_runs}:
        return []
    smp = {"evader_checkpoint": results[f"smp/{m}/res{r}/evader"]["checkpoint"],
           "pursuer_checkpoint": results[f"smp/{m}/res{r}/pursuer"]["checkpoint"]}
    deps = (f"smp/{m}/res{r}/evader", f"smp/{m}/res{r}/pursuer")
    steps = []
    if (m, r) in budget.distill_pairs:
        kwargs = {"map": m, "res": r, **smp, "preset": budget.distill_presets.get((m, r), budget.distill_preset),
                  "test_games": budget.two_sided_games, "search": default_depth(r)}
        if budget.distill_settings:
            kwargs["settings"] = dict(budget.distill_settings)
        steps.append(training_step("distill", f"distill/{m}/res{r}", kwargs, deps))
    for map_name, res, preset in budget.minimax_runs:
        if (map_name, res) == (m, r):
            kwargs = {"map": m, "res": r, **smp, "preset": preset, "test_games": budget.two_sided_games,
                      "search": default_depth(r)}
            if budget.minimax_settings:
                kwargs["settings"] = dict(budget.minimax_settings)
            steps.append(training_step("minimax", f"minimax/{m}/res{r}", kwargs, deps))
    return steps


def generalist_steps(budget: Budget) -> list[Step]:
    """The step ``generalist`` (one map-conditioned network per player on generated maps, measured on
    held-out generated maps and the four thesis maps) where the budget has one; it needs no earlier
    result and is planned for any ``--maps`` (it plays every thesis map)."""
    g = budget.generalist
    if g is None:
        return []
    # the network's version keys the step too: new planes or a new network run it again
    from learners.generalist.model import GENERALIST_VERSION
    from learners.search import DEFAULT_SEARCH

    kwargs = {"sizes": [list(s) for s in g["sizes"]], **{k: dict(g[k]) for k in ("train", "val", "heldout")},
              "offset_games": g["offset_games"], "preset": g.get("preset"), "network_version": GENERALIST_VERSION,
              "search": int(g.get("search", DEFAULT_SEARCH))}
    if g.get("preset") is not None:  # carried with its settings, so an edited preset runs the step again
        from learners.reproduce.steps import generalist_preset

        kwargs["preset_settings"] = generalist_preset(g["preset"])
    if g.get("settings"):
        kwargs["settings"] = dict(g["settings"])
    return [Step("generalist", f"{STEPS}:step_generalist", kwargs)]


def checkpoint_steps(results: dict, budget: Budget, maps: list[str] | None) -> list[Step]:
    """The steps that need the SMP checkpoints' paths (known once the steps of :func:`plan` ran)."""
    out = []
    for m, r in _pairs(budget, maps):
        out += _scenario_steps(results, budget, m, r)
        if r == 1:
            out += _policy_steps(results, budget, m)
        out += _two_sided_steps(results, budget, m, r)
    return out


def planned_steps(budget: Budget, maps: list[str] | None) -> list[Step]:
    """Every step of the plan, in order, the later steps planned with placeholder results (their
    names and CPUs are the real ones, their keywords are not)."""
    first = plan(budget, maps)
    placeholders = {s.name: {"checkpoint": "", "free_cells": 0} for s in first}
    return first + generalist_steps(budget) + checkpoint_steps(placeholders, budget, maps)


def step_names(budget: Budget, maps: list[str] | None) -> list[str]:
    """Every step name of the plan, in order, the league steps last."""
    return [s.name for s in planned_steps(budget, maps)] + league_step_names(budget, maps)


def check_force(force: tuple[str, ...], budget: Budget, maps: list[str] | None) -> None:
    """Refuse a ``--force`` value that names no step of the plan and no prefix of one, in one line
    listing the known step prefixes."""
    names = step_names(budget, maps)
    for f in force:
        prefix = f.rstrip("/") + "/"
        if not any(n == f or n.startswith(prefix) for n in names):
            known = list(dict.fromkeys(n.split("/")[0] for n in names))
            raise ValueError(f"--force {f!r}: no step of the --{budget.name} plan is named so or lies under it "
                             f"(step prefixes: {', '.join(known)}; e.g. smp/env1 or rl/env1/rmp)")


def reproduce(budget: Budget, out: Path, maps: list[str] | None = None, force: tuple[str, ...] = (),
              jobs: int = 1, log=print, publish: Path | None = PUBLISH_ROOT) -> dict:
    """Run the pipeline and write its report folder ``out/report/`` (``report.md``, ``report.html``,
    ``report.json``, ``figures/``; :func:`learners.reproduce.report.write_report_folder`); then
    publish the thesis SMPs under ``publish`` (:func:`learners.reproduce.publish.publish_smps`; None: not)."""
    t0 = time.perf_counter()
    pipe = Pipeline(out, force=force, jobs=jobs, log=log)
    pipe.check(planned_steps(budget, maps))  # too few CPUs on a cluster: refused before the folder is written
    pipe.log(f"reproduce --{budget.name}: {budget.note}")
    first = plan(budget, maps) + generalist_steps(budget)
    results = pipe.run(first)
    steps = first + checkpoint_steps(results, budget, maps)
    results = pipe.run(steps)
    results = pipe.run(steps + league_steps(results, budget, maps))  # the networks' paths are known now
    report, folder = write_report_folder(build_report(budget, results, pipe.status, time.perf_counter() - t0), out)
    if publish is not None:
        pipe.log(publish_message(*publish_smps(results, out, publish)))
    pipe.log(f"report: {folder / 'report.md'} and report.html ({time.perf_counter() - t0:.1f} s)")
    return report
