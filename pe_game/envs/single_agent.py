"""A single-agent Gymnasium view of :class:`~pe_game.envs.parallel.TrackingEnv` for learners.

:class:`SingleAgentEnv` is a ``gymnasium.Env`` for one side against a fixed opponent
:class:`~pe_game.policies.Policy` (the thesis' pursuer-only RL: the pursuer learns against the
loop evader). One ``step`` is one full time step for the learner. The AEC view is
:func:`pe_game.envs.parallel.env`.
"""

from __future__ import annotations

from collections.abc import Mapping

import gymnasium
import numpy as np

from pe_game.envs.parallel import EVADER, PURSUER, Phase, TrackingEnv, check_action
from pe_game.policies.base import AGENTS as SIDES
from pe_game.policies.base import Policy, PolicyError


class SingleAgentEnv(gymnasium.Env):
    """One side of the tracking game as a ``gymnasium.Env``; the other side is a fixed policy.

    ## Spaces

    As :class:`~pe_game.envs.parallel.TrackingEnv` for ``agent``: ``Dict(observation=Box(float32, (4,)),
    action_mask=Box(int8, (A,)))`` and ``Discrete(4)`` (evader) or ``Discrete(5)`` (pursuer).
    :meth:`action_masks` returns the current mask as bool (the ``sb3-contrib`` convention).

    ## Dynamics

    * ``agent="pursuer"``: at reset (and after every step) the opponent evader plays its phase,
      so the learner always observes ``[e_{t+1}, p_t]``. ``step(a)`` plays the pursuer phase,
      then the next evader phase. Reward ``+1`` per time step in sight (thesis chapter 5).
    * ``agent="evader"``: the learner observes ``[e_t, p_t]``; ``step(a)`` plays the evader phase
      then the opponent pursuer's phase. Reward ``-1`` per time step in sight (zero-sum).

    Terminated on escape, truncated at ``horizon`` time steps. ``info`` is the learner's
    ``infos`` entry of the underlying env, plus ``opponent_illegal`` (the opponent's move was
    illegal) and ``state`` (float64 ``[e_y, e_x, p_y, p_x]``).

    ## Seeding

    ``reset(seed=...)`` seeds ``self.np_random``, which draws the initial state and the seed the
    opponent is reset with (``opponent.reset(1, seed)``); nothing else is random.

    ## Arguments

    ``agent`` (``"evader"`` | ``"pursuer"``), ``opponent`` (a Policy playing the other side),
    ``continuous`` (default False: the learner acts in the ``Box`` ``(r, phi)`` of
    :class:`~pe_game.envs.continuous.ContinuousTrackingEnv`, observes ``Box(float32, (4,))`` and
    has no :meth:`action_masks`; the opponent still plays its discrete policy, each action ``k``
    becoming the step of length ``1 / res`` in move ``k``'s direction; ``r_max`` may be passed),
    then the arguments of :class:`~pe_game.envs.parallel.TrackingEnv` (``map``, ``res``, ``rule``,
    ``horizon``, ``render_mode``, ``reset_options``, ...).
    """

    metadata = TrackingEnv.metadata

    def __init__(self, agent: str, opponent: Policy, render_mode: str | None = None, continuous: bool = False,
                 **env_kwargs):
        if agent not in SIDES:
            raise ValueError(f"agent {agent!r}: must be one of {', '.join(SIDES)}")
        other = SIDES[1 - SIDES.index(agent)]
        for attr in ("act", "reset"):
            if not hasattr(opponent, attr):
                raise PolicyError(f"opponent {opponent!r}: not a Policy (no {attr!r} method)")
        if getattr(opponent, "agent", other) != other:
            raise PolicyError(
                f"opponent {getattr(opponent, 'name', opponent)!r} plays the {opponent.agent}, but the opponent of the {agent} is the {other}"
            )
        self.side = agent
        self.opponent = opponent
        self.continuous = bool(continuous)
        if self.continuous:
            from pe_game.envs.continuous import ContinuousTrackingEnv

            self.env = ContinuousTrackingEnv(render_mode=render_mode, **env_kwargs)
        else:
            self.env = TrackingEnv(render_mode=render_mode, **env_kwargs)
        self.render_mode = render_mode
        self._me = EVADER if agent == "evader" else PURSUER
        self._them = PURSUER if agent == "evader" else EVADER
        self._my_phase = Phase.EVADER if agent == "evader" else Phase.PURSUER
        self.observation_space = self.env.observation_space(self._me)
        self.action_space = self.env.action_space(self._me)
        self._obs: dict | None = None
        self._done = True

    @property
    def game(self):
        return self.env.game

    def action_masks(self) -> np.ndarray:
        """Bool mask of the learner's legal actions now."""
        if self.continuous:
            raise ValueError("action_masks: continuous actions have no mask")
        if self._obs is None:
            raise ValueError("action_masks: call reset() first")
        return self._obs[self._me]["action_mask"].astype(bool)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options {options!r}: must be a dict")
        env_seed = int(self.np_random.integers(2**31))
        opp_seed = int(self.np_random.integers(2**31))
        obs, infos = self.env.reset(seed=env_seed, options=options)
        self.opponent.reset(1, opp_seed)
        self._done = False
        self._opp_illegal = False
        if self.side == "pursuer":
            obs, _, term, trunc, infos = self._opponent_phase(obs)
            # an evader phase never ends the game unless max_cycles is 1
            self._done = term or trunc
        self._obs = obs
        return obs[self._me], self._info(infos)

    def _opponent_phase(self, obs: dict):
        if self.continuous:
            return self._continuous_opponent_phase()
        o = obs[self._them]
        action = self.opponent.act(o["observation"][None], o["action_mask"][None])
        a = check_action(
            self._them, np.asarray(action).reshape(-1)[0], self.env.action_space(self._them).n
        )
        obs, rewards, terms, truncs, infos = self.env.step({self._them: a})
        self._opp_illegal = bool(infos[self._them]["illegal"])
        return obs, rewards[self._me], terms[self._me], truncs[self._me], infos

    def _continuous_opponent_phase(self):
        """The discrete opponent's move as the polar action of the same step."""
        from pe_game.continuous import displacement_to_polar

        game, pos = self.game, self.env.positions
        side = self._them.split("_")[0]
        own = pos[:2] if side == "evader" else pos[2:]
        mask = game.masks(own[None], side).astype(np.int8)
        k = int(np.asarray(self.opponent.act(pos[None].astype(np.float32), mask)).reshape(-1)[0])
        deltas = game.grid.evader_deltas if side == "evader" else game.grid.pursuer_deltas
        if not 0 <= k < len(deltas):
            raise PolicyError(f"opponent action {k}: out of range [0, {len(deltas)})")
        polar = displacement_to_polar(deltas[k][None] / game.res, 1.0 / game.res)[0]
        obs, rewards, terms, truncs, infos = self.env.step({self._them: polar})
        self._opp_illegal = bool(infos[self._them]["illegal"])
        return obs, rewards[self._me], terms[self._me], truncs[self._me], infos

    def step(self, action):
        if self._done:
            raise ValueError("step: the episode is over; call reset() to start a new one")
        a = action if self.continuous else check_action(self._me, action, self.env.action_space(self._me).n)
        obs, rewards, terms, truncs, infos = self.env.step({self._me: a})
        reward = rewards[self._me]
        term, trunc = terms[self._me], truncs[self._me]
        self._opp_illegal = False
        if not (term or trunc) and self.env.phase != self._my_phase:
            obs, r2, term, trunc, infos = self._opponent_phase(obs)
            reward += r2
        self._obs = obs
        self._done = term or trunc
        return obs[self._me], float(reward), bool(term), bool(trunc), self._info(infos)

    def _info(self, infos: dict) -> dict:
        info = dict(infos[self._me])
        info["opponent_illegal"] = self._opp_illegal
        info["state"] = self.env.positions
        return info

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()
