"""SMP data sets: thesis sizes, labels = DMP (recomputed here from E alone), files, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learners.datasets import (
    DatasetError,
    build_dataset,
    build_datasets,
    dataset_path,
    distribution_table,
    game_meta,
    load_dataset,
    plot_distribution,
    save_dataset,
)
from pe_game import thesis
from pe_game.cli import main
from pe_game.solver import INF, solve

EVADER_STEPS = [(0, 1), (-1, 0), (0, -1), (1, 0)]  # right, up, left, down (thesis 4.1)
PURSUER_STEPS = [(0, 0), (0, 1), (-1, 0), (0, -1), (1, 0)]  # stay, right, up, left, down


@pytest.mark.parametrize(("name", "res"), sorted(thesis.dataset_sizes()))
def test_sizes_equal_thesis(name, res):
    sol = solve(name, res)
    sets = build_datasets(sol)
    assert (len(sets["evader"]), len(sets["pursuer"])) == thesis.dataset_sizes()[(name, res)]
    for agent, ds in sets.items():
        assert ds.features.dtype == np.float32 and ds.features.shape == (len(ds), 4)
        assert (
            ds.labels.dtype == np.int64 and ds.labels.min() >= 0 and ds.labels.max() < ds.n_actions
        )
        assert ds.meta["count"] == len(ds) and sum(ds.meta["label_counts"]) == len(ds)
        # features are the cell centres (i + 0.5) / r of the state's cells, rounded to float32
        cells = np.concatenate([sol.grid.cells[ds.e_cells], sol.grid.cells[ds.p_cells]], axis=1)
        assert np.array_equal(ds.features, ((cells + 0.5) / res).astype(np.float32))
        states = sol.visible if agent == "evader" else sol.pursuer_set
        assert states[ds.e_cells, ds.p_cells].all()
        assert len(np.unique(ds.e_cells * sol.n + ds.p_cells)) == len(ds)


def _literal_labels(sol, agent: str, e_cells, p_cells) -> list[int]:
    """DMP actions of thesis eqs. 3.3-3.5, from E and cell coordinates only."""
    cells = [tuple(c) for c in sol.grid.cells.tolist()]
    index = {c: i for i, c in enumerate(cells)}

    def step(i, d):
        return index.get((cells[i][0] + d[0], cells[i][1] + d[1]), -1)

    def dist2(i, j):
        return (cells[i][0] - cells[j][0]) ** 2 + (cells[i][1] - cells[j][1]) ** 2

    def replies(p):
        out = [(a, step(p, d)) for a, d in enumerate(PURSUER_STEPS) if step(p, d) >= 0]
        return out if sol.pursuer_stay else [(a, q) for a, q in out if a != 0]

    E = sol.E
    labels = []
    for e, p in zip(e_cells.tolist(), p_cells.tolist(), strict=True):
        if agent == "evader":
            moves = [(a, step(e, d)) for a, d in enumerate(EVADER_STEPS) if step(e, d) >= 0]
            if E[e, p] == INF:  # released code: min E[e', p], ties to the farthest from p
                key = [(int(E[q, p]), -dist2(q, p), a) for a, q in moves]
            else:  # eq. 3.4: argmin over moves of the max over the pursuer's replies
                key = [(max(int(E[q, r]) for _, r in replies(p)), a) for a, q in moves]
            labels.append(min(key)[-1])
        else:
            if E[e, p] == INF and sol.pursuer_stay:
                labels.append(0)
                continue
            key = [(-int(E[e, q]), dist2(q, e), a) for a, q in replies(p)]
            labels.append(min(key)[-1])
    return labels


@pytest.mark.parametrize(("name", "res"), [("env1", 1), ("env3", 1), ("env4", 1), ("env2", 2)])
@pytest.mark.parametrize("agent", ["evader", "pursuer"])
def test_labels_equal_literal_dmp(name, res, agent):
    sol = solve(name, res)
    ds = build_dataset(sol, agent)
    rng = np.random.default_rng(7)
    infinite = np.flatnonzero(sol.E[ds.e_cells, ds.p_cells] == INF)
    finite = np.flatnonzero(sol.E[ds.e_cells, ds.p_cells] != INF)
    rows = np.concatenate(
        [
            rng.choice(infinite, min(150, len(infinite)), replace=False),
            rng.choice(finite, min(250, len(finite)), replace=False),
        ]
    )
    assert len(infinite) > 0 and len(finite) > 0
    expected = _literal_labels(sol, agent, ds.e_cells[rows], ds.p_cells[rows])
    assert ds.labels[rows].tolist() == expected


def test_pursuer_set_includes_one_move_states():
    """The pursuer set adds states where one pursuer move regains sight (thesis 4.2)."""
    sol = solve("env1", 1)
    ds = build_dataset(sol, "pursuer")
    extra = ~sol.visible[ds.e_cells, ds.p_cells]
    assert extra.sum() == thesis.dataset_sizes()[("env1", 1)][1] - thesis.dataset_sizes()[("env1", 1)][0]
    # there the DMP moves to a cell that sees the evader again
    nxt = sol.grid.pursuer_next[ds.p_cells[extra], ds.labels[extra]]
    assert (nxt >= 0).all() and sol.visible[ds.e_cells[extra], nxt].all()


def test_no_stay_pursuer_never_stays():
    """With ``pursuer_stay = false`` (the released program) the pursuer's labels never stay."""
    a = build_dataset(solve("env3", 1, pursuer_stay=True), "pursuer")
    b = build_dataset(solve("env3", 1, pursuer_stay=False), "pursuer")
    assert len(a) == len(b) and a.meta["pursuer_stay"] and not b.meta["pursuer_stay"]
    assert (a.labels == 0).sum() > 0.1 * len(a)
    assert (b.labels != 0).all()


def test_save_load_roundtrip(tmp_path):
    sol = solve("env1", 1)
    ds = build_dataset(sol, "pursuer")
    path = save_dataset(tmp_path / "p.npz", ds)
    back = load_dataset(path, expect=game_meta(sol) | {"agent": "pursuer"})
    assert np.array_equal(back.features, ds.features) and np.array_equal(back.labels, ds.labels)
    assert back.meta["encoding"] == ["stay", "right", "up", "left", "down"]
    assert back.meta["map_digest"] == sol.grid.map.digest() and back.meta["rule"] == "thesis"
    assert [p.name for p in tmp_path.iterdir()] == ["p.npz"]  # no temporary file left


def test_load_refuses_other_game_and_corruption(tmp_path):
    ds = build_dataset(solve("env1", 1), "evader")
    path = save_dataset(tmp_path / "e.npz", ds)
    other = game_meta(solve("env1", 2)) | {"agent": "evader"}
    with pytest.raises(DatasetError, match=r"field 'res' = 1, expected 2"):
        load_dataset(path, expect=other)
    with pytest.raises(DatasetError, match=r"field 'agent' = 'evader', expected 'pursuer'"):
        load_dataset(path, expect={"agent": "pursuer"})
    with pytest.raises(DatasetError, match="field 'map' = 'env1', expected 'env2'"):
        load_dataset(path, expect=game_meta(solve("env2", 1)))
    blob = bytearray(path.read_bytes())
    (tmp_path / "cut.npz").write_bytes(bytes(blob[: len(blob) // 2]))
    with pytest.raises(DatasetError, match="not a readable data-set file"):
        load_dataset(tmp_path / "cut.npz")
    with pytest.raises(DatasetError, match="not found"):
        load_dataset(tmp_path / "missing.npz")
    # a well-formed file whose arrays were edited fails the checksum
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["labels"] = (arrays["labels"] + 1) % 4
    np.savez(tmp_path / "edited.npz", **arrays)
    with pytest.raises(DatasetError, match="checksum"):
        load_dataset(tmp_path / "edited.npz")


def test_distribution_table_and_png(tmp_path):
    sets = build_datasets(solve("env1", 1))
    table = distribution_table(sets)
    # thesis Fig. 4.5: more than 40 % of the pursuer's labels are "stay"
    stay = sets["pursuer"].label_counts()[0] / len(sets["pursuer"])
    assert stay > 0.4 and f"| pursuer | 0 | stay | {sets['pursuer'].label_counts()[0]} |" in table
    png = plot_distribution(sets, tmp_path / "labels.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dataset_cli(tmp_path, capsys):
    assert main(["dataset", "env1", "--res", "2", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sizes"] == {"evader": 19232, "pursuer": 21052} == out["thesis_sizes"]
    for agent in ("evader", "pursuer"):
        ds = load_dataset(dataset_path(tmp_path, "env1", 2, agent))
        assert (
            len(ds) == out["sizes"][agent]
            and ds.label_counts().tolist() == out["label_counts"][agent]
        )
    assert (tmp_path / "env1" / "res2" / "labels.png").exists()
    assert main(["dataset", "env1", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "1209 states (thesis 1209, equal)" in text and "| evader | 0 | right |" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["dataset", "env1", "--res", "0"], "resolution 0"),
        (["dataset", "nowhere"], "unknown map 'nowhere'"),
    ],
)
def test_dataset_cli_bad_input(argv, message, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_dataset_cli_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["dataset", "env1", "--out", str(blocker / "sub")]) == 2
    assert "--out" in capsys.readouterr().err
    assert blocker.read_text() == "not a folder"
