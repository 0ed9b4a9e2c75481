"""Property test of ``--set KEY=VALUE`` for every trainer configuration: a drawn key and value is
either parsed into the dataclass (and then accepted or refused by the trainer's own check), or
refused with a one-line ``ValueError`` naming the key; nothing else is raised."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from learners.config import ConfigError, parse_value, settable_keys, with_settings
from learners.distill.config import DistillConfig
from learners.rl.config import RLConfig, validate_config
from learners.smp import TrainConfig

TRAINERS = {
    "smp": (TrainConfig, lambda cfg: cfg.validated()),
    "rl": (RLConfig, validate_config),
    "distill": (DistillConfig, lambda cfg: cfg.validate()),
}

values = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e308", "1e999", "0", "-1", "true", "false", "none", "abc", '"x"',
                     "[]", '["entropy"]', "{x = 1}", "1.5", "10000000000000", "", "=", "[1, 2", "adam", "cells"]),
    st.integers(-5, 10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=8),
)


def _keys(cls) -> st.SearchStrategy:
    real = settable_keys(cls)
    return st.one_of(st.sampled_from(real), st.sampled_from(real).map(lambda k: k + ".x"),
                     st.sampled_from(["evil", "hyper", "hyper.evil", "", "seed "]), st.text(max_size=6))


@pytest.mark.parametrize("trainer", sorted(TRAINERS))
def test_a_drawn_set_item_is_parsed_or_refused_in_one_line(trainer):
    cls, check = TRAINERS[trainer]

    @settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(_keys(cls), values)
    def prop(key, text):
        try:
            cfg = with_settings(cls(), {key.strip(): parse_value(text.strip())}, "--set")
        except ConfigError as exc:
            assert "\n" not in str(exc) and "setting" in str(exc), repr(exc)
            return
        assert isinstance(cfg, cls) and dataclasses.is_dataclass(cfg)
        try:
            check(cfg)
        except ValueError as exc:
            assert "\n" not in str(exc) and str(exc), repr(exc)

    prop()
