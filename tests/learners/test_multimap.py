"""The multi-map data set: exact labels against the solver and the DMPs, the manifest's digests,
resumption (a damaged or unlisted shard is rebuilt, a good one is kept), parallel builds equal to
inline ones, and one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learners import multimap
from learners.executors import InlineExecutor, ProcessExecutor
from pe_game import mapgen
from pe_game.cli import main
from pe_game.dmp import evader_dmp, pursuer_dmp
from pe_game.offset_game import exact_escape_lengths
from pe_game.solver import INF, solve

SETTINGS = multimap.MultimapSettings(offset_games=2, maps_per_shard=2)


@pytest.fixture(scope="module")
def maps():
    return mapgen.generate_maps(5, 11, sizes=[(5, 10), (6, 8)], density=0.2)


def _build(out, maps, settings=SETTINGS, executor=None, **kw):
    lines = []
    manifest = multimap.build(out, maps, settings, executor or InlineExecutor(), log=lines.append, **kw)
    return manifest, lines


def _digests(manifest):
    return {name: s["sha256"] for name, s in manifest["shards"].items()}


def test_labels_are_exact(tmp_path, maps):
    manifest, _ = _build(tmp_path, maps)
    arrays = multimap.read_shard(tmp_path / "shards" / "shard-00000.npz", manifest["shards"]["shard-00000"]["sha256"])
    sol = solve(maps[0])
    seg = {(m, g): (lo, hi) for m, g, lo, hi in arrays["evader_segments"].tolist()}
    lo, hi = seg[(0, 0)]
    e, p = arrays["evader_states"][lo:hi].T
    assert hi - lo == sol.visible_states
    assert (arrays["evader_E"][lo:hi] == np.where(sol.E[e, p] == INF, -1, sol.E[e, p])).all()
    assert (arrays["evader_infinite"][lo:hi] == (sol.E[e, p] == INF)).all()
    bits = arrays["evader_optimal"][lo:hi]
    assert ((bits >> evader_dmp(sol, e, p)) & 1).all()  # the DMP plays an optimal move
    assert (bits & ~arrays["evader_legal"][lo:hi] == 0).all()
    pseg = {(m, g): (lo, hi) for m, g, lo, hi in arrays["pursuer_segments"].tolist()}
    lo, hi = pseg[(0, 0)]
    e2, p = arrays["pursuer_states"][lo:hi].T
    assert hi - lo == sol.pursuer_states
    assert ((arrays["pursuer_optimal"][lo:hi] >> pursuer_dmp(sol, e2, p)) & 1).all()
    # shifted-lattice games: each evader row's E is the continuous game's exact value at its positions
    pos = multimap.positions(manifest, arrays, "evader")
    for g in (1, 2):
        lo, hi = seg[(1, g)]
        assert np.abs(arrays["offsets"][1, g]).max() > 0
        exact = exact_escape_lengths(solve(maps[1]), pos[lo:hi, :2], pos[lo:hi, 2:])
        assert (arrays["evader_E"][lo:hi] == exact).all()


def test_resume_keeps_good_shards_and_rebuilds_damaged_ones(tmp_path, maps):
    first, lines = _build(tmp_path, maps)
    assert first["complete"] and len(first["shards"]) == 3 and "0 kept, 3 to build" in lines[0]
    _, lines = _build(tmp_path, maps)
    assert "3 kept, 0 to build" in lines[0]
    shard = tmp_path / "shards" / "shard-00001.npz"
    shard.write_bytes(shard.read_bytes()[:1000])  # a half-written file
    (tmp_path / "shards" / ".shard-00002.npz.host-1.x.tmp").write_bytes(b"debris")
    again, lines = _build(tmp_path, maps)
    assert "2 kept, 1 to build" in lines[0] and lines[1].startswith("shard-00001:")
    assert _digests(again) == _digests(first)
    # a shard file that the manifest does not list (killed before the manifest was rewritten)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    del manifest["shards"]["shard-00002"]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    _, lines = _build(tmp_path, maps)
    assert "2 kept, 1 to build" in lines[0] and lines[1].startswith("shard-00002:")


def test_another_build_in_the_folder_is_refused_unless_overwritten(tmp_path, maps):
    _build(tmp_path, maps[:2])
    with pytest.raises(multimap.MultimapError, match="another 'settings'; use --overwrite"):
        _build(tmp_path, maps[:2], multimap.MultimapSettings(offset_games=1, maps_per_shard=2))
    with pytest.raises(multimap.MultimapError, match="another 'maps'"):
        _build(tmp_path, maps[2:4])
    _build(tmp_path, maps, overwrite=True)
    _, lines = _build(tmp_path, maps[2:4], overwrite=True)
    assert "0 kept, 1 to build" in lines[0]
    assert sorted(p.name for p in (tmp_path / "shards").iterdir()) == ["shard-00000.npz"]


def test_processes_build_the_same_shards_as_inline(tmp_path, maps):
    inline, _ = _build(tmp_path / "a", maps)
    parallel, _ = _build(tmp_path / "b", maps, executor=ProcessExecutor(2))
    assert _digests(parallel) == _digests(inline)


def test_cli_dataset_multimap(tmp_path, capsys, maps):
    folder = tmp_path / "maps"
    folder.mkdir()
    for m in maps[:2]:
        (folder / f"{m.name}.toml").write_text(m.to_toml())
    out = tmp_path / "ds"
    assert main(["dataset", "multimap", str(folder), "env1", "--offset-games", "1", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["maps"] == 3 and summary["complete"] and summary["bytes"] > 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert [m["name"] for m in manifest["maps"]] == [maps[0].name, maps[1].name, "env1"]
    cell_rows = 0
    for entry in manifest["shards"].values():
        segments = multimap.read_shard(out / entry["file"], entry["sha256"])["evader_segments"]
        cell_rows += sum(hi - lo for _, g, lo, hi in segments.tolist() if g == 0)
    assert cell_rows == sum(solve(m).visible_states for m in [*maps[:2], "env1"])
    for argv, message in ((["--offset-games", "-1"], "--offset-games -1"), (["--offset-sd", "0.5"], "--offset-sd 0.5"),
                          (["--jobs", "0"], "--jobs 0")):
        assert main(["dataset", "multimap", "env1", "--out", str(out), *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err
    assert main(["dataset", "multimap", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "map file not found" in capsys.readouterr().err
