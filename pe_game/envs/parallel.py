"""The tracking game as a PettingZoo ``ParallelEnv`` with an ordered step.

The rules are :class:`pe_game.game.Game` at batch size 1; this module only adapts them to the
PettingZoo API. Module-level :func:`parallel_env` and :func:`env` (the AEC view) make the module
usable where PettingZoo expects an environment module (``pettingzoo.test.max_cycles_test``).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from enum import IntEnum
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from pe_game.game import Game
from pe_game.limits import MAX_GAMES, MAX_HORIZON, check_count
from pe_game.maps import GameMap
from pe_game.rules import Rules
from pe_game.states import draw_states

EVADER = "evader_0"
PURSUER = "pursuer_0"
AGENTS = (EVADER, PURSUER)
#: Default horizon in time steps (the thesis RL caps are 33 in env1 and 101 in env3).
DEFAULT_HORIZON = 100
#: The reset option keys the environment reads (others are ignored with a warning).
RESET_OPTION_KEYS = frozenset({"state", "states", "init", "distance", "sd"})


class Phase(IntEnum):
    """Who moves in the next env step (``infos[agent]["phase"]``, ``state()[4]``)."""

    EVADER = 0
    PURSUER = 1


class BatchClock:
    """What the batched envs share: the phase, the time steps, the ended games and the started
    check (set ``_phase``, ``_t`` (``(N,)`` int64), ``_done`` (``(N,)`` bool) and ``_started`` in
    the env)."""

    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def time_steps(self) -> np.ndarray:
        """``(N,)`` completed time steps of each game's episode (a copy)."""
        self._require_started("time_steps")
        return self._t.copy()

    @property
    def done(self) -> np.ndarray:
        """``(N,)`` bool, the games whose episode has ended (a copy)."""
        self._require_started("done")
        return self._done.copy()

    def _require_started(self, what: str) -> None:
        if not self._started:
            raise ValueError(f"{what}: call reset() first")


def reset_options_dict(reset_options) -> dict:
    """A constructor's ``reset_options`` (None or a mapping) as a dict of its own; anything else
    is a one-line ``ValueError``."""
    if reset_options is not None and not isinstance(reset_options, Mapping):
        raise ValueError(f"reset_options {reset_options!r}: must be a dict of reset options")
    return dict(reset_options or {})


def check_int(value, name: str, low: int = 1) -> int:
    """``value`` as an int, refused with a one-line error unless it is an integer >= ``low``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name} {value!r}: must be an integer >= {low}")
    return int(value)


def check_horizon(horizon) -> int:
    """An env's ``horizon`` (time steps): an integer in ``[1, MAX_HORIZON]``, else one line."""
    return check_count(check_int(horizon, "horizon"), MAX_HORIZON, "horizon")


def check_num_envs(num_envs) -> int:
    """A batched env's ``num_envs``: an integer in ``[1, MAX_GAMES]``, else one line."""
    return check_count(check_int(num_envs, "num_envs"), MAX_GAMES, "num_envs")


def checked_reset_options(game: Game, reset_options) -> tuple[dict, dict]:
    """``(options, pools)``: a constructor's ``reset_options`` as a dict of its own
    (:func:`reset_options_dict`) and the start-state pools of :func:`~pe_game.states.draw_states`,
    after one draw so that bad options fail in the constructor, not at the first reset."""
    options, pools = reset_options_dict(reset_options), {}
    draw_states(game, 0, 1, options, pools)
    return options, pools


def make_game(
    game_map: GameMap | str | Game,
    res: int = 1,
    rule: str = "thesis",
    pursuer_stay: bool = True,
    rules: Rules | None = None,
) -> Game:
    """A :class:`Game` from a map (built-in name, path, :class:`GameMap`) or a ready Game;
    ``rules`` (a :class:`~pe_game.rules.Rules`) replaces ``rule`` / ``pursuer_stay`` when given."""
    if isinstance(game_map, Game):
        if rules is not None and rules != game_map.rules:
            raise ValueError(f"rules {rules}: the Game given plays {game_map.rules}")
        return game_map
    return Game(game_map, res, rule, pursuer_stay, rules=rules)


def check_one_pursuer(game: Game, what: str) -> None:
    """Refuse, in one line naming ``pursuers``, a game whose rules have more than one pursuer."""
    if game.rules.pursuers != 1:
        raise ValueError(f"{what}: key 'pursuers' = {game.rules.pursuers}: this environment has one pursuer "
                         "(two pursuers: pe_game.envs.two_pursuers.TwoPursuerEnv)")


def check_action(agent: str, value: Any, n_actions: int) -> int:
    """An action as a Python int; ``ValueError`` for non-integers and values out of range.

    Accepted: ``int`` (not ``bool``), numpy integer scalars, and integer arrays of one element.
    """
    v = value
    if isinstance(v, np.ndarray):
        if v.size != 1 or not np.issubdtype(v.dtype, np.integer):
            raise ValueError(
                f"action {value!r} for {agent!r}: must be one integer, got dtype {v.dtype} shape {v.shape}"
            )
        v = v.reshape(()).item()
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
        raise ValueError(
            f"action {value!r} for {agent!r}: must be an integer, got {type(value).__name__}"
        )
    v = int(v)
    if not 0 <= v < n_actions:
        raise ValueError(f"action {v} for {agent!r}: out of range, must be in [0, {n_actions})")
    return v


def _fix_stuck(masks: np.ndarray) -> np.ndarray:
    """Rows without a legal move get action 0 (an illegal move, which leaves the agent in place,
    as the solver assumes for a stuck agent), so every mask offers at least one action."""
    masks[~masks.any(axis=1), 0] = 1
    return masks


class TrackingEnvBase:
    """What the tracking envs share: metadata, the constructor's checks (:meth:`_setup`), the
    spaces (:meth:`_make_spaces`), the reset options (:meth:`_start_options`), seeding, the agent
    check and the clock of the ordered step (:meth:`_end_phase`). A subclass sets
    ``metadata["name"]``, :attr:`RESET_OPTION_KEYS` and :attr:`START_KEYS`."""

    metadata = {
        "render_modes": ["human", "rgb_array"],
        "name": "tracking_v0",
        "is_parallelizable": True,
        "render_fps": 4,
    }
    #: The reset option keys the environment reads (others are ignored with a warning).
    RESET_OPTION_KEYS: frozenset = RESET_OPTION_KEYS
    #: Option keys that choose the start on their own: a ``reset`` option dict with one of them
    #: (not None) replaces the constructor's ``reset_options``, any other is merged over them.
    START_KEYS: tuple[str, ...] = ("state", "states", "init")

    def _setup(self, game: Game, horizon, max_cycles, render_mode, render_size, reset_options) -> None:
        """Store the game and the checked constructor arguments (one-line ``ValueError`` each);
        no episode runs until ``reset``."""
        self.game = game
        self.horizon = check_horizon(horizon)
        self.max_cycles = None if max_cycles is None else check_int(max_cycles, "max_cycles")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r}: must be None or one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        self.render_size = check_int(render_size, "render_size", 16)
        self.reset_options = reset_options_dict(reset_options)
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        self._renderer = None
        self._started = False

    def _make_spaces(self, n_actions: dict[str, int], positions: int) -> None:
        """Agents (in ``n_actions`` order), their spaces and idle masks: observations are
        ``positions`` points ``(y, x)`` in the map, float32; ``state_space`` adds phase and time step."""
        self.possible_agents = list(n_actions)
        self.agents: list[str] = []
        self._n_actions = dict(n_actions)
        m = self.game.map
        high = np.array([m.height, m.width] * positions, dtype=np.float32)
        self._observation_spaces = {
            agent: spaces.Dict(
                {
                    "observation": spaces.Box(0.0, high, shape=(2 * positions,), dtype=np.float32),
                    "action_mask": spaces.Box(0, 1, shape=(n,), dtype=np.int8),
                }
            )
            for agent, n in self._n_actions.items()
        }
        self._action_spaces = {agent: spaces.Discrete(n) for agent, n in self._n_actions.items()}
        self.state_space = spaces.Box(
            0.0,
            np.concatenate([high, [1.0, float(self.horizon)]]).astype(np.float32),
            shape=(2 * positions + 2,),
            dtype=np.float32,
        )
        self._idle_masks = {agent: np.eye(n, dtype=np.int8)[0] for agent, n in self._n_actions.items()}

    def _centre_masks(self, who: str) -> np.ndarray:
        """``(n, A)`` int8 action masks of ``who`` (``"evader"`` | ``"pursuer"``) at every subcell
        centre (computed once, looked up per step), stuck rows fixed by :func:`_fix_stuck`."""
        return _fix_stuck(self.game.masks(self.game.grid.centres, who).astype(np.int8))

    def _check_options(self, options: Mapping) -> None:
        unknown = sorted(set(options) - self.RESET_OPTION_KEYS)
        if unknown:
            warnings.warn(
                f"reset options {unknown} ignored (known: {', '.join(sorted(self.RESET_OPTION_KEYS))})",
                stacklevel=3,
            )

    def _start_options(self, seed: int | None, options: dict | None) -> dict:
        """The options one ``reset`` plays, after seeding ``np_random`` with ``seed`` (when given):
        ``options`` when one of :attr:`START_KEYS` is set there, else ``options`` merged over the
        constructor's ``reset_options``."""
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options {options!r}: must be a dict")
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        opts = self.reset_options
        if options:
            self._check_options(options)
            if any(options.get(k) is not None for k in self.START_KEYS):
                opts = dict(options)
            else:
                opts = {**opts, **options}
        return opts

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[self._check_agent(agent)]

    @property
    def np_random(self) -> np.random.Generator:
        """The environment's generator (created from a random seed if ``reset`` had none)."""
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    @property
    def np_random_seed(self) -> int | None:
        return self._np_random_seed

    def _check_agent(self, agent: str) -> str:
        if agent not in self._n_actions:
            raise ValueError(f"agent {agent!r}: unknown, the agents are {', '.join(self._n_actions)}")
        return agent

    def _check_step_actions(self, actions) -> None:
        """What every ``step`` refuses first, in one line each: a step before ``reset`` or after
        the episode's end, ``actions`` that are not a dict, an agent the env does not have."""
        if not self.agents:
            if self._started:
                raise ValueError("step: the episode is over; call reset() to start a new one")
            raise ValueError("step: call reset() before step()")
        if type(actions) is not dict and not isinstance(actions, Mapping):
            raise ValueError(f"actions {actions!r}: must be a dict {{agent: action}}")
        for agent in actions:
            if agent not in self._n_actions:
                raise ValueError(f"actions: unknown agent {agent!r}, the agents are {', '.join(self._n_actions)}")

    def _end_phase(self, visible: bool | None) -> tuple[float, bool, bool]:
        """Advance the clock after a phase; ``(pursuer reward, terminated, truncated)``.

        ``visible`` is None after the evader's phase, else whether the evader is seen after the
        pursuers' phase, which ends the time step: reward 1 if seen, terminated if not, truncated
        at ``horizon`` time steps (or at ``max_cycles`` phases, when set)."""
        reward, terminated, truncated = 0.0, False, False
        if visible is None:
            self._phase = Phase.PURSUER
        else:
            self._visible = visible
            self._t += 1
            self._phase = Phase.EVADER
            reward = 1.0 if visible else 0.0
            terminated = not visible
            truncated = not terminated and self._t >= self.horizon
        self._env_steps += 1
        if self.max_cycles is not None and self._env_steps >= self.max_cycles:
            truncated = not terminated
        return reward, terminated, truncated


class TrackingEnv(TrackingEnvBase, ParallelEnv):
    """Visibility-based pursuit-evasion tracking game (thesis chapter 3), ordered parallel step.

    ## Description

    A pursuer (blue diamond) tries to keep an evader (red square) in sight on a map of
    rectilinear obstacles; the evader tries to break the line of sight. Positions are continuous
    ``(y, x)`` points in unit cells (``y`` down, ``x`` right); every move is ``1 / res`` long.
    Visibility follows ``rule`` (``thesis`` or ``interior``, see :mod:`pe_game.visibility`).

    One **time step** (thesis 3.2) is two env steps: the *evader phase* (the evader moves,
    knowing ``(e_t, p_t)``), then the *pursuer phase* (the pursuer moves, knowing ``(e_{t+1},
    p_t)``). In each phase both agents are live and submit actions; the idle agent's
    ``action_mask`` allows exactly one action (action 0) and its action is ignored whatever it is.
    ``infos[agent]["phase"]`` says who moves next.

    ## Action Space

    | Agent       | Space         | Actions                                         |
    |-------------|---------------|-------------------------------------------------|
    | `evader_0`  | `Discrete(4)` | 0 right, 1 up, 2 left, 3 down (it must move)    |
    | `pursuer_0` | `Discrete(5)` | 0 stay, 1 right, 2 up, 3 left, 4 down           |

    A move is legal when the mover stays inside the map and its straight path does not enter an
    obstacle's interior. An illegal (but in-range) move leaves the agent in place and is reported
    in ``infos`` (``illegal``, ``illegal_moves``); the mask lists the legal moves.

    ## Observation Space

    ``Dict(observation=Box(float32, (4,)), action_mask=Box(int8, (A,)))`` for both agents; the
    observation is the thesis network input, the current positions in unit cells:

    | Index | Observation | Min | Max      |
    |-------|-------------|-----|----------|
    | 0     | evader y    | 0   | `height` |
    | 1     | evader x    | 0   | `width`  |
    | 2     | pursuer y   | 0   | `height` |
    | 3     | pursuer x   | 0   | `width`  |

    In the evader phase this is ``[e_t, p_t]`` (the evader's input), in the pursuer phase
    ``[e_{t+1}, p_t]`` (the pursuer's input). ``state()`` is float32
    ``[e_y, e_x, p_y, p_x, phase, time_step]`` (``state_space``).

    ## Rewards (zero-sum)

    After each pursuer phase: the pursuer gets ``+1`` if it sees the evader (sight kept), ``0``
    if not (the evader escaped); the evader gets the negative, ``-1`` per time step kept in sight.
    Evader phases give ``0`` to both. So the pursuer's return is the number of time steps it
    kept sight (thesis chapter 5), the evader's is its negative.

    ## Starting State

    ``reset(seed, options)``; the options (or the constructor's ``reset_options`` when the call
    gives none) choose the state, see :func:`pe_game.states.draw_states`:
    ``{"state": [e_y, e_x, p_y, p_x]}``; ``{"states": [...]}`` (uniform over a list);
    ``{"init": "visible-cells"}`` (default, uniform over visible cell states);
    ``{"init": "perturbed", "sd": s}`` (a visible cell state plus Gaussian noise, sd ``1/(4 res)``
    by default, redrawn until in free space and in sight); ``{"init": "distance", "distance": d}``
    (evader-pursuer distance ``<= d``). Draws use ``self.np_random`` only, seeded by ``seed``.
    A state where the pursuer does not see the evader is refused (the game would be over).

    ## Episode End

    * Termination: after a pursuer phase in which the pursuer does not see the evader (escape).
    * Truncation: after ``horizon`` time steps, or after ``max_cycles`` env steps when given
      (PettingZoo's convention; it may cut a time step in half).

    Then ``agents`` is empty; ``step`` raises ``ValueError`` until ``reset``.

    ## Infos (every live agent, numbers only, so torchrl can stack them)

    ``phase`` (who moves next, :class:`Phase`), ``time_step`` (completed time steps),
    ``visible`` (pursuer sees evader now), ``illegal`` (this agent's action in this env step was
    an illegal move), ``illegal_moves`` (this agent's illegal moves this episode).

    ## Arguments

    ``map`` (built-in name, path to a TOML map, :class:`~pe_game.maps.GameMap`, or a ready
    :class:`~pe_game.game.Game` to share tables between envs), ``res`` (subcells per unit),
    ``rule`` (``"thesis"`` | ``"interior"``), ``horizon`` (time steps), ``render_mode``
    (``None`` | ``"human"`` | ``"rgb_array"``), ``max_cycles`` (env steps, optional),
    ``pursuer_stay`` (solver option, used for the ``E`` shown when rendering), ``rules`` (a
    :class:`~pe_game.rules.Rules`, replacing ``rule`` / ``pursuer_stay``: with ``moves = 8`` the
    evader has 8 actions and the pursuer 9, encoded as in :mod:`pe_game.grid`; a sight range
    bounds visibility; with ``slip = q > 0`` a chosen move is replaced, with probability ``q``,
    by a uniform one of the mover's move set, drawn from ``np_random`` in the order of
    :mod:`pe_game.slip` (``infos`` and the masks are those of the chosen-move game; ``illegal``
    reports the move carried out); more than one pursuer is refused),
    ``reset_options`` (default options of ``reset``), ``render_size`` (pixels, longer side).

    ## Bad input

    ``ValueError`` naming the value for: unknown agent names or a missing action of the moving
    agent in ``step``; non-integer actions (floats, bools, strings) and actions out of range (for
    either agent, even the idle one); ``step`` before ``reset`` or after the episode ended; initial
    states outside the map, inside an obstacle, NaN, or out of sight. A refused call leaves the
    environment exactly as it was. The idle agent may be left out of ``actions`` (or given
    ``None``).

    ## Version History

    * v0: first version (ordered step, continuous positions, thesis and interior visibility).
    """

    metadata = {**TrackingEnvBase.metadata, "name": "tracking_v0"}

    def __init__(
        self,
        map: GameMap | str | Game = "env1",  # shadows the builtin: the documented name
        res: int = 1,
        rule: str = "thesis",
        horizon: int = DEFAULT_HORIZON,
        render_mode: str | None = None,
        *,
        max_cycles: int | None = None,
        pursuer_stay: bool = True,
        reset_options: dict | None = None,
        render_size: int = 600,
        rules: Rules | None = None,
    ):
        game = make_game(map, res, rule, pursuer_stay, rules)
        check_one_pursuer(game, "TrackingEnv")
        self._setup(game, horizon, max_cycles, render_mode, render_size, reset_options)
        self._pools: dict = {}
        self._check_options(self.reset_options)
        draw_states(self.game, 0, 1, self.reset_options, self._pools)  # fail early on bad options
        self._make_spaces({EVADER: self.game.n_actions["evader"], PURSUER: self.game.n_actions["pursuer"]}, 2)
        self._cell_masks = {agent: self._centre_masks(agent.split("_")[0]) for agent in AGENTS}

    # -- PettingZoo API ----------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(observations, infos)``. See *Starting State*."""
        opts = self._start_options(seed, options)
        state = draw_states(self.game, self.np_random, 1, opts, self._pools)[0]
        self.set_state(state)
        return self._observations(), self._infos()

    def set_state(self, state) -> None:
        """Start an episode at ``[e_y, e_x, p_y, p_x]`` (validated, must be in sight), evader to move."""
        from pe_game.states import check_states

        s = check_states(self.game, state, "state")
        if len(s) != 1:
            raise ValueError(f"state {state!r}: one state [e_y, e_x, p_y, p_x]")
        self._e = s[:, 0:2].copy()
        self._p = s[:, 2:4].copy()
        self._ce = self.game.snap(self._e)
        self._cp = self.game.snap(self._p)
        self._phase = Phase.EVADER
        self._t = 0
        self._env_steps = 0
        self._visible = True
        self._illegal = {EVADER: False, PURSUER: False}
        self._illegal_moves = {EVADER: 0, PURSUER: 0}
        self._trail = [(self._e, self._p)]
        self._mask = self._legal_mask(EVADER)
        self.agents = list(AGENTS)
        self._started = True

    def step(self, actions: dict):
        """One phase of the ordered step; returns ``(obs, rewards, terminations, truncations, infos)``."""
        self._check_step_actions(actions)
        mover = EVADER if self._phase == Phase.EVADER else PURSUER
        if actions.get(mover) is None:
            raise ValueError(f"actions: no action for {mover!r}, whose phase it is")
        for agent, value in actions.items():
            if value is not None and agent != mover:
                check_action(agent, value, self._n_actions[agent])
        a = np.array([check_action(mover, actions[mover], self._n_actions[mover])])
        # -- validated: from here on the state changes --
        game = self.game
        if mover == EVADER:
            a = game.slip_actions(self._e, self._ce, a, "evader", self.np_random)  # as chosen at slip 0
            self._e, self._ce, bad = game.advance(self._e, self._ce, a, "evader")
            visible = None
        else:
            a = game.slip_actions(self._p, self._cp, a, "pursuer", self.np_random)
            self._p, self._cp, bad = game.advance(self._p, self._cp, a, "pursuer")
            visible = bool(game.visible(self._p, self._e, self._cp, self._ce)[0])
        reward, terminated, truncated = self._end_phase(visible)
        illegal = bool(bad[0])
        self._illegal[EVADER] = self._illegal[PURSUER] = False
        self._illegal[mover] = illegal
        self._illegal_moves[mover] += illegal
        self._trail.append((self._e, self._p))  # game.advance returns new arrays: safe to keep
        self._mask = self._legal_mask(EVADER if self._phase == Phase.EVADER else PURSUER)
        obs = self._observations()
        infos = self._infos()
        rewards = {EVADER: -reward if reward else 0.0, PURSUER: reward}
        terms = {EVADER: terminated, PURSUER: terminated}
        truncs = {EVADER: truncated, PURSUER: truncated}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def _legal_mask(self, agent: str) -> np.ndarray:
        pos, cells = (self._e, self._ce) if agent == EVADER else (self._p, self._cp)
        c = int(cells[0])
        if c >= 0:
            return self._cell_masks[agent][c].copy()
        return _fix_stuck(self.game.masks(pos, agent.split("_")[0], cells).astype(np.int8))[0]

    def _observations(self) -> dict:
        obs = np.concatenate([self._e[0], self._p[0]]).astype(np.float32)
        if self._phase == Phase.EVADER:  # copies: a caller who edits a mask changes no state
            mask_e, mask_p = self._mask.copy(), self._idle_masks[PURSUER].copy()
        else:
            mask_e, mask_p = self._idle_masks[EVADER].copy(), self._mask.copy()
        return {
            EVADER: {"observation": obs, "action_mask": mask_e},
            PURSUER: {"observation": obs.copy(), "action_mask": mask_p},
        }

    def _infos(self) -> dict:
        return {
            agent: {
                "phase": int(self._phase),
                "time_step": self._t,
                "visible": self._visible,
                "illegal": self._illegal[agent],
                "illegal_moves": self._illegal_moves[agent],
            }
            for agent in AGENTS
        }

    def state(self) -> np.ndarray:
        """Global state, float32 ``[e_y, e_x, p_y, p_x, phase, time_step]`` (``state_space``)."""
        if not self._started:
            raise ValueError("state: call reset() first")
        return np.array([*self._e[0], *self._p[0], int(self._phase), self._t], dtype=np.float32)

    # -- read-only views of the state ------------------------------------------------------

    @property
    def positions(self) -> np.ndarray:
        """float64 ``[e_y, e_x, p_y, p_x]`` (a copy; exact, unlike the float32 observations)."""
        if not self._started:
            raise ValueError("positions: call reset() first")
        return np.concatenate([self._e[0], self._p[0]])

    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def time_step(self) -> int:
        """Completed time steps of the current episode."""
        return self._t

    @property
    def trail(self) -> np.ndarray:
        """``(K, 4)`` float64 positions after reset and after every env step of the episode."""
        return np.array([[*e[0], *p[0]] for e, p in self._trail], dtype=np.float64)

    # -- rendering ---------------------------------------------------------------------------

    def render(self):
        """``rgb_array``: an ``(H, W, 3)`` uint8 frame; ``human``: draws the window, returns None."""
        if self.render_mode is None:
            warnings.warn(
                "render() called without render_mode; pass render_mode='rgb_array' or 'human'",
                stacklevel=2,
            )
            return None
        if not self._started:
            raise ValueError("render: call reset() first")
        if self._renderer is None:
            from pe_game.render import Renderer

            self._renderer = Renderer(
                self.game,
                size=self.render_size,
                mode=self.render_mode,
                fps=self.metadata["render_fps"],
            )
        return self._renderer.draw(
            self.positions, trail=self.trail, time_step=self._t, phase=int(self._phase)
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __repr__(self) -> str:
        g = self.game
        variant = "".join(f", {k}={v!r}" for k, v in g.rules.variant().items())
        return f"TrackingEnv({g.map.name!r}, res={g.res}, rule={g.rule!r}{variant}, horizon={self.horizon})"


def parallel_env(**kwargs) -> TrackingEnv:
    """A :class:`TrackingEnv` (PettingZoo module convention)."""
    return TrackingEnv(**kwargs)


def env(**kwargs):
    """The AEC view of a :class:`TrackingEnv` (PettingZoo module convention)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(TrackingEnv(**kwargs))


__all__ = [
    "AGENTS",
    "DEFAULT_HORIZON",
    "EVADER",
    "PURSUER",
    "Phase",
    "TrackingEnv",
    "check_action",
    "env",
    "make_game",
    "parallel_env",
]
