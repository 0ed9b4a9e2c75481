"""Bad scenario files and --set values: each gives one line naming the file, the key and the value.

Every case is the outcome a user must see; none may raise anything but a ``ValueError`` with a
one-line message.
"""

from __future__ import annotations

import pytest

from pe_game.analysis.evaluate import run_scenario
from pe_game.analysis.scenario import load_scenario, parse_overrides

BASE = 'map = "env1"\ngames = 5\n[evader]\nkind = "dmp"\n[pursuer]\nkind = "dmp"\n'

CASES = {
    "seed-string": ('seed = "abc"\n' + BASE, "key 'seed' = 'abc': must be a non-negative integer"),
    "huge-distance": (BASE + '[initial]\nmode = "distance"\ndistance = 1e308\n', "key 'initial.distance' = 1e+308"),
    "output-dir": (BASE + '[output]\ndir = "/tmp/x"\n', "key 'output.dir' = '/tmp/x': unknown key"),
    "confusion-strings": (BASE + '[thesis]\nconfusion = ["a", "b", "c", "d"]\n', "key 'thesis.confusion'"),
    "confusion-short": (BASE + "[thesis]\nconfusion = [1, 2]\n", "must be [X, Y, Z, W]"),
    "ragged-states": (BASE.replace("games = 5\n", "") + '[initial]\nmode = "list"\nstates = [[0.5, 0.5, 0.5]]\n',
                      "key 'initial.states[0]' = [0.5, 0.5, 0.5]"),
    "nul-in-map": (BASE.replace('"env1"', '"env\\u0000x"'), "key 'map' = 'env\\x00x': unknown map"),
    "traversal-name": ('name = "../../x"\n' + BASE, "field 'name' = '../../x': a name is"),
    "horizon-huge": ("horizon = 1000000000000\n" + BASE, "key 'horizon' = 1000000000000"),
    "games-huge": (BASE.replace("games = 5", "games = 10000000"), "key 'games' = 10000000"),
    "initial-not-a-table": ("initial = 5\n" + BASE, "key 'initial' = 5: must be a table"),
}


def _one_line_error(call) -> str:
    with pytest.raises(ValueError) as err:
        call()
    msg = str(err.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_scenario_file(tmp_path, name):
    text, expected = CASES[name]
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    msg = _one_line_error(lambda: run_scenario(load_scenario(path)))
    assert msg.startswith(str(path)) and expected in msg, msg


def test_a_file_that_is_not_utf8_names_itself(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'map = "env1"\nname = "\xff"\n')
    assert _one_line_error(lambda: load_scenario(path)) == f"{path}: not UTF-8 text (byte 21: invalid start byte)"


@pytest.mark.parametrize("item", ["initial=5", "output=1", "thesis=1"])
def test_set_values_that_replace_a_table(tmp_path, item):
    path = tmp_path / "ok.toml"
    path.write_text(BASE)
    key = item.split("=")[0]
    msg = _one_line_error(lambda: load_scenario(path, parse_overrides([item])))
    assert f"key '{key}' = " in msg and "must be a table" in msg
