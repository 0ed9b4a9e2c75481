"""The one protocol every player implements, and the context policies are built in.

A policy plays one agent (``"evader"`` or ``"pursuer"``) in a batch of games. It sees exactly the
thesis network input of its agent as float32 ``(N, 4)`` observations in unit coordinates:

* evader: ``[e_y, e_x, p_y, p_x]`` (state before the time step),
* pursuer: ``[e'_y, e'_x, p_y, p_x]`` (the evader has already moved: ordered step),

plus a ``(N, A)`` legal-action mask (``A = 4`` evader, ``5`` pursuer, or ``8`` and ``9`` with
``moves = 8``; nonzero = legal), and
returns ``(N,)`` int64 actions in the thesis encoding. ``reset(n_games, seed)`` starts a new
batch (policies with per-game state, e.g. loops, re-initialise it; stochastic ones reseed).

Stochastic policies may also implement the optional method ``action_probs(obs, mask) -> (N, A)``
float64: the distribution ``act`` samples from, rows summing to 1, memoryless (the same for the
same observation and mask). Exact analyses (:mod:`pe_game.analysis.exploit`) use it when present and
otherwise take ``act`` as deterministic (one-hot).

Two further optional parts of the protocol:

* ``set_steps_left(k)``: a player of a finite-horizon game (the slip DMPs of
  :mod:`pe_game.policies.slip_dmp`) is told, before each time step's ``act`` calls, the number of
  time steps left, ``k = H - t + 1`` for the ``t``-th time step (1-based) of a horizon ``H``.
  The scenario runner of the slip game calls it; a player that is never told plays as if ``H``
  steps were left.
* ``actions = "continuous"`` (attribute; absent means ``"discrete"``): the policy plays the
  continuous actions of :mod:`pe_game.continuous`. Its ``act(obs, None)`` returns float64
  ``(N, 2)`` actions ``(r, phi)`` inside the box ``[0, r_max] x [0, 2 pi]`` (there is no mask);
  it is built only in a context with ``r_max`` set (:mod:`pe_game.policies.continuous`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from pe_game.grid import N_EVADER_ACTIONS, N_PURSUER_ACTIONS, Grid
from pe_game.maps import GameMap
from pe_game.resources import RUNS_PLACEHOLDER, RUNS_ROOT
from pe_game.rules import Rules

if TYPE_CHECKING:
    from pe_game.game import Game

AGENTS = ("evader", "pursuer")
N_ACTIONS = {"evader": N_EVADER_ACTIONS, "pursuer": N_PURSUER_ACTIONS}


class PolicyError(ValueError):
    """A policy specification cannot be built; the message says what to fix."""


@runtime_checkable
class Policy(Protocol):
    """A batched player. See the module docstring for the observation contract."""

    name: str
    agent: str

    def reset(self, n_games: int, seed: int | None = None) -> None: ...

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray: ...


@dataclass
class PolicyContext:
    """What a policy factory may need: the game it plays in and where relative paths start."""

    agent: str
    game_map: GameMap
    res: int
    rule: str = "thesis"
    pursuer_stay: bool = True
    base_dir: Path = field(default_factory=Path.cwd)
    source: str = "<policy>"  # where the spec came from, for error messages
    game: Game | None = None  # the game being played, whose grid and solution the policy shares
    allow_code: bool = True  # may the ``python`` kind import and run code? (scenario files: opt-in)
    rules: Rules | None = None  # the game's rules (default: ``rule`` / ``pursuer_stay``, 4 moves)
    r_max: float | None = None  # continuous actions: the largest step (unit cells); None = discrete

    @cached_property
    def game_rules(self) -> Rules:
        """The rules played: the game's, else ``rules``, else ``rule`` / ``pursuer_stay``."""
        if self.game is not None:
            return self.game.rules
        return self.rules or Rules(self.rule, self.pursuer_stay)

    @cached_property
    def grid(self) -> Grid:
        return self.game.grid if self.game is not None else Grid(self.game_map, self.res, self.game_rules.moves)

    @cached_property
    def solution(self):
        """The solved table of this game (solved on demand, cached on disk)."""
        if self.game is not None:
            return self.game.solution
        from pe_game.solver import solve

        return solve(self.grid, rules=self.game_rules, progress=True)

    def resolve(self, path: str | Path) -> Path:
        """A path from a spec: ``{runs}/...`` starts at the working folder's ``runs/`` (where the
        trainers write, so a scenario shipped inside an installed package finds them), any other
        relative path at the spec's folder."""
        text = str(path)
        if text == RUNS_PLACEHOLDER or text.startswith(RUNS_PLACEHOLDER + "/"):
            return RUNS_ROOT / text[len(RUNS_PLACEHOLDER) + 1 :]
        p = Path(path).expanduser()
        return p if p.is_absolute() else (self.base_dir / p)
