"""The steps of ``pe-game reproduce``: one function per kind of step.

Each is called as ``step(out_dir, **kwargs)`` and returns a JSON-able summary; they live at module
level because :class:`learners.reproduce.pipeline.Pipeline` may run them in worker processes. Each
imports what it needs (torch, the trainers) inside, so that planning a run stays light.
"""

from __future__ import annotations

import math
from pathlib import Path

from learners.reproduce.budget import SCENARIO_KINDS
from pe_game.atomic import write_json_atomic, write_text_atomic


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


def _two_sided_figures(out: Path, map: str, res: int, nets: dict, label: str, evader_checkpoint: str,
                       pursuer_checkpoint: str, sol, horizon: int, test_games: int) -> tuple[dict, str]:
    """The trained pair's two-sided figures beside the SMP pair's on the same games (centre and
    ``test_games`` held-out offset games, :func:`learners.distill.pair_figures`), and
    ``held_region.png``: the held region before (SMP pursuer) and after (the trained pursuer)."""
    from learners.distill import pair_figures
    from learners.nets import NetPolicy
    from pe_game.analysis.exploit import exploitability
    from pe_game.analysis.exploit_plots import plot_held_region
    from pe_game.analysis.plots import save_figure
    from pe_game.maps import load_map
    from pe_game.policies import PolicyContext, make_policy

    game_map = load_map(map)
    pairs = {"policy": {a: NetPolicy(net, a, f"{label}-{a}") for a, net in nets.items()},
             "smp": {a: make_policy({"kind": "smp", "checkpoint": ck}, PolicyContext(a, game_map, res))
                     for a, ck in (("evader", evader_checkpoint), ("pursuer", pursuer_checkpoint))}}
    figures = {k: pair_figures(sol, p["evader"], p["pursuer"], test_games, horizon) for k, p in pairs.items()}
    held = [exploitability(sol, pairs[k]["evader"], pairs[k]["pursuer"], horizon=horizon) for k in ("smp", "policy")]
    png = save_figure(plot_held_region(held, ["SMP pursuer", f"{label} pursuer"]), out / "held_region.png")
    write_json_atomic(out / "figures.json", figures)
    return figures, str(png.resolve())


def _preset_config(config, presets: Path, preset: str | None, settings: dict | None):
    from learners.config import load_presets, with_settings

    if preset is not None:
        config = with_settings(config, load_presets(presets)[preset], f"preset {preset}:")
    return with_settings(config, settings or {}, "settings:")


def step_distill(out: Path, map: str, res: int, evader_checkpoint: str, pursuer_checkpoint: str,
                 preset: str | None = None, test_games: int = 32, settings: dict | None = None) -> dict:
    """Both players distilled from the exact solution (``pe-game train distill``, settings of
    ``preset`` in ``learners/presets/distill.toml``, None = the defaults, then ``settings``), then the two-sided
    figures of the distilled pair beside the SMP pair of the same game (:func:`_two_sided_figures`)."""
    import torch

    from learners.distill import DistillConfig, train
    from learners.distill.cli import PRESETS

    torch.set_num_threads(1)
    cfg = _preset_config(DistillConfig(map=map, res=res), PRESETS, preset, settings)
    result = train(cfg, out / "run", overwrite=True, progress=False)
    figures, png = _two_sided_figures(out, map, res, result.nets, "distilled", evader_checkpoint, pursuer_checkpoint,
                                      result.solution, cfg.horizon, test_games)
    return {"map": map, "res": res, "trainer": "distill", "preset": preset, "seconds": round(result.seconds, 1),
            "epochs": result.summary["epochs"], "best_epoch": result.best["epoch"], "test_games": test_games,
            "policy": figures["policy"], "smp": figures["smp"],
            "figures": {"held_region": png, "curve": str((out / "run" / "curve.png").resolve())}}


def step_minimax(out: Path, map: str, res: int, evader_checkpoint: str, pursuer_checkpoint: str,
                 preset: str | None = None, test_games: int = 32, settings: dict | None = None) -> dict:
    """Both players from play alone (``pe-game train minimax``, ``preset`` of
    ``learners/presets/minimax.toml``, then ``settings``); its ``best/`` pair (the measured round of
    least exact NashConv) gets the same two-sided figures as the distilled one."""
    import torch

    from learners.minimax import MinimaxConfig, train
    from learners.minimax.cli import PRESETS
    from pe_game.solver import solve

    torch.set_num_threads(1)
    cfg = _preset_config(MinimaxConfig(map=map, res=res), PRESETS, preset, settings)
    result = train(cfg, out / "run", overwrite=True, progress=False)
    sol = solve(map, res, rule=cfg.rule, pursuer_stay=cfg.pursuer_stay)
    figures, png = _two_sided_figures(out, map, res, result.best_nets, "minimax", evader_checkpoint,
                                      pursuer_checkpoint, sol, cfg.horizon, test_games)
    return {"map": map, "res": res, "trainer": "minimax", "preset": preset, "seconds": round(result.seconds, 1),
            "rounds": cfg.rounds, "best_round": result.best["round"], "test_games": test_games,
            "policy": figures["policy"], "smp": figures["smp"],
            "figures": {"held_region": png, "curve": str((out / "run" / "curve.png").resolve())}}
