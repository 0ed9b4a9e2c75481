"""The thesis' numbers, one home: ``scenarios/thesis.toml``, read once and shared.

Tests, the reproduce report and the benchmarks compare against these values; nothing trains on
them. Keys are ``(map, res)`` or ``(map, res, agent)`` tuples; a missing key means the thesis
does not report that case.
"""

from __future__ import annotations

import tomllib
from functools import cache

from pe_game.resources import scenarios_dir


@cache
def _raw() -> dict:
    path = scenarios_dir() / "thesis.toml"
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def _by_map_res(table: str) -> dict[tuple[str, int], object]:
    return {
        (name, int(res.removeprefix("res"))): value
        for name, row in _raw()[table].items()
        for res, value in row.items()
    }


def free_cells() -> dict[tuple[str, int], int]:
    """Free (sub)cells per ``(map, res)`` (Tables 4.4 / C.1)."""
    return _by_map_res("free_cells")


def dataset_sizes() -> dict[tuple[str, int], tuple[int, int]]:
    """``(evader, pursuer)`` data-set sizes per ``(map, res)`` (Tables 4.4 / C.1)."""
    return {key: (int(v[0]), int(v[1])) for key, v in _by_map_res("dataset_sizes").items()}


def e_table_seconds() -> dict[tuple[str, int], float]:
    """Seconds of the thesis' Algorithm 2 for the escape table per ``(map, res)`` (Tables 3.1 / 4.3)."""
    return {key: float(v) for key, v in _by_map_res("e_table_seconds").items()}


def simulations() -> dict[tuple[str, int], int]:
    """Games per evaluation scenario, eq. 4.1's ``m``, per ``(map, res)`` (section 4.3)."""
    return _by_map_res("simulations")


def interior_dataset_sizes_res1() -> dict[str, tuple[int, int]]:
    """``(evader, pursuer)`` sizes at resolution 1 under classic (interior) visibility."""
    return {name: (int(v[0]), int(v[1])) for name, v in _raw()["interior_dataset_sizes_res1"].items()}


def env3_res1_infinite_states(pursuer_stay: bool) -> int:
    """Infinite-``E`` states on env3 at resolution 1 with / without the pursuer's stay move."""
    row = _raw()["env3_res1_infinite_states"]
    return int(row["with_stay" if pursuer_stay else "without_stay"])


def smp_training() -> dict[tuple[str, int, str], dict]:
    """Thesis SMP training per ``(map, res, agent)``: ``epochs``, ``optimizer``, ``seconds``,
    ``train_acc`` and ``val_acc`` (%) (Table 4.5 / C.1, unambiguous rows only)."""
    return {
        (name, int(res.removeprefix("res")), agent): dict(row)
        for name, by_res in _raw()["smp_training"].items()
        for res, by_agent in by_res.items()
        for agent, row in by_agent.items()
    }


def rl(task: str) -> dict:
    """Chapter-5 numbers of an RL task (``env1``, ``env3``): ``mean_escape`` per policy,
    ``dmp_test_mean`` and ``training_hours[states][algo]``; empty for other tasks."""
    return dict(_raw().get("rl", {}).get(task, {}))


def confusions() -> dict[tuple[str, int], dict[str, list[int]]]:
    """``[X, Y, Z, W]`` of the four evaluation scenarios per ``(map, res)`` (Tables 4.7-4.10, C.2),
    by scenario (``evader``, ``pursuer``, ``simultaneous``, ``generalization``)."""
    return {key: {k: list(v) for k, v in row.items()} for key, row in _by_map_res("confusion").items()}
