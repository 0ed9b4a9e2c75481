"""Map files: a rectangle of unit cells with rectilinear polygonal obstacles.

A map file is TOML::

    name = "env1"                  # optional, defaults to the file stem
    description = "one obstacle"   # optional
    height = 5                     # rows of unit cells (y extent)
    width = 10                     # columns of unit cells (x extent)
    obstacles = [                  # polygons as (y, x) integer vertex lists, in order
      [[2, 2], [2, 7], [3, 7], [3, 2]],
    ]

A ``[rules]`` table (see :mod:`pe_game.rules`) gives the map's default rules, e.g. ``moves = 8``;
they are not part of the map's geometry or digest (a game's identity names its rules apart).

Coordinates are matrix-like: ``(y, x)``, ``y`` grows downwards, ``x`` to the right, one unit is
one cell side. Obstacle polygons must be simple, rectilinear (every edge horizontal or vertical),
have integer vertices inside ``[0, height] x [0, width]``, and are kept exactly as listed: the
thesis visibility rule depends on how obstacles are split into polygons.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely

from pe_game.resources import builtin_maps_dir, read_toml
from pe_game.rules import Rules, rules_from_data

#: Largest map side accepted, in unit cells (a guard against absurd inputs).
MAX_MAP_SIDE = 1000


class MapError(ValueError):
    """A map file or map specification is invalid; the message names file, field and value."""


Vertex = tuple[int, int]
Polygon = tuple[Vertex, ...]


@dataclass(frozen=True)
class GameMap:
    """A validated map. Obstacles are tuples of ``(y, x)`` integer vertices, in file order."""

    name: str
    height: int
    width: int
    obstacles: tuple[Polygon, ...]
    description: str = ""
    source: str | None = field(default=None, compare=False)
    rules: Rules | None = field(default=None, compare=False)  # the file's [rules] table, if any

    def geometry(self) -> dict:
        """The data that determines every table computed on this map (no name or source)."""
        return {
            "height": self.height,
            "width": self.width,
            "obstacles": [[list(v) for v in poly] for poly in self.obstacles],
        }

    def digest(self) -> str:
        """SHA-256 (hex, 16 chars) of the canonical geometry; keys caches and checkpoints."""
        text = json.dumps(self.geometry(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def blocked_cells(self) -> np.ndarray:
        """Boolean ``(height, width)`` array: True where a unit cell lies inside an obstacle."""
        return _rasterize(self.obstacles, self.height, self.width)

    def to_toml(self) -> str:
        """The map in the file format above (round-trips through :func:`parse_map`)."""
        lines = [f"name = {json.dumps(self.name)}"]
        if self.description:
            lines.append(f"description = {json.dumps(self.description)}")
        lines += [f"height = {self.height}", f"width = {self.width}", "obstacles = ["]
        for poly in self.obstacles:
            lines.append("  [" + ", ".join(f"[{y}, {x}]" for y, x in poly) + "],")
        lines.append("]")
        if self.rules is not None:
            lines.append("")
            lines.append("[rules]")
            for key, value in {"rule": self.rules.rule, "pursuer_stay": self.rules.pursuer_stay,
                               **self.rules.variant()}.items():
                lines.append(f"{key} = {json.dumps(value)}")
        return "\n".join(lines) + "\n"

    def ascii(self, marks: dict[tuple[int, int], str] | None = None) -> str:
        """An ASCII picture: ``#`` obstacle cell, ``.`` free cell, optional marks at cells."""
        blocked = self.blocked_cells()
        rows = []
        for y in range(self.height):
            row = []
            for x in range(self.width):
                ch = "#" if blocked[y, x] else "."
                if marks and (y, x) in marks:
                    ch = marks[(y, x)]
                row.append(ch)
            rows.append("".join(row))
        return "\n".join(rows)


def builtin_map_names() -> list[str]:
    """Names of the maps shipped in ``scenarios/maps``."""
    return sorted(p.stem for p in builtin_maps_dir().glob("*.toml"))


def load_map(spec: str | Path | GameMap) -> GameMap:
    """Load a map from a built-in name (``"env1"``), a path to a TOML file, or pass one through."""
    if isinstance(spec, GameMap):
        return spec
    text = str(spec)
    path = Path(text)
    shown = text if len(text) <= 80 else text[:77] + "..."
    try:
        is_file = path.is_file()
        if path.suffix == ".toml" or is_file or "/" in text or "\\" in text:
            if not path.exists():
                raise MapError(f"{text}: map file not found")
            return read_map_file(path)
        builtin = builtin_maps_dir() / f"{text}.toml"
        found = builtin.exists()
    except OSError as exc:  # e.g. a name longer than the file system allows
        raise MapError(f"map {shown!r}: not a usable map name or path ({exc.strerror or exc})") from None
    if found:
        return read_map_file(builtin)
    known = ", ".join(builtin_map_names())
    raise MapError(f"unknown map {text!r}: built-in maps are {known}; or give a path to a .toml file")


def read_map_file(path: Path) -> GameMap:
    """Read and validate one map file."""
    data = read_toml(path, MapError)
    return parse_map(data, source=str(path), default_name=path.stem)


#: A name that may become part of a file name: a letter or digit, then letters, digits, ``.``,
#: ``_`` or ``-``; at most :data:`MAX_NAME_LENGTH` characters. Map, scenario and task names
#: are checked by this one rule before anything is written under them.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
MAX_NAME_LENGTH = 64


def check_name(value, source: str, field: str = "name") -> str:
    """``value`` if it is a safe name (:data:`NAME_PATTERN`), else a one-line :class:`MapError`."""
    if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value) or len(value) > MAX_NAME_LENGTH:
        shown = value if not isinstance(value, str) or len(value) <= 80 else value[:77] + "..."
        raise MapError(
            f"{source}: field {field!r} = {shown!r}: a name is 1-{MAX_NAME_LENGTH} letters, digits, "
            "'.', '_' or '-', starting with a letter or digit (it becomes part of file names)"
        )
    return value


def name_from_stem(stem: str) -> str:
    """A safe default name from a file name: other characters become ``-``."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]", "-", stem).lstrip("._-")[:MAX_NAME_LENGTH]
    return cleaned or "unnamed"


def parse_map(data: dict, source: str = "<map>", default_name: str = "map") -> GameMap:
    """Validate a map given as a dict (the parsed TOML). Errors name source, field and value."""

    def fail(fld: str, value, why: str):
        raise MapError(f"{source}: field {fld!r} = {value!r}: {why}")

    known = {"name", "description", "height", "width", "obstacles", "rules"}
    for key in data:
        if key not in known:
            fail(key, data[key], f"unknown field (expected one of {sorted(known)})")
    for key in ("height", "width"):
        if key not in data:
            raise MapError(f"{source}: missing field {key!r}")
        value = data[key]
        if not isinstance(value, int) or isinstance(value, bool):
            fail(key, value, "must be an integer")
        if not 1 <= value <= MAX_MAP_SIDE:
            fail(key, value, f"must be between 1 and {MAX_MAP_SIDE}")
    height, width = data["height"], data["width"]
    name = check_name(data["name"], source) if "name" in data else name_from_stem(default_name)
    description = data.get("description", "")
    if not isinstance(description, str):
        fail("description", description, "must be a string")
    raw = data.get("obstacles", [])
    if not isinstance(raw, list):
        fail("obstacles", raw, "must be a list of polygons")
    polygons = []
    for k, poly in enumerate(raw):
        polygons.append(_validate_polygon(poly, f"obstacles[{k}]", height, width, fail))
    _check_overlaps(polygons, raw, fail)
    rules = rules_from_data({"rules": data["rules"]}, source, MapError) if "rules" in data else None
    game_map = GameMap(name, height, width, tuple(polygons), description, source, rules)
    if game_map.blocked_cells().all():
        fail("obstacles", f"{len(polygons)} polygons", "the map has no free cell")
    return game_map


def _validate_polygon(poly, fld: str, height: int, width: int, fail) -> Polygon:
    if not isinstance(poly, list) or len(poly) < 4:
        fail(fld, poly, "a polygon is a list of at least 4 [y, x] vertices")
    verts = []
    for i, v in enumerate(poly):
        ok = isinstance(v, list) and len(v) == 2
        ok = ok and all(isinstance(c, int) and not isinstance(c, bool) for c in v)
        if not ok:
            fail(f"{fld}[{i}]", v, "a vertex is [y, x] with integer coordinates")
        y, x = v
        if not (0 <= y <= height and 0 <= x <= width):
            fail(f"{fld}[{i}]", v, f"vertex outside the map [0, {height}] x [0, {width}]")
        verts.append((y, x))
    if verts[0] == verts[-1]:
        verts.pop()  # a closing vertex repeating the first is tolerated
    n = len(verts)
    if n < 4:
        fail(fld, poly, "a polygon needs at least 4 distinct vertices")
    for i in range(n):
        (y0, x0), (y1, x1) = verts[i], verts[(i + 1) % n]
        if (y0, x0) == (y1, x1):
            fail(f"{fld}[{i}]", [y0, x0], "repeated vertex (zero-length edge)")
        if y0 != y1 and x0 != x1:
            fail(f"{fld}[{i}]", [[y0, x0], [y1, x1]], "edge is not horizontal or vertical (maps are rectilinear)")
    shape = shapely.Polygon([(x, y) for y, x in verts])
    if not shape.is_valid or not shapely.LinearRing([(x, y) for y, x in verts]).is_simple:
        reason = shapely.is_valid_reason(shape)
        fail(fld, poly, f"polygon is not simple ({reason})")
    if shape.area == 0:
        fail(fld, poly, "polygon has zero area")
    return tuple(verts)


def _check_overlaps(polygons: list[Polygon], raw: list, fail) -> None:
    """Refuse two obstacles whose interiors overlap (sharing an edge or a corner is fine)."""
    if len(polygons) < 2:
        return
    shapes = [shapely.Polygon([(x, y) for y, x in verts]) for verts in polygons]
    tree = shapely.STRtree(shapes)
    pairs = tree.query(shapes, predicate="intersects")
    for j, i in sorted({(max(a, b), min(a, b)) for a, b in pairs.T.tolist() if a != b}):
        if not shapes[i].touches(shapes[j]):
            fail(f"obstacles[{j}]", raw[j], f"overlaps obstacles[{i}] (obstacles may touch but not "
                 "overlap; draw overlapping ones as one polygon)")


def _rasterize(obstacles: tuple[Polygon, ...], height: int, width: int) -> np.ndarray:
    """Unit cells whose centre lies inside a polygon (exact: centres never lie on an edge)."""
    blocked = np.zeros((height, width), dtype=bool)
    ys, xs = np.mgrid[0:height, 0:width]
    cy, cx = ys + 0.5, xs + 0.5
    for poly in obstacles:
        inside = np.zeros((height, width), dtype=bool)
        n = len(poly)
        for i in range(n):
            (y0, x0), (y1, x1) = poly[i], poly[(i + 1) % n]
            if x0 == x1:  # vertical edge at x = x0 spanning [min y, max y]: ray casting along +x
                lo, hi = min(y0, y1), max(y0, y1)
                inside ^= (cy > lo) & (cy < hi) & (cx < x0)
        blocked |= inside
    return blocked
