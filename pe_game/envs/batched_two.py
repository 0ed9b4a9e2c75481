"""``N`` two-pursuer games stepped together, in numpy: the batched twin of
:class:`~pe_game.envs.two_pursuers.TwoPursuerEnv`.

The rules are :class:`~pe_game.game.Game`'s at batch ``N`` (the same ``advance``, ``visible``
and ``masks`` the single env calls at batch 1), with the single env's ordered step: each
:meth:`BatchedTwoPursuerEnv.step` is one phase, the evader's (actions ``(N,)``) or the
pursuers' (actions ``(N,)`` for each of ``pursuer_0`` and ``pursuer_1``, both moving at once);
after a pursuer phase the evader is seen when either pursuer sees it, the pursuers get ``+1`` per
game where it is seen, the evader ``-1``, and a game where it is not seen terminates. Truncation
after ``horizon`` time steps. Every game shares the phase; a game that ended stays ended (a
``step`` refuses it) until :meth:`~BatchedTwoPursuerEnv.reset_games` starts it again, between
time steps.

Observations (:meth:`~BatchedTwoPursuerEnv.observations`): ``"observation"`` float32 ``(N, 6)``
``[e_y, e_x, p0_y, p0_x, p1_y, p1_x]`` (unit cells; ``e_{t+1}`` in the pursuer phase) and
``"action_mask"``, per agent a bool ``(N, A)`` (an idle agent: only action 0; a stuck mover:
action 0, which leaves it in place). Initial states: ``"visible-cells"`` (uniform over the cell
states where the evader is seen, by rejection, from the env's generator) or given ``(N, 6)``
float64 states (free points, the evader seen).

Bad input (``ValueError``, state unchanged): a missing, non-integer or out-of-range action of a
mover, ``step`` before ``reset`` or on a game that is over, a partial reset in the middle of a
time step, bad start states.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from pe_game.envs.parallel import (
    DEFAULT_HORIZON,
    BatchClock,
    Phase,
    check_horizon,
    check_num_envs,
    make_game,
)
from pe_game.envs.two_pursuers import AGENTS, EVADER, PURSUERS, two_rules
from pe_game.game import Game
from pe_game.maps import GameMap
from pe_game.states import check_states

#: Draws per rejection round of ``"visible-cells"`` (times the number of games to draw), rounds.
_DRAW_FACTOR, _DRAW_ROUNDS = 2, 1000


class BatchedTwoPursuerEnv(BatchClock):
    """``N`` two-pursuer tracking games (see the module docstring).

    Args:
        map, res, rule, pursuer_stay, rules: the game, as for
            :class:`~pe_game.envs.two_pursuers.TwoPursuerEnv`.
        num_envs: batch size ``N``; horizon: truncation, in time steps.
        seed: seed of the generator that draws start states.
    """

    def __init__(
        self,
        map: GameMap | str | Game = "env1",  # shadows the builtin: the documented name
        res: int = 1,
        rule: str = "thesis",
        num_envs: int = 1,
        horizon: int = DEFAULT_HORIZON,
        seed: int | None = None,
        pursuer_stay: bool = True,
        rules=None,
    ):
        self.num_envs = check_num_envs(num_envs)
        self.game = make_game(map, res, rule, pursuer_stay, two_rules(rules))
        self.horizon = check_horizon(horizon)
        self.n_actions = {EVADER: self.game.n_actions["evader"], **dict.fromkeys(PURSUERS, self.game.n_actions["pursuer"])}
        self._rng = np.random.default_rng(seed)
        centres = self.game.grid.centres
        self._centre_masks = {who: self._fixed(self.game.masks(centres, who)) for who in ("evader", "pursuer")}
        self._idle = {a: np.eye(k, dtype=bool)[np.zeros(self.num_envs, dtype=np.int64)] for a, k in self.n_actions.items()}
        self._started = False

    @staticmethod
    def _fixed(mask: np.ndarray) -> np.ndarray:
        mask[~mask.any(axis=1), 0] = True  # a stuck mover is offered action 0, which stays
        return mask

    # -- state -------------------------------------------------------------------------------

    @property
    def positions(self) -> np.ndarray:
        """float64 ``(N, 6)`` ``[e_y, e_x, p0_y, p0_x, p1_y, p1_x]`` (a copy)."""
        self._require_started("positions")
        return self._pos.reshape(self.num_envs, 6).copy()

    @property
    def illegal_moves(self) -> np.ndarray:
        """``(N, 3)`` int64 illegal moves (evader, pursuer_0, pursuer_1) of each game's episode."""
        self._require_started("illegal_moves")
        return self._illegal.copy()

    # -- reset -------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, states=None) -> dict:
        """Start every game; ``states``: ``(N, 6)`` start states, else drawn. Returns
        :meth:`observations`."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        return self.reset_games(np.ones(self.num_envs, dtype=bool), states)

    def reset_games(self, which, states=None) -> dict:
        """Start new episodes of the games ``which`` (bool ``(N,)``), between time steps;
        ``states``: ``(len, 6)`` start states of those games, else drawn."""
        which = np.asarray(which, dtype=bool).reshape(-1)
        if which.shape != (self.num_envs,):
            raise ValueError(f"reset_games: which has shape {which.shape}, expected ({self.num_envs},)")
        idx = np.flatnonzero(which)
        if self._started and len(idx) < self.num_envs and self._phase != Phase.EVADER:
            raise ValueError("reset_games: a partial reset is only allowed between time steps (evader phase)")
        if not self._started and len(idx) < self.num_envs:
            raise ValueError("reset_games: the first reset must reset every game")
        pos, cells = self._drawn(len(idx)) if states is None else self._checked(states, len(idx))
        if not self._started:
            n = self.num_envs
            self._pos = np.zeros((n, 3, 2))
            self._cells = np.zeros((n, 3), dtype=np.int64)
            self._t = np.zeros(n, dtype=np.int64)
            self._done = np.zeros(n, dtype=bool)
            self._term = np.zeros(n, dtype=bool)
            self._trunc = np.zeros(n, dtype=bool)
            self._visible = np.ones(n, dtype=bool)
            self._illegal = np.zeros((n, 3), dtype=np.int64)
        self._pos[idx], self._cells[idx] = pos, cells
        for arr, value in ((self._t, 0), (self._done, False), (self._term, False), (self._trunc, False),
                           (self._visible, True), (self._illegal, 0)):
            arr[idx] = value
        self._phase = Phase.EVADER
        self._started = True
        self._mask = self._masks(0, "evader")
        return self.observations()

    def _drawn(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        grid, visible = self.game.grid, self.game.visible_table
        got = np.empty((0, 3), dtype=np.int64)
        for _ in range(_DRAW_ROUNDS):
            if len(got) >= k:
                break
            c = self._rng.integers(0, grid.n, size=(_DRAW_FACTOR * k + 16, 3))
            got = np.concatenate([got, c[visible[c[:, 0], c[:, 1]] | visible[c[:, 0], c[:, 2]]]])
        if len(got) < k:
            raise ValueError(f"init 'visible-cells': no cell state of {grid.map.name} where the evader is seen")
        cells = got[:k]
        return grid.centres[cells], cells

    def _checked(self, states, k: int) -> tuple[np.ndarray, np.ndarray]:
        try:
            s = np.array(states, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"states: must be ({k}, 6) numbers [e_y, e_x, p0_y, p0_x, p1_y, p1_x]") from None
        if s.shape != (k, 6):
            raise ValueError(f"states: shape {s.shape}, expected ({k}, 6) [e_y, e_x, p0_y, p0_x, p1_y, p1_x]")
        for i in (0, 1):  # finite, in the map, free (one line naming the value)
            check_states(self.game, np.concatenate([s[:, 0:2], s[:, 2 + 2 * i : 4 + 2 * i]], axis=1), "states", False)
        pos = s.reshape(k, 3, 2)
        cells = self.game.snap(pos.reshape(-1, 2)).reshape(k, 3)
        unseen = np.flatnonzero(~self._seen(pos, cells))
        if len(unseen):
            raise ValueError(f"states: row {int(unseen[0])} {s[unseen[0]].tolist()}: neither pursuer sees the evader")
        return pos, cells

    # -- step --------------------------------------------------------------------------------

    def _seen(self, pos: np.ndarray, cells: np.ndarray) -> np.ndarray:
        game = self.game
        return game.visible(pos[:, 1], pos[:, 0], cells[:, 1], cells[:, 0]) | game.visible(
            pos[:, 2], pos[:, 0], cells[:, 2], cells[:, 0]
        )

    def _masks(self, i: int, who: str) -> np.ndarray:
        cells = self._cells[:, i]
        if cells.min() >= 0:
            return self._centre_masks[who][cells]
        return self._fixed(self.game.masks(self._pos[:, i], who, cells))

    def _movers(self) -> tuple[str, ...]:
        return (EVADER,) if self._phase == Phase.EVADER else PURSUERS

    def _actions(self, actions) -> list[np.ndarray]:
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions {type(actions).__name__}: must be a dict {{agent: (N,) actions}}")
        out = []
        for agent in self._movers():
            if actions.get(agent) is None:
                raise ValueError(f"actions: no actions for {agent!r}, whose phase it is")
            a = np.asarray(actions[agent])
            if not np.issubdtype(a.dtype, np.integer) or a.shape != (self.num_envs,):
                raise ValueError(f"actions[{agent!r}]: must be ({self.num_envs},) integers, got {a.dtype} {a.shape}")
            if a.min() < 0 or a.max() >= self.n_actions[agent]:
                bad = int(a.min() if a.min() < 0 else a.max())
                raise ValueError(f"actions[{agent!r}]: {bad} out of range [0, {self.n_actions[agent]})")
            out.append(a.astype(np.int64))
        return out

    def step(self, actions: Mapping) -> tuple[dict, dict, np.ndarray, np.ndarray]:
        """One phase; ``actions[agent]`` ``(N,)`` ints for the movers (idle agents' are ignored).
        Returns ``(observations, rewards per agent (N,) float32, terminated (N,), truncated (N,))``."""
        self._require_started("step")
        if self._done.any():
            raise ValueError(f"step: game {int(np.flatnonzero(self._done)[0])} (and maybe others) is over; "
                             "reset it first (reset_games)")
        acts = self._actions(actions)
        # -- validated: from here on the state changes --
        game, n = self.game, self.num_envs
        reward = np.zeros(n, dtype=np.float32)
        if self._phase == Phase.EVADER:
            self._pos[:, 0], self._cells[:, 0], bad = game.advance(self._pos[:, 0], self._cells[:, 0], acts[0], "evader")
            self._illegal[:, 0] += bad
            self._phase = Phase.PURSUER
            self._mask = (self._masks(1, "pursuer"), self._masks(2, "pursuer"))
        else:
            for i, a in ((1, acts[0]), (2, acts[1])):
                self._pos[:, i], self._cells[:, i], bad = game.advance(self._pos[:, i], self._cells[:, i], a, "pursuer")
                self._illegal[:, i] += bad
            self._visible = self._seen(self._pos, self._cells)
            self._t += 1
            reward = self._visible.astype(np.float32)
            self._term = ~self._visible
            self._trunc = self._visible & (self._t >= self.horizon)
            self._done = self._term | self._trunc
            self._phase = Phase.EVADER
            self._mask = self._masks(0, "evader")
        rewards = {EVADER: np.subtract(0.0, reward, dtype=np.float32), **{a: reward.copy() for a in PURSUERS}}
        return self.observations(), rewards, self._term.copy(), self._trunc.copy()

    def observations(self) -> dict:
        """``{"observation": (N, 6) float32, "action_mask": {agent: (N, A) bool}}`` (copies)."""
        self._require_started("observations")
        obs = self._pos.reshape(self.num_envs, 6).astype(np.float32)
        if self._phase == Phase.EVADER:
            masks = {EVADER: self._mask.copy(), **{a: self._idle[a].copy() for a in PURSUERS}}
        else:
            masks = {EVADER: self._idle[EVADER].copy(), PURSUERS[0]: self._mask[0].copy(), PURSUERS[1]: self._mask[1].copy()}
        return {"observation": obs, "action_mask": masks}

    def __repr__(self) -> str:
        g = self.game
        return f"BatchedTwoPursuerEnv({g.map.name!r}, res={g.res}, num_envs={self.num_envs}, horizon={self.horizon})"


__all__ = ["AGENTS", "BatchedTwoPursuerEnv"]
