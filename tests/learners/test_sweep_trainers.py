"""The one table of trainers and its step builder, shared by ``pe-game reproduce`` and ``pe-game sweep``."""

from __future__ import annotations

import hashlib
import importlib
import inspect
import json
from dataclasses import fields, replace
from pathlib import Path

import pytest

from learners.executors import ExecutorError, InlineExecutor
from learners.reproduce.budget import FULL, QUICK
from learners.reproduce.pipeline import Pipeline
from learners.reproduce.plan import checkpoint_steps, plan
from learners.reproduce.trainers import TRAINERS, configure
from learners.sweep import load_sweep, run_sweep, sweep_steps

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "sweeps"


def _plan(budget) -> list:
    first = plan(budget, None)
    placeholders = {s.name: {"checkpoint": f"/ck/{s.name}", "free_cells": 100} for s in first}
    return first + checkpoint_steps(placeholders, budget, None)


def _fingerprint(steps, root: Path) -> str:
    pipe = Pipeline(root)
    for s in steps:
        pipe.digests[s.name] = pipe.digest(s)
    text = json.dumps([[s.name, pipe.digests[s.name]] for s in steps])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def test_the_plans_keep_their_digests_so_earlier_run_folders_are_reused(tmp_path):
    # Every step's digest (its function, keywords and dependencies) as pe-game 2026-12-15 planned
    # them: a changed keyword, name or function makes every cached run of the plan run again.
    # A step with a named preset carries the preset's settings, so an edited preset runs it again.
    assert _fingerprint(_plan(QUICK), tmp_path) == "7cd57995ec4b9fcc"
    assert _fingerprint(_plan(FULL), tmp_path) == "c4f9b9b5fb052021"  # --full distils each thesis pair with its preset


def _training_steps():
    steps = [s for b in (QUICK, FULL) for s in _plan(b)]
    steps += [s for path in sorted(EXAMPLES.glob("*.toml")) for s in sweep_steps(load_sweep(path))]
    funcs = {t.func for t in TRAINERS.values()}
    return [s for s in steps if s.func in funcs]


def test_every_training_step_of_both_commands_binds_to_its_step_function():
    steps = _training_steps()
    assert {s.func.rpartition(":")[2] for s in steps} == {t.step for t in TRAINERS.values()}
    for s in steps:
        module, _, name = s.func.partition(":")
        fn = getattr(importlib.import_module(module), name)
        bound = inspect.signature(fn).bind(Path("."), **s.kwargs)
        extra = bound.arguments.get("config", {})  # step_smp: TrainConfig fields
        assert not set(extra) - {f.name for f in fields(TRAINERS["smp"].config_class())}, s.name


def test_a_named_preset_is_carried_with_its_settings_so_an_edit_changes_the_digest(tmp_path, monkeypatch):
    from learners.reproduce.trainers import training_step

    step = training_step("distill", "distill/env1/res1", {"map": "env1", "res": 1, "preset": "quick"})
    assert step.kwargs["preset_settings"] == {"epochs": 4, "offset_games": 16, "val_games": 4}
    edited = tmp_path / "distill.toml"
    edited.write_text("[quick]\nepochs = 5\n")
    monkeypatch.setitem(TRAINERS, "distill", replace(TRAINERS["distill"], presets=edited))
    again = training_step("distill", "distill/env1/res1", {"map": "env1", "res": 1, "preset": "quick"})
    assert Pipeline(tmp_path).digest(again) != Pipeline(tmp_path).digest(step)
    with pytest.raises(ValueError, match=r"^distill/env1/res1: preset 'fast' is not in distill.toml"):
        training_step("distill", "distill/env1/res1", {"map": "env1", "res": 1, "preset": "fast"})


def test_configure_applies_defaults_then_the_preset_then_the_settings():
    cfg = configure("distill", "quick", {"epochs": 7}, map="env2", res=2)
    assert (cfg.map, cfg.res, cfg.epochs, cfg.offset_games, cfg.val_games) == ("env2", 2, 7, 16, 4)
    assert configure("minimax", "defaults") == TRAINERS["minimax"].config_class()()
    assert configure("rl", "best").hyper.episodes == 32000
    with pytest.raises(ValueError, match=r"^settings: preset 'fast' is not in smp.toml \(presets: deployment, thesis\)$"):
        configure("smp", "fast")


class _NoRoom(InlineExecutor):
    """An executor on which no step fits (as a cluster whose nodes have too few CPUs)."""

    def check_step(self, name, cpus):
        raise ExecutorError(f"step {name}: needs num_cpus={cpus}, but the largest node of the Ray cluster has 0 CPUs")


def test_both_commands_refuse_a_step_that_fits_no_node_before_writing_anything(tmp_path):
    from learners.reproduce.plan import reproduce

    sweep = load_sweep(EXAMPLES / "minimax-seeds.toml")
    with pytest.raises(ExecutorError, match=r"^step minimax/env1/res1/quick/s0: needs num_cpus=1, but the largest"):
        run_sweep(sweep, tmp_path / "sweep", _NoRoom(), log=lambda _: None)
    with pytest.raises(ExecutorError, match=r"^step solve/env1/res1: needs num_cpus=1"):
        reproduce(QUICK, tmp_path / "rep", jobs=_NoRoom(), log=lambda _: None, publish=None)
    assert not list(tmp_path.iterdir())
