"""Procedural maps: every generated map is a valid map file with the promised properties, the same
seed gives the same maps, and impossible settings are one-line errors naming the flag."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pe_game import mapgen
from pe_game.cli import main
from pe_game.maps import _rasterize, load_map, parse_map


def _components(free: np.ndarray) -> int:
    """Number of 4-connected components of the True cells (plain BFS, the slow twin of the generator's check)."""
    seen = np.zeros_like(free)
    count = 0
    H, W = free.shape
    for y0, x0 in zip(*np.nonzero(free), strict=True):
        if seen[y0, x0]:
            continue
        count += 1
        stack = [(y0, x0)]
        seen[y0, x0] = True
        while stack:
            y, x = stack.pop()
            for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                v, u = y + dy, x + dx
                if 0 <= v < H and 0 <= u < W and free[v, u] and not seen[v, u]:
                    seen[v, u] = True
                    stack.append((v, u))
    return count


def _check_map(m, density):
    again = parse_map(tomllib.loads(m.to_toml()))  # the file as written passes validation
    assert again == m
    blocked = m.blocked_cells()
    free = ~blocked
    assert free.sum() >= mapgen.MIN_FREE_CELLS
    assert _components(free) == 1
    share = blocked.mean()
    assert share >= density - mapgen.DENSITY_TOLERANCE - 1e-9
    assert blocked.sum() <= round(density * blocked.size) + max(2, round(0.05 * blocked.size))
    # one free cell of clearance between obstacles (8-neighbourhood): no two polygons' cells touch
    masks = [_rasterize((p,), m.height, m.width) for p in m.obstacles]
    for i, a in enumerate(masks):
        for b in masks[i + 1:]:
            assert not (mapgen._dilate(a) & b).any()


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**6), index=st.integers(0, 10**4),
       size=st.sampled_from([(5, 10), (8, 10), (10, 10), (15, 15), (20, 30), (3, 12), (12, 4)]),
       density=st.sampled_from([0.0, 0.1, 0.2, 0.3, 0.45]))
def test_generated_maps_are_valid(seed, index, size, density):
    if size[0] * size[1] - round(density * size[0] * size[1]) < mapgen.MIN_FREE_CELLS:
        return
    _check_map(mapgen.generate_map(seed, index, [size], density), density)


def test_same_seed_same_maps_and_map_i_independent_of_count():
    a = mapgen.generate_maps(6, 7)
    assert [m.to_toml() for m in a] == [m.to_toml() for m in mapgen.generate_maps(6, 7)]
    assert [m.digest() for m in mapgen.generate_maps(3, 7)] == [m.digest() for m in a[:3]]
    assert [m.digest() for m in mapgen.generate_maps(6, 8)] != [m.digest() for m in a]


def test_every_obstacle_kind_appears_and_sizes_cover_the_range():
    maps = mapgen.generate_maps(40, 0, sizes=[(5, 10), (15, 15), (20, 30)], density=0.3)
    vertices = {len(p) for m in maps for p in m.obstacles}
    assert {4, 6, 8} <= vertices  # rectangles; L (6 corners); T and U (8 corners)
    assert {(m.height, m.width) for m in maps} == {(5, 10), (15, 15), (20, 30)}
    kinds = " ".join(m.description for m in maps)
    assert all(f" {k}" in kinds for k in mapgen.KINDS)


def test_outline_of_an_l_shape():
    cells = np.array([[1, 0], [1, 1]], dtype=bool)
    assert mapgen.outline(cells, 2, 3) == ((2, 3), (2, 4), (3, 4), (3, 5), (4, 5), (4, 3))


@pytest.mark.parametrize(("call", "message"), [
    (lambda: mapgen.parse_size("10y3"), "--size '10y3': a size is HxW"),
    (lambda: mapgen.parse_size("2x40"), "--size '2x40': each side must be between 3 and 40"),
    (lambda: mapgen.check_settings([(10, 10)], 0.7), "--density 0.7: must be between 0 and 0.45"),
    (lambda: mapgen.check_settings([(3, 3)], 0.2), "--size 3x3: at --density 0.2 it leaves 7 free cells"),
    (lambda: mapgen.check_settings([(10, 10)], 0.2, 0), "--count 0"),
])
def test_impossible_settings_are_one_line_errors(call, message):
    with pytest.raises(mapgen.GenerateError, match=message) as info:
        call()
    assert "\n" not in str(info.value)


def test_unreachable_density_is_an_error(monkeypatch):
    monkeypatch.setattr(mapgen, "MAX_REDRAWS", 1)
    monkeypatch.setattr(mapgen, "MAX_REJECTS", 1)
    monkeypatch.setattr(mapgen, "DENSITY_TOLERANCE", 0.0)
    with pytest.raises(mapgen.GenerateError, match=r"--density 0.45: a 15x15 map reached 0\.\d\d at most"):
        mapgen.generate_map(0, 0, [(15, 15)], 0.45)


def test_cli_generate_writes_maps_statistics_and_sheet(tmp_path, capsys):
    out = tmp_path / "maps"
    assert main(["maps", "generate", "--count", "4", "--seed", "2", "--sizes", "5x10", "8x10",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for label in ("obstacles", "free cells", "share of infinite-E states", "largest finite E"):
        assert label in text
    files = sorted(out.glob("*.toml"))
    assert [f.stem for f in files] == [f"gen-s2-{i:04d}" for i in range(4)]
    assert [load_map(f).digest() for f in files] == [m.digest() for m in mapgen.generate_maps(4, 2, [(5, 10), (8, 10)])]
    index = json.loads((out / "maps.json").read_text())
    assert index["summary"]["free_cells"]["min"] == min(r["free_cells"] for r in index["maps"])
    assert (out / "maps.png").stat().st_size > 1000
    assert main(["maps", str(files[0])]) == 0  # the plain listing still reads map files
    assert main(["maps", "generate", "--count", "2", "--seed", "3", "--out", str(out)]) == 2
    assert "holds 4 map files this run would not write" in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "message"), [
    (["--density", "0.9"], "--density 0.9"),
    (["--size", "1x5"], "--size '1x5'"),
    (["--sizes", "5x10", "3x3"], "--sizes 3x3"),
    (["--seed", "-1"], "--seed -1"),
])
def test_cli_generate_bad_input_one_line(tmp_path, capsys, argv, message):
    assert main(["maps", "generate", "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
