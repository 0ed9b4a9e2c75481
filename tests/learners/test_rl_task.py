"""Pursuer-RL task files: samplers, and bad loops, states and fields named in one line."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from learners.rl.task import (
    RLConfigError,
    evaluation_states,
    generalized_states,
    load_task,
    parse_task,
    with_loop,
)


@pytest.fixture(scope="module")
def env1():
    return load_task("env1")


def test_state_samplers_are_seeded_and_valid(env1):
    a = generalized_states(env1, 160, 0)
    assert np.array_equal(a, generalized_states(env1, 160, 0)) and len(a) == 160
    assert not np.array_equal(a, generalized_states(env1, 160, 1))
    assert env1.game.visible(a[:, 2:], a[:, :2]).all() and (env1.loop_phase(a[:, :2]) >= 0).all()
    ev = evaluation_states(env1)
    assert len(ev) == 160 and (np.linalg.norm(ev[:, :2] - ev[:, 2:], axis=1) <= 1 + 1e-9).all()
    cells = evaluation_states(env1, positions="cells")
    assert (env1.game.snap(cells[:, 2:]) >= 0).all()


def test_bad_loops_and_states(env1):
    with pytest.raises(RLConfigError, match=r"loop\[2\].*not a free cell"):
        with_loop(env1, [[1, 1], [1, 2], [2, 2], [2, 1]])  # (2, 2) is inside the obstacle
    with pytest.raises(RLConfigError, match="4-adjacent"):
        with_loop(env1, [[0, 0], [0, 2], [1, 2], [1, 0]])
    with pytest.raises(RLConfigError, match="4-adjacent"):
        with_loop(env1, [[0, 0], [0, 1], [0, 2]])  # not closed
    data = tomllib.loads(Path(env1.source).read_text())
    bad = dict(data, test_states=[[1.5, 1.5, 2.5, 3.5]])  # pursuer inside the obstacle
    with pytest.raises(RLConfigError, match=r"test_states\[0\].*outside the free space"):
        parse_task(bad, "bad.toml")
    bad = dict(data, test_states=[[0.5, 0.5, 1.5, 1.5]])  # evader off the loop
    with pytest.raises(RLConfigError, match=r"test_states\[0\].*loop cell"):
        parse_task(bad, "bad.toml")
    with pytest.raises(RLConfigError, match="unknown"):
        parse_task(dict(data, hyperparameters=dict(data["hyperparameters"], lr=1.0)), "bad.toml")
    hyper = dict(data["hyperparameters"])
    del hyper["gamma"]
    with pytest.raises(RLConfigError, match="bad.toml: hyperparameters: missing field 'gamma'"):
        parse_task(dict(data, hyperparameters=hyper), "bad.toml")
    with pytest.raises(RLConfigError, match="'alpha' = -1.0: must be > 0"):
        parse_task(dict(data, hyperparameters=dict(data["hyperparameters"], alpha=-1.0)), "bad.toml")


def test_task_files_hold_no_thesis_numbers():
    for name in ("env1", "env3"):
        assert "thesis" not in tomllib.loads(Path(load_task(name).source).read_text())


def test_a_task_name_is_checked_like_a_map_name(tmp_path):
    from learners.rl.task import load_task

    text = (Path(__file__).resolve().parents[2] / "scenarios" / "rl" / "env1.toml").read_text()
    bad = tmp_path / "t.toml"
    bad.write_text('name = "/tmp/x"\n' + "\n".join(ln for ln in text.splitlines() if not ln.startswith("name")))
    with pytest.raises(ValueError, match=r"field 'name' = '/tmp/x': a name is"):
        load_task(bad)
