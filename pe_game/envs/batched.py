"""A batched torchrl environment over :class:`pe_game.game.Game`: ``N`` games stepped together.

:class:`BatchedTrackingEnv` is the training twin of :class:`~pe_game.envs.parallel.TrackingEnv`: the same
rules (the same ``Game`` methods, at batch ``N`` instead of 1), the same ordered step (each env
step is one phase: evader, then pursuer), the same rewards, ends and masks. Its tensordict is
kept lean for speed (every leaf costs time in torchrl's step, ``step_mdp`` and partial resets):

| key                                       | shape / dtype                                     |
|-------------------------------------------|---------------------------------------------------|
| ``(group, "observation")``                | ``[N, 1, 4]`` float32 ``[e_y, e_x, p_y, p_x]``    |
| ``(group, "action_mask")``                | ``[N, 1, A]`` bool (idle agent: only action 0)    |
| ``(group, "action")``                     | ``[N, 1]`` int64 (the idle agent's is ignored)    |
| ``(group, "reward")``                     | ``[N, 1, 1]`` float32, zero-sum                   |
| ``"phase"``                               | ``[N, 1]`` int64, who moves next (0 evader, 1 pursuer) |
| ``"done"`` / ``"terminated"`` / ``"truncated"`` | ``[N, 1]`` bool                             |

``group`` is ``"evader"`` (``A = 4``) or ``"pursuer"`` (``A = 5``), with an agent dimension of
size 1 as torchrl's multi-agent envs have. (``PettingZooWrapper(TrackingEnv(...))`` nests the
observation one level deeper, ``(group, "observation", "observation")``, and adds per-group
done and info entries; the values are the same.)

All games share the phase (a game ends only after a pursuer phase, so a reset game starts in
step with the others); a partial reset in the middle of a time step raises ``ValueError``.
Initial states are drawn from ``reset_options`` (see :func:`pe_game.states.draw_states`) with
the env's generator (seeded by ``seed`` or ``set_seed``); ``env.reset(TensorDict({"init_state":
S}, [N]), set_state=True)`` starts the reset games at the float64 ``[N, 4]`` states ``S``
instead. ``env.positions`` is the exact float64 ``[N, 4]`` state, ``env.time_steps`` the
completed time steps, ``env.illegal_moves`` the ``[N, 2]`` illegal-move counts of the episodes.

Bad input (``ValueError``, state unchanged): non-integer or out-of-range actions of either
group, ``step`` on a game that is over (reset it first: torchrl's rollouts and collectors do).

Use ``torch.set_num_threads(1)`` for throughput on small CPUs: the step is numpy, the tensors
wrap its arrays.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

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

GROUPS = ("evader", "pursuer")


class BatchedTrackingEnv(BatchClock, EnvBase):
    """``N`` tracking games as one torchrl env (see the module docstring for the layout).

    Args:
        map: built-in map name, TOML path, :class:`~pe_game.maps.GameMap` or a ready ``Game``.
        res: resolution (subcells per unit); rule: ``"thesis"`` | ``"interior"``.
        rules: a :class:`~pe_game.rules.Rules` replacing ``rule`` / ``pursuer_stay`` (with
            ``moves = 8`` the action specs have 8 and 9 actions; with ``slip = q > 0`` each phase
            draws ``(2, N)`` uniforms from the env's generator, as
            :meth:`pe_game.game.Game.slip_actions` says; more than one pursuer is refused).
        num_envs: batch size ``N``.
        horizon: truncation, in time steps.
        reset_options: how reset draws initial states (``{"init": ...}``, ``{"state": ...}``,
            ``{"states": ...}``), default uniform visible cell states.
        seed: seed of the initial-state generator (also settable with ``set_seed``).
    """

    _supports_set_state = True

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
        device: str | torch.device = "cpu",
        rules=None,
    ):
        n = check_num_envs(num_envs)
        super().__init__(batch_size=torch.Size([n]), device=device)
        self.game = make_game(map, res, rule, pursuer_stay, rules)
        check_one_pursuer(self.game, "BatchedTrackingEnv")
        self.horizon = check_horizon(horizon)
        self.reset_options, self._pools = checked_reset_options(self.game, reset_options)
        self.num_envs = n
        self._n_actions = dict(self.game.n_actions)
        self._rng = np.random.default_rng(seed)
        centres = self.game.grid.centres
        self._may_stick = {
            g: bool((~self.game.masks(centres, g).any(axis=1)).any()) for g in GROUPS
        }
        self._make_specs()
        self._on_cpu = torch.device(self.device).type == "cpu"
        self._td_device = self.device if self._on_cpu else None  # numpy data lives on the cpu
        self._started = False

    # -- specs -------------------------------------------------------------------------------

    def _make_specs(self) -> None:
        n, dev = self.num_envs, self.device
        m = self.game.map
        high = torch.tensor([m.height, m.width, m.height, m.width], dtype=torch.float32)
        obs = {"phase": Categorical(2, shape=(n, 1), dtype=torch.int64, device=dev)}
        act, rew = {}, {}
        for group in GROUPS:
            a = self._n_actions[group]
            obs[group] = Composite(
                {
                    "observation": Bounded(
                        low=torch.zeros(n, 1, 4),
                        high=high.expand(n, 1, 4).clone(),
                        shape=(n, 1, 4),
                        dtype=torch.float32,
                        device=dev,
                    ),
                    "action_mask": Categorical(2, shape=(n, 1, a), dtype=torch.bool, device=dev),
                },
                shape=(n, 1),
            )
            act[group] = Composite(
                {"action": Categorical(a, shape=(n, 1), dtype=torch.int64, device=dev)},
                shape=(n, 1),
            )
            rew[group] = Composite(
                {"reward": Unbounded(shape=(n, 1, 1), dtype=torch.float32, device=dev)},
                shape=(n, 1),
            )
        self.full_observation_spec = Composite(obs, shape=(n,), device=dev)
        self.full_action_spec = Composite(act, shape=(n,), device=dev)
        self.full_reward_spec = Composite(rew, shape=(n,), device=dev)
        self.full_done_spec = Composite(
            {
                k: Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev)
                for k in ("done", "terminated", "truncated")
            },
            shape=(n,),
            device=dev,
        )

    # -- state -------------------------------------------------------------------------------

    @property
    def positions(self) -> np.ndarray:
        """float64 ``[N, 4]`` ``[e_y, e_x, p_y, p_x]`` (a copy)."""
        self._require_started("positions")
        return np.concatenate([self._e, self._p], axis=1)

    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    # -- reset / step ------------------------------------------------------------------------

    def _reset(
        self, tensordict: TensorDictBase | None = None, set_state: bool = False, **kwargs
    ) -> TensorDictBase:
        n = self.num_envs
        which = np.ones(n, dtype=bool)
        if tensordict is not None and self._started:
            flag = tensordict.get("_reset", None)
            if flag is not None:
                which = flag.reshape(n, -1).any(dim=1).cpu().numpy()
        states = None
        if set_state:
            given = None if tensordict is None else tensordict.get("init_state", None)
            if given is None:
                raise ValueError(
                    "reset(set_state=True): the tensordict needs an 'init_state' entry [N, 4]"
                )
            states = np.asarray(given.detach().cpu().numpy(), dtype=np.float64).reshape(n, -1)
        return self._reset_games(which, states)

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Reset the games whose ``"done"`` is set (the contract of ``EnvBase.maybe_reset``).

        Faster than the generic path: the reset output already holds every game's current
        data, so it replaces the entries instead of being merged under the reset mask.
        """
        done = tensordict.get("done", None)
        if done is None or not bool(done.any()):
            return tensordict
        tensordict.update(
            self._reset_games(done.reshape(self.num_envs, -1).any(dim=1).cpu().numpy())
        )
        return tensordict

    def _reset_games(self, which: np.ndarray, states: np.ndarray | None = None) -> TensorDictBase:
        """Start new episodes for games ``which`` (bool ``[N]``); ``states``: ``[N, 4]`` or drawn."""
        n = self.num_envs
        idx = np.flatnonzero(which)
        partial = len(idx) < n
        if partial and self._started and self._phase != Phase.EVADER:
            raise ValueError(
                "reset: a partial reset is only allowed between time steps (evader phase)"
            )
        if states is not None:
            states = check_states(self.game, states[idx], "init_state")
        else:
            states = draw_states(self.game, self._rng, len(idx), self.reset_options, self._pools)
        if not self._started:
            if partial:
                raise ValueError("reset: the first reset must reset every game")
            self._alloc()
        # -- validated: from here on the state changes --
        game = self.game
        self._e[idx] = states[:, 0:2]
        self._p[idx] = states[:, 2:4]
        self._ce[idx] = game.snap(states[:, 0:2])
        self._cp[idx] = game.snap(states[:, 2:4])
        self._t[idx] = 0
        self._done[idx] = False
        self._visible[idx] = True
        self._illegal_moves[idx] = 0
        self._term[idx] = False
        self._trunc[idx] = False
        self._phase = Phase.EVADER
        self._started = True
        self._mask_e = self._legal_masks("evader")
        return self._output(rewards=None)

    def _alloc(self) -> None:
        n = self.num_envs
        self._e = np.zeros((n, 2))
        self._p = np.zeros((n, 2))
        self._ce = np.zeros(n, dtype=np.int64)
        self._cp = np.zeros(n, dtype=np.int64)
        self._t = np.zeros(n, dtype=np.int64)
        self._done = np.zeros(n, dtype=bool)
        self._term = np.zeros(n, dtype=bool)
        self._trunc = np.zeros(n, dtype=bool)
        self._visible = np.ones(n, dtype=bool)
        self._illegal_moves = np.zeros((n, 2), dtype=np.int64)
        self._idle = {
            g: np.eye(a, dtype=bool)[np.zeros(n, dtype=np.int64)]
            for g, a in self._n_actions.items()
        }

    def _legal_masks(self, group: str) -> np.ndarray:
        if group == "evader":
            mask = self.game.masks(self._e, "evader", self._ce)
        else:
            mask = self.game.masks(self._p, "pursuer", self._cp)
        cells = self._ce if group == "evader" else self._cp
        if self._may_stick[group] or cells.min() < 0:
            # as the ParallelEnv: a stuck agent is offered action 0, which leaves it in place
            mask[~mask.any(axis=1), 0] = True
        return mask

    def _actions(self, tensordict: TensorDictBase, group: str) -> np.ndarray:
        a = tensordict.get((group, "action"))
        if a.dtype in (torch.float16, torch.float32, torch.float64, torch.bfloat16, torch.bool):
            raise ValueError(f"({group!r}, 'action'): must be an integer tensor, got {a.dtype}")
        a = a.reshape(self.num_envs, -1)
        if a.shape[1] != 1:
            raise ValueError(
                f"({group!r}, 'action'): one action per game expected, got shape {tuple(a.shape)}"
            )
        a = a[:, 0].cpu().numpy()
        lo, hi = a.min(), a.max()
        if lo < 0 or hi >= self._n_actions[group]:
            bad = lo if lo < 0 else hi
            raise ValueError(
                f"({group!r}, 'action'): {int(bad)} out of range [0, {self._n_actions[group]})"
            )
        return a

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._require_started("step")
        if self._done.any():
            k = int(np.flatnonzero(self._done)[0])
            raise ValueError(
                f"step: game {k} (and maybe others) is over; reset it first ('_reset')"
            )
        a_e = self._actions(tensordict, "evader")
        a_p = self._actions(tensordict, "pursuer")
        # -- validated: from here on the state changes --
        game = self.game
        n = self.num_envs
        reward = np.zeros(n, dtype=np.float32)
        if self._phase == Phase.EVADER:
            a_e = game.slip_actions(self._e, self._ce, a_e, "evader", self._rng)  # as chosen at slip 0
            self._e, self._ce, bad = game.advance(self._e, self._ce, a_e, "evader")
            self._illegal_moves[:, 0] += bad
            self._phase = Phase.PURSUER
            self._mask_p = self._legal_masks("pursuer")
        else:
            a_p = game.slip_actions(self._p, self._cp, a_p, "pursuer", self._rng)
            self._p, self._cp, bad = game.advance(self._p, self._cp, a_p, "pursuer")
            self._illegal_moves[:, 1] += bad
            self._visible = game.visible(self._p, self._e, self._cp, self._ce)
            self._t += 1
            reward = self._visible.astype(np.float32)
            self._term = ~self._visible
            self._trunc = self._visible & (self._t >= self.horizon)
            self._done = self._term | self._trunc
            self._phase = Phase.EVADER
            self._mask_e = self._legal_masks("evader")
        return self._output(rewards=reward)

    @property
    def illegal_moves(self) -> np.ndarray:
        """``[N, 2]`` int64 illegal moves (evader, pursuer) in each game's current episode."""
        self._require_started("illegal_moves")
        return self._illegal_moves.copy()

    def _output(self, rewards: np.ndarray | None) -> TensorDictBase:
        n = self.num_envs
        obs = np.empty((n, 1, 4), dtype=np.float32)
        obs[:, 0, 0:2] = self._e
        obs[:, 0, 2:4] = self._p
        if self._phase == Phase.EVADER:
            mask_e, mask_p = self._mask_e, self._idle["pursuer"]
        else:
            mask_e, mask_p = self._idle["evader"], self._mask_p
        term = torch.from_numpy(self._term[:, None].copy())
        trunc = torch.from_numpy(self._trunc[:, None].copy())
        evader = {
            "observation": torch.from_numpy(obs),
            "action_mask": torch.from_numpy(mask_e[:, None, :].copy()),
        }
        pursuer = {
            "observation": torch.from_numpy(obs.copy()),
            "action_mask": torch.from_numpy(mask_p[:, None, :].copy()),
        }
        if rewards is not None:
            r = torch.from_numpy(rewards.reshape(n, 1, 1))
            pursuer["reward"] = r
            zero_sum = np.subtract(0.0, rewards, dtype=np.float32)  # 0 - 0 is +0.0, not -0.0
            evader["reward"] = torch.from_numpy(zero_sum.reshape(n, 1, 1))
        out = {
            "evader": TensorDict(evader, batch_size=[n, 1], device=self._td_device),
            "pursuer": TensorDict(pursuer, batch_size=[n, 1], device=self._td_device),
            "phase": torch.from_numpy(np.full((n, 1), int(self._phase), dtype=np.int64)),
            "done": torch.from_numpy(self._done[:, None].copy()),
            "terminated": term,
            "truncated": trunc,
        }
        td = TensorDict(out, batch_size=self.batch_size, device=self._td_device)
        return td if self._on_cpu else td.to(self.device)
