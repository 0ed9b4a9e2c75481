"""Pictures of the tracking game with pygame (imported lazily: the core never needs it).

:class:`Renderer` draws one state: obstacles (dark grey), the grid at the game's resolution, the
pursuer's **visibility region** (green: the subcell centres where an evader would be seen, from
the same rule as the game: the exact table for a pursuer on a centre, the continuous test at
every centre otherwise), trails, the evader as a red square and the pursuer as a blue diamond
(thesis convention), and a status line with the time step and ``E`` of the current cell state.
It renders from the state it is given and never changes it.

Modes: ``"rgb_array"`` returns ``(H, W, 3)`` uint8 frames; ``"human"`` shows a window (use
``SDL_VIDEODRIVER=dummy`` to run headless). The static layers are drawn once and cached, so a
frame costs a few blits.

:func:`render_game` turns a recorded trajectory (``(T + 1, 4)`` states, e.g. from
:func:`pe_game.game.play` with ``record=True``) into frames, a window replay, or a GIF/MP4 file.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pe_game.game import Game

#: Colours (RGB).
FREE = (255, 255, 255)
OBSTACLE = (64, 64, 64)
GRID = (215, 215, 215)
UNIT_GRID = (165, 165, 165)
VISIBLE = (150, 230, 150)
EVADER = (220, 30, 30)
PURSUER = (30, 60, 220)
EVADER_TRAIL = (245, 150, 150)
PURSUER_TRAIL = (140, 160, 245)
TEXT = (20, 20, 20)
BAR = (240, 240, 240)
#: Height of the status bar, pixels.
BAR_HEIGHT = 28
RENDER_MODES = ("human", "rgb_array")


class DependencyNotInstalled(ImportError):
    """pygame is missing (install the project's dependencies)."""


def _pygame():
    import os

    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - pygame is a declared dependency
        raise DependencyNotInstalled("rendering needs pygame: pip install pygame") from exc
    return pygame


class Renderer:
    """Draws states of one game. ``size``: pixels of the longer board side (rounded down to a
    whole number of pixels per subcell, at least 2)."""

    def __init__(
        self,
        game: Game,
        size: int = 600,
        mode: str = "rgb_array",
        fps: float | None = 4,
        show_E: bool = True,
        title: str | None = None,
    ):
        if mode not in RENDER_MODES:
            raise ValueError(f"render mode {mode!r}: must be one of {', '.join(RENDER_MODES)}")
        if isinstance(size, bool) or not isinstance(size, int) or size < 16:
            raise ValueError(f"size {size!r}: must be an integer >= 16 (pixels)")
        pg = _pygame()
        self.pg = pg
        self.game = game
        self.mode = mode
        self.fps = fps
        self.show_E = show_E
        m, r = game.map, game.res
        self.px = max(2, size // (max(m.height, m.width) * r))  # pixels per subcell
        self.scale = self.px * r  # pixels per unit
        self.board = (m.width * self.scale, m.height * self.scale)  # (w, h)
        self.shape = (self.board[1] + BAR_HEIGHT, self.board[0])  # (h, w) of the frames
        pg.font.init()
        self.font = pg.font.Font(None, 22)
        self._plain = self._draw_base(FREE)  # free space white
        self._green = self._draw_base(VISIBLE)  # free space green: the region is cut from here
        self._frame = self._surface((self.board[0], self.shape[0]))
        self._region_key: tuple | None = None
        self._region: list = []
        self._texts: dict[str, object] = {}
        self._window = None
        self._clock = None
        self.title = title or f"pe-game: {m.name} res {r} ({game.rules.label()})"

    # -- static layers ----------------------------------------------------------------------

    def _to_px(self, y: float, x: float) -> tuple[float, float]:
        return (x * self.scale, y * self.scale + BAR_HEIGHT)

    def _surface(self, size: tuple[int, int]):
        """A 24-bit surface whose bytes are R, G, B in memory order (frames copy out in one pass)."""
        little = sys.byteorder == "little"
        masks = (0xFF, 0xFF00, 0xFF0000, 0) if little else (0xFF0000, 0xFF00, 0xFF, 0)
        return self.pg.Surface(size, 0, 24, masks)

    def _draw_base(self, free_color: tuple[int, int, int]):
        """Status bar, free space in ``free_color``, obstacles, grid lines (unit lines darker)."""
        pg = self.pg
        w, h = self.board
        surf = self._surface((w, self.shape[0]))
        surf.fill(BAR)
        surf.fill(free_color, pg.Rect(0, BAR_HEIGHT, w, h))
        r = self.game.res
        for i in range(self.game.map.height * r + 1):
            y = BAR_HEIGHT + i * self.px
            pg.draw.line(surf, UNIT_GRID if i % r == 0 else GRID, (0, y), (w, y))
        for j in range(self.game.map.width * r + 1):
            pg.draw.line(
                surf,
                UNIT_GRID if j % r == 0 else GRID,
                (j * self.px, BAR_HEIGHT),
                (j * self.px, BAR_HEIGHT + h),
            )
        for poly in self.game.map.obstacles:
            pg.draw.polygon(surf, OBSTACLE, [self._to_px(y, x) for y, x in poly])
        return surf

    # -- per-state layers -------------------------------------------------------------------

    def visible_cells(self, p: np.ndarray) -> np.ndarray:
        """Bool ``(n,)``: free subcells whose centre the pursuer at ``p`` sees (the region)."""
        game = self.game
        p = np.asarray(p, dtype=np.float64).reshape(1, 2)
        cp = int(game.snap(p)[0])
        if cp >= 0:
            return game.visible_table[:, cp]
        centres = game.grid.centres
        return game.visible(np.repeat(p, len(centres), axis=0), centres)

    def _region_rects(self, p: np.ndarray) -> list:
        """Rectangles (runs of visible subcells along each row) of the region, cached per ``p``."""
        key = tuple(np.asarray(p, dtype=np.float64).reshape(-1).tolist())
        if key == self._region_key:
            return self._region
        grid = self.game.grid
        seen = np.zeros(grid.shape, dtype=np.int8)
        seen[tuple(grid.cells[self.visible_cells(p)].T)] = 1
        padded = np.zeros((grid.shape[0], grid.shape[1] + 2), dtype=np.int8)
        padded[:, 1:-1] = seen
        step = np.diff(padded, axis=1)
        rows, starts = np.nonzero(step == 1)
        _, ends = np.nonzero(step == -1)  # same row-major order as the starts
        px = self.px
        rects = [
            (self._green, area, area)
            for area in (
                self.pg.Rect(
                    int(c0) * px, BAR_HEIGHT + int(row) * px, int(c1 - c0) * px + 1, px + 1
                )
                for row, c0, c1 in zip(rows, starts, ends, strict=True)
            )
        ]
        self._region_key, self._region = key, rects
        return rects

    def _text(self, text: str):
        surf = self._texts.get(text)
        if surf is None:
            if len(self._texts) > 512:
                self._texts.clear()
            surf = self._texts[text] = self.font.render(text, True, TEXT)
        return surf

    def status(self, state: np.ndarray, time_step: int | None, phase: int | None) -> str:
        """The status line: time step, ``E`` of the cell state, phase, sight.

        ``E`` is the table value of the subcells holding the agents; off the centres it is
        labelled ``E(cells)`` (the continuous game has no exact value).
        """
        game = self.game
        e, p = state[None, 0:2], state[None, 2:4]
        parts = []
        if time_step is not None:
            parts.append(f"t = {time_step}")
        if self.show_E:
            E = int(game.escape_length(e, p)[0])
            on_cells = game.snap(e)[0] >= 0 and game.snap(p)[0] >= 0
            label = "E" if on_cells else "E(cells)"
            parts.append(f"{label} = inf" if E < 0 else f"{label} = {E}")
        if phase is not None:
            parts.append("evader to move" if phase == 0 else "pursuer to move")
        parts.append("in sight" if bool(game.visible(p, e)[0]) else "escaped")
        return "   ".join(parts)

    def draw(
        self,
        state: Sequence[float] | np.ndarray,
        trail: np.ndarray | None = None,
        time_step: int | None = None,
        phase: int | None = None,
    ) -> np.ndarray | None:
        """Draw ``[e_y, e_x, p_y, p_x]``; ``trail`` is ``(K, 4)`` earlier states (oldest first).

        Returns the ``(H, W, 3)`` uint8 frame in ``rgb_array`` mode, ``None`` in ``human`` mode.
        """
        pg = self.pg
        state = np.asarray(state, dtype=np.float64).reshape(4)
        frame = self._frame
        frame.blit(self._plain, (0, 0))
        frame.blits(self._region_rects(state[2:4]), doreturn=False)
        if trail is not None and len(trail) > 1:
            trail = np.asarray(trail, dtype=np.float64).reshape(-1, 4)
            for cols, color in ((slice(0, 2), EVADER_TRAIL), (slice(2, 4), PURSUER_TRAIL)):
                pts = [self._to_px(y, x) for y, x in trail[:, cols]]
                pg.draw.lines(frame, color, False, pts, 3)
        half = max(2.0, 0.3 * self.px)
        ex, ey = self._to_px(*state[0:2])
        frame.fill(
            EVADER, pg.Rect(round(ex - half), round(ey - half), round(2 * half), round(2 * half))
        )
        d = max(3.0, 0.42 * self.px)
        px_, py_ = self._to_px(*state[2:4])
        pg.draw.polygon(
            frame, PURSUER, [(px_, py_ - d), (px_ + d, py_), (px_, py_ + d), (px_ - d, py_)]
        )
        frame.blit(self._text(self.status(state, time_step, phase)), (8, (BAR_HEIGHT - 16) // 2))
        if self.mode == "rgb_array":
            return self._rgb(frame)
        self._show(frame)
        return None

    def _rgb(self, frame) -> np.ndarray:
        """The frame as a new ``(H, W, 3)`` uint8 array (rows copied from the RGB pixel buffer)."""
        h, w = self.shape
        buf = frame.get_buffer()
        try:
            rows = np.frombuffer(buf, dtype=np.uint8).reshape(h, frame.get_pitch())
            return rows[:, : 3 * w].reshape(h, w, 3).copy()
        finally:
            del buf

    def _show(self, frame) -> None:
        pg = self.pg
        if self._window is None:
            pg.display.init()
            self._window = pg.display.set_mode((self.shape[1], self.shape[0]))
            pg.display.set_caption(self.title)
            self._clock = pg.time.Clock()
        self._window.blit(frame, (0, 0))
        pg.event.pump()
        pg.display.flip()
        if self.fps:
            self._clock.tick(self.fps)

    def close(self) -> None:
        """Close the window (if any)."""
        if self._window is not None:
            self.pg.display.quit()
            self._window = None


def render_frames(
    game: Game,
    trajectory: np.ndarray,
    size: int = 600,
    show_E: bool = True,
) -> list[np.ndarray]:
    """One ``rgb_array`` frame per state of a ``(T + 1, 4)`` trajectory (frame t: time step t)."""
    traj = _check_trajectory(trajectory)
    renderer = Renderer(game, size=size, mode="rgb_array", show_E=show_E)
    return [renderer.draw(traj[t], trail=traj[: t + 1], time_step=t) for t in range(len(traj))]


def save_animation(frames: Sequence[np.ndarray], path: str | Path, fps: float = 4) -> Path:
    """Write frames to ``.gif`` (pillow) or ``.mp4`` (needs ``imageio-ffmpeg``)."""
    import imageio.v2 as imageio

    path = check_save_path(path)
    if len(frames) == 0:
        raise ValueError("save_animation: no frames")
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not fps > 0:
        raise ValueError(f"fps {fps!r}: must be a number > 0")
    path.parent.mkdir(parents=True, exist_ok=True)
    stack = np.stack(frames)
    if path.suffix.lower() == ".gif":
        imageio.mimwrite(path, list(stack), duration=1000.0 / fps, loop=0)
    else:
        # H.264 needs even sizes
        h, w = stack.shape[1] - stack.shape[1] % 2, stack.shape[2] - stack.shape[2] % 2
        imageio.mimwrite(path, list(stack[:, :h, :w]), fps=fps, macro_block_size=1)
    return path


def display_available() -> bool:
    """Whether a window can be shown: not with SDL's ``dummy`` / ``offscreen`` video drivers, and
    on Linux only with ``DISPLAY`` or ``WAYLAND_DISPLAY`` set."""
    if os.environ.get("SDL_VIDEODRIVER", "").lower() in ("dummy", "offscreen"):
        return False
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def check_save_path(path: str | Path) -> Path:
    """``path`` if frames can be saved there: ``.gif``, or ``.mp4`` with ``imageio-ffmpeg``."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"save path {str(path)!r}: must end in .gif or .mp4")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError(
                f"save path {str(path)!r}: .mp4 needs the imageio-ffmpeg package "
                "(pip install imageio-ffmpeg); or save a .gif"
            ) from None
    return path


def render_game(
    game: Game,
    trajectory: np.ndarray,
    path: str | Path | None = None,
    fps: float = 4,
    size: int = 600,
    show_E: bool = True,
) -> Path | None:
    """Show a recorded game in a window (``path=None``) or save it as a GIF/MP4; returns the path."""
    traj = _check_trajectory(trajectory)
    if path is not None:
        return save_animation(render_frames(game, traj, size, show_E), path, fps)
    renderer = Renderer(game, size=size, mode="human", fps=fps, show_E=show_E)
    try:
        for t in range(len(traj)):
            renderer.draw(traj[t], trail=traj[: t + 1], time_step=t)
    finally:
        renderer.close()
    return None


def _check_trajectory(trajectory) -> np.ndarray:
    traj = np.asarray(trajectory, dtype=np.float64)
    if traj.ndim == 3 and traj.shape[1] == 1:
        traj = traj[:, 0]
    if traj.ndim != 2 or traj.shape[1] != 4 or len(traj) == 0:
        raise ValueError(
            f"trajectory of shape {traj.shape}: must be (T + 1, 4) states [e_y, e_x, p_y, p_x]"
        )
    return traj
