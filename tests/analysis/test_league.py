"""League tables: one pair is `pe-game evaluate` of its scenario, DMP play lies on the value and
bounds every pursuer, the same file gives the same report bytes, the cache resumes, bad files fail
in one line naming the field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pe_game.analysis.league import LeagueError, load_league, pair_scenario, run_league
from pe_game.analysis.league_report import league_summary, write_league_report
from pe_game.cli import main

ENV1_LOOP = ("[[1, 1], [2, 1], [3, 1], [3, 2], [3, 3], [3, 4], [3, 5], [3, 6], [3, 7], [2, 7], [1, 7], "
             "[1, 6], [1, 5], [1, 4], [1, 3], [1, 2]]")
HEAD = """name = "small"
map = "env1"
res = 1
games = {games}
horizon = {horizon}
seed = 3
[initial]
mode = "{mode}"
[exploit]
horizon = 40
offsets = {offsets}
"""
SIDES = """
[[evaders]]
label = "DMP"
kind = "dmp"
[[evaders]]
label = "random"
kind = "random"
[[evaders]]
label = "loop"
kind = "loop"
loop = {loop}
[[pursuers]]
label = "DMP"
kind = "dmp"
[[pursuers]]
label = "random"
kind = "random"
[[pursuers]]
label = "exact"
kind = "dmp"
offsets = "exact"
"""


def _league(tmp_path: Path, sides: str = SIDES, games: int | str = 60, horizon: int = 80, mode: str = "visible-cells",
            offsets: int = 0, name: str = "l.toml") -> Path:
    """A league file; ``sides`` may start with top-level keys, up to a line ``---``."""
    path = tmp_path / name
    top, _, sides = sides.rpartition("---\n")
    path.write_text(top + HEAD.format(games=games, horizon=horizon, mode=mode, offsets=offsets)
                    + sides.format(loop=ENV1_LOOP))
    return path


def test_one_pair_equals_pe_game_evaluate_of_its_scenario(tmp_path, capsys):
    """Game for game, with the same seed: a stochastic evader against a stochastic pursuer."""
    one = '[[evaders]]\nlabel = "r"\nkind = "random"\n[[pursuers]]\nlabel = "r"\nkind = "random"\n'
    league = _league(tmp_path, one, games=50, horizon=30)
    scenario = tmp_path / "s.toml"
    scenario.write_text(HEAD.split("[exploit]")[0].format(games=50, horizon=30, mode="visible-cells")
                        + '[evader]\nkind = "random"\n[pursuer]\nkind = "random"\n')
    assert main(["league", str(league), "--out", str(tmp_path / "L")]) == 0
    assert main(["evaluate", str(scenario), "--out", str(tmp_path / "E"), "--no-plots"]) == 0
    capsys.readouterr()
    pair = json.loads((tmp_path / "L/report/report.json").read_text())["pairs"][0]
    ev = json.loads((tmp_path / "E/report.json").read_text())
    assert pair["escape"] == ev["per_game"]["escape"]
    assert pair["mean_time_in_view"] == ev["mean_escape"]
    assert pair["confusion"] == ev["confusion"] and pair["escaped"] == ev["escaped"]
    assert pair["illegal_moves"] == ev["illegal_moves"]
    summary = json.loads((tmp_path / "L/report/report.json").read_text())
    assert summary["initial_states"] == ev["per_game"]["initial"]
    assert pair_scenario(load_league(league), *(load_league(league).side(a)[0] for a in ("evader", "pursuer"))
                         ).describe()["initial"] == {"mode": "visible-cells"}


def test_dmp_pair_lies_on_the_value_and_bounds_every_pursuer(tmp_path):
    run = run_league(load_league(_league(tmp_path)))
    s = league_summary(run)
    value = s["value"]["mean_time_in_view"]
    ev, pu = s["evaders"], s["pursuers"]
    dmp_row = s["payoff"][ev.index("DMP")]
    assert dmp_row[pu.index("DMP")] == value
    assert all(v <= value + 1e-9 for v in dmp_row)  # every pursuer, against the optimal evader
    assert max(dmp_row) == value  # the DMP pursuer (and the exact one, at the centres) reach it
    assert s["checks"] == {"dmp_pair_on_value": True, "no_pursuer_above_value_against_dmp_evader": True}
    assert s["payoff"][ev.index("random")][pu.index("DMP")] >= value  # the DMP pursuer bounds from below
    H = run.league.base.horizon
    per_game = np.minimum(np.where(run.starts.value < 0, H, run.starts.value), H)
    assert value == round(float(per_game.mean()), 6)


def test_off_the_centres_the_value_is_the_exact_game_and_the_exact_pair_plays_it(tmp_path):
    exact = 'label = "exact"\nkind = "dmp"\noffsets = "exact"\n'
    sides = f'[[evaders]]\n{exact}[[pursuers]]\n{exact}[[pursuers]]\nlabel = "DMP"\nkind = "dmp"\n'
    run = run_league(load_league(_league(tmp_path, sides, games=30, mode="perturbed")))
    s = league_summary(run)
    assert s["payoff"][0][0] == s["value"]["mean_time_in_view"]
    assert s["checks"] == {"dmp_pair_on_value": True, "no_pursuer_above_value_against_dmp_evader": True}
    assert s["payoff"][0][1] != s["payoff"][0][0]  # the cell DMP pursuer is not optimal off the centres
    assert not np.array_equal(run.starts.value, run.starts.truth)  # some starts differ from their cells


def test_same_file_and_seed_give_the_same_report_bytes_cached_or_not(tmp_path, capsys):
    league = _league(tmp_path, offsets=2)
    for out in ("a", "b", "a"):  # fresh, fresh elsewhere, then all from the cache
        assert main(["league", str(league), "--out", str(tmp_path / out)]) == 0
    assert "0 pairs played, 9 from the cache" in capsys.readouterr().out
    files = sorted(p.name for p in (tmp_path / "a/report").iterdir())
    assert {"report.json", "report.md", "report.html", "payoff.png", "escape.png"} <= set(files)
    for name in files:
        assert (tmp_path / "a/report" / name).read_bytes() == (tmp_path / "b/report" / name).read_bytes(), name


def test_the_cache_resumes_and_replays_only_what_changed(tmp_path):
    league = load_league(_league(tmp_path))
    first = run_league(league, tmp_path / "cache")
    assert (first.played, first.cached) == (9, 0)
    pairs = sorted((tmp_path / "cache/pairs").iterdir())
    pairs[0].unlink()  # a run killed before this pair was written
    pairs[1].write_text("{not json")  # a torn or foreign file counts as absent
    again = run_league(league, tmp_path / "cache")
    assert (again.played, again.cached) == (2, 7)
    assert again.pairs == first.pairs
    moved = load_league(_league(tmp_path, SIDES.replace('kind = "random"', 'kind = "random"\nseed = 5', 1)))
    third = run_league(moved, tmp_path / "cache")
    assert (third.played, third.cached) == (3, 6)  # the changed evader's row only


def test_exploitability_and_opponents_per_policy(tmp_path):
    s = league_summary(run_league(load_league(_league(tmp_path, offsets=2))))
    by = {(p["agent"], p["label"]): p for p in s["policies"]}
    assert by[("evader", "DMP")]["exploitability"]["mean_gap"] == 0
    assert by[("pursuer", "DMP")]["exploitability"]["mean_gap"] == 0
    assert by[("pursuer", "random")]["exploitability"]["mean_gap"] > 0
    assert by[("pursuer", "exact")]["exploitability"]["offsets"]["mean"] == 0  # optimal off the centres too
    assert by[("pursuer", "DMP")]["exploitability"]["offsets"]["games"] == 2
    assert by[("evader", "DMP")]["best_opponent"]["label"] == "random"  # escapes the random pursuer fastest
    assert by[("pursuer", "random")]["worst_opponent"]["label"] == "DMP"


def test_report_folder_holds_the_tables(tmp_path):
    run = run_league(load_league(_league(tmp_path)))
    write_league_report(run, tmp_path / "r", plots=False)
    md = (tmp_path / "r/report.md").read_text()
    assert "| evader \\ pursuer | DMP | random | exact | row mean |" in md
    assert "Checks" in md and "holds" in md
    assert "<table>" in (tmp_path / "r/report.html").read_text()


BAD = [
    ("dup", SIDES.replace('label = "random"', 'label = "DMP"', 1), "evaders[1].label' = 'DMP': duplicate label"),
    ("empty", "pursuers = []\n---\n" + SIDES.split("[[pursuers]]")[0], "key 'pursuers' = []: needs at least one pursuer"),
    ("none", SIDES.split("[[pursuers]]")[0], "key 'pursuers' = None: needs at least one pursuer"),
    ("agent", SIDES + '[[pursuers]]\nlabel = "walker"\nkind = "loop"\nloop = {loop}\n',
     "pursuers[3] (label 'walker'): policy kind 'loop' plays the evader only"),
    ("kind", SIDES + '[[pursuers]]\nlabel = "k"\nkind = "nosuch"\n', "pursuers[3] (label 'k'): field 'kind' = 'nosuch'"),
    ("human", SIDES + '[[evaders]]\nlabel = "me"\nkind = "human"\n', "evaders[3].kind' = 'human'"),
    ("label", SIDES.replace('label = "loop"', 'label = "a|b"'), "evaders[2].label' = 'a|b'"),
]


@pytest.mark.parametrize(("case", "sides", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_leagues_fail_in_one_line_naming_the_field(tmp_path, capsys, case, sides, message):
    path = _league(tmp_path, sides)
    assert main(["league", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(path) in err and message in err, err
    assert not (tmp_path / "o").exists()  # refused before anything was played or written


@pytest.mark.parametrize(("edit", "message"), [
    (lambda t: t.replace("offsets = 0", "offsets = -1"), "key 'exploit.offsets' = -1"),
    (lambda t: "colour = 1\n" + t, "key 'colour' = 1: unknown key"),
    (lambda t: t.replace("res = 1", 'res = "x"'), "key 'res' = 'x'"),
    (lambda t: t.replace('mode = "visible-cells"', 'mode = "nowhere"'), "key 'initial.mode' = 'nowhere'"),
])
def test_bad_keys_name_the_key(tmp_path, edit, message):
    path = tmp_path / "b.toml"
    path.write_text(edit(_league(tmp_path).read_text()))
    with pytest.raises(LeagueError, match="b.toml") as info:
        load_league(path)
    assert message in str(info.value)


def test_a_missing_league_file_is_one_line(tmp_path):
    with pytest.raises(LeagueError, match="league file not found"):
        load_league(tmp_path / "nope.toml")


def test_python_policies_run_only_when_allowed_and_their_file_keys_the_cache(tmp_path, capsys):
    code = tmp_path / "mine.py"
    code.write_text("from pe_game.policies.builtin import RandomPolicy\n\n\ndef make(params, ctx):\n"
                    "    return RandomPolicy(ctx, seed=1)\n")
    mine = '[[evaders]]\nlabel = "mine"\nkind = "python"\ncallable = "mine.py:make"\n'
    path = _league(tmp_path, mine + '[[pursuers]]\nlabel = "DMP"\nkind = "dmp"\n', games=10, horizon=20)
    assert main(["league", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "--allow-python" in capsys.readouterr().err
    assert run_league(load_league(path, allow_python=True), tmp_path / "c").played == 1
    assert run_league(load_league(path, allow_python=True), tmp_path / "c").played == 0
    code.write_text(code.read_text().replace("seed=1", "seed=2"))
    assert run_league(load_league(path, allow_python=True), tmp_path / "c").played == 1
