"""Rendering (pe_game.render), the human policy, and ``pe-game watch``: headless (SDL dummy driver)."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import imageio.v2 as imageio  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pe_game.cli import main  # noqa: E402
from pe_game.envs.parallel import EVADER, TrackingEnv  # noqa: E402
from pe_game.game import Game  # noqa: E402
from pe_game.policies import PolicyContext, make_policy  # noqa: E402
from pe_game.policies.base import PolicyError  # noqa: E402
from pe_game.render import (  # noqa: E402
    BAR_HEIGHT,
    FREE,
    OBSTACLE,
    VISIBLE,
    Renderer,
    render_frames,
    render_game,
    save_animation,
)
from pe_game.render import EVADER as RED
from pe_game.render import PURSUER as BLUE
from pe_game.states import visible_cell_states  # noqa: E402


def pixel(frame: np.ndarray, r: Renderer, y: float, x: float) -> tuple[int, int, int]:
    return tuple(int(v) for v in frame[int(y * r.scale) + BAR_HEIGHT, int(x * r.scale)])


def check_region(frame, r: Renderer, game: Game, state, seen: np.ndarray) -> None:
    """Every free subcell centre away from the agents is green iff seen, white otherwise."""
    agents = np.array([state[0:2], state[2:4]])
    for k, (y, x) in enumerate(game.grid.centres):
        if np.abs(agents - [y, x]).max(axis=1).min() < 1.0 / game.res:
            continue
        expected = VISIBLE if seen[k] else FREE
        assert pixel(frame, r, y, x) == expected, ((y, x), seen[k])


@pytest.mark.parametrize(
    "name,res,rule", [("env1", 1, "thesis"), ("env3", 2, "thesis"), ("env4", 1, "interior")]
)
def test_pixels_show_agents_obstacles_and_region(name, res, rule):
    game = Game(name, res, rule)
    r = Renderer(game, size=300)
    rng = np.random.default_rng(0)
    for state in visible_cell_states(game, rng, 3):
        if np.abs(state[0:2] - state[2:4]).max() < 2.0 / res:
            continue
        frame = r.draw(state, time_step=4)
        assert frame.shape == (r.shape[0], r.shape[1], 3) and frame.dtype == np.uint8
        assert pixel(frame, r, *state[0:2]) == RED
        assert pixel(frame, r, *state[2:4]) == BLUE
        for cy, cx in np.argwhere(game.map.blocked_cells()):
            assert pixel(frame, r, cy + 0.5, cx + 0.5) == OBSTACLE
        cp = game.snap(state[None, 2:4])[0]
        check_region(frame, r, game, state, game.visible_table[:, cp])


def test_region_off_grid_uses_continuous_rule():
    game = Game("env1", 2)
    r = Renderer(game, size=300)
    state = np.array([0.3, 0.4, 4.1, 9.3])  # off the centres
    seen = r.visible_cells(state[2:4])
    centres = game.grid.centres
    np.testing.assert_array_equal(
        seen, game.continuous.visible(np.repeat(state[None, 2:4], len(centres), 0), centres)
    )
    assert seen.any() and not seen.all()
    check_region(r.draw(state), r, game, state, seen)


def test_status_line_and_trails():
    game = Game("env3")
    r = Renderer(game, size=300)
    state = np.array([1.5, 1.5, 0.5, 0.5])
    assert r.status(state, 3, 0) == "t = 3   E = inf   evader to move   in sight"
    assert r.status(np.array([12.5, 7.5, 13.5, 2.5]), None, None) == "E = 3   in sight"
    assert (
        r.status(np.array([12.6, 7.5, 13.5, 2.5]), 0, 1)
        == "t = 0   E(cells) = 3   pursuer to move   in sight"
    )
    trail = np.array([[1.5, 3.5, 4.5, 5.5], [1.5, 2.5, 3.5, 5.5], [1.5, 1.5, 2.5, 5.5]])
    plain = r.draw(trail[-1])
    with_trail = r.draw(trail[-1], trail=trail)
    changed = np.argwhere((plain != with_trail).any(axis=2))
    assert len(changed) > 20
    rows = (changed[:, 0] - BAR_HEIGHT) / r.scale
    cols = changed[:, 1] / r.scale
    # the changed pixels lie along the trails
    assert rows.min() > 1.0 and rows.max() < 5.0 and cols.min() > 1.0 and cols.max() < 6.0


def test_env_render_does_not_change_state_and_human_mode():
    env = TrackingEnv(map="env1", render_mode="rgb_array", render_size=200)
    env.reset(seed=0)
    env.step({EVADER: int(np.flatnonzero(env._observations()[EVADER]["action_mask"])[0])})
    before = (env.positions.tobytes(), env.phase, env.time_step, env.trail.tobytes())
    a, b = env.render(), env.render()
    np.testing.assert_array_equal(a, b)
    assert (env.positions.tobytes(), env.phase, env.time_step, env.trail.tobytes()) == before
    env.close()
    human = TrackingEnv(map="env1", render_mode="human", render_size=200)
    human.reset(seed=0)
    assert human.render() is None
    human.close()
    with pytest.warns(UserWarning, match="without render_mode"):
        TrackingEnv(map="env1").render()


def test_render_game_gif(tmp_path):
    game = Game("env1")
    traj = np.array(
        [[0.5, 0.5, 0.5, 9.5], [0.5, 1.5, 0.5, 9.5], [1.5, 1.5, 0.5, 9.5], [2.5, 1.5, 0.5, 9.5]]
    )
    frames = render_frames(game, traj, size=200)
    assert len(frames) == 4
    path = render_game(game, traj, tmp_path / "g.gif", fps=5, size=200)
    back = imageio.mimread(path)
    assert len(back) == 4 and back[0].shape[:2] == frames[0].shape[:2]
    assert render_game(game, traj, None, fps=1000, size=200) is None  # a (headless) window replay
    for bad, message in [
        (tmp_path / "g.png", "must end in .gif or .mp4"),
    ]:
        with pytest.raises(ValueError, match=message):
            save_animation(frames, bad)
    with pytest.raises(ValueError, match="fps 0"):
        save_animation(frames, tmp_path / "h.gif", fps=0)
    with pytest.raises(ValueError, match="trajectory of shape"):
        render_frames(game, traj[:, :3])
    with pytest.raises(ValueError, match="size 8"):
        Renderer(game, size=8)
    with pytest.raises(ValueError, match="render mode 'ansi'"):
        Renderer(game, mode="ansi")


def test_render_fast_enough():
    """A loose floor (the benchmark has the 200 fps target): states change every frame."""
    import time

    game = Game("env3")
    r = Renderer(game, size=600)
    rng = np.random.default_rng(0)
    states = np.concatenate([game.grid.centres[rng.integers(0, game.grid.n, 200)]] * 2, axis=1)
    r.draw(states[0])
    t0 = time.perf_counter()
    for s in states:
        r.draw(s, trail=states[:10], time_step=1)
    assert len(states) / (time.perf_counter() - t0) > 60


def test_human_policy_reads_keys():
    import pygame

    game = Game("env1")
    ctx = PolicyContext("evader", game.map, 1)
    human = make_policy("human", ctx)
    human.reset(1)
    obs = np.array([[0.5, 0.5, 0.5, 9.5]], dtype=np.float32)
    mask = np.array([[1, 0, 0, 1]], dtype=np.int8)
    pygame.display.quit()
    with pytest.raises(PolicyError, match="needs an open pygame window"):
        human.act(obs, mask)
    pygame.display.init()
    pygame.display.set_mode((50, 50))
    try:
        pygame.event.clear()
        for key in (pygame.K_UP, pygame.K_DOWN):  # up is illegal here: ignored
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key))
        assert human.act(obs, mask).tolist() == [3]
        pursuer = make_policy(
            {"kind": "human", "timeout_s": 0.05}, PolicyContext("pursuer", game.map, 1)
        )
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_SPACE))
        assert pursuer.act(obs, np.ones((1, 5), dtype=np.int8)).tolist() == [0]
        with pytest.raises(PolicyError, match="no key pressed"):
            pursuer.act(obs, np.ones((1, 5), dtype=np.int8))
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE))
        with pytest.raises(KeyboardInterrupt):
            human.act(obs, mask)
        with pytest.raises(PolicyError, match="one game at a time"):
            human.reset(2)
    finally:
        pygame.display.quit()
    with pytest.raises(PolicyError, match="no parameter 'keys'"):
        make_policy({"kind": "human", "keys": "wasd"}, ctx)


def test_watch_command(tmp_path, capsys):
    out = tmp_path / "game.gif"
    assert (
        main(
            [
                "watch",
                "env1",
                "--state",
                "0.5",
                "0.5",
                "0.5",
                "9.5",
                "--save",
                str(out),
                "--size",
                "200",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "evader escaped after 2 time steps; E[e0, p0] = 2" in text and out.exists()
    assert len(imageio.mimread(out)) == 3
    assert (
        main(
            [
                "watch",
                "env3",
                "--seed",
                "3",
                "--pursuer",
                '{"kind": "random", "seed": 1}',
                "--horizon",
                "5",
                "--save",
                str(tmp_path / "r.gif"),
                "--size",
                "100",
            ]
        )
        == 0
    )
    for argv, message in [
        (["watch", "env1", "--save", str(tmp_path / "x.png")], "must end in .gif or .mp4"),
        (["watch", "env1", "--state", "2.5", "3.5", "0.5", "0.5"], "inside an obstacle"),
        (["watch", "env1", "--pursuer", "{bad json"], "not valid JSON"),
        (["watch", "env1", "--pursuer", "teleport"], "unknown policy kind"),
        (["watch", "env1", "--init", "distance"], "needs --distance"),
        (["watch", "env1", "--horizon", "0"], "--horizon 0"),
    ]:
        assert main(argv) == 2
        assert message in capsys.readouterr().err


def test_watch_interactive_with_human(tmp_path, monkeypatch, capsys):
    """A human evader through the window: keys posted ahead, the game is saved."""
    import pygame

    from pe_game.policies import human as human_module

    keys = iter([pygame.K_RIGHT, pygame.K_DOWN, pygame.K_DOWN])
    real_act = human_module.HumanPolicy.act

    def act(self, obs, mask):
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=next(keys)))
        return real_act(self, obs, mask)

    monkeypatch.setattr(human_module.HumanPolicy, "act", act)
    out = tmp_path / "h.gif"
    argv = [
        "watch",
        "env1",
        "--evader",
        "human",
        "--state",
        "0.5",
        "0.5",
        "0.5",
        "9.5",
        "--save",
        str(out),
        "--fps",
        "1000",
        "--size",
        "200",
    ]
    assert main(argv) == 0
    assert "evader escaped after 3 time steps" in capsys.readouterr().out
    assert len(imageio.mimread(out)) == 4
