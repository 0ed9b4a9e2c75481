"""Continuous-action players: the ``towards`` kind, and what every continuous kind shares.

A continuous player has ``actions = "continuous"`` and returns, from ``act(obs, None)``, float64
``(N, 2)`` actions ``(r, phi)`` of :mod:`pe_game.continuous` (``r`` in unit cells, at most the
context's ``r_max``; ``phi`` in radians, ``0`` right, ``pi / 2`` up). It is built only in a
context whose ``r_max`` is set, i.e. in a game with continuous actions (a scenario with
``actions = "continuous"``); elsewhere its factory refuses in one line.

:data:`CONTINUOUS_KINDS` names the continuous kinds, with the command that trains a learned one:
``towards`` (built in) and ``cppo`` (the continuous PPO pursuer of ``pe-game train cppo``,
registered by the ``learners`` package through the ``pe_game.policies`` entry points).
"""

from __future__ import annotations

import numpy as np

from pe_game.continuous import TWO_PI
from pe_game.policies.base import PolicyContext, PolicyError

#: Continuous-action policy kinds, each with how to make it (``None``: built in).
CONTINUOUS_KINDS: dict[str, str | None] = {
    "towards": None,
    "cppo": "pe-game train cppo {map}",
}


def is_continuous(policy) -> bool:
    """Whether a built policy plays continuous actions (its ``actions`` attribute)."""
    return getattr(policy, "actions", "discrete") == "continuous"


def continuous_r_max(ctx: PolicyContext, kind: str, agents: tuple[str, ...] = ("pursuer",)) -> float:
    """The context's ``r_max`` for a continuous kind that plays ``agents``; a one-line
    :class:`PolicyError` in a discrete game or for another agent."""
    if ctx.agent not in agents:
        raise PolicyError(f"{ctx.source}: policy kind {kind!r} plays the {' or '.join(agents)} only, not the {ctx.agent}")
    if ctx.r_max is None:
        raise PolicyError(
            f"{ctx.source}: policy kind {kind!r} plays continuous actions (r, phi); it plays only in a game with "
            "continuous actions (a scenario with actions = \"continuous\")"
        )
    return float(ctx.r_max)


class TowardsPolicy:
    """A scripted continuous pursuer: it heads straight for the evader's new position at full
    speed, never past it: ``r = min(r_max, |e' - p|)``, ``phi`` the heading of ``e' - p`` (``0``
    when the two coincide). Deterministic; walls stop it as the motion rule says."""

    actions = "continuous"

    def __init__(self, ctx: PolicyContext, r_max: float):
        self.agent = "pursuer"
        self.name = "towards-pursuer"
        self.r_max = r_max

    def reset(self, n_games: int, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray, mask=None) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, 4)
        d = obs[:, 0:2] - obs[:, 2:4]
        r = np.minimum(np.hypot(d[:, 0], d[:, 1]), self.r_max)
        phi = np.mod(np.arctan2(-d[:, 0], d[:, 1]), TWO_PI)
        phi = np.where(phi >= TWO_PI, 0.0, phi)
        return np.stack([r, phi], axis=1)


def make_towards(params: dict, ctx: PolicyContext):
    """Continuous pursuer heading for the evader at full speed (continuous-action games only)."""
    if params:
        raise PolicyError(f"{ctx.source}: policy kind 'towards' has no parameter {sorted(params)[0]!r} (allowed: none)")
    return TowardsPolicy(ctx, continuous_r_max(ctx, "towards"))
