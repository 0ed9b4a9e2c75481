"""Property tests of the file parsers: every drawn map or scenario table is either valid, or refused
with a one-line error of the parser's own ``ValueError`` subclass; nothing else is raised."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pe_game.analysis.scenario import (
    INITIAL_MODES,
    KNOWN_KEYS,
    Scenario,
    ScenarioError,
    parse_scenario,
)
from pe_game.maps import GameMap, MapError, parse_map

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.lists(st.integers(-3, 9), max_size=4), st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)
#: Numbers no count, distance or coordinate may be (a bool is no number either).
bad_numbers = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 1e308, True, "1", [1.0]])
side = st.one_of(st.integers(-1, 9), st.sampled_from([0, 1, 1000, 1001]), junk)


@st.composite
def rectangle(draw, height: int, width: int):
    """An axis-aligned rectangle inside the map (its vertices in order), often a valid obstacle."""
    y0, x0 = draw(st.integers(0, height - 1)), draw(st.integers(0, width - 1))
    y1, x1 = draw(st.integers(y0 + 1, height)), draw(st.integers(x0 + 1, width))
    return [[y0, x0], [y0, x1], [y1, x1], [y1, x0]]


MAP_CHANGES = ["none", "none", "none", "height", "width", "drop", "obstacles", "vertex", "off-map", "diagonal",
               "short", "close", "float", "name", "extra"]


@st.composite
def map_tables(draw):
    """A valid map table, then (often) one change drawn from :data:`MAP_CHANGES`."""
    height, width = draw(st.integers(1, 9)), draw(st.integers(1, 9))
    rects = draw(st.lists(rectangle(height, width), max_size=3))
    data = {"height": height, "width": width, "obstacles": rects}
    change = draw(st.sampled_from(MAP_CHANGES))
    poly = rects[draw(st.integers(0, len(rects) - 1))] if rects else None
    if change in ("height", "width"):
        data[change] = draw(side)
    elif change == "drop":
        del data[draw(st.sampled_from(["height", "width"]))]
    elif change == "obstacles":
        data["obstacles"] = draw(junk)
    elif change == "name":
        data["name"] = draw(st.one_of(st.sampled_from(["m", "env-1", "../x", "/abs", "a\x00b", "n" * 70]),
                                      st.text(max_size=8), junk))
    elif change == "extra":
        data[draw(st.sampled_from(["description", "colour", "obstacle"]))] = draw(junk)
    elif poly is not None:
        k = draw(st.integers(0, 3))
        if change == "vertex":
            poly[k] = draw(junk)
        elif change == "off-map":
            poly[k] = [poly[k][0] + draw(st.sampled_from([-20, 20])), poly[k][1]]
        elif change == "diagonal":
            poly[k] = [poly[k][0], poly[k][1] + 1]
        elif change == "short":
            poly.pop()
        elif change == "close":
            poly.append(list(poly[0]))
        elif change == "float":
            poly[k] = [poly[k][0] + 0.5, poly[k][1]]
    return data


def _one_line(exc: ValueError) -> None:
    assert "\n" not in str(exc) and str(exc), repr(exc)


@FAST
@given(map_tables())
def test_a_drawn_map_is_valid_or_a_one_line_map_error(data):
    try:
        game_map = parse_map(data, source="m.toml")
    except MapError as exc:
        _one_line(exc)
        assert str(exc).startswith("m.toml")
        return
    assert isinstance(game_map, GameMap)
    assert 1 <= game_map.height <= 1000 and 1 <= game_map.width <= 1000
    assert not game_map.blocked_cells().all()
    import tomllib

    again = parse_map(tomllib.loads(game_map.to_toml()), source="round-trip")
    assert again.geometry() == game_map.geometry()


@st.composite
def initial_tables(draw):
    """An ``[initial]`` table: a mode with the key it needs (often valid), and maybe an ``sd``."""
    mode = draw(mostly(st.sampled_from(INITIAL_MODES), st.sampled_from(["evil", 3, None])))
    out = {"mode": mode}
    if draw(st.booleans()):
        out["sd"] = draw(st.one_of(st.floats(0, 2), bad_numbers))
    if mode == "distance":
        out["distance"] = draw(st.one_of(st.floats(0, 3), bad_numbers))
    if mode == "list":
        row = st.lists(st.floats(0, 5), min_size=4, max_size=4)
        bad_row = st.one_of(st.lists(st.one_of(st.floats(0, 5), bad_numbers), min_size=4, max_size=4),
                            st.lists(st.floats(0, 5), max_size=6), junk)
        out["states"] = draw(st.one_of(st.lists(row, min_size=1, max_size=2), st.lists(bad_row, min_size=1, max_size=2),
                                       junk))
    if mode == "file":
        out["file"] = draw(st.one_of(st.sampled_from(["s.csv", "s.npy", "s.txt", "/etc/passwd", "."]), junk))
    if draw(st.integers(0, 9)) == 9:
        out[draw(st.sampled_from(["replace", "colour"]))] = draw(junk)
    return out


def mostly(valid: st.SearchStrategy, bad: st.SearchStrategy) -> st.SearchStrategy:
    """``valid`` three times in four, else ``bad``: a drawn table then often has one bad value only."""
    return st.integers(0, 3).flatmap(lambda k: valid if k < 3 else bad)


scenario_values = {
    "name": mostly(st.sampled_from(["s", "s-1.x"]), st.one_of(st.sampled_from(["../x", "a b", "", "n" * 65]), junk)),
    "description": mostly(st.text(max_size=8), junk),
    "map": mostly(st.just("env1"), st.one_of(st.sampled_from(["env9", "nope.toml", "../x.toml", "", "a\x00b"]), junk)),
    "res": mostly(st.integers(1, 2), st.one_of(st.sampled_from([0, -1, 65, 10**9, True, 1.0]), junk)),
    "rule": mostly(st.sampled_from(["thesis", "interior"]), st.one_of(st.just("evil"), junk)),
    "pursuer_stay": mostly(st.booleans(), junk),
    "rules": mostly(st.fixed_dictionaries({}, optional={"moves": st.sampled_from([4, 8]), "range": st.sampled_from([1, 2.5, 3]),
                                                        "rule": st.sampled_from(["thesis", "interior"])}),
                    st.one_of(st.fixed_dictionaries({"moves": st.sampled_from([6, 0, True, "8"])}),
                              st.fixed_dictionaries({"range": bad_numbers}), st.fixed_dictionaries({"slip": junk}), junk)),
    "games": mostly(st.one_of(st.integers(1, 5), st.just("thesis")),
                    st.one_of(st.sampled_from([0, -1, 10**6 + 1, 10**12, True, "all"]), junk)),
    "horizon": mostly(st.integers(1, 100_000), st.one_of(st.sampled_from([0, -1, 100_001, 10**12, True]), junk)),
    "seed": mostly(st.integers(0, 2**63), st.one_of(st.sampled_from([-1, True, "abc"]), junk)),
    "evader": mostly(st.sampled_from([{"kind": "dmp"}, {"kind": "random"}, "dmp"]),
                     st.one_of(st.sampled_from([{"x": 1}, {"kind": 3}, {"kind": "evil"}]), junk)),
    "pursuer": mostly(st.sampled_from([{"kind": "dmp"}, "random"]), st.one_of(st.just({"kind": "smp"}), junk)),
    "initial": mostly(initial_tables(), junk),
    "actions": mostly(st.sampled_from(["discrete", "continuous"]), st.one_of(st.just("hybrid"), junk)),
    "r_max": mostly(st.sampled_from([0.5, 1, 2.0]), st.one_of(st.sampled_from([0, 0.0]), bad_numbers, junk)),
    "output": mostly(st.fixed_dictionaries({}, optional={"trajectories": st.booleans(), "exact_truth": st.booleans()}),
                     st.one_of(st.fixed_dictionaries({"dir": junk}), st.fixed_dictionaries({"trajectories": junk}), junk)),
    "thesis": mostly(st.fixed_dictionaries({"confusion": st.lists(st.integers(0, 9), min_size=4, max_size=4)}),
                     st.one_of(st.fixed_dictionaries({"confusion": st.lists(st.integers(-1, 5), max_size=5)}), junk)),
}
assert set(scenario_values) == KNOWN_KEYS


@st.composite
def scenario_tables(draw):
    """A valid scenario table (DMPs on env1), then up to three keys set to drawn values (often valid)."""
    data = {"map": "env1", "evader": {"kind": "dmp"}, "pursuer": {"kind": "dmp"}}
    if draw(st.booleans()):  # the initial-state table has the most keys: draw it often
        data["initial"] = draw(scenario_values["initial"])
    for key in draw(st.lists(st.sampled_from(sorted(KNOWN_KEYS)), max_size=2, unique=True)):
        data[key] = draw(scenario_values[key])
    # hypothesis draws small integers first: "== 9" makes these rare, so that many tables are valid
    if draw(st.integers(0, 9)) == 9:
        data.pop(draw(st.sampled_from(["map", "evader", "pursuer"])))
    if draw(st.integers(0, 9)) == 9:
        data[draw(st.sampled_from(["colour", "Map", "out"]))] = draw(junk)
    return data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario_tables())
def test_a_drawn_scenario_is_valid_or_a_one_line_error(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("s")
    try:
        scenario = parse_scenario(data, folder / "s.toml")
    except ValueError as exc:
        assert isinstance(exc, ScenarioError | MapError), repr(exc)
        _one_line(exc)
        return
    assert isinstance(scenario, Scenario)
    assert (scenario.rules.rule, scenario.rules.pursuer_stay) == (scenario.rule, scenario.pursuer_stay)
    assert 1 <= scenario.res <= 64 and 1 <= scenario.horizon <= 100_000 and scenario.seed >= 0
    assert scenario.games == "thesis" or 1 <= scenario.games <= 1_000_000
    for key in ("sd", "distance"):
        if key in scenario.initial:
            assert math.isfinite(scenario.initial[key])
    for state in scenario.initial.get("states", []) if scenario.initial["mode"] == "list" else []:
        assert len(state) == 4 and all(math.isfinite(v) for v in state)
