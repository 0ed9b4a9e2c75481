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
side = st.one_of(st.integers(-1, 9), st.sampled_from([0, 1, 1000, 1001]), junk)


@st.composite
def rectangle(draw, height: int = 9, width: int = 9):
    """A rectilinear polygon: an axis-aligned rectangle (in or off the map), sometimes mangled."""
    y0, x0 = draw(st.integers(-1, height)), draw(st.integers(-1, width))
    y1, x1 = draw(st.integers(-1, height + 1)), draw(st.integers(-1, width + 1))
    poly = [[y0, x0], [y0, x1], [y1, x1], [y1, x0]]
    change = draw(st.sampled_from(["none", "none", "close", "drop", "diagonal", "float", "junk"]))
    if change == "close":
        poly.append(list(poly[0]))
    elif change == "drop":
        poly.pop()
    elif change == "diagonal":
        poly[1] = [y1, x1 + 1]
    elif change == "float":
        poly[2] = [y1 + 0.5, x1]
    elif change == "junk":
        poly[draw(st.integers(0, 3))] = draw(junk)
    return poly


@st.composite
def map_tables(draw):
    data = {"height": draw(side), "width": draw(side)}
    for key in ("height", "width"):
        if draw(st.integers(0, 9)) == 0:
            del data[key]
    data["obstacles"] = draw(st.one_of(st.lists(rectangle(), max_size=4), junk))
    if draw(st.booleans()):
        data["name"] = draw(st.one_of(st.sampled_from(["m", "env-1", "../x", "/abs", "a\x00b", "n" * 70]),
                                      st.text(max_size=8), junk))
    if draw(st.integers(0, 5)) == 0:
        data[draw(st.sampled_from(["description", "colour", "obstacle"]))] = draw(junk)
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


scenario_values = {
    "name": st.one_of(st.sampled_from(["s", "../x", "a b", ""]), junk),
    "description": st.one_of(st.text(max_size=8), junk),
    "map": st.one_of(st.sampled_from(["env1", "env9", "nope.toml", "../x.toml", "", "a\x00b"]), junk),
    "res": st.one_of(st.integers(-1, 3), st.sampled_from([64, 65, 10**9]), junk),
    "rule": st.one_of(st.sampled_from(["thesis", "interior", "evil"]), junk),
    "pursuer_stay": st.one_of(st.booleans(), junk),
    "games": st.one_of(st.integers(-1, 5), st.sampled_from(["thesis", 10**6, 10**6 + 1, 10**12]), junk),
    "horizon": st.one_of(st.integers(-1, 5), st.sampled_from([100_000, 100_001, 10**12]), junk),
    "seed": st.one_of(st.integers(-2, 5), junk),
    "evader": st.one_of(st.sampled_from([{"kind": "dmp"}, {"kind": "random"}, "dmp", {"x": 1}, {"kind": 3}]), junk),
    "pursuer": st.one_of(st.sampled_from([{"kind": "dmp"}, "random", {"kind": "smp"}]), junk),
    "initial": st.one_of(
        st.fixed_dictionaries({"mode": st.sampled_from(INITIAL_MODES + ("evil",))},
                              optional={"replace": st.one_of(st.booleans(), junk),
                                        "sd": st.one_of(st.floats(allow_nan=True), junk),
                                        "distance": st.one_of(st.floats(allow_nan=True), junk),
                                        "states": st.one_of(st.lists(st.lists(st.floats(allow_nan=True), max_size=5),
                                                                     max_size=3), junk),
                                        "file": st.one_of(st.sampled_from(["s.csv", "s.npy", "/etc/passwd"]), junk),
                                        "colour": junk}),
        junk),
    "output": st.one_of(st.fixed_dictionaries({}, optional={"trajectories": junk, "exact_truth": st.booleans(),
                                                            "dir": junk}), junk),
    "thesis": st.one_of(st.fixed_dictionaries({}, optional={"confusion": st.one_of(
        st.lists(st.integers(-1, 5), max_size=5), junk)}), junk),
}
assert set(scenario_values) == KNOWN_KEYS


@st.composite
def scenario_tables(draw):
    data = {"map": "env1", "evader": {"kind": "dmp"}, "pursuer": {"kind": "dmp"}}
    for key in draw(st.lists(st.sampled_from(sorted(KNOWN_KEYS)), max_size=5, unique=True)):
        data[key] = draw(scenario_values[key])
    for key in draw(st.lists(st.sampled_from(["map", "evader", "pursuer"]), max_size=1)):
        data.pop(key, None)
    if draw(st.integers(0, 9)) == 0:
        data[draw(st.sampled_from(["colour", "Map", "out"]))] = draw(junk)
    return data


@FAST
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
    assert 1 <= scenario.res <= 64 and 1 <= scenario.horizon <= 100_000 and scenario.seed >= 0
    assert scenario.games == "thesis" or 1 <= scenario.games <= 1_000_000
    for key in ("sd", "distance"):
        if key in scenario.initial:
            assert math.isfinite(scenario.initial[key])
