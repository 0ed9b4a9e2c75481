"""``N`` tracking games with continuous actions ``(r, phi)``, stepped together in numpy.

:class:`BatchedContinuousEnv` is the batched twin of
:class:`~pe_game.envs.continuous.ContinuousTrackingEnv`: the same ordered step (each call is one
phase, evader then pursuer), the motion rule of :mod:`pe_game.continuous` (a move stops where it
would enter an obstacle's open interior or leave the map), visibility at continuous positions
(:meth:`pe_game.game.Game.visible`), the same rewards, termination (sight lost after the
pursuer's phase) and truncation (``horizon`` time steps). Game ``i`` of the batch, started at the
same state and given the same actions, goes through the same positions, rewards and ends as a
single env (tested step for step).

Arrays, not dicts or tensordicts:

* :meth:`reset` returns the ``(N, 4)`` float32 observations ``[e_y, e_x, p_y, p_x]``;
* :meth:`step` takes the mover's ``(N, 2)`` actions ``(r, phi)`` (the idle agent has none) and
  returns ``(obs, reward, terminated, truncated)``: ``(N, 4)`` float32, ``(N,)`` float32 (the
  pursuer's reward, 1 when the evader is seen after the pursuer's phase; the evader's is its
  negative), ``(N,)`` bool and ``(N,)`` bool.

All games share the phase. A game that has ended stays where it is, out of play (reward 0, its
flags kept, its actions ignored though still checked against the box) until :meth:`reset` restarts
it; a partial reset is allowed between time steps only (evader to move). ``positions`` is the
exact float64 ``(N, 4)`` state, ``time_steps`` the completed time steps, ``done`` the ended
games, ``stopped_short`` the last phase's moves that stopped at a wall (the single env's
``illegal``) and ``illegal_moves`` the ``(N, 2)`` counts of those per episode.

Bad input (one-line :class:`ValueError`, state unchanged): actions outside the box ``[0, r_max]
x [0, 2 pi]``, NaN, or not ``(N, 2)`` (a :class:`~pe_game.continuous.ContinuousActionError`
naming the game and the value; nothing is clipped); ``step`` before ``reset``; a partial reset
in the pursuer's phase; rules with a slip (continuous actions have none) or two pursuers.
"""

from __future__ import annotations

import numpy as np

from pe_game.continuous import PHI_HIGH, ContinuousActionError, default_r_max, move_polar
from pe_game.envs.parallel import (
    DEFAULT_HORIZON,
    BatchClock,
    Phase,
    check_horizon,
    check_num_envs,
    check_one_pursuer,
    checked_reset_options,
    make_game,
)
from pe_game.game import Game
from pe_game.maps import GameMap
from pe_game.states import check_states, draw_states


class BatchedContinuousEnv(BatchClock):
    """``N`` continuous-action tracking games (see the module docstring).

    Args:
        map: built-in map name, TOML path, :class:`~pe_game.maps.GameMap` or a ready ``Game``.
        res: resolution; rule: ``"thesis"`` | ``"interior"``; rules: a
            :class:`~pe_game.rules.Rules` replacing ``rule`` / ``pursuer_stay``.
        num_envs: batch size ``N``.
        horizon: truncation, in time steps.
        reset_options: how :meth:`reset` draws initial states (as the single env's).
        seed: seed of the initial-state generator.
        r_max: largest step length in unit cells (default the discrete step ``1 / res``).
    """

    def __init__(
        self,
        map: GameMap | str | Game = "env1",  # shadows the builtin: the documented name
        res: int = 1,
        rule: str = "thesis",
        num_envs: int = 1,
        horizon: int = DEFAULT_HORIZON,
        reset_options: dict | None = None,
        seed: int | None = None,
        pursuer_stay: bool = True,
        rules=None,
        r_max: float | None = None,
    ):
        self.num_envs = check_num_envs(num_envs)
        self.game = make_game(map, res, rule, pursuer_stay, rules)
        check_one_pursuer(self.game, "BatchedContinuousEnv")
        if self.game.rules.slip:
            raise ValueError(f"rules slip = {self.game.rules.slip!r}: continuous actions have no slip (use slip = 0)")
        self.horizon = check_horizon(horizon)
        r = default_r_max(self.game.res) if r_max is None else r_max
        if isinstance(r, bool) or not isinstance(r, int | float) or not np.isfinite(r) or r <= 0:
            raise ValueError(f"r_max {r_max!r}: must be a finite number > 0 (unit cells)")
        self.r_max = float(r)
        self._limit = max(float(np.float32(self.r_max)), self.r_max)  # the float32 Box's rounded top
        self.reset_options, self._pools = checked_reset_options(self.game, reset_options)
        self._rng = np.random.default_rng(seed)
        self._started = False
        self._phase = Phase.EVADER

    # -- state -------------------------------------------------------------------------------

    @property
    def positions(self) -> np.ndarray:
        """float64 ``(N, 4)`` ``[e_y, e_x, p_y, p_x]`` (a copy)."""
        self._require_started("positions")
        return np.concatenate([self._e, self._p], axis=1)

    @property
    def stopped_short(self) -> np.ndarray:
        """``(N,)`` bool, the last phase's moves that stopped short at a wall or the border."""
        self._require_started("stopped_short")
        return self._short.copy()

    @property
    def illegal_moves(self) -> np.ndarray:
        """``(N, 2)`` int64 moves that stopped short (evader, pursuer) in each game's episode."""
        self._require_started("illegal_moves")
        return self._illegal_moves.copy()

    def observations(self) -> np.ndarray:
        """``(N, 4)`` float32 ``[e_y, e_x, p_y, p_x]``, the observation of both agents."""
        self._require_started("observations")
        return np.concatenate([self._e, self._p], axis=1).astype(np.float32)

    # -- reset / step ------------------------------------------------------------------------

    def reset(self, which: np.ndarray | None = None, states: np.ndarray | None = None, seed: int | None = None) -> np.ndarray:
        """Start new episodes for games ``which`` (bool ``(N,)``, default all; the first reset
        must start all), at ``states`` (float64 ``(k, 4)``, one per started game, validated as
        the single env's ``set_state``) or drawn from ``reset_options`` with the env's generator
        (reseeded by ``seed``); the evader moves first. Returns the observations of all games."""
        n = self.num_envs
        which = np.ones(n, dtype=bool) if which is None else np.asarray(which, dtype=bool).reshape(-1)
        if which.shape != (n,):
            raise ValueError(f"reset: which must be {n} booleans, got shape {which.shape}")
        idx = np.flatnonzero(which)
        if not self._started and len(idx) < n:
            raise ValueError("reset: the first reset must start every game")
        if self._started and len(idx) < n and self._phase != Phase.EVADER:
            raise ValueError("reset: a partial reset is only allowed between time steps (evader to move)")
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if states is not None:
            states = check_states(self.game, states, "states")
            if len(states) != len(idx):
                raise ValueError(f"reset: {len(states)} states for {len(idx)} games")
        else:
            states = draw_states(self.game, self._rng, len(idx), self.reset_options, self._pools)
        # -- validated: from here on the state changes --
        if not self._started:
            self._alloc()
        self._e[idx], self._p[idx] = states[:, 0:2], states[:, 2:4]
        self._ce[idx], self._cp[idx] = self.game.snap(states[:, 0:2]), self.game.snap(states[:, 2:4])
        for flags in (self._t, self._done, self._term, self._trunc, self._short, self._illegal_moves):
            flags[idx] = 0
        self._phase = Phase.EVADER
        self._started = True
        return self.observations()

    def _alloc(self) -> None:
        n = self.num_envs
        self._e, self._p = np.zeros((n, 2)), np.zeros((n, 2))
        self._ce, self._cp = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        self._t = np.zeros(n, dtype=np.int64)
        self._done, self._term, self._trunc = (np.zeros(n, dtype=bool) for _ in range(3))
        self._short = np.zeros(n, dtype=bool)
        self._illegal_moves = np.zeros((n, 2), dtype=np.int64)

    def check_actions(self, actions) -> np.ndarray:
        """The actions as float64 ``(N, 2)`` ``(r, phi)``; a one-line
        :class:`~pe_game.continuous.ContinuousActionError` naming the first game outside the box."""
        mover = "evader" if self._phase == Phase.EVADER else "pursuer"
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ContinuousActionError(f"actions for {mover!r}: must be an array (N, 2) of (r, phi)") from None
        if a.shape != (self.num_envs, 2):
            raise ContinuousActionError(f"actions for {mover!r}: shape {a.shape}, must be ({self.num_envs}, 2) (r, phi)")
        r, phi = a[:, 0], a[:, 1]
        bad = ~((r >= 0) & (r <= self._limit) & (phi >= 0) & (phi <= PHI_HIGH))  # NaN fails too
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ContinuousActionError(f"actions for {mover!r}: game {k}: (r, phi) = ({r[k]!r}, {phi[k]!r}) "
                                        f"out of the box [0, {self.r_max!r}] x [0, 2 pi]")
        return a

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One phase: the mover's actions ``(N, 2)`` ``(r, phi)``; returns ``(obs, reward,
        terminated, truncated)`` (module docstring). Ended games stay put."""
        self._require_started("step")
        a = self.check_actions(actions)
        # -- validated: from here on the state changes --
        game = self.game
        live = np.flatnonzero(~self._done)
        reward = np.zeros(self.num_envs, dtype=np.float32)
        self._short[:] = False
        evader = self._phase == Phase.EVADER
        pos, cells = (self._e, self._ce) if evader else (self._p, self._cp)
        if len(live):
            new, short = move_polar(game.continuous, game.bounds, pos[live], a[live, 0], a[live, 1])
            pos[live], cells[live] = new, game.snap(new)
            self._short[live] = short
            self._illegal_moves[live, 0 if evader else 1] += short
        if evader:
            self._phase = Phase.PURSUER
        else:
            self._phase = Phase.EVADER
            if len(live):
                seen = game.visible(self._p[live], self._e[live], self._cp[live], self._ce[live])
                self._t[live] += 1
                reward[live] = seen
                self._term[live] = ~seen
                self._trunc[live] = seen & (self._t[live] >= self.horizon)
                self._done[live] = self._term[live] | self._trunc[live]
        return self.observations(), reward, self._term.copy(), self._trunc.copy()

    def __repr__(self) -> str:
        return (f"BatchedContinuousEnv(map={self.game.map.name!r}, res={self.game.res}, num_envs={self.num_envs}, "
                f"horizon={self.horizon}, r_max={self.r_max!r})")


__all__ = ["BatchedContinuousEnv"]
