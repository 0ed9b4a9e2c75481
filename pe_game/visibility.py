"""Line of sight between points among rectilinear polygonal obstacles.

Two rules, both exact on integer input and both used everywhere:

``thesis`` (default)
    The segment ``pe`` is blocked by a polygon when it meets the polygon's boundary in more than
    one connected piece. Grazing a single corner, or running along one edge, stays visible.
    Counting pieces: walk the boundary cycle; each edge meeting the segment contributes one piece,
    and each vertex lying on the segment glues the pieces of its two edges together, so
    ``pieces = (#edges met) - (#vertices on the segment)`` for a simple polygon.
``interior``
    Classic visibility: blocked when the segment meets a polygon's open interior. Exactly: it
    properly crosses an edge, or leaves an endpoint lying on an edge towards the inside, or
    passes through a vertex in a direction pointing into the interior cone there.

Every test is built from orientation signs. With integer coordinates (cell centres scaled by
``2 r``: centre ``(i + 0.5) / r`` becomes ``2 i + 1``) the arithmetic is exact, which is what
reproduces the thesis' data-set sizes; floating point at resolution 3 does not. For continuous
positions the same code runs on float64 with a tolerance ``EPS`` on orientation signs; at cell
centres every non-zero orientation is at least ``1 / (2 r)^2`` in unit coordinates, far above
``EPS``, so the continuous test agrees with the exact table at every pair of centres.

**Sight range.** With a sight range ``R`` (unit cells, see :mod:`pe_game.rules`) the pursuer also
needs ``|p - e| <= R``. The table tests it in the same scaled integers: with ``R = a / b`` (``b``
divides 100) and centres scaled by ``2 r``, ``dist2 * b^2 <= (2 r a)^2`` in int64. The continuous
test compares ``dist^2 <= R^2 + RANGE_EPS`` in float64; at centres ``dist^2 - R^2`` is a multiple
of ``1 / (r b)^2 >= 2.4e-8`` (``r <= 64``), far above :data:`RANGE_EPS`, so both agree at every
pair of centres.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np

from pe_game.grid import Grid
from pe_game.maps import GameMap, MapError

Rule = Literal["thesis", "interior"]
RULES: tuple[str, ...] = ("thesis", "interior")
#: Tolerance on orientation values for float input (unit coordinates).
EPS = 1e-9
#: Tolerance on squared distances (unit coordinates) of the continuous sight-range test.
RANGE_EPS = 1e-9
#: Largest number of (pair x vertex) elements handled at once, to bound memory.
_CHUNK_ELEMENTS = 1 << 20


def check_rule(rule: str) -> str:
    """Validate a visibility rule name."""
    if rule not in RULES:
        raise MapError(f"visibility rule {rule!r}: must be one of {', '.join(RULES)}")
    return rule


@dataclass(frozen=True)
class PreparedPolygon:
    """A polygon ready for vectorised tests: CCW vertices, edge vectors, convexity, bounds."""

    vertices: np.ndarray  # (K, 2) (y, x), counter-clockwise in the (y, x) cross convention
    edges: np.ndarray  # (K, 2) vertices[i + 1] - vertices[i]
    incoming: np.ndarray  # (K, 2) vertices[i] - vertices[i - 1]
    convex: np.ndarray  # (K,) bool, interior angle 90 degrees (else 270)
    lo: np.ndarray  # (2,) bounding box min
    hi: np.ndarray  # (2,) bounding box max


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def prepare_polygons(game_map: GameMap, scale: int | float = 1) -> list[PreparedPolygon]:
    """The map's obstacles scaled by ``scale`` (int scale keeps exact integer arithmetic)."""
    out = []
    dtype = exact_dtype(game_map, scale) if isinstance(scale, int | np.integer) else np.float64
    for poly in game_map.obstacles:
        v = np.asarray(poly, dtype=dtype) * scale
        area2 = _cross(v, np.roll(v, -1, axis=0)).sum()
        if area2 < 0:
            v = v[::-1].copy()
        edges = np.roll(v, -1, axis=0) - v
        incoming = v - np.roll(v, 1, axis=0)
        convex = _cross(incoming, edges) > 0
        out.append(PreparedPolygon(v, edges, incoming, convex, v.min(axis=0), v.max(axis=0)))
    return out


def exact_dtype(game_map: GameMap, scale: int):
    """int32 when every orientation value fits in it (products of coordinates), else int64."""
    side = max(game_map.height, game_map.width) * int(scale)
    return np.int32 if 4 * side * side < 2**31 else np.int64


def _sign(x: np.ndarray, eps: float) -> np.ndarray:
    if eps == 0:
        return np.sign(x).astype(np.int8)
    return ((x > eps).astype(np.int8) - (x < -eps).astype(np.int8))


def _blocked_one(P: np.ndarray, Q: np.ndarray, poly: PreparedPolygon, rule: str, eps: float) -> np.ndarray:
    """Blocked flags (N,) of segments P->Q by one polygon (coordinates kept apart for speed)."""
    Py, Px, Qy, Qx = P[:, :1], P[:, 1:], Q[:, :1], Q[:, 1:]
    Vy, Vx = poly.vertices[None, :, 0], poly.vertices[None, :, 1]
    Ey, Ex = poly.edges[None, :, 0], poly.edges[None, :, 1]
    dy, dx = Qy - Py, Qx - Px
    ry, rx = Vy - Py, Vx - Px  # vertex relative to P
    s_vert = _sign(dy * rx - dx * ry, eps)  # side of each vertex w.r.t. line PQ
    lo_y, hi_y = np.minimum(Py, Qy), np.maximum(Py, Qy)
    lo_x, hi_x = np.minimum(Px, Qx), np.maximum(Px, Qx)
    on_seg = s_vert == 0
    on_seg &= (Vy >= lo_y - eps) & (Vy <= hi_y + eps) & (Vx >= lo_x - eps) & (Vx <= hi_x + eps)
    nxt = np.roll(np.arange(len(poly.vertices)), -1)
    s_a, s_b = s_vert, s_vert[:, nxt]  # edge i runs from vertex i to vertex i + 1
    op_val = Ex * ry - Ey * rx  # cross(E, P - V): side of P w.r.t. each edge line (+ = interior)
    o_p = _sign(op_val, eps)
    o_q = _sign(op_val + (Ey * dx - Ex * dy), eps)
    if rule == "thesis":
        met = (s_a * s_b <= 0) & (o_p * o_q <= 0)
        collinear = (s_a == 0) & (s_b == 0)
        if collinear.any():
            i, j = np.nonzero(collinear)
            Vc, Wc = poly.vertices[j], poly.vertices[j] + poly.edges[j]
            lo = np.minimum(P[i], Q[i])
            hi = np.maximum(P[i], Q[i])
            e_lo, e_hi = np.minimum(Vc, Wc), np.maximum(Vc, Wc)
            met[i, j] = (np.maximum(lo, e_lo) <= np.minimum(hi, e_hi) + eps).all(axis=-1)
        pieces = np.count_nonzero(met, axis=1) - np.count_nonzero(on_seg, axis=1)
        return pieces >= 2
    # interior rule
    crossing = ((s_a * s_b < 0) & (o_p * o_q < 0)).any(axis=1)
    V = poly.vertices[None]
    E = poly.edges[None]
    W = V + E
    Pn, Qn = P[:, None, :], Q[:, None, :]
    d = Qn - Pn
    # endpoint strictly inside an edge (not at its vertices), the other end on the interior side
    p_on_edge = (o_p == 0) & (_dot(Pn - V, E) > eps) & (_dot(Pn - W, -E) > eps)
    q_on_edge = (o_q == 0) & (_dot(Qn - V, E) > eps) & (_dot(Qn - W, -E) > eps)
    endpoint_in = ((p_on_edge & (o_q > 0)) | (q_on_edge & (o_p > 0))).any(axis=1)
    # through a vertex: directions d (leaving P side) and -d available unless the vertex is an end
    at_p = (np.abs(V - Pn) <= eps).all(axis=-1)
    at_q = (np.abs(V - Qn) <= eps).all(axis=-1)
    inc, out = poly.incoming[None], poly.edges[None]
    fwd = _enters(d, inc, out, poly.convex[None], eps)
    bwd = _enters(-d, inc, out, poly.convex[None], eps)
    vertex_in = (on_seg & ((fwd & ~at_q) | (bwd & ~at_p))).any(axis=1)
    return crossing | endpoint_in | vertex_in


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def _enters(d, inc, out, convex, eps) -> np.ndarray:
    """Does direction d point into the open interior cone at a vertex (CCW polygon)?"""
    left_in = _cross(inc, d) > eps
    left_out = _cross(out, d) > eps
    nonzero = (np.abs(d) > eps).any(axis=-1)
    return np.where(convex, left_in & left_out, left_in | left_out) & nonzero


def segments_blocked(
    P: np.ndarray,
    Q: np.ndarray,
    polygons: list[PreparedPolygon],
    rule: str = "thesis",
    eps: float = EPS,
) -> np.ndarray:
    """Blocked flags for segments ``P[k] -> Q[k]`` (arrays ``(N, 2)``, ``(y, x)``).

    Integer input with ``eps=0`` is exact; float input uses the tolerance ``eps``.
    """
    P = np.asarray(P)
    Q = np.asarray(Q)
    n = len(P)
    blocked = np.zeros(n, dtype=bool)
    if n == 0:
        return blocked
    lo = np.minimum(P, Q)
    hi = np.maximum(P, Q)
    for poly in polygons:
        near = np.flatnonzero(((lo <= poly.hi + eps) & (hi >= poly.lo - eps)).all(axis=1) & ~blocked)
        step = max(1, _CHUNK_ELEMENTS // len(poly.vertices))
        for start in range(0, len(near), step):
            idx = near[start : start + step]
            blocked[idx] = _blocked_one(P[idx], Q[idx], poly, rule, eps)
    return blocked


def in_range_scaled(P: np.ndarray, Q: np.ndarray, sight_range, scale: int) -> np.ndarray:
    """Exact ``|P - Q| <= sight_range * scale`` for integer points ``(N, 2)`` (int64 arithmetic);
    all True when ``sight_range`` is None."""
    if sight_range is None:
        return np.ones(len(P), dtype=bool)
    frac = Fraction(str(sight_range))
    d = np.asarray(P, dtype=np.int64) - np.asarray(Q, dtype=np.int64)
    dist2 = (d * d).sum(axis=-1)
    return dist2 * (frac.denominator**2) <= (scale * frac.numerator) ** 2


class ContinuousVisibility:
    """Vectorised line-of-sight test between arbitrary ``(y, x)`` points of one map, with an
    optional sight range (unit cells)."""

    def __init__(self, game_map: GameMap, rule: str = "thesis", sight_range=None):
        self.rule = check_rule(rule)
        self.sight_range = sight_range
        self.polygons = prepare_polygons(game_map, 1.0)

    def visible(self, p: np.ndarray, e: np.ndarray) -> np.ndarray:
        """True where the pursuer at ``p`` sees the evader at ``e`` (arrays ``(N, 2)``)."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        e = np.asarray(e, dtype=np.float64).reshape(-1, 2)
        if self.sight_range is None:
            return ~segments_blocked(p, e, self.polygons, self.rule, EPS)
        d = p - e
        near = (d * d).sum(axis=-1) <= float(self.sight_range) ** 2 + RANGE_EPS
        out = np.zeros(len(p), dtype=bool)
        out[near] = ~segments_blocked(p[near], e[near], self.polygons, self.rule, EPS)
        return out

    def path_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """True where the straight path ``a -> b`` does not enter any obstacle's open interior."""
        a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
        return ~segments_blocked(a, b, self.polygons, "interior", EPS)


@dataclass
class VisibilityTable:
    """Exact visibility between all pairs of free-subcell centres of a grid."""

    visible: np.ndarray  # (n, n) bool, symmetric, diagonal True
    seconds: float


def visibility_table(grid: Grid, rule: str = "thesis", sight_range=None) -> VisibilityTable:
    """Exact pairwise visibility of the grid's centres (integer arithmetic, scale ``2 r``), within
    ``sight_range`` unit cells when it is given (pairs out of range are not visible)."""
    check_rule(rule)
    t0 = time.perf_counter()
    polygons = prepare_polygons(grid.map, 2 * grid.res)
    pts = grid.scaled_centres.astype(exact_dtype(grid.map, 2 * grid.res))
    n = grid.n
    iu, ju = np.triu_indices(n, k=1)
    if sight_range is None:
        blocked = segments_blocked(pts[iu], pts[ju], polygons, rule, eps=0)
    else:
        near = in_range_scaled(pts[iu], pts[ju], sight_range, 2 * grid.res)
        blocked = ~near
        blocked[near] = segments_blocked(pts[iu[near]], pts[ju[near]], polygons, rule, eps=0)
    visible = np.ones((n, n), dtype=bool)
    visible[iu[blocked], ju[blocked]] = False
    visible[ju[blocked], iu[blocked]] = False
    return VisibilityTable(visible, time.perf_counter() - t0)
