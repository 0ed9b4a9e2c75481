"""Configuration dataclasses and the command line generated from them."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

import pytest

from learners.config import (
    ConfigError,
    add_config_arguments,
    config_from_args,
    config_to_dict,
    field_docs,
    settable_keys,
    with_settings,
)


@dataclass(frozen=True)
class Inner:
    """Optimiser settings.

    Attributes:
        alpha: learning rate.
        episodes: total episodes
            (continued on a second line).
    """

    alpha: float = 5e-4
    episodes: int = 12000


@dataclass(frozen=True)
class Outer:
    """A trainer.

    Attributes:
        algo: which algorithm.
        seed, patience: seed, and epochs without progress (none = never).
        variants: named additions.
        verbose: print more.
        inner: the optimiser.
        arch: network description.
    """

    algo: str = "rmp"
    seed: int = 0
    patience: int | str | None = "auto"
    variants: tuple[str, ...] = ()
    verbose: bool = False
    inner: Inner = field(default_factory=Inner)
    arch: dict = field(default_factory=lambda: {"hidden": 256})


def _parse(argv, presets=None):
    parser = argparse.ArgumentParser(prog="pe-game train x", formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(parser, Outer, flags=("algo", "seed", "inner.episodes", "verbose"), presets=presets)
    return parser, parser.parse_args(argv)


def test_docs_come_from_the_attributes_section():
    assert field_docs(Outer)["algo"] == "which algorithm."
    assert field_docs(Outer)["patience"] == "seed, and epochs without progress (none = never)."
    assert field_docs(Inner)["episodes"] == "total episodes (continued on a second line)."
    assert settable_keys(Outer) == ["algo", "seed", "patience", "variants", "verbose", "inner.alpha", "inner.episodes", "arch"]


def test_defaults_then_flags_then_set():
    _, args = _parse([])
    assert config_from_args(Outer, args) == Outer()
    _, args = _parse(["--algo", "mrmp", "--episodes", "600", "--verbose", "--set", "inner.alpha=1e-3",
                      "--set", "variants=entropy,ppo", "--set", "patience=none", "--set", "seed=4", "--seed", "3"])
    cfg = config_from_args(Outer, args)
    assert cfg == Outer("mrmp", 4, None, ("entropy", "ppo"), True, Inner(1e-3, 600))
    _, args = _parse(["--set", 'variants=["a"]', "--set", "arch={hidden = 32, inputs = \"relative\"}", "--set", "patience=7"])
    cfg = config_from_args(Outer, args)
    assert cfg.variants == ("a",) and cfg.arch == {"hidden": 32, "inputs": "relative"} and cfg.patience == 7


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("colour=red", "no setting 'colour' (known: algo, seed"),
        ("inner.beta=1", "no setting 'inner.beta'"),
        ("seed=abc", "setting seed = 'abc': expected an integer"),
        ("seed=1.5", "expected an integer"),
        ("verbose=1", "expected true or false"),
        ("inner.alpha=fast", "expected a number"),
        ("arch=3", "expected a table"),
        ("seed", "expected KEY=VALUE"),
    ],
)
def test_bad_settings_name_the_key_and_value(item, message):
    _, args = _parse(["--set", item])
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(".", r"\.")):
        config_from_args(Outer, args)


def test_a_typed_flag_refuses_a_bad_value_through_argparse(capsys):
    parser = argparse.ArgumentParser(prog="p")
    add_config_arguments(parser, Outer, flags=("seed",))
    with pytest.raises(SystemExit):
        parser.parse_args(["--seed", "x"])
    assert "setting seed = 'x': expected an integer" in capsys.readouterr().err


def test_presets_are_data_applied_before_flags(tmp_path):
    presets = tmp_path / "p.toml"
    presets.write_text('[best]\nalgo = "rmp"\nvariants = ["ppo"]\n[best.inner]\nepisodes = 32000\n\n[bad]\ncolour = 1\n')
    _, args = _parse(["--preset", "best", "--algo", "irmp"], presets)
    cfg = config_from_args(Outer, args)
    assert cfg.algo == "irmp" and cfg.variants == ("ppo",) and cfg.inner.episodes == 32000
    _, args = _parse(["--preset", "bad"], presets)
    with pytest.raises(ConfigError, match="--preset bad: colour = 1: no setting 'colour'"):
        config_from_args(Outer, args)


def test_help_lists_every_setting_with_its_default():
    parser, _ = _parse([])
    text = parser.format_help()
    assert "inner.alpha = 0.0005: learning rate." in text and "--episodes EPISODES" in text
    assert "  arch = {'hidden': 256}: network description.\n" in text
    assert "(default 12000)" in " ".join(text.split())


def test_dict_round_trip():
    cfg = Outer("mrmp", 2, None, ("a", "b"), True, Inner(1.0, 5), {"hidden": 8})
    d = config_to_dict(cfg)
    assert d["variants"] == ["a", "b"] and d["inner"] == {"alpha": 1.0, "episodes": 5}
    assert with_settings(Outer(), d) == cfg  # nested tables read back as nested configurations
    with pytest.raises(ConfigError, match="no setting 'inner.gamma'"):
        with_settings(Outer(), d | {"inner": {"gamma": 0.9}})
