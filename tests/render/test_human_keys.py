"""The human policy's diagonal keys under 8-connectivity: headless (SDL dummy driver)."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pe_game.game import Game  # noqa: E402
from pe_game.grid import EVADER_DELTAS_BY_MOVES, PURSUER_DELTAS_BY_MOVES  # noqa: E402
from pe_game.policies import PolicyContext, make_policy  # noqa: E402
from pe_game.policies.base import PolicyError  # noqa: E402
from pe_game.rules import Rules  # noqa: E402

pygame = pytest.importorskip("pygame")

#: Key name -> (dy, dx) it must move by (y grows downwards): Q W E / A S D / Z X C around S,
#: and the numeric keypad 7 9 / 1 3.
DIRECTIONS = {"K_q": (-1, -1), "K_e": (-1, 1), "K_z": (1, -1), "K_c": (1, 1),
              "K_KP7": (-1, -1), "K_KP9": (-1, 1), "K_KP1": (1, -1), "K_KP3": (1, 1)}
OBS = np.array([[2.5, 2.5, 2.5, 2.5]], dtype=np.float32)


def _policy(agent: str, moves: int, timeout_s: float | None = None):
    game = Game("env1", rules=Rules(moves=moves))
    spec = {"kind": "human"} | ({} if timeout_s is None else {"timeout_s": timeout_s})
    return make_policy(spec, PolicyContext(agent, game.map, 1, source="test", game=game))


@pytest.fixture
def window():
    pygame.display.init()
    pygame.display.set_mode((50, 50))
    pygame.event.clear()
    yield
    pygame.display.quit()


@pytest.mark.parametrize("agent", ["evader", "pursuer"])
def test_each_diagonal_key_is_its_action_under_8_moves(agent, window):
    deltas = (EVADER_DELTAS_BY_MOVES if agent == "evader" else PURSUER_DELTAS_BY_MOVES)[8]
    human = _policy(agent, 8)
    human.reset(1)
    mask = np.ones((1, len(deltas)), dtype=np.int8)
    for name, direction in DIRECTIONS.items():
        action = human.keys[getattr(pygame, name)]
        assert tuple(deltas[action]) == direction, name
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=getattr(pygame, name)))
        assert human.act(OBS, mask).tolist() == [action]
    assert "Q/E/Z/C" in pygame.display.get_caption()[0]
    # the arrows keep their meaning
    assert human.keys[pygame.K_RIGHT] == (0 if agent == "evader" else 1)


def test_diagonal_keys_are_ignored_under_4_moves(window):
    human = _policy("pursuer", 4, timeout_s=0.05)
    human.reset(1)
    assert not set(human.keys) & {getattr(pygame, n) for n in DIRECTIONS}
    for name in DIRECTIONS:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=getattr(pygame, name)))
    with pytest.raises(PolicyError, match="no key pressed"):
        human.act(OBS, np.ones((1, 5), dtype=np.int8))
    assert "Q/E/Z/C" not in pygame.display.get_caption()[0]
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_c))  # still ignored, then a real move
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_DOWN))
    assert human.act(OBS, np.ones((1, 5), dtype=np.int8)).tolist() == [4]


def test_watch_help_names_the_diagonal_keys(capsys):
    from pe_game.cli import main

    with pytest.raises(SystemExit):
        main(["watch", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "Q/E/Z/C" in text and "keypad 7/9/1/3" in text
