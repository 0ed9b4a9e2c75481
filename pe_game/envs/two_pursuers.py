"""The two-pursuer tracking game as a PettingZoo ``ParallelEnv`` with an ordered step.

The rules are those of :class:`pe_game.game.Game` (moves, legality, continuous positions,
visibility) applied to one evader and two pursuers; the evader is seen when either pursuer sees
it. Checks, the phase enum and the stuck-move rule are those of :mod:`pe_game.envs.parallel`.
Module-level :func:`parallel_env` and :func:`env` (the AEC view) follow PettingZoo's module
convention.
"""

from __future__ import annotations

import warnings

import numpy as np
from pettingzoo import ParallelEnv

from pe_game import render as rd
from pe_game.envs.parallel import (
    DEFAULT_HORIZON,
    Phase,
    TrackingEnvBase,
    _fix_stuck,
    check_action,
    make_game,
)
from pe_game.game import Game
from pe_game.maps import GameMap
from pe_game.rules import Rules
from pe_game.solver import INF
from pe_game.states import check_states

EVADER = "evader"
PURSUERS = ("pursuer_0", "pursuer_1")
AGENTS = (EVADER, *PURSUERS)
#: The reset option keys the environment reads (others are ignored with a warning).
RESET_OPTION_KEYS = frozenset({"state", "init"})
#: Triples drawn per try when ``init = "visible-cells"`` rejects unseen ones; tries allowed.
_DRAW_BATCH, _DRAW_TRIES = 64, 1000


class TwoPursuerEnv(TrackingEnvBase, ParallelEnv):
    """Visibility-based pursuit-evasion with two pursuers and one evader, ordered parallel step.

    ## Description

    Two pursuers (blue diamonds; ``pursuer_1`` has a white centre) try to keep an evader (red
    square) in sight: the evader is **seen** when at least one pursuer sees it (pursuers do not
    block sight). Positions are continuous ``(y, x)`` points in unit cells; every move is
    ``1 / res`` long; visibility follows ``rule``.

    One **time step** is two env steps: the *evader phase* (the evader moves, knowing
    ``(e_t, p0_t, p1_t)``), then the *pursuer phase*: both pursuers move at once, each knowing
    ``(e_{t+1}, p0_t, p1_t)``. Then, if neither sees the evader, it has escaped. This is the
    game :mod:`pe_game.two_pursuers` solves exactly (``E2``). In each phase every agent is live
    and submits actions; an idle agent's ``action_mask`` allows exactly one action (0), and its
    action is ignored. ``infos[agent]["phase"]`` says who moves next.

    ## Action Space

    ``evader``: ``Discrete(m)`` of the grid's evader moves (4: 0 right, 1 up, 2 left, 3 down; it
    must move); ``pursuer_0``, ``pursuer_1``: ``Discrete(b)`` of the grid's pursuer moves (5: 0
    stay, 1 right, 2 up, 3 left, 4 down). An illegal in-range move leaves the agent in place and
    is reported in ``infos``; the mask lists the legal moves.

    ## Observation Space

    ``Dict(observation=Box(float32, (6,)), action_mask=Box(int8, (A,)))`` for every agent; the
    observation is ``[e_y, e_x, p0_y, p0_x, p1_y, p1_x]`` (unit cells): ``e_t`` in the evader
    phase, ``e_{t+1}`` in the pursuer phase. ``state()`` is float32 ``[the six positions, phase,
    time_step]``.

    ## Rewards (zero-sum, the pursuers a team)

    After each pursuer phase each pursuer gets ``+1`` if the evader is seen, ``0`` if it escaped;
    the evader gets ``-1`` per time step seen. Evader phases give ``0``.

    ## Starting State

    ``reset(seed, options)`` with ``{"state": [e_y, e_x, p0_y, p0_x, p1_y, p1_x]}`` (free points,
    the evader seen) or ``{"init": "visible-cells"}`` (default: uniform over the cell states
    ``(e, p0, p1)`` where the evader is seen, by rejection, from ``self.np_random`` only).

    ## Episode End

    Termination after a pursuer phase in which neither pursuer sees the evader; truncation after
    ``horizon`` time steps or ``max_cycles`` env steps. Then ``agents`` is empty.

    ## Arguments

    As :class:`~pe_game.envs.parallel.TrackingEnv`'s; ``rules`` (a :class:`~pe_game.rules.Rules`
    with ``pursuers`` 1 or 2, played with two) brings ``moves = 8`` (the evader has 8 actions,
    each pursuer 9, encoded as in :mod:`pe_game.grid`) and a sight range (both pursuers' sight
    bounded); a ``slip`` is refused by the rules themselves with two pursuers.

    ## Bad input

    ``ValueError`` naming the value, as in :class:`~pe_game.envs.parallel.TrackingEnv`: unknown
    agents, a missing action of a moving agent, non-integer or out-of-range actions, ``step``
    outside an episode, bad or unseen initial states. A refused call changes nothing.

    ## Version History

    * v0: first version.
    """

    metadata = {**TrackingEnvBase.metadata, "name": "tracking_two_pursuers_v0"}
    RESET_OPTION_KEYS = RESET_OPTION_KEYS
    START_KEYS = ("state", "init")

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
        self._setup(make_game(map, res, rule, pursuer_stay, two_rules(rules)), horizon, max_cycles,
                    render_mode, render_size, reset_options)
        self._check_options(self.reset_options)
        n = self.game.n_actions
        self._make_spaces({EVADER: n["evader"], **dict.fromkeys(PURSUERS, n["pursuer"])}, 3)
        self._cell_masks = {who: self._centre_masks(who) for who in ("evader", "pursuer")}
        self._two = None

    # -- PettingZoo API ----------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(observations, infos)``. See *Starting State*."""
        opts = self._start_options(seed, options)
        if opts.get("state") is not None:
            self.set_state(opts["state"])
        else:
            init = opts.get("init", "visible-cells")
            if init != "visible-cells":
                raise ValueError(f"init {init!r}: must be 'visible-cells'")
            self.set_state(self._draw_cell_state())
        return self._observations(), self._infos()

    def _draw_cell_state(self) -> np.ndarray:
        grid, visible = self.game.grid, self.game.visible_table
        for _ in range(_DRAW_TRIES):
            e, p0, p1 = self.np_random.integers(0, grid.n, size=(3, _DRAW_BATCH))
            ok = np.flatnonzero(visible[e, p0] | visible[e, p1])
            if len(ok):
                k = ok[0]
                return grid.centres[[e[k], p0[k], p1[k]]].reshape(6)
        raise ValueError(f"init 'visible-cells': no cell state of {grid.map.name} where the evader is seen")

    def set_state(self, state) -> None:
        """Start an episode at ``[e_y, e_x, p0_y, p0_x, p1_y, p1_x]`` (free points, the evader seen)."""
        try:
            s = np.array(state, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"state {state!r}: must be 6 numbers [e_y, e_x, p0_y, p0_x, p1_y, p1_x]") from None
        if s.shape != (6,):
            raise ValueError(f"state {state!r}: must be 6 numbers [e_y, e_x, p0_y, p0_x, p1_y, p1_x]")
        for i in (0, 1):  # positions finite, in the map and free (one message naming the value)
            check_states(self.game, np.concatenate([s[0:2], s[2 + 2 * i : 4 + 2 * i]]), "state", False)
        pos = s.reshape(3, 2)
        cells = self.game.snap(pos)
        if not self._seen(pos, cells):
            raise ValueError(f"state {s.tolist()}: neither pursuer sees the evader (the game is over before it starts)")
        self._pos, self._cells = pos, cells
        self._phase = Phase.EVADER
        self._t = self._env_steps = 0
        self._visible = True
        self._illegal = dict.fromkeys(AGENTS, False)
        self._illegal_moves = dict.fromkeys(AGENTS, 0)
        self._trail = [pos.reshape(6).copy()]
        self.agents = list(AGENTS)
        self._started = True

    def _seen(self, pos: np.ndarray, cells: np.ndarray) -> bool:
        """Either pursuer sees the evader (one game per call: Game's one-game fast path)."""
        game = self.game
        return any(bool(game.visible(pos[i : i + 1], pos[0:1], cells[i : i + 1], cells[0:1])[0]) for i in (1, 2))

    def _movers(self) -> tuple[str, ...]:
        return (EVADER,) if self._phase == Phase.EVADER else PURSUERS

    def _check_actions(self, actions) -> np.ndarray:
        """The movers' actions, validated (the state is untouched if anything is wrong)."""
        self._check_step_actions(actions)
        movers = self._movers()
        for agent in movers:
            if actions.get(agent) is None:
                raise ValueError(f"actions: no action for {agent!r}, whose phase it is")
        for agent, value in actions.items():
            if value is not None and agent not in movers:
                check_action(agent, value, self._n_actions[agent])
        return np.array([check_action(a, actions[a], self._n_actions[a]) for a in movers])

    def step(self, actions: dict):
        """One phase of the ordered step; returns ``(obs, rewards, terminations, truncations, infos)``."""
        acts = self._check_actions(actions)
        game, movers = self.game, self._movers()
        who = "evader" if self._phase == Phase.EVADER else "pursuer"
        pos, cells = self._pos.copy(), self._cells.copy()
        bad = []
        for agent, a in zip(movers, acts, strict=True):  # one game each: Game's one-game fast path
            i = AGENTS.index(agent)
            pos[i : i + 1], cells[i : i + 1], flag = game.advance(pos[i : i + 1], cells[i : i + 1], a[None], who)
            bad.append(bool(flag[0]))
        self._pos, self._cells = pos, cells
        reward, terminated, truncated = self._end_phase(None if who == "evader" else self._seen(pos, cells))
        for agent in AGENTS:
            self._illegal[agent] = False
        for agent, flag in zip(movers, bad, strict=True):
            self._illegal[agent] = flag
            self._illegal_moves[agent] += flag
        self._trail.append(pos.reshape(6).copy())
        rewards = {EVADER: -reward if reward else 0.0, **dict.fromkeys(PURSUERS, reward)}
        terms = dict.fromkeys(AGENTS, terminated)
        truncs = dict.fromkeys(AGENTS, truncated)
        obs, infos = self._observations(), self._infos()
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def _mask(self, agent: str) -> np.ndarray:
        if agent not in self._movers():
            return self._idle_masks[agent].copy()
        i = AGENTS.index(agent)
        who = "evader" if agent == EVADER else "pursuer"
        c = int(self._cells[i])
        if c >= 0:
            return self._cell_masks[who][c].copy()
        return _fix_stuck(self.game.masks(self._pos[i : i + 1], who).astype(np.int8))[0]

    def _observations(self) -> dict:
        obs = self._pos.reshape(6).astype(np.float32)
        return {agent: {"observation": obs.copy(), "action_mask": self._mask(agent)} for agent in AGENTS}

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
        """Global state, float32 ``[e_y, e_x, p0_y, p0_x, p1_y, p1_x, phase, time_step]``."""
        if not self._started:
            raise ValueError("state: call reset() first")
        return np.array([*self._pos.reshape(6), int(self._phase), self._t], dtype=np.float32)

    @property
    def positions(self) -> np.ndarray:
        """float64 ``[e_y, e_x, p0_y, p0_x, p1_y, p1_x]`` (a copy)."""
        if not self._started:
            raise ValueError("positions: call reset() first")
        return self._pos.reshape(6).copy()

    @property
    def trail(self) -> np.ndarray:
        """``(K, 6)`` float64 positions after reset and after every env step of the episode."""
        return np.array(self._trail, dtype=np.float64)

    # -- rendering ---------------------------------------------------------------------------

    @property
    def solution(self):
        """The solved two-pursuer game (:class:`~pe_game.two_pursuers.TwoSolution`) of this map,
        solved on first use (seconds at res 1) and kept."""
        if self._two is None:
            from pe_game.two_pursuers import solve_two

            self._two = solve_two(self.game.grid, single=self.game.solution)
        return self._two

    def escape_length(self) -> int | None:
        """``E2`` of the current cell state (-1 = infinite), ``None`` off the subcell centres."""
        if not self._started:
            raise ValueError("escape_length: call reset() first")
        if (self._cells < 0).any():
            return None
        v = int(self.solution.E[tuple(self._cells)])
        return -1 if v == INF else v

    def render(self):
        """``rgb_array``: an ``(H, W, 3)`` uint8 frame; ``human``: draws the window, returns None."""
        if self.render_mode is None:
            warnings.warn(
                "render() called without render_mode; pass render_mode='rgb_array' or 'human'", stacklevel=2
            )
            return None
        if not self._started:
            raise ValueError("render: call reset() first")
        if self._renderer is None:
            self._renderer = TwoPursuerRenderer(
                self.game, size=self.render_size, mode=self.render_mode, fps=self.metadata["render_fps"]
            )
        status = _status(self._t, self.escape_length(), self._phase, self._visible)
        return self._renderer.draw(self.positions, trail=self.trail, status=status)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __repr__(self) -> str:
        g = self.game
        variant = "".join(f", {k}={v!r}" for k, v in g.rules.variant().items() if k != "pursuers")
        return f"TwoPursuerEnv({g.map.name!r}, res={g.res}, rule={g.rule!r}{variant}, horizon={self.horizon})"


def two_rules(rules: Rules | None) -> Rules | None:
    """``rules`` as the two-pursuer game's (``pursuers = 2``; a ``Rules`` with one pursuer is
    taken as the same game with a second pursuer); ``None`` stays None (the map's rules, two
    pursuers). Any other number of pursuers is a one-line ``ValueError`` naming ``pursuers``."""
    if rules is None or rules.pursuers == 2:
        return rules
    if rules.pursuers != 1:
        raise ValueError(f"TwoPursuerEnv: key 'pursuers' = {rules.pursuers}: this environment has two pursuers")
    return rules.with_(pursuers=2)


def _status(t: int, E2: int | None, phase: Phase, seen: bool) -> str:
    value = "E2(cells) = ?" if E2 is None else ("E2 = inf" if E2 < 0 else f"E2 = {E2}")
    mover = "evader to move" if phase == Phase.EVADER else "pursuers to move"
    return "   ".join([f"t = {t}", value, mover, "in sight" if seen else "escaped"])


class TwoPursuerRenderer(rd.Renderer):
    """:class:`~pe_game.render.Renderer` for states ``[e, p0, p1]``: the visibility region is the
    union of both pursuers' regions, ``pursuer_1`` is a diamond with a white centre."""

    def visible_cells(self, p: np.ndarray) -> np.ndarray:
        """Bool ``(n,)``: centres seen by a pursuer at ``p[0:2]`` or ``p[2:4]`` (or ``p`` alone)."""
        p = np.asarray(p, dtype=np.float64).reshape(-1)
        if len(p) == 2:
            return super().visible_cells(p)
        return super().visible_cells(p[0:2]) | super().visible_cells(p[2:4])

    def draw(self, state, trail=None, status: str = ""):
        """Draw ``[e_y, e_x, p0_y, p0_x, p1_y, p1_x]`` with ``(K, 6)`` trail and a status line."""
        pg = self.pg
        state = np.asarray(state, dtype=np.float64).reshape(6)
        frame = self._frame
        frame.blit(self._plain, (0, 0))
        frame.blits(self._region_rects(state[2:6]), doreturn=False)
        if trail is not None and len(trail) > 1:
            trail = np.asarray(trail, dtype=np.float64).reshape(-1, 6)
            for lo, color in ((0, rd.EVADER_TRAIL), (2, rd.PURSUER_TRAIL), (4, rd.PURSUER_TRAIL)):
                pg.draw.lines(frame, color, False, [self._to_px(y, x) for y, x in trail[:, lo : lo + 2]], 3)
        half = max(2.0, 0.3 * self.px)
        ex, ey = self._to_px(*state[0:2])
        frame.fill(rd.EVADER, pg.Rect(round(ex - half), round(ey - half), round(2 * half), round(2 * half)))
        for lo, inner in ((2, None), (4, rd.FREE)):
            cx, cy = self._to_px(*state[lo : lo + 2])
            for d, color in ((max(3.0, 0.42 * self.px), rd.PURSUER), (max(1.0, 0.18 * self.px), inner)):
                if color is not None:
                    pg.draw.polygon(frame, color, [(cx, cy - d), (cx + d, cy), (cx, cy + d), (cx - d, cy)])
        frame.blit(self._text(status), (8, (rd.BAR_HEIGHT - 16) // 2))
        if self.mode == "rgb_array":
            return self._rgb(frame)
        self._show(frame)
        return None


def parallel_env(**kwargs) -> TwoPursuerEnv:
    """A :class:`TwoPursuerEnv` (PettingZoo module convention)."""
    return TwoPursuerEnv(**kwargs)


def env(**kwargs):
    """The AEC view of a :class:`TwoPursuerEnv` (PettingZoo module convention)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(TwoPursuerEnv(**kwargs))


__all__ = ["AGENTS", "EVADER", "PURSUERS", "TwoPursuerEnv", "TwoPursuerRenderer", "env", "parallel_env"]
