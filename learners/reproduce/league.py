"""The league section of ``pe-game reproduce``: the built-in league of a map at resolution 1
(``scenarios/MAP/res1/league.toml``, :mod:`pe_game.analysis.league`) played with the networks the
run trained.

:func:`league_steps` plans one step ``league/MAP/res1`` per map of ``Budget.league_maps`` once
the training steps ran: each learned entry of the league whose label :data:`NETWORKS` maps to a
step of the plan plays that step's network (the step is a dependency); one whose step is not in
the plan (the best RL variant and min-max RL on env3 in ``--full``, the best variant in
``--quick``) is reported missing with its ``train`` command. :func:`step_league` writes the
league's report and cache into its step folder; :func:`league_rows` gives the report section.
"""

from __future__ import annotations

from pathlib import Path

from learners.reproduce.pipeline import Step

#: ``(agent, league label) -> step`` of the network that plays it (``{map}``: the map).
NETWORKS = {
    ("evader", "SMP"): "smp/{map}/res1/evader",
    ("pursuer", "SMP"): "smp/{map}/res1/pursuer",
    ("pursuer", "RMP"): "rl/{map}/rmp",
    ("pursuer", "IRMP"): "rl/{map}/irmp",
    ("pursuer", "MRMP"): "rl/{map}/mrmp",
    ("pursuer", "best"): "rl/{map}/best",
    ("evader", "distill"): "distill/{map}/res1",
    ("pursuer", "distill"): "distill/{map}/res1",
    ("evader", "minimax"): "minimax/{map}/res1",
    ("pursuer", "minimax"): "minimax/{map}/res1",
}


def league_file(map: str) -> Path:
    """The built-in league of ``map`` at resolution 1."""
    from pe_game.resources import scenarios_dir

    return scenarios_dir() / map / "res1" / "league.toml"


def checkpoint_of(step: str, result: dict) -> str:
    """Where a training step's result keeps its network: an SMP's file, an RL run's
    ``best.safetensors``, a two-sided run's ``best/`` folder."""
    if "checkpoint" in result:
        return result["checkpoint"]
    if step.startswith("rl/"):
        return str(Path(result["curve_png"]).parent / "best.safetensors")
    return str(Path(result["figures"]["curve"]).parent / "best")


def league_step_names(budget, maps: list[str] | None) -> list[str]:
    """The league steps of the plan (for ``--force``)."""
    return [f"league/{m}/res1" for m in budget.league_maps if maps is None or m in maps]


def league_steps(results: dict, budget, maps: list[str] | None) -> list[Step]:
    """One league step per map of ``budget.league_maps`` whose resolution-1 game the plan solved."""
    from pe_game.analysis.league import file_digest, load_league

    steps = []
    for m in budget.league_maps:
        if (maps is not None and m not in maps) or f"solve/{m}/res1" not in results:
            continue
        path = league_file(m)
        league = load_league(path)
        checkpoints: dict[str, dict] = {"evader": {}, "pursuer": {}}
        deps = []
        for agent in ("evader", "pursuer"):
            for entry in league.side(agent):
                step = NETWORKS.get((agent, entry.label), "").format(map=m)
                if not step or "checkpoint" not in entry.spec:
                    continue
                checkpoints[agent][entry.label] = checkpoint_of(step, results[step]) if step in results else None
                deps += [step] if step in results else []
        kwargs = {"map": m, "league_sha256": file_digest(path), "checkpoints": checkpoints,
                  "settings": dict(budget.league_settings)}
        steps.append(Step(f"league/{m}/res1", "learners.reproduce.league:step_league", kwargs,
                          tuple(dict.fromkeys(deps))))
    return steps


def step_league(out: Path, map: str, league_sha256: str, checkpoints: dict, settings: dict | None = None) -> dict:
    """Play the built-in league of ``map`` with these ``checkpoints`` (``settings``: dotted keys of the
    league file replaced, e.g. ``games``); its report in ``out/report``, its cache in ``out/cache``."""
    from pe_game.analysis.league import load_league, run_league
    from pe_game.analysis.league_report import write_league_report

    league = load_league(league_file(map), checkpoints, overrides=settings)
    run = run_league(league, out / "cache")
    summary = write_league_report(run, out / "report")
    keep = ("league", "evaders", "pursuers", "value", "payoff", "escape_rate", "policies", "thesis_cells", "checks",
            "missing")
    report = out / "report"
    return {"map": map, **{k: summary[k] for k in keep}, "games": summary["definition"]["games_played"],
            "figures": {k: str((report / f"{k}.png").resolve()) for k in ("payoff", "escape")},
            "report": str((report / "report.md").resolve())}


def _opponent(o: dict | None) -> str | None:
    return None if o is None else f"{o['label']} ({o['mean_time_in_view']:.2f})"


def league_rows(results: dict) -> list[dict]:
    """The report section: per league, the value row, then one row per policy (the first row
    carries the two heat maps)."""
    rows = []
    for name, r in results.items():
        if not name.startswith("league/"):
            continue
        v = r["value"]
        rows.append({"map": r["map"], "side": "value", "label": "DMP pair (optimal play)", "games": r["games"],
                     "mean_time_in_view": v["mean_time_in_view"], "escape_rate": v["escape_rate"],
                     "figures": dict(r["figures"])})
        for p in r["policies"]:
            row = {"map": r["map"], "side": p["agent"], "label": p["label"], "games": r["games"]}
            if p["status"] == "missing":
                rows.append(row | {"status": p["missing"].rpartition("; ")[2] if p.get("train") else "missing"})
                continue
            x = p["exploitability"]
            off = x.get("offsets") or {}
            rows.append(row | {"policy": p["name"], "mean_time_in_view": p["mean_time_in_view"],
                               "escape_rate": p["escape_rate"], "best": _opponent(p["best_opponent"]),
                               "worst": _opponent(p["worst_opponent"]), "mean_gap": x["mean_gap"],
                               "offsets_gap": off.get("mean"), "status": "played"})
    return rows


#: The section's title, note and columns in the reproduce report.
TITLE = "League tables: every evader against every pursuer (beyond the thesis)"
NOTE = ("The built-in league of each map (`scenarios/MAP/res1/league.toml`, `pe-game league`) with this run's "
        "networks: each policy's mean time in view and escape rate over the league's opponents, the opponent it "
        "scores best and worst against, and its exact exploitability (mean gap to the best response at the cell "
        "centres and over shifted-lattice games, H and the games as the league file sets them). The value row is optimal play from the same starts. "
        "The heat maps hold every pair; the step folder's `report/report.md` has the full tables.")
COLUMNS = [("map", "map"), ("side", "side"), ("label", "label"), ("policy", "policy"), ("games", "games per pair"),
           ("mean_time_in_view", "mean time in view"), ("escape_rate", "escape rate"), ("best", "best opponent"),
           ("worst", "worst opponent"), ("mean_gap", "mean gap"), ("offsets_gap", "offsets mean gap"),
           ("status", "status")]
