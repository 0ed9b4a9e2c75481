"""Procedural maps: random rectilinear obstacle layouts that pass :func:`pe_game.maps.parse_map`.

Sampling of map ``i`` of seed ``S`` (its own generator ``numpy.random.default_rng([S, i])``, so a
map does not depend on how many others are drawn with it):

1. The size ``H x W`` is drawn uniformly from the given sizes.
2. The target is ``round(density * H * W)`` obstacle cells.
3. Obstacles are drawn one at a time until the target is met: a kind uniformly among those that
   fit the drawn box (``rect``; ``L``, a box less one corner rectangle; ``T``, a bar with a stem;
   ``U``, a base with two arms), a box of ``h x w`` cells with each side uniform in
   ``[1, max(2, side // 2)]`` of the map's side, the kind's parts uniform inside the box, a
   rotation by a multiple of 90 degrees, and a top-left cell uniform over the positions that keep
   the box on the map.
4. An obstacle is kept only when it keeps one free cell of clearance (8-neighbourhood) from
   every earlier obstacle (it may touch the border), adds at most
   ``max(2, round(0.05 * H * W))`` cells beyond the target, and leaves the free cells
   4-connected. Drawing stops at the target or after :data:`MAX_REJECTS` rejections in a row;
   a layout more than :data:`DENSITY_TOLERANCE` (share of cells) below the density is drawn
   again from the same generator, and when all :data:`MAX_REDRAWS` draws fall short that is an
   error naming ``--density``.

Each obstacle is one polygon: the outline of its cells, vertices ``(y, x)`` in unit
coordinates, clockwise on screen (``y`` down) from the smallest vertex, collinear points
dropped. Every map has at least :data:`MIN_FREE_CELLS` free cells.
"""

from __future__ import annotations

import re

import numpy as np
import shapely

from pe_game.maps import GameMap, MapError, parse_map

#: Smallest and largest map side accepted, in unit cells.
MIN_SIDE, MAX_SIDE = 3, 40
#: Fewest free cells a generated map has.
MIN_FREE_CELLS = 8
#: Largest obstacle density (share of blocked cells) accepted.
MAX_DENSITY = 0.45
#: Rejected obstacle draws in a row before a map is drawn again.
MAX_REJECTS = 200
#: Draws of one map before its density counts as unreachable.
MAX_REDRAWS = 20
#: A map may fall this far (share of cells) below the density.
DENSITY_TOLERANCE = 0.05
#: The obstacle kinds, in the order their counts are reported.
KINDS = ("rect", "L", "T", "U")
#: Sizes drawn by default: the thesis maps' range (5 x 10 to 15 x 15).
DEFAULT_SIZES = ((5, 10), (8, 10), (10, 10), (10, 15), (15, 15))
#: Density drawn by default (env1-env4 block 10-30 % of their cells).
DEFAULT_DENSITY = 0.2


class GenerateError(MapError):
    """Generator settings that cannot make a valid map; the message names the flag and value."""


def parse_size(text: str, flag: str = "--size") -> tuple[int, int]:
    """``"HxW"`` -> ``(H, W)``; each side in ``[MIN_SIDE, MAX_SIDE]``, else :class:`GenerateError`."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not match:
        raise GenerateError(f"{flag} {text!r}: a size is HxW, e.g. 10x15")
    h, w = int(match[1]), int(match[2])
    for side in (h, w):
        if not MIN_SIDE <= side <= MAX_SIDE:
            raise GenerateError(f"{flag} {text!r}: each side must be between {MIN_SIDE} and {MAX_SIDE} cells")
    return h, w


def check_settings(sizes, density: float, count: int = 1, size_flag: str = "--size") -> None:
    """Refuse settings no map can meet (:class:`GenerateError` naming the flag and value)."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise GenerateError(f"--count {count!r}: must be an integer >= 1")
    if not isinstance(density, int | float) or not 0.0 <= float(density) <= MAX_DENSITY:
        raise GenerateError(f"--density {density!r}: must be between 0 and {MAX_DENSITY}")
    if not sizes:
        raise GenerateError("--sizes: give at least one size HxW")
    for h, w in sizes:
        free = h * w - round(density * h * w)
        if free < MIN_FREE_CELLS:
            raise GenerateError(f"{size_flag} {h}x{w}: at --density {density} it leaves {free} free cells, "
                                f"fewer than the {MIN_FREE_CELLS} a map needs")


def _shape(kind: str, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """A boolean ``(h, w)`` cell mask of ``kind`` filling its box (see the module docstring)."""
    m = np.ones((h, w), dtype=bool)
    if kind == "L":  # remove one corner rectangle
        a, b = int(rng.integers(1, h)), int(rng.integers(1, w))
        m[:a, w - b:] = False
    elif kind == "T":  # a bar of thickness t on top, a stem of width s not touching the sides
        t = int(rng.integers(1, h))
        s = int(rng.integers(1, w - 1))
        c = int(rng.integers(1, w - s))
        m[t:, :] = False
        m[t:, c:c + s] = True
    elif kind == "U":  # a base of thickness t at the bottom, arms of widths a and b
        t = int(rng.integers(1, h))
        a = int(rng.integers(1, w - 1))
        b = int(rng.integers(1, w - a))
        m[: h - t, a: w - b] = False
    return m


def _kinds_for(h: int, w: int) -> list[str]:
    out = ["rect"]
    if h >= 2 and w >= 2:
        out.append("L")
    if h >= 2 and w >= 3:
        out += ["T", "U"]
    return out


def _connected(free: np.ndarray) -> bool:
    """Whether the True cells of ``free`` are 4-connected (and there is at least one)."""
    ys, xs = np.nonzero(free)
    if not len(ys):
        return False
    seen = np.zeros_like(free)
    seen[ys[0], xs[0]] = True
    total = len(ys)
    count = 1
    while True:
        grown = seen.copy()
        grown[1:] |= seen[:-1]
        grown[:-1] |= seen[1:]
        grown[:, 1:] |= seen[:, :-1]
        grown[:, :-1] |= seen[:, 1:]
        grown &= free
        new = int(grown.sum())
        if new == count:
            return count == total
        seen, count = grown, new


def _dilate(mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by one cell in the 8-neighbourhood."""
    out = mask.copy()
    p = np.pad(mask, 1)
    H, W = mask.shape
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            out |= p[1 + dy: 1 + dy + H, 1 + dx: 1 + dx + W]
    return out


def outline(cells: np.ndarray, y0: int = 0, x0: int = 0) -> tuple[tuple[int, int], ...]:
    """The rectilinear outline of a 4-connected, hole-free cell mask placed at ``(y0, x0)``:
    ``(y, x)`` vertices clockwise on screen from the smallest one, collinear points dropped."""
    boxes = [shapely.box(x0 + x, y0 + y, x0 + x + 1, y0 + y + 1) for y, x in zip(*np.nonzero(cells), strict=True)]
    poly = shapely.unary_union(boxes)
    coords = [(round(y), round(x)) for x, y in poly.exterior.coords[:-1]]
    keep = []
    n = len(coords)
    for i in range(n):
        (ay, ax), (by, bx), (cy, cx) = coords[i - 1], coords[i], coords[(i + 1) % n]
        if not ((ay == by == cy) or (ax == bx == cx)):
            keep.append((by, bx))
    start = keep.index(min(keep))
    keep = keep[start:] + keep[:start]
    if keep[1][0] != keep[0][0]:  # leave the smallest vertex along its row (clockwise on screen)
        keep = [keep[0]] + keep[:0:-1]
    return tuple(keep)


def _draw_obstacle(blocked: np.ndarray, rng: np.random.Generator):
    """One candidate obstacle: ``(kind, cells mask, y0, x0)``."""
    H, W = blocked.shape
    h = int(rng.integers(1, max(2, H // 2) + 1))
    w = int(rng.integers(1, max(2, W // 2) + 1))
    kinds = _kinds_for(h, w)
    kind = kinds[int(rng.integers(len(kinds)))]
    cells = np.rot90(_shape(kind, h, w, rng), int(rng.integers(4)))
    ch, cw = cells.shape
    if ch > H or cw > W:
        return None
    y0, x0 = int(rng.integers(H - ch + 1)), int(rng.integers(W - cw + 1))
    return kind, cells, y0, x0


def _draw_layout(H: int, W: int, target: int, rng: np.random.Generator) -> list[tuple[str, np.ndarray, int, int]]:
    """Obstacles drawn until ``target`` cells are blocked or :data:`MAX_REJECTS` in a row fail."""
    blocked = np.zeros((H, W), dtype=bool)
    halo = np.zeros((H, W), dtype=bool)
    slack = max(2, round(0.05 * H * W))
    placed, rejects = [], 0
    while blocked.sum() < target and rejects < MAX_REJECTS:
        cand = _draw_obstacle(blocked, rng)
        rejects += 1
        if cand is None:
            continue
        kind, cells, y0, x0 = cand
        mask = np.zeros((H, W), dtype=bool)
        mask[y0:y0 + cells.shape[0], x0:x0 + cells.shape[1]] = cells
        if (mask & halo).any() or blocked.sum() + mask.sum() > target + slack:
            continue
        if not _connected(~(blocked | mask)):
            continue
        blocked |= mask
        halo = _dilate(blocked)
        placed.append(cand)
        rejects = 0
    return placed


def generate_map(seed: int, index: int, sizes=DEFAULT_SIZES, density: float = DEFAULT_DENSITY) -> GameMap:
    """Map ``index`` of ``seed`` (see the module docstring), validated by :func:`parse_map`."""
    sizes = [tuple(s) for s in sizes]
    check_settings(sizes, density)
    rng = np.random.default_rng([int(seed), int(index)])
    H, W = sizes[int(rng.integers(len(sizes)))]
    target = round(density * H * W)
    best = None
    for _ in range(MAX_REDRAWS):
        placed = _draw_layout(H, W, target, rng)
        cells = sum(int(c.sum()) for _, c, _, _ in placed)
        if best is None or cells > best[0]:
            best = (cells, placed)
        if cells >= target - DENSITY_TOLERANCE * H * W:
            break
    cells, placed = best
    if cells < target - DENSITY_TOLERANCE * H * W:
        raise GenerateError(f"--density {density}: a {H}x{W} map reached {cells / (H * W):.2f} at most "
                            f"({MAX_REDRAWS} draws); use a lower density or a larger size")
    counts = {k: sum(1 for p in placed if p[0] == k) for k in KINDS}
    shown = ", ".join(f"{v} {k}" for k, v in counts.items() if v) or "no obstacles"
    data = {
        "name": f"gen-s{int(seed)}-{int(index):04d}",
        "description": f"generated: seed {int(seed)}, map {int(index)}, {H}x{W}, density {density}: {shown}",
        "height": H,
        "width": W,
        "obstacles": [[list(v) for v in outline(c, y0, x0)] for _, c, y0, x0 in placed],
    }
    return parse_map(data, source=f"generated map {index} of seed {seed}")


def generate_maps(count: int, seed: int, sizes=DEFAULT_SIZES, density: float = DEFAULT_DENSITY) -> list[GameMap]:
    """Maps ``0 .. count - 1`` of ``seed`` (:func:`generate_map`)."""
    check_settings([tuple(s) for s in sizes], density, count)
    return [generate_map(seed, i, sizes, density) for i in range(count)]
