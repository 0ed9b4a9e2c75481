"""The steps of ``pe-game reproduce`` and ``pe-game sweep``: one function per kind of step.

The training steps (``step_smp``, ``step_rl``, ``step_distill``, ``step_minimax``) are the
entries of :data:`learners.reproduce.trainers.TRAINERS`, planned by both commands through
:func:`learners.reproduce.trainers.training_step`. Each is called as ``step(out_dir, **kwargs)`` and returns a JSON-able summary; they live at module
level because :class:`learners.reproduce.pipeline.Pipeline` may run them in worker processes. Each
imports what it needs (torch, the trainers) inside, so that planning a run stays light.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path

from learners.reproduce.budget import SCENARIO_KINDS
from pe_game.atomic import write_json_atomic, write_text_atomic


def step_solve(out: Path, map: str, res: int) -> dict:
    from pe_game.solver import solve

    sol = solve(map, res, cache=False)
    solve(map, res)  # leave the table in the user cache for the later steps
    return sol.summary()


def step_smp(out: Path, map: str, res: int, agent: str, seed: int | None = None, batch: int | None = None,
             max_steps: int | None = None, offset_games: int = 0, preset: str | None = None,
             settings: dict | None = None, preset_settings: dict | None = None, **config) -> dict:
    """One SMP network (``pe-game train smp``): :class:`learners.smp.TrainConfig` from ``preset`` and
    ``settings`` (:func:`learners.reproduce.trainers.configure`), then ``config`` (its fields, e.g.
    ``epochs``, ``patience``, ``optimizer``, ``fit``, ``lr_schedule``), ``batch`` (``batch_size``) and
    ``seed``. ``max_steps`` caps the epochs so that at most that many gradient steps run
    (deterministic, unlike a wall-clock budget); ``offset_games`` adds that many exactly labelled
    shifted-lattice sets (:func:`learners.datasets.build_offset_dataset`)."""
    import torch

    from learners.datasets import training_dataset
    from learners.reproduce.trainers import configure
    from learners.smp import TrainError, train_smp, write_outputs
    from pe_game.solver import solve

    torch.set_num_threads(1)
    cfg = configure("smp", preset, settings, preset_settings)
    known = {f.name for f in fields(cfg)}
    if set(config) - known:
        raise TrainError(f"step_smp: no setting {sorted(set(config) - known)[0]!r} (known: {', '.join(sorted(known))})")
    given = {"batch_size": batch, "seed": seed}
    cfg = replace(cfg, **config, **{k: v for k, v in given.items() if v is not None}).validated()
    sol = solve(map, res)
    ds = training_dataset(sol, agent, offset_games)
    if max_steps is not None:
        n_train = len(ds.labels) - (0 if cfg.fit == "all" else math.ceil(cfg.val_fraction * len(ds.labels)))
        cfg = replace(cfg, epochs=max(1, min(cfg.epochs, max_steps // math.ceil(n_train / cfg.batch_size))))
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


def step_rl(out: Path, map: str, algo: str, episodes: int | None = None, smp_checkpoint: str | None = None,
            seed: int | None = None, preset: str = "thesis", settings: dict | None = None,
            preset_settings: dict | None = None) -> dict:
    """One pursuer-RL run (``pe-game train rl``) on the map's task: :class:`learners.rl.config.RLConfig`
    from ``preset`` of ``learners/presets/rl.toml`` (``thesis``: the defaults, the thesis' algorithm
    on generalized states; ``best``: our best variant) and ``settings``, then ``algo``, ``seed``,
    ``episodes`` (None: the preset's, else the task file's) and ``smp_checkpoint`` (the SMP pursuer
    irmp / mrmp start from; None: ``runs/smp/MAP/res1/pursuer.safetensors``). Then the thesis'
    complementary evaluation from the continuous states of this policy, the DMP, the exact
    ceiling and, given ``smp_checkpoint``, the SMP pursuer. The policy's name is the algorithm in
    capitals under the thesis preset, else the preset's name."""
    import torch

    from learners.reproduce.trainers import TRAINERS, configure
    from learners.rl.evaluate import evaluate, pursuer_from_checkpoint
    from learners.rl.task import evaluation_states, load_task
    from learners.rl.train import train
    from pe_game import thesis

    torch.set_num_threads(1)
    task = load_task(map)
    cfg = configure("rl", preset, settings, preset_settings)
    hyper = cfg.hyper if episodes is None else replace(cfg.hyper, episodes=episodes)
    cfg = replace(cfg, algo=algo, hyper=hyper, seed=cfg.seed if seed is None else seed,
                  smp=smp_checkpoint or cfg.smp)
    name = algo.upper() if preset == TRAINERS["rl"].base else preset
    result = train(task, cfg, out / "run", overwrite=True, progress=False)
    hyper = result.config.hyper
    best = out / "run" / "best.safetensors"
    pursuers = {"SMP": pursuer_from_checkpoint(task, smp_checkpoint, "smp")} if smp_checkpoint else {}
    pursuers[name] = pursuer_from_checkpoint(task, best, "rl", name)
    states = evaluation_states(task, positions="continuous")
    scores = evaluate(task, pursuers, states)
    means = {k: float(v.mean()) for k, v in scores.items()}
    numbers = thesis.rl(map)
    return {"map": map, "algo": algo, "name": name, "seed": cfg.seed, "label": cfg.label, "episodes": hyper.episodes,
            "batch_size": hyper.batch_size, "train_seconds": round(result.seconds, 1),
            "best_test_reward": result.best_test, "evaluation_states": len(states), "cap": task.cap,
            "means": means, "thesis_means": dict(numbers.get("mean_escape", {})),
            "thesis_hours": numbers.get("training_hours", {}).get("generalized", {}).get(algo),
            "curve_png": str((out / "run" / "curve.png").resolve())}


def _two_sided_figures(out: Path, map: str, res: int, nets: dict, label: str, evader_checkpoint: str | None,
                       pursuer_checkpoint: str | None, sol, horizon: int, test_games: int,
                       search: int = 0) -> tuple[dict, str]:
    """The trained pair's two-sided figures on the cell game and ``test_games`` held-out offset
    games (:func:`learners.distill.pair_figures`), beside the SMP pair's on the same games when
    both checkpoints are given, and (``search`` > 0, key ``search``) the pair playing the search of
    that depth (:mod:`learners.search`); ``held_region.png``: the held region of the SMP pursuer
    (if any) and of the trained one."""
    from learners.distill import pair_figures
    from learners.nets import NetPolicy
    from learners.search import SearchSettings, solution_players
    from pe_game.analysis.exploit import exploitability
    from pe_game.analysis.exploit_plots import plot_held_region
    from pe_game.analysis.plots import save_figure
    from pe_game.maps import load_map
    from pe_game.policies import PolicyContext, make_policy

    if (evader_checkpoint is None) != (pursuer_checkpoint is None):
        raise ValueError("evader_checkpoint and pursuer_checkpoint: give both SMPs or neither")
    game_map = load_map(map)
    pairs = {"policy": {a: NetPolicy(net, a, f"{label}-{a}") for a, net in nets.items()}}
    if evader_checkpoint is not None:
        pairs["smp"] = {a: make_policy({"kind": "smp", "checkpoint": ck}, PolicyContext(a, game_map, res))
                        for a, ck in (("evader", evader_checkpoint), ("pursuer", pursuer_checkpoint))}
    if search:
        players = solution_players(nets, sol, SearchSettings(search))
        pairs["search"] = {a: NetPolicy(net, a, f"{label}-{a}-search{search}") for a, net in players.items()}
    figures = {k: pair_figures(sol, p["evader"], p["pursuer"], test_games, horizon) for k, p in pairs.items()}
    shown = [k for k in ("smp", "policy") if k in pairs]
    held = [exploitability(sol, pairs[k]["evader"], pairs[k]["pursuer"], horizon=horizon) for k in shown]
    names = {"smp": "SMP pursuer", "policy": f"{label} pursuer"}
    png = save_figure(plot_held_region(held, [names[k] for k in shown]), out / "held_region.png")
    write_json_atomic(out / "figures.json", figures)
    return figures, str(png.resolve())


def step_distill(out: Path, map: str, res: int, evader_checkpoint: str | None = None,
                 pursuer_checkpoint: str | None = None, preset: str | None = None, test_games: int = 32,
                 settings: dict | None = None, seed: int | None = None, preset_settings: dict | None = None,
                 search: int = 0) -> dict:
    """Both players distilled from the exact solution (``pe-game train distill``: settings of
    ``preset`` in ``learners/presets/distill.toml``, None = the defaults, then ``settings``, then
    ``seed``), then the distilled pair's two-sided figures, beside the SMP pair of the same game
    when its checkpoints are given, and playing the search of depth ``search`` (:func:`_two_sided_figures`)."""
    import torch

    from learners.distill import train
    from learners.reproduce.trainers import configure

    torch.set_num_threads(1)
    cfg = configure("distill", preset, settings, preset_settings, map=map, res=res)
    cfg = cfg if seed is None else replace(cfg, seed=seed)
    result = train(cfg, out / "run", overwrite=True, progress=False)
    figures, png = _two_sided_figures(out, map, res, result.nets, "distilled", evader_checkpoint, pursuer_checkpoint,
                                      result.solution, cfg.horizon, test_games, search)
    return {"map": map, "res": res, "trainer": "distill", "preset": preset, "seconds": round(result.seconds, 1),
            "epochs": result.summary["epochs"], "best_epoch": result.best["epoch"], "test_games": test_games,
            "policy": figures["policy"], "smp": figures.get("smp"), "search_depth": search, "search": figures.get("search"),
            "figures": {"held_region": png, "curve": str((out / "run" / "curve.png").resolve())}}


def step_minimax(out: Path, map: str, res: int, evader_checkpoint: str | None = None,
                 pursuer_checkpoint: str | None = None, preset: str | None = None, test_games: int = 32,
                 settings: dict | None = None, seed: int | None = None, preset_settings: dict | None = None,
                 search: int = 0) -> dict:
    """Both players from play alone (``pe-game train minimax``: ``preset`` of
    ``learners/presets/minimax.toml``, then ``settings``, then ``seed``); its ``best/`` pair (the
    measured round of least population gap, chosen without the oracle) gets the same two-sided figures as the distilled one."""
    import torch

    from learners.minimax import train
    from learners.reproduce.trainers import configure
    from pe_game.solver import solve

    torch.set_num_threads(1)
    cfg = configure("minimax", preset, settings, preset_settings, map=map, res=res)
    cfg = cfg if seed is None else replace(cfg, seed=seed)
    result = train(cfg, out / "run", overwrite=True, progress=False)
    sol = solve(map, res, rule=cfg.rule, pursuer_stay=cfg.pursuer_stay)
    figures, png = _two_sided_figures(out, map, res, result.best_nets, "minimax", evader_checkpoint,
                                      pursuer_checkpoint, sol, cfg.horizon, test_games, search)
    return {"map": map, "res": res, "trainer": "minimax", "preset": preset, "seconds": round(result.seconds, 1),
            "rounds": cfg.rounds, "best_round": result.best["round"], "test_games": test_games,
            "policy": figures["policy"], "smp": figures.get("smp"), "search_depth": search, "search": figures.get("search"),
            "figures": {"held_region": png, "curve": str((out / "run" / "curve.png").resolve())}}


def _generated_maps(folder: Path, seed: int, count: int, sizes: list[tuple[int, int]]) -> list:
    """Maps ``0 .. count - 1`` of ``seed`` (:func:`pe_game.mapgen.generate_maps`, default density)
    written to ``folder`` as ``NAME.toml``; other map files there (of an earlier run) are removed,
    since the trainer reads every map file of the folder."""
    from pe_game import mapgen

    maps = mapgen.generate_maps(count, seed, sizes)
    names = {m.name for m in maps}
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.glob("*.toml"):
        if stale.stem not in names:
            stale.unlink()
    for m in maps:
        write_text_atomic(folder / f"{m.name}.toml", m.to_toml())
    return maps


def generalist_preset(preset: str | None) -> dict:
    """The settings of ``preset`` in ``learners/presets/generalist.toml`` (None: none); a bad name is one line."""
    from learners.config import load_presets
    from learners.generalist.cli import PRESETS
    from learners.reproduce.trainers import named_preset

    return {} if preset is None else named_preset(load_presets(PRESETS), preset, PRESETS.name, "generalist")


def _generalist_config(data: Path, val: Path, heldout: Path, preset: str | None, settings: dict | None,
                       preset_settings: dict | None = None):
    """:class:`learners.generalist.config.GeneralistConfig` on these folders: the defaults, then
    ``preset`` (``preset_settings`` if given, else :func:`generalist_preset`), then ``settings``."""
    from learners.config import with_settings
    from learners.generalist.config import GeneralistConfig

    cfg = GeneralistConfig(data=str(data), val=str(val), heldout=str(heldout))
    if preset is not None:
        table = generalist_preset(preset) if preset_settings is None else preset_settings
        cfg = with_settings(cfg, table, f"generalist: preset {preset}:")
    return with_settings(cfg, settings or {}, "generalist: settings:").validate()


def step_generalist(out: Path, sizes: list, train: dict, val: dict, heldout: dict, offset_games: int = 2,
                    preset: str | None = None, settings: dict | None = None, preset_settings: dict | None = None,
                    network_version: str | None = None, search: int = 0) -> dict:
    """One map-conditioned network per player on generated maps (``pe-game maps generate``,
    ``pe-game dataset multimap``, ``pe-game train generalist``), in ``out``: ``maps/train``,
    ``maps/val``, ``maps/heldout`` (maps ``0 .. count - 1`` of each ``{"seed", "count"}``, sizes
    drawn from ``sizes``), ``data/`` (the multimap data set of the training maps with
    ``offset_games`` shifted-lattice games per map, built inline), ``run/`` (the training run of
    ``preset`` (its ``preset_settings``) then ``settings``, with ``eval.json`` / ``eval.md``;
    ``network_version`` only keys the cache to the network's version). The pair is measured by
    :func:`learners.generalist.cli.write_evaluation` on training, held-out and the four thesis maps,
    as networks and (``search`` > 0) playing the search of that depth; returns each set's summary
    (``sets``, a list in the evaluation's order) and the per-thesis-map rows (exact figures at the
    cell centres; ``thesis_maps_search`` with the search)."""
    import torch

    from learners import multimap
    from learners.executors import InlineExecutor
    from learners.generalist.cli import write_evaluation
    from learners.generalist.training import train as train_generalist

    torch.set_num_threads(1)
    sizes = [tuple(int(v) for v in s) for s in sizes]
    maps = {name: _generated_maps(out / "maps" / name, int(spec["seed"]), int(spec["count"]), sizes)
            for name, spec in (("train", train), ("val", val), ("heldout", heldout))}
    manifest = multimap.build(out / "data", maps["train"], multimap.MultimapSettings(offset_games=offset_games),
                              InlineExecutor(), overwrite=True, log=lambda *a: None)
    cfg = _generalist_config(out / "data", out / "maps" / "val", out / "maps" / "heldout", preset, settings, preset_settings)
    res = train_generalist(cfg, out / "run", overwrite=True, progress=False)
    if res.interrupted:  # a Ctrl-C during training: stop the run rather than cache a shortened step
        raise KeyboardInterrupt("generalist: training interrupted")
    report = write_evaluation(res, cfg, out / "run", thesis=True, search=search)
    keep = ("map", "free_cells", "nash_conv", "evader_gap", "pursuer_gap", "hold", "leaks", "evader_optimal",
            "pursuer_optimal", "evader_optimal_nontrivial", "pursuer_optimal_nontrivial")
    return {"preset": preset, "maps": {k: {"seed": int(v["seed"]), "count": int(v["count"])}
                                       for k, v in (("train", train), ("val", val), ("heldout", heldout))},
            "sizes": [list(s) for s in sizes], "offset_games": offset_games, "data": multimap.summarize(manifest),
            "train_maps": report["train_maps"], "horizon": cfg.horizon, "best": res.best,
            "seconds": round(res.seconds, 1), "sets": [{"set": k, **v} for k, v in report["summary"].items()],
            "thesis_maps": [{k: r[k] for k in keep if k in r} for r in report["sets"]["thesis maps"]],
            "search": search, "thesis_maps_search": [{k: r[k] for k in keep if k in r}
                                                     for r in report["sets"].get(f"thesis maps, search {search}", [])],
            "figures": {"curve": str((out / "run" / "curve.png").resolve())}}
