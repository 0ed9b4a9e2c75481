"""Continuous actions ``(r, phi)``: the polar action box and straight-line motion that stops at walls.

An action is a pair ``(r, phi)``: a length ``r`` in unit cells, ``0 <= r <= r_max``, and a heading
``phi`` in radians, ``0 <= phi <= 2 pi`` (``2 pi``, rounded up to float32, is the same heading as ``0``), measured as the
discrete moves are numbered: ``phi = 0`` is right (``+x``), ``pi / 2`` up (``-y``), ``pi`` left,
``3 pi / 2`` down. The displacement in ``(y, x)`` is ``r * (-sin phi, cos phi)``; so ``(1 / res,
k pi / 2)`` is discrete move ``k`` of the evader.

**Motion rule.** The mover goes along the segment from ``p`` to ``p + d`` and stops at
``p + s d``, ``s`` the largest fraction in ``[0, 1]`` for which the segment ``p -> p + s d`` stays
inside the map (closed) and does not enter any obstacle's open interior
(:meth:`~pe_game.visibility.ContinuousVisibility.path_clear`). ``s = 1`` when the whole segment is
clear (one test); otherwise ``s`` is found by bisection on ``[0, 1]``, :data:`BISECTION_STEPS`
halvings (bracket width ``2^-40`` of the segment), and the lower, clear end of the final bracket is
taken. There is no further margin: the stop point lies on the clear side of the boundary as the
float test sees it (orientation tolerance :data:`~pe_game.visibility.EPS`), within ``1e-8`` unit
cells of the true boundary (measured ``2e-10``); the clear set along a segment from a free point is
an interval, so bisection finds its end. A mover already on a boundary may slide along it (edges are not interior).

**Box handling.** :func:`check_polar` refuses actions outside the box (NaN, ``r < 0``,
``r > r_max``, ``phi`` outside ``[0, 2 pi]``) with a one-line :class:`ContinuousActionError`;
nothing is clipped. Learners that sample unbounded displacements map them into the box with
:func:`displacement_to_polar` (length capped at ``r_max``) before they act.
"""

from __future__ import annotations

import math

import numpy as np

from pe_game.visibility import ContinuousVisibility

#: Halvings of the bisection for the stop fraction (bracket ``2^-40`` of the segment).
BISECTION_STEPS = 40
TWO_PI = 2.0 * math.pi
#: Largest accepted heading: ``2 pi`` rounded up to float32 (the top of the float32 action Box).
PHI_HIGH = float(np.float32(TWO_PI))


class ContinuousActionError(ValueError):
    """A continuous action outside its box ``[0, r_max] x [0, 2 pi]`` (or not two finite numbers)."""


def default_r_max(res: int) -> float:
    """The default largest step length: the discrete step ``1 / res`` unit cells."""
    return 1.0 / res


def check_polar(value, r_max: float, who: str = "action") -> tuple[float, float]:
    """``(r, phi)`` as floats; :class:`ContinuousActionError` (one line) outside the box."""
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ContinuousActionError(f"{who} {value!r}: must be two numbers (r, phi)") from None
    if arr.shape != (2,) or not np.isfinite(arr).all():
        raise ContinuousActionError(f"{who} {value!r}: must be two finite numbers (r, phi)")
    r, phi = float(arr[0]), float(arr[1])
    if not 0.0 <= r <= r_max:
        raise ContinuousActionError(f"{who} r = {r!r}: out of the box, must be in [0, {r_max!r}]")
    if not 0.0 <= phi <= PHI_HIGH:
        raise ContinuousActionError(f"{who} phi = {phi!r}: out of the box, must be in [0, 2 pi]")
    return r, phi


def polar_to_displacement(r: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """``(N, 2)`` displacements ``(dy, dx) = r (-sin phi, cos phi)``."""
    r = np.asarray(r, dtype=np.float64).reshape(-1)
    phi = np.asarray(phi, dtype=np.float64).reshape(-1)
    return np.stack([-r * np.sin(phi), r * np.cos(phi)], axis=1)


def displacement_to_polar(d: np.ndarray, r_max: float) -> np.ndarray:
    """``(N, 2)`` ``(r, phi)`` of displacements ``(dy, dx)``, ``r`` capped at ``r_max``, ``phi`` in ``[0, 2 pi)``."""
    d = np.asarray(d, dtype=np.float64).reshape(-1, 2)
    r = np.minimum(np.hypot(d[:, 0], d[:, 1]), r_max)
    phi = np.mod(np.arctan2(-d[:, 0], d[:, 1]), TWO_PI)
    phi = np.where(phi >= TWO_PI, 0.0, phi)  # mod may round up to 2 pi
    return np.stack([r, phi], axis=1)


def _clear(vis: ContinuousVisibility, bounds: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """True where the segment ``a -> b`` stays in the closed map and out of every open interior."""
    inside = (b >= 0).all(axis=1) & (b <= bounds).all(axis=1)
    out = np.zeros(len(a), dtype=bool)
    if inside.any():
        out[inside] = vis.path_clear(a[inside], b[inside])
    return out


def stop_fraction(vis: ContinuousVisibility, bounds: np.ndarray, p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``(N,)`` the fraction ``s`` of the motion rule (module docstring) for moves ``p -> p + d``.

    ``p`` must be free points; ``bounds`` is ``[height, width]`` of the map.
    """
    p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(d, dtype=np.float64).reshape(-1, 2)
    s = np.ones(len(p))
    blocked = np.flatnonzero(~_clear(vis, bounds, p, p + d))
    if blocked.size == 0:
        return s
    lo = np.zeros(blocked.size)
    hi = np.ones(blocked.size)
    pb, db = p[blocked], d[blocked]
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        ok = _clear(vis, bounds, pb, pb + mid[:, None] * db)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    s[blocked] = lo
    return s


def move_polar(
    vis: ContinuousVisibility, bounds: np.ndarray, p: np.ndarray, r: np.ndarray, phi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """New positions ``(N, 2)`` after actions ``(r, phi)`` from free points ``p``, and ``(N,)``
    bool flags for the moves that stopped short at a wall or the map border."""
    p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    d = polar_to_displacement(r, phi)
    s = stop_fraction(vis, bounds, p, d)
    return p + s[:, None] * d, s < 1.0


__all__ = [
    "BISECTION_STEPS",
    "ContinuousActionError",
    "check_polar",
    "default_r_max",
    "displacement_to_polar",
    "move_polar",
    "polar_to_displacement",
    "stop_fraction",
]
