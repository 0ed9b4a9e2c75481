"""The table cache: keyed by content, corrupt or stale files rebuilt with a warning."""

from __future__ import annotations

import numpy as np
import pytest

from pe_game import cache
from pe_game.grid import Grid
from pe_game.maps import parse_map
from pe_game.solver import solve


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PE_GAME_CACHE", str(tmp_path))
    return tmp_path


def test_roundtrip_and_hit(private_cache):
    first = solve("env1", 2)
    assert not first.from_cache
    again = solve("env1", 2)
    assert again.from_cache
    assert np.array_equal(again.E, first.E) and np.array_equal(again.visible, first.visible)


def test_key_depends_on_everything(private_cache):
    g = Grid("env1", 1)
    keys = {
        cache.table_key(g, "thesis", True),
        cache.table_key(g, "interior", True),
        cache.table_key(g, "thesis", False),
        cache.table_key(Grid("env1", 2), "thesis", True),
        cache.table_key(Grid(parse_map({"height": 5, "width": 10, "obstacles": [[[2, 2], [2, 6], [3, 6], [3, 2]]]}), 1), "thesis", True),
    }
    assert len(keys) == 5
    renamed = parse_map({"name": "other", "height": 5, "width": 10, "obstacles": [[[2, 2], [2, 7], [3, 7], [3, 2]]]})
    assert cache.table_key(Grid(renamed, 1), "thesis", True) == cache.table_key(g, "thesis", True)


def test_truncated_file_is_rebuilt(private_cache):
    sol = solve("env1", 1)
    path = cache.cache_path(sol.grid, "thesis", True)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.warns(cache.CacheWarning, match="unusable"):
        again = solve("env1", 1)
    assert not again.from_cache and np.array_equal(again.E, sol.E)
    assert solve("env1", 1).from_cache  # rebuilt file is good again


def test_tampered_values_are_rebuilt(private_cache):
    sol = solve("env1", 1)
    path = cache.cache_path(sol.grid, "thesis", True)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["E"] = arrays["E"].copy()
    arrays["E"][0, 1] += 1
    np.savez_compressed(path, **arrays)
    with pytest.warns(cache.CacheWarning, match="checksum"):
        again = solve("env1", 1)
    assert np.array_equal(again.E, sol.E)


def test_no_cache_leaves_no_file(private_cache):
    solve("env2", 1, cache=False)
    assert not list(private_cache.glob("*.npz"))


def test_an_unwritable_cache_warns_names_the_variable_and_still_solves(tmp_path, monkeypatch):
    import os

    from pe_game.cache import CacheWarning
    from pe_game.solver import solve

    blocked = tmp_path / "ro"
    blocked.write_text("a file where the cache folder should be")
    monkeypatch.setenv("PE_GAME_CACHE", str(blocked))
    with pytest.warns(CacheWarning, match="going on without caching .set PE_GAME_CACHE"):
        sol = solve("env1", 1)
    assert sol.grid.n == 45 and not os.path.isdir(blocked)
