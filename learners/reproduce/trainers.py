"""The training runs of the pipelines: one table of trainers and one step builder.

``pe-game reproduce`` (its SMP networks, pursuer-RL seeds and two-sided runs) and ``pe-game
sweep`` (a grid of runs) plan every training run with :func:`training_step`, which makes a
:class:`learners.reproduce.pipeline.Step` calling the trainer's step function of
:mod:`learners.reproduce.steps` (``step_smp``, ``step_rl``, ``step_distill``, ``step_minimax``).
A :class:`Trainer` entry of :data:`TRAINERS` holds everything both need: the step function, the
configuration class and its presets file, the sweep's grid axes and options, and the metrics a
sweep reports from a step's result. The steps build their configuration with :func:`configure`:
defaults, then the preset's settings, then ``settings``; what the step's own keywords set wins.

This module imports neither torch nor a trainer (their classes are named as ``"module:Class"``
and imported when a configuration is built), so planning a run stays light.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from learners.reproduce.pipeline import Step

PRESETS = Path(__file__).resolve().parents[1] / "presets"
STEPS = "learners.reproduce.steps"


def _smp_metrics(r: dict) -> dict:
    return {"val_acc": r.get("val_acc"), "train_acc": r["train_acc"], "epochs_run": r["epochs_run"],
            "seconds": r["seconds"]}


def _rl_metrics(r: dict) -> dict:
    return {"mean_time_in_view": r["means"][r["name"]], "best_test_reward": r["best_test_reward"],
            "train_seconds": r["train_seconds"]}


def _two_sided_metrics(r: dict) -> dict:
    centre, off = r["policy"]["centre"], r["policy"]["offsets"]
    return {"nash_conv": centre["nash_conv"], "offset_nash_conv": off["nash_conv"],
            "held_share": centre["pursuer_held_share"], "offset_held_share": off["held_share"],
            "held_enough_share": off["held_enough_share"], "seconds": r["seconds"]}


def _validated(cfg):
    return cfg.validated()


def _validate(cfg):
    return cfg.validate()


def _validate_rl(cfg):
    from learners.rl.config import validate_config

    return validate_config(cfg)


@dataclass(frozen=True)
class Trainer:
    """A trainer the pipelines run.

    Attributes:
        step: the step function's name in :mod:`learners.reproduce.steps`, called as
            ``step(out, map=..., [res=..., agent=..., algo=...,] seed=..., preset=...,
            settings=..., preset_settings=...)``; it returns a JSON-able result.
        config: ``"module:Class"`` of the trainer's configuration (a frozen dataclass).
        presets: the presets file (``[NAME]`` tables of settings, ``learners/presets/*.toml``).
        base: the preset name that stands for the defaults (the sweep's default preset).
        axes: the sweep's own grid axes of this trainer -> (the step's keyword, the default values,
            the allowed values).
        options: the sweep file's scalar keys of this trainer -> (the step's keyword, the default,
            the least value); every step of the sweep gets them.
        metrics: the metrics a sweep reports, in order.
        measure: a step's result -> ``{metric: number}``.
        check: raises a one-line ``ValueError`` for a configuration outside its domain.
    """

    step: str
    config: str
    presets: Path
    base: str
    axes: dict
    options: dict
    metrics: tuple[str, ...]
    measure: Callable[[dict], dict]
    check: Callable[[Any], Any]

    @property
    def func(self) -> str:
        """``"module:function"`` of the step function (the :class:`Step`'s ``func``)."""
        return f"{STEPS}:{self.step}"

    def config_class(self) -> type:
        module, _, name = self.config.partition(":")
        return getattr(importlib.import_module(module), name)

    def preset_table(self) -> dict[str, dict]:
        """Preset name -> settings: the presets file's, and :attr:`base` (the defaults) if it has none."""
        from learners.config import load_presets

        return {self.base: {}} | load_presets(self.presets)


RES = ("res", (1,), (1, 2, 3, 4))
TEST_GAMES = {"test_games": ("test_games", 32, 1)}
TWO_SIDED_METRICS = ("nash_conv", "offset_nash_conv", "held_share", "offset_held_share", "held_enough_share", "seconds")

#: The trainers, by the name a sweep file's ``trainer`` gives.
TRAINERS: dict[str, Trainer] = {
    "smp": Trainer("step_smp", "learners.smp:TrainConfig", PRESETS / "smp.toml", "thesis",
                   {"res": RES, "agents": ("agent", ("evader", "pursuer"), ("evader", "pursuer"))}, {},
                   ("val_acc", "train_acc", "epochs_run", "seconds"), _smp_metrics, _validated),
    "rl": Trainer("step_rl", "learners.rl.config:RLConfig", PRESETS / "rl.toml", "thesis",
                  {"algos": ("algo", ("rmp",), ("rmp", "irmp", "mrmp"))}, {},
                  ("mean_time_in_view", "best_test_reward", "train_seconds"), _rl_metrics, _validate_rl),
    "distill": Trainer("step_distill", "learners.distill.config:DistillConfig", PRESETS / "distill.toml",
                       "defaults", {"res": RES}, TEST_GAMES, TWO_SIDED_METRICS, _two_sided_metrics, _validate),
    "minimax": Trainer("step_minimax", "learners.minimax.config:MinimaxConfig", PRESETS / "minimax.toml",
                       "defaults", {"res": RES}, TEST_GAMES, TWO_SIDED_METRICS, _two_sided_metrics, _validate),
}


def named_preset(table: dict[str, dict], preset: str, presets_file: str, source: str) -> dict:
    """The settings of ``preset`` in ``table`` (the presets file ``presets_file``'s); a name it lacks
    is one ``ValueError`` line naming ``source`` and the presets there are."""
    if preset not in table:
        raise ValueError(f"{source}: preset {preset!r} is not in {presets_file} (presets: {', '.join(sorted(table))})")
    return table[preset]


def configure(trainer: str, preset: str | None = None, settings: dict | None = None,
              preset_settings: dict | None = None, source: str = "settings", **fields):
    """The configuration of ``trainer``: its class built with ``fields`` (e.g. ``map``, ``res``),
    then the settings of ``preset`` (``preset_settings`` if given, else the presets file's; None: no
    preset), then ``settings``. A bad key or value is one line naming ``source`` and the key."""
    from learners.config import with_settings

    t = TRAINERS[trainer]
    cfg = t.config_class()(**fields)
    if preset_settings is None and preset is not None:
        preset_settings = named_preset(t.preset_table(), preset, t.presets.name, source)
    cfg = with_settings(cfg, preset_settings or {}, f"{source}: preset {preset}:")
    return with_settings(cfg, settings or {}, f"{source}: [set]" if source != "settings" else "settings:")


def training_step(trainer: str, name: str, kwargs: dict, deps: tuple[str, ...] = ()) -> Step:
    """The pipeline step ``name`` that runs ``trainer`` with ``kwargs``: the keywords of its step
    function, JSON-able, and the step's digest is taken over exactly these (so a keyword left out
    takes the step function's default, and a plan that leaves it out keeps its cached steps). A
    named ``preset`` is carried with its settings (``preset_settings``, read from the presets file
    unless given), so an edited preset makes its steps run again."""
    kwargs = dict(kwargs)
    preset = kwargs.get("preset")
    if preset is not None and kwargs.get("preset_settings") is None:
        t = TRAINERS[trainer]
        kwargs["preset_settings"] = named_preset(t.preset_table(), preset, t.presets.name, name)
    return Step(name, TRAINERS[trainer].func, kwargs, tuple(deps))
