"""The report of a league (:mod:`pe_game.analysis.league`): JSON, Markdown, HTML and PNG heat maps.

:func:`league_summary` turns a :class:`~pe_game.analysis.league.LeagueRun` into one JSON-able dict
(no timings, no dates, no cache state: the same league file and seed give the same bytes, whether
its pairs were played or read from the cache); :func:`write_league_report` writes the report folder
whole (:func:`pe_game.atomic.atomic_folder`): ``report.json``, ``report.md``, ``report.html`` (the
figures embedded) and the heat maps ``payoff.png`` (mean time in view) and ``escape.png`` (escape
rate). Rows are evaders, columns pursuers.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from pe_game.analysis.league import SIDES, LeagueRun, capped
from pe_game.analysis.report import environment_info

#: The scenario files of a map's built-in folder that the thesis reports, and what each pairs.
THESIS_SCENARIOS = ("evader", "pursuer", "simultaneous", "generalization")
FIGURES = {"payoff": "payoff.png", "escape": "escape.png"}
DEFINITIONS = [
    ("mean time in view", "the escape length of a game, a game without escape within the horizon counting as "
     "the horizon, averaged over the league's start states (time steps); the pursuer wants it high, the evader low"),
    ("escape rate", "share of the games that end in an escape within the horizon"),
    ("value", "the same average under optimal play of both (the DMP pair): min(E, horizon) of each start, with E "
     "of the start's cells, or of the exact shifted-lattice game for a start off its cell centre (where the "
     "optimal DMPs are `dmp` with `offsets = \"exact\"`)"),
    ("best / worst opponent", "the opponent a policy scores best / worst against: the lowest / highest mean time "
     "in view for an evader, the highest / lowest for a pursuer"),
    ("mean gap", "exact exploitability: the mean over the visible cell states of what a best-responding opponent "
     "gains against the policy in the H-step game (time steps; 0 = optimal in every state); *offsets*: its mean "
     "and sd over shifted-lattice games from perturbed starts"),
    ("held / caught", "pursuer: share of the infinite-E states it keeps in sight forever against every evader; "
     "evader: share of the finite-E states where some pursuer keeps it in sight forever"),
]


def _mean(values) -> float | None:
    values = [v for v in values if v is not None]
    return round(float(np.mean(values)), 6) if values else None


def _opponents(agent: str, scores: list[tuple[str, float]]) -> tuple[dict | None, dict | None]:
    """(best, worst) opponent of a policy of ``agent`` from ``(opponent, its mean time in view)``."""
    if not scores:
        return None, None
    sign = -1.0 if agent == "evader" else 1.0  # an evader scores best at the lowest time in view
    best = max(scores, key=lambda s: sign * s[1])  # the first of ties, in the league's order
    worst = min(scores, key=lambda s: sign * s[1])
    return ({"label": best[0], "mean_time_in_view": best[1]}, {"label": worst[0], "mean_time_in_view": worst[1]})


def _policy_rows(run: LeagueRun) -> list[dict]:
    rows = []
    for agent in SIDES:
        for p in run.players[agent]:
            e = p.entry
            row = {"agent": agent, "label": e.label, "kind": e.spec["kind"], "spec": e.spec, "train": e.train,
                   "status": "missing" if p.policy is None else "played"}
            if p.policy is None:
                rows.append(row | {"missing": p.missing})
                continue
            mine = [r for k, r in run.pairs.items() if k[0 if agent == "evader" else 1] == e.label]
            other = "pursuer" if agent == "evader" else "evader"
            best, worst = _opponents(agent, [(r[other], r["mean_time_in_view"]) for r in mine])
            rows.append(row | {"name": p.policy.name, "mean_time_in_view": _mean(r["mean_time_in_view"] for r in mine),
                               "escape_rate": _mean(r["escape_rate"] for r in mine), "best_opponent": best,
                               "worst_opponent": worst, "exploitability": run.exploitability[(agent, e.label)]})
    return rows


def _scenario_key(scn, res: int) -> dict:
    """What a pair must share with a scenario file to be its cell (its policies aside)."""
    from pe_game.states import default_sd

    key = {k: v for k, v in scn.describe().items() if k not in ("name", "description", "evader", "pursuer")}
    init = dict(key["initial"])
    init.setdefault("replace", False)
    if init["mode"] == "perturbed":
        init.setdefault("sd", default_sd(res))
    if init["mode"] == "file":
        init["file"] = str((scn.base_dir / init["file"]).resolve())
    key["initial"] = init
    return key


def _spec_key(spec: dict) -> dict:
    """A spec without its checkpoint path: which networks play is the league's choice."""
    return {k: ("<checkpoint>" if k == "checkpoint" else v) for k, v in spec.items()}


def thesis_cells(run: LeagueRun) -> list[dict]:
    """The league's cells that are the thesis' scenarios: pairs whose game, games and policy kinds
    and parameters (checkpoint paths aside) equal those of a built-in scenario file of the map
    and resolution (``scenarios/MAP/resR/{evader,pursuer,simultaneous,generalization}.toml``)
    that carries the thesis' confusion matrix; with ours beside it."""
    from pe_game.analysis.scenario import load_scenario
    from pe_game.resources import scenarios_dir

    league = run.league
    scn = league.base
    folder = scenarios_dir() / scn.game_map.name / f"res{scn.res}"
    want = _scenario_key(scn, scn.res)
    out = []
    for kind in THESIS_SCENARIOS:
        path = folder / f"{kind}.toml"
        try:
            thesis = load_scenario(path) if path.is_file() else None
        except ValueError:
            thesis = None
        if thesis is None or not thesis.thesis.get("confusion") or _scenario_key(thesis, scn.res) != want:
            continue
        for (ev, pu), rec in run.pairs.items():
            e_spec = next(p.entry.spec for p in run.players["evader"] if p.label == ev)
            p_spec = next(p.entry.spec for p in run.players["pursuer"] if p.label == pu)
            if _spec_key(e_spec) == _spec_key(thesis.evader) and _spec_key(p_spec) == _spec_key(thesis.pursuer):
                x, y, z, w = thesis.thesis["confusion"]
                out.append({"scenario": kind, "file": f"{scn.game_map.name}/res{scn.res}/{kind}.toml",
                            "description": thesis.description, "evader": ev, "pursuer": pu,
                            "confusion": rec["confusion"], "off_diagonal": rec["off_diagonal"],
                            "thesis": {"X": x, "Y": y, "Z": z, "W": w}, "thesis_off_diagonal": y + z})
    return out


def _optimal(spec: dict, at_centres: bool) -> bool:
    """A ``dmp`` spec plays optimally from the league's starts: the exact one anywhere, the cell one
    (the default) when every start lies on cell centres."""
    return spec.get("kind") == "dmp" and (spec.get("offsets", "cell") == "exact" or at_centres)


def checks(run: LeagueRun) -> dict:
    """Two facts of optimal play, game by game against the value of each start: an optimal (DMP)
    evader against an optimal pursuer scores the value; no pursuer scores above it against an
    optimal evader (None where the league has no optimal policy on that side; see :func:`_optimal`)."""
    H = run.league.base.horizon
    value = capped(run.starts.value, H)
    dmp = {a: {p.label for p in run.players[a] if p.policy is not None and _optimal(p.entry.spec, run.starts.at_centres)}
           for a in SIDES}
    on_value, below = [], []
    for (ev, pu), rec in run.pairs.items():
        if ev not in dmp["evader"]:
            continue
        got = capped(np.asarray(rec["escape"]), H)
        below.append(bool((got <= value).all()))
        if pu in dmp["pursuer"]:
            on_value.append(bool((got == value).all()))
    return {"dmp_pair_on_value": all(on_value) if on_value else None,
            "no_pursuer_above_value_against_dmp_evader": all(below) if below else None}


def league_summary(run: LeagueRun) -> dict:
    """The JSON-able report of a league run (deterministic; see the module docstring)."""
    league, starts = run.league, run.starts
    scn = league.base
    H = scn.horizon
    ev = [p.label for p in run.players["evader"]]
    pu = [p.label for p in run.players["pursuer"]]
    value = capped(starts.value, H)
    value_mean = round(float(value.mean()), 6)

    def matrix(key):
        return [[run.pairs.get((e, p), {}).get(key) for p in pu] for e in ev]

    pairs = [rec | {"value": value_mean, "minus_value": round(rec["mean_time_in_view"] - value_mean, 6)}
             for rec in run.pairs.values()]
    definition = {k: v for k, v in scn.describe().items() if k not in ("name", "description", "evader", "pursuer")}
    return {
        "league": league.name,
        "description": league.description,
        "definition": definition | {"games_played": len(starts.states),
                                    "exploit": {"horizon": league.exploit_horizon, "offsets": league.offsets}},
        "evaders": ev,
        "pursuers": pu,
        "value": {"mean_time_in_view": value_mean,
                  "escape_rate": round(float(((starts.value >= 0) & (starts.value <= H)).mean()), 6)},
        "payoff": matrix("mean_time_in_view"),
        "escape_rate": matrix("escape_rate"),
        "policies": _policy_rows(run),
        "pairs": pairs,
        "thesis_cells": thesis_cells(run),
        "checks": checks(run),
        "missing": [p.missing for a in SIDES for p in run.players[a] if p.policy is None],
        "initial_states": [[round(float(v), 9) for v in row] for row in starts.states],
        "start_values": starts.value.tolist(),
        "versions": environment_info(deterministic=True),
    }


# -- figures -------------------------------------------------------------------------------------


def heatmap(matrix: list[list], rows: list[str], cols: list[str], title: str, fmt: str, value: float | None,
            cmap: str):
    """A heat map with the number in every cell (rows evaders, columns pursuers); empty cells
    (a missing policy) grey; ``value`` marked on the colour bar."""
    from pe_game.analysis.plots import pyplot

    plt = pyplot()
    data = np.array([[np.nan if v is None else float(v) for v in row] for row in matrix], dtype=np.float64)
    fig, ax = plt.subplots(figsize=(1.6 + 1.05 * max(len(cols), 2), 1.4 + 0.55 * max(len(rows), 2)),
                           layout="constrained")
    finite = data[np.isfinite(data)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if value is not None:
        lo, hi = min(lo, value), max(hi, value)
    hi = hi if hi > lo else lo + 1.0
    ax.imshow(np.where(np.isfinite(data), np.nan, 1.0), cmap="Greys", vmin=0, vmax=4, aspect="auto")
    im = ax.imshow(data, cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
    for (i, j), v in np.ndenumerate(data):
        if np.isfinite(v):
            shade = (v - lo) / (hi - lo)
            ax.text(j, i, format(v, fmt), ha="center", va="center", fontsize=8,
                    color="white" if shade < 0.35 else "black")
        else:
            ax.text(j, i, "missing", ha="center", va="center", fontsize=7, color="#555")
    ax.set_xticks(range(len(cols)), cols, rotation=35, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.set_xlabel("pursuer")
    ax.set_ylabel("evader")
    ax.set_title(title, fontsize=9)
    bar = fig.colorbar(im, ax=ax, fraction=0.05, pad=0.02)
    if value is not None:
        bar.ax.axhline(value, color="red", lw=1.5)
        bar.set_label(f"red line: value {format(value, fmt)}", fontsize=8)
    return fig


def write_figures(summary: dict, folder: Path) -> dict[str, Path]:
    """``payoff.png`` and ``escape.png`` of a summary, into ``folder``."""
    from pe_game.analysis.plots import save_figure

    name, d = summary["league"], summary["definition"]
    what = f"{d['games_played']} games per pair, horizon {d['horizon']}"
    figs = {
        "payoff": heatmap(summary["payoff"], summary["evaders"], summary["pursuers"],
                          f"{name}: mean time in view ({what})", ".2f", summary["value"]["mean_time_in_view"],
                          "viridis"),
        "escape": heatmap(summary["escape_rate"], summary["evaders"], summary["pursuers"],
                          f"{name}: escape rate ({what})", ".3f", summary["value"]["escape_rate"], "magma"),
    }
    return {k: save_figure(fig, Path(folder) / FIGURES[k]) for k, fig in figs.items()}


# -- text ----------------------------------------------------------------------------------------


def _num(v, fmt: str = ".2f") -> str:
    return "" if v is None else format(v, fmt)


def _matrix_table(summary: dict, key: str, fmt: str) -> tuple[list[str], list[list[str]]]:
    head = ["evader \\ pursuer"] + summary["pursuers"] + ["row mean"]
    rows = []
    for label, row in zip(summary["evaders"], summary[key], strict=True):
        rows.append([label] + [_num(v, fmt) for v in row] + [_num(_mean(row), fmt)])
    cols = list(zip(*summary[key], strict=True)) if summary[key] else []
    rows.append(["column mean"] + [_num(_mean(c), fmt) for c in cols] + [""])
    return head, rows


def _policy_table(summary: dict) -> tuple[list[str], list[list[str]]]:
    head = ["side", "label", "policy", "mean time in view", "escape rate", "best opponent", "worst opponent",
            "mean gap (centres)", "exploitable states", "mean gap (offsets)", "held / caught"]
    rows = []
    for p in summary["policies"]:
        if p["status"] == "missing":
            rows.append([p["agent"], p["label"], p["kind"], "missing"] + [""] * 7)
            continue
        x = p["exploitability"]
        off = x.get("offsets")
        held = x.get("held_share", x.get("caught_share"))
        rows.append([p["agent"], p["label"], p["name"], _num(p["mean_time_in_view"]), _num(p["escape_rate"], ".3f"),
                     f"{p['best_opponent']['label']} ({p['best_opponent']['mean_time_in_view']:.2f})",
                     f"{p['worst_opponent']['label']} ({p['worst_opponent']['mean_time_in_view']:.2f})",
                     f"{x['mean_gap']:.4g}", f"{100 * x['exploitable_share']:.1f} %",
                     f"{off['mean']:.4g} ± {off['sd']:.3g}" if off else "",
                     f"{100 * held:.1f} %"])
    return head, rows


def _pair_table(summary: dict) -> tuple[list[str], list[list[str]]]:
    head = ["evader", "pursuer", "mean time in view", "value", "minus value", "escape rate", "X / Y / Z / W",
            "illegal moves (evader / pursuer)"]
    rows = []
    for r in summary["pairs"]:
        c = r["confusion"]
        rows.append([r["evader"], r["pursuer"], _num(r["mean_time_in_view"]), _num(r["value"]),
                     f"{r['minus_value']:+.2f}", _num(r["escape_rate"], ".3f"),
                     f"{c['X']} / {c['Y']} / {c['Z']} / {c['W']}",
                     f"{r['illegal_moves']['evader']} / {r['illegal_moves']['pursuer']}"])
    return head, rows


def _thesis_table(summary: dict) -> tuple[list[str], list[list[str]]]:
    head = ["scenario", "evader", "pursuer", "X / Y / Z / W", "Y+Z", "thesis X / Y / Z / W", "thesis Y+Z"]
    rows = []
    for t in summary["thesis_cells"]:
        c, h = t["confusion"], t["thesis"]
        rows.append([t["scenario"], t["evader"], t["pursuer"], f"{c['X']} / {c['Y']} / {c['Z']} / {c['W']}",
                     str(t["off_diagonal"]), f"{h['X']} / {h['Y']} / {h['Z']} / {h['W']}",
                     str(t["thesis_off_diagonal"])])
    return head, rows


def _check_text(v) -> str:
    return "no such pair in the league" if v is None else ("holds" if v else "VIOLATED")


def report_blocks(summary: dict) -> list[tuple]:
    """The report as blocks (``("h1"|"h2"|"p", text)``, ``("table", head, rows)``, ``("img", key)``,
    ``("ul", items)``), rendered by :func:`render_markdown` and :func:`render_html`."""
    d, v, ch = summary["definition"], summary["value"], summary["checks"]
    x = d["exploit"]
    blocks = [("h1", f"League {summary['league']}")]
    if summary["description"]:
        blocks.append(("p", summary["description"]))
    blocks += [
        ("p", f"Map `{d['map']}` at resolution {d['res']}, rule `{d['rule']}`, pursuer "
              f"{'may' if d['pursuer_stay'] else 'may not'} stay; {len(summary['evaders'])} evaders x "
              f"{len(summary['pursuers'])} pursuers, {d['games_played']} games per pair (games = {d['games']}), "
              f"horizon {d['horizon']}, seed {d['seed']}, start states `{d['initial']}` (the same for every pair). "
              f"Exploitability: H = {x['horizon']}, {x['offsets']} offset games per policy."),
        ("p", f"Value under optimal play (the DMP pair) from these starts: mean time in view "
              f"**{v['mean_time_in_view']:.2f}**, escape rate **{v['escape_rate']:.3f}**."),
    ]
    if summary["missing"]:
        blocks += [("h2", "Missing policies (not played)"), ("ul", summary["missing"])]
    blocks += [("h2", "Mean time in view (rows evaders, columns pursuers)"), ("table", *_matrix_table(summary, "payoff", ".2f")),
               ("img", "payoff"),
               ("h2", "Escape rate"), ("table", *_matrix_table(summary, "escape_rate", ".3f")), ("img", "escape"),
               ("h2", "Per policy"), ("table", *_policy_table(summary)),
               ("h2", "Every pair beside the value"), ("table", *_pair_table(summary))]
    blocks.append(("h2", "The thesis' scenarios in this league"))
    if summary["thesis_cells"]:
        blocks.append(("table", *_thesis_table(summary)))
    else:
        blocks.append(("p", "No cell of this league is one of the thesis' scenarios of this map and resolution "
                            "(the generalization scenario starts off the centres: `[initial] mode = \"perturbed\"`)."))
    blocks += [("h2", "Checks"),
               ("ul", ["an optimal (DMP) evader against an optimal pursuer scores the value in every game: "
                       f"{_check_text(ch['dmp_pair_on_value'])}",
                       "no pursuer scores above the value against an optimal evader, in any game: "
                       f"{_check_text(ch['no_pursuer_above_value_against_dmp_evader'])}"]),
               ("h2", "Definitions"), ("ul", [f"**{t}**: {text}" for t, text in DEFINITIONS])]
    return blocks


def render_markdown(blocks: list[tuple]) -> str:
    out = []
    for b in blocks:
        if b[0] in ("h1", "h2"):
            out += [("# " if b[0] == "h1" else "## ") + b[1], ""]
        elif b[0] == "p":
            out += [b[1], ""]
        elif b[0] == "ul":
            out += [f"- {item}" for item in b[1]] + [""]
        elif b[0] == "img":
            out += [f"![{b[1]}]({FIGURES[b[1]]})", ""]
        else:
            _, head, rows = b
            out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            out += ["| " + " | ".join(r) + " |" for r in rows] + [""]
    return "\n".join(out)


def _inline(text: str) -> str:
    """Markdown's ``code`` and **bold** as HTML, the rest escaped."""
    parts = html.escape(text).split("`")
    text = "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
    parts = text.split("**")
    return "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))


def render_html(blocks: list[tuple], images: dict[str, bytes]) -> str:
    """A self-contained page; ``images`` maps figure keys to PNG bytes (embedded as data URIs)."""
    title = next((b[1] for b in blocks if b[0] == "h1"), "league")
    out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
           "<style>body{font-family:sans-serif;max-width:1300px;margin:2em auto}table{border-collapse:collapse}"
           "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}</style></head><body>"]
    for b in blocks:
        if b[0] in ("h1", "h2", "p"):
            out.append(f"<{b[0]}>{_inline(b[1])}</{b[0]}>")
        elif b[0] == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b[1]) + "</ul>")
        elif b[0] == "img":
            if b[1] in images:
                data = base64.b64encode(images[b[1]]).decode()
                out.append(f'<img alt="{b[1]}" src="data:image/png;base64,{data}">')
        else:
            _, head, rows = b
            out.append("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>")
            out += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows]
            out.append("</table>")
    return "\n".join(out + ["</body></html>"]) + "\n"


def write_league_report(run: LeagueRun, folder: str | Path, plots: bool = True) -> dict:
    """Write the report folder whole (``report.json``, ``report.md``, ``report.html``, and with
    ``plots`` the two heat maps); returns the summary."""
    from pe_game.atomic import atomic_folder, write_json_atomic, write_text_atomic

    summary = league_summary(run)
    blocks = report_blocks(summary)
    if not plots:
        blocks = [b for b in blocks if b[0] != "img"]
    with atomic_folder(folder) as stage:
        images = {k: p.read_bytes() for k, p in write_figures(summary, stage).items()} if plots else {}
        write_json_atomic(stage / "report.json", summary)
        write_text_atomic(stage / "report.md", render_markdown(blocks))
        write_text_atomic(stage / "report.html", render_html(blocks, images))
    return summary


__all__ = ["THESIS_SCENARIOS", "league_summary", "thesis_cells", "write_league_report"]
