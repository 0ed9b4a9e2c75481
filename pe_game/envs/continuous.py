"""The tracking game with continuous actions ``(r, phi)``: a PettingZoo ``ParallelEnv``.

:class:`ContinuousTrackingEnv` is :class:`~pe_game.envs.parallel.TrackingEnv` (same phases,
rewards, reset options, episode end, render) with a ``Box`` action for both agents and the motion
rule of :mod:`pe_game.continuous`. :class:`~pe_game.envs.batched_continuous.BatchedContinuousEnv`
steps ``N`` of these games together in numpy, with the same results game for game.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from pe_game.continuous import TWO_PI, check_polar, default_r_max, move_polar
from pe_game.envs.parallel import AGENTS, EVADER, PURSUER, Phase, TrackingEnv


class ContinuousTrackingEnv(TrackingEnv):
    """:class:`~pe_game.envs.parallel.TrackingEnv` with continuous actions.

    ## Action Space

    Both agents: ``Box(float32, low=[0, 0], high=[r_max, 2 pi])``, an action ``(r, phi)``: the
    mover goes ``r`` unit cells in heading ``phi`` (``0`` right, ``pi / 2`` up, ``pi`` left,
    ``3 pi / 2`` down) and stops where it would enter an obstacle's open interior or leave the
    map (:mod:`pe_game.continuous`: largest clear fraction by 40 bisection halvings, no margin).
    ``r = 0`` stays, for either agent. ``r_max`` defaults to the discrete step ``1 / res``.
    The idle agent's action is ignored (it may be left out or ``None``; if given it must still
    lie in the box).

    ## Observation Space

    ``Box(float32, (4,))``, the positions as in :class:`TrackingEnv` (no action mask: every
    action in the box is legal). Visibility at continuous positions is
    :class:`~pe_game.visibility.ContinuousVisibility` (the exact table at subcell centres).

    ## Infos

    As :class:`TrackingEnv`; ``illegal`` here means the move stopped short at a wall or the map
    border, ``illegal_moves`` counts those.

    ## Bad input

    An action outside the box, NaN or not two numbers is refused with a one-line
    :class:`~pe_game.continuous.ContinuousActionError` (a ``ValueError``) naming the agent and
    the value, and the environment is left as it was; nothing is clipped.

    ## Arguments

    ``r_max`` (unit cells, > 0; default ``1 / res``), then those of :class:`TrackingEnv`.
    """

    metadata = {**TrackingEnv.metadata, "name": "tracking_continuous_v0"}

    def __init__(self, map="env1", res: int = 1, *args, r_max: float | None = None, **kwargs):
        super().__init__(map, res, *args, **kwargs)
        r = default_r_max(self.game.res) if r_max is None else r_max
        if isinstance(r, bool) or not isinstance(r, int | float) or not np.isfinite(r) or r <= 0:
            raise ValueError(f"r_max {r_max!r}: must be a finite number > 0 (unit cells)")
        self.r_max = float(r)
        high = np.asarray(self._observation_spaces[EVADER]["observation"].high)
        box = spaces.Box(0.0, high, shape=(4,), dtype=np.float32)
        self._observation_spaces = {agent: box for agent in AGENTS}
        self._action_spaces = {
            agent: spaces.Box(
                np.zeros(2, dtype=np.float32),
                np.array([self.r_max, TWO_PI], dtype=np.float32),
                dtype=np.float32,
            )
            for agent in AGENTS
        }

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[self._check_agent(agent)]

    def _legal_mask(self, agent: str):  # no masks in continuous mode
        return None

    def _observations(self) -> dict:
        obs = np.concatenate([self._e[0], self._p[0]]).astype(np.float32)
        return {EVADER: obs, PURSUER: obs.copy()}

    def step(self, actions: dict):
        """One phase with continuous actions; returns ``(obs, rewards, terminations, truncations, infos)``."""
        self._check_step_actions(actions)
        mover = EVADER if self._phase == Phase.EVADER else PURSUER
        if actions.get(mover) is None:
            raise ValueError(f"actions: no action for {mover!r}, whose phase it is")
        # the box is a float32 Box: allow its rounded upper end
        limit = float(np.float32(self.r_max))
        polar = {a: check_polar(v, max(limit, self.r_max), f"action for {a!r}")
                 for a, v in actions.items() if v is not None}
        r, phi = polar[mover]
        # -- validated: from here on the state changes --
        game = self.game
        pos = self._e if mover == EVADER else self._p
        new, short = move_polar(game.continuous, game.bounds, pos, [r], [phi])
        if mover == EVADER:
            self._e, self._ce = new, game.snap(new)
            visible = None
        else:
            self._p, self._cp = new, game.snap(new)
            visible = bool(game.visible(self._p, self._e, self._cp, self._ce)[0])
        reward, terminated, truncated = self._end_phase(visible)
        self._illegal[EVADER] = self._illegal[PURSUER] = False
        self._illegal[mover] = bool(short[0])
        self._illegal_moves[mover] += bool(short[0])
        self._trail.append((self._e, self._p))
        rewards = {EVADER: -reward if reward else 0.0, PURSUER: reward}
        terms = {EVADER: terminated, PURSUER: terminated}
        truncs = {EVADER: truncated, PURSUER: truncated}
        if terminated or truncated:
            self.agents = []
        return self._observations(), rewards, terms, truncs, self._infos()

    def __repr__(self) -> str:
        return super().__repr__()[:-1].replace("TrackingEnv(", "ContinuousTrackingEnv(", 1) + f", r_max={self.r_max!r})"


def parallel_env(**kwargs) -> ContinuousTrackingEnv:
    """A :class:`ContinuousTrackingEnv` (PettingZoo module convention)."""
    return ContinuousTrackingEnv(**kwargs)


def env(**kwargs):
    """The AEC view of a :class:`ContinuousTrackingEnv` (PettingZoo module convention)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(ContinuousTrackingEnv(**kwargs))


__all__ = ["ContinuousTrackingEnv", "env", "parallel_env"]
