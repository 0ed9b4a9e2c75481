"""The ``human`` policy kind: a person plays one side with the keyboard of the pygame window.

Keys: arrow keys move (right, up, left, down); **space** = stay (pursuer only). With
``moves = 8`` the diagonals are **Q / E / Z / C** (up-left, up-right, down-left, down-right, their
places around S on the keyboard) or the numeric keypad's **7 / 9 / 1 / 3**; with 4 moves those
keys are ignored. A key for an illegal move (masked out) is ignored and the policy keeps waiting. Closing the window or
pressing Escape raises ``KeyboardInterrupt``. The window must already be open (``pe-game watch``
opens it and redraws the state before each of the person's moves); one game at a time.
"""

from __future__ import annotations

import numpy as np

from pe_game.grid import EvaderAction, PursuerAction
from pe_game.policies.base import PolicyContext, PolicyError

#: Milliseconds between polls of the event queue while waiting for a key.
POLL_MS = 10


#: The diagonal keys: action offset after the four straight moves (``pe_game.grid``: up-right,
#: up-left, down-left, down-right) -> the pygame key names that choose it.
DIAGONAL_KEYS = {0: ("K_e", "K_KP9"), 1: ("K_q", "K_KP7"), 2: ("K_z", "K_KP1"), 3: ("K_c", "K_KP3")}
#: The keys, as the window's caption and ``pe-game watch --help`` name them.
KEY_HELP = "arrows move, space stays (pursuer); with --moves 8 Q/E/Z/C or keypad 7/9/1/3 move diagonally"


def _key_maps(pg, moves: int = 4) -> dict[str, dict[int, int]]:
    """Key code -> action index of each agent with ``moves``-connectivity (4 or 8)."""
    maps = _straight_keys(pg)
    if moves == 8:
        for agent, first in (("evader", 4), ("pursuer", 5)):
            for offset, names in DIAGONAL_KEYS.items():
                maps[agent].update({getattr(pg, name): first + offset for name in names})
    return maps


def _straight_keys(pg) -> dict[str, dict[int, int]]:
    return {
        "evader": {
            pg.K_RIGHT: EvaderAction.RIGHT,
            pg.K_UP: EvaderAction.UP,
            pg.K_LEFT: EvaderAction.LEFT,
            pg.K_DOWN: EvaderAction.DOWN,
        },
        "pursuer": {
            pg.K_SPACE: PursuerAction.STAY,
            pg.K_RIGHT: PursuerAction.RIGHT,
            pg.K_UP: PursuerAction.UP,
            pg.K_LEFT: PursuerAction.LEFT,
            pg.K_DOWN: PursuerAction.DOWN,
        },
    }


class HumanPolicy:
    """Waits for a key press in the open pygame window and returns its action (batch of 1)."""

    #: Tells players such as ``pe-game watch`` to redraw the window before every move.
    interactive = True

    def __init__(self, ctx: PolicyContext, timeout_s: float | None = None):
        import pygame

        self.pg = pygame
        self.agent = ctx.agent
        self.name = f"human-{ctx.agent}"
        self.moves = ctx.game_rules.moves
        self.keys = _key_maps(pygame, self.moves)[ctx.agent]
        self.timeout_s = timeout_s

    def reset(self, n_games: int, seed: int | None = None) -> None:
        if n_games != 1:
            raise PolicyError(f"{self.name}: a person plays one game at a time, not {n_games}")

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        pg = self.pg
        if len(obs) != 1:
            raise PolicyError(f"{self.name}: a person plays one game at a time, not {len(obs)}")
        if not pg.display.get_init() or pg.display.get_surface() is None:
            raise PolicyError(
                f"{self.name}: needs an open pygame window (play with 'pe-game watch')"
            )
        legal = np.asarray(mask).reshape(-1) > 0
        hint = "arrows move" + (", space stays" if self.agent == "pursuer" else "")
        if self.moves == 8:
            hint += ", Q/E/Z/C or keypad 7/9/1/3 diagonals"
        pg.display.set_caption(f"pe-game: {self.agent} to move ({hint}; Esc quits)")
        waited = 0
        while True:
            for event in pg.event.get():
                if event.type == pg.QUIT or (event.type == pg.KEYDOWN and event.key == pg.K_ESCAPE):
                    raise KeyboardInterrupt
                if event.type == pg.KEYDOWN and event.key in self.keys:
                    action = int(self.keys[event.key])
                    if legal[action]:
                        return np.array([action], dtype=np.int64)
            pg.time.wait(POLL_MS)
            waited += POLL_MS
            if self.timeout_s is not None and waited >= 1000 * self.timeout_s:
                raise PolicyError(f"{self.name}: no key pressed within {self.timeout_s} s")


def make_human(params: dict, ctx: PolicyContext) -> HumanPolicy:
    """A person at the keyboard (arrow keys; space = stay; Q/E/Z/C or keypad 7/9/1/3 diagonals
    with 8 moves); optional ``timeout_s``."""
    extra = sorted(set(params) - {"timeout_s"})
    if extra:
        raise PolicyError(
            f"{ctx.source}: policy kind 'human' has no parameter {extra[0]!r} (allowed: timeout_s)"
        )
    timeout = params.get("timeout_s")
    if timeout is not None and (
        isinstance(timeout, bool) or not isinstance(timeout, int | float) or timeout <= 0
    ):
        raise PolicyError(
            f"{ctx.source}: field 'timeout_s' = {timeout!r}: must be a number of seconds > 0"
        )
    return HumanPolicy(ctx, timeout)
