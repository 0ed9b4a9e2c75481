"""Map files: the thesis maps load as written; every kind of bad map is a one-line error."""

from __future__ import annotations

import pytest

from pe_game import thesis
from pe_game.cli import main
from pe_game.maps import MapError, builtin_map_names, load_map, parse_map

ENV1 = {"height": 5, "width": 10, "obstacles": [[[2, 2], [2, 7], [3, 7], [3, 2]]]}


def test_builtin_maps_are_the_thesis_maps():
    assert builtin_map_names() == ["env1", "env2", "env3", "env4"]
    env3 = load_map("env3")
    assert (env3.height, env3.width, len(env3.obstacles)) == (15, 15, 6)
    # the L-shaped polygon is kept as listed (10 vertices), not re-split
    assert env3.obstacles[1][:3] == ((2, 10), (2, 12), (1, 12))
    assert len(load_map("env4").obstacles) == 13


@pytest.mark.parametrize("name", ["env1", "env2", "env3", "env4"])
def test_free_cells_at_res1(name):
    assert int((~load_map(name).blocked_cells()).sum()) == thesis.free_cells()[(name, 1)]


def test_map_by_path_and_roundtrip(tmp_path):
    m = load_map("env4")
    path = tmp_path / "copy.toml"
    path.write_text(m.to_toml())
    again = load_map(str(path))
    assert again == m and again.digest() == m.digest()


def test_digest_changes_with_geometry():
    a = parse_map(ENV1)
    b = parse_map({**ENV1, "obstacles": [[[2, 2], [2, 6], [3, 6], [3, 2]]]})
    assert a.digest() != b.digest()
    assert parse_map({**ENV1, "name": "other"}).digest() == a.digest()


BAD = [
    ({"width": 10, "obstacles": []}, "missing field 'height'"),
    ({**ENV1, "height": 0}, "'height' = 0"),
    ({**ENV1, "width": "ten"}, "'width' = 'ten'"),
    ({**ENV1, "height": 10**6}, "between 1 and"),
    ({**ENV1, "colour": "red"}, "unknown field"),
    ({**ENV1, "obstacles": [[[2, 2], [2, 7], [3, 8], [3, 2]]]}, "not horizontal or vertical"),
    ({**ENV1, "obstacles": [[[2, 2], [2, 11], [3, 11], [3, 2]]]}, "outside the map"),
    ({**ENV1, "obstacles": [[[2, 2], [2, 7], [3, 7]]]}, "at least 4"),
    ({**ENV1, "obstacles": [[[2, 2.5], [2, 7], [3, 7], [3, 2]]]}, "integer coordinates"),
    ({**ENV1, "obstacles": [[[0, 0], [0, 3], [2, 3], [2, 1], [1, 1], [1, 2], [3, 2], [3, 0]]]}, "not simple"),
    ({**ENV1, "obstacles": [[[0, 0], [0, 10], [5, 10], [5, 0]]]}, "no free cell"),
    ({**ENV1, "obstacles": [[[2, 2], [2, 2], [3, 7], [3, 2]]]}, "repeated vertex"),
    ({**ENV1, "obstacles": "none"}, "list of polygons"),
]


@pytest.mark.parametrize(("data", "message"), BAD)
def test_bad_maps_name_field_and_value(data, message):
    with pytest.raises(MapError, match=message) as info:
        parse_map(data, source="bad.toml")
    assert str(info.value).startswith("bad.toml")
    assert "\n" not in str(info.value)


def test_unknown_map_lists_builtins():
    with pytest.raises(MapError, match="built-in maps are env1, env2, env3, env4"):
        load_map("env9")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("height = 5\nwidth = [", "malformed TOML"),
        ("height = 5\n", "missing field 'width'"),
        ("height = 5\nwidth = 5\nobstacles = [[[0, 0], [0, 1], [1, 2], [1, 0]]]\n", "obstacles[0]"),
    ],
)
def test_cli_bad_map_file_exit_2_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "broken.toml"
    path.write_text(text)
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err
    assert "Traceback" not in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["solve", "nowhere"], "unknown map 'nowhere'"),
        (["solve", "missing.toml"], "map file not found"),
        (["solve", "env1", "--res", "0"], "resolution 0"),
        (["solve", "env1", "--res", "1000"], "resolution 1000"),
    ],
)
def test_cli_bad_arguments(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_cli_unknown_rule_is_usage_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["solve", "env1", "--rule", "fuzzy"])
    assert info.value.code == 2
    assert "invalid choice: 'fuzzy'" in capsys.readouterr().err


def test_maps_command_lists_all(capsys):
    assert main(["maps"]) == 0
    out = capsys.readouterr().out
    for name in ("env1", "env2", "env3", "env4"):
        assert f"{name}: " in out
    assert "45 free cells" in out and "#####" in out


@pytest.mark.parametrize("name", ["../../../../tmp/x", "/tmp/x", "a\x00b", "x" * 300, 42, "", ".hidden", "a b"])
def test_names_that_could_leave_the_output_folder_are_refused_in_one_line(name):
    from pe_game.maps import MapError, parse_map

    with pytest.raises(MapError) as err:
        parse_map({"name": name, "height": 2, "width": 2}, "m.toml")
    msg = str(err.value)
    assert msg.startswith("m.toml: field 'name' = ") and "\n" not in msg and len(msg) < 300


def test_a_default_name_from_a_file_stem_is_made_safe(tmp_path):
    from pe_game.maps import load_map

    path = tmp_path / "my map (v2).toml"
    path.write_text("height = 2\nwidth = 3\n")
    assert load_map(path).name == "my-map--v2-"


def _square(y: int, x: int, side: int) -> list[list[int]]:
    return [[y, x], [y, x + side], [y + side, x + side], [y + side, x]]


@pytest.mark.parametrize(("obstacles", "message"), [
    ([_square(0, 0, 2), _square(4, 4, 1), _square(1, 1, 2)],
     "m.toml: field 'obstacles[2]' = [[1, 1], [1, 3], [3, 3], [3, 1]]: overlaps obstacles[0] (obstacles may "
     "touch but not overlap; draw overlapping ones as one polygon)"),
    ([_square(0, 0, 4), _square(1, 1, 1)], "field 'obstacles[1]' = [[1, 1], [1, 2], [2, 2], [2, 1]]: overlaps obstacles[0]"),
    ([_square(2, 2, 2), _square(0, 0, 6)], "field 'obstacles[1]' = [[0, 0], [0, 6], [6, 6], [6, 0]]: overlaps obstacles[0]"),
])
def test_overlapping_obstacles_are_refused_naming_both(obstacles, message):
    with pytest.raises(MapError) as err:
        parse_map({"height": 8, "width": 8, "obstacles": obstacles}, "m.toml")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_obstacles_that_touch_are_fine_and_no_builtin_map_overlaps():
    touching = [_square(0, 0, 2), _square(0, 2, 2), _square(2, 4, 1)]  # an edge, a corner
    assert parse_map({"height": 8, "width": 8, "obstacles": touching}).blocked_cells().sum() == 9
    for name in builtin_map_names():
        load_map(name)  # parses with the overlap check
