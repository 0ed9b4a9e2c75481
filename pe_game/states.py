"""Initial states of the tracking game: validation, and the draws of the evaluation scenarios and of RL.

A state is ``[e_y, e_x, p_y, p_x]`` in unit coordinates (float64); a batch is ``(N, 4)``. Every
draw takes a numpy ``Generator`` (or a seed) and is reproducible bit for bit from it. The draws:

* :func:`visible_cell_states` -- uniform over the **visible cell states**: pairs of free (sub)cell
  centres ``(e, p)`` with ``p`` seeing ``e`` (``e == p`` included), the thesis' evaluation states;
  with or without replacement.
* :func:`distance_cell_states` -- the same, restricted to evader-pursuer **Euclidean** distance
  ``<= d`` (unit coordinates, centre to centre): the thesis' RL evaluation states (``d = 1`` in
  env1, ``3`` in env3).
* :func:`perturb_states` -- Gaussian noise, mean 0, sd ``1 / (4 r)`` by default, on each coordinate
  of each point; a point that falls outside the free space is redrawn (scenario 4 of thesis 4.3).
  :func:`perturbed_cell_states` draws visible cell states and perturbs them.
* :func:`draw_states` -- the option dicts the environments accept (``{"init": ...}``, ``{"state":
  ...}``, ``{"states": ...}``), dispatched to the above.

``source`` arguments are a :class:`~pe_game.game.Game` or a :class:`~pe_game.solver.Solution`
(only its visibility table and grid are used). Impossible requests (no state within a distance,
more states without replacement than exist) raise :class:`ValueError` naming the request.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pe_game.game import Game
    from pe_game.grid import Grid
    from pe_game.solver import Solution

#: Initial-state draws by name (the ``init`` option of the environments).
INITS = ("visible-cells", "perturbed", "distance")
#: Tolerance on the distance bound (unit coordinates), so ``d = 1`` keeps neighbours exactly 1 apart.
DISTANCE_TOL = 1e-9
#: Redraws allowed per point (perturbation) before giving up.
MAX_REDRAWS = 1000


def _tables(source: Game | Solution) -> tuple[Grid, np.ndarray]:
    """``(grid, visible table)`` of a Game or a Solution."""
    if hasattr(source, "visible_table"):
        return source.grid, source.visible_table
    return source.grid, source.visible


def _describe(grid: Grid) -> str:
    return f"{grid.map.name} at res {grid.res}"


def cell_state_pool(source: Game | Solution, distance: float | None = None) -> np.ndarray:
    """``(M, 2)`` int64 ``(e, p)`` free-cell numbers of the visible cell states, row-major order.

    With ``distance``, only states whose centres are at most ``distance`` apart (Euclidean, unit
    coordinates). Raises ``ValueError`` when no state qualifies.
    """
    grid, visible = _tables(source)
    ok = visible
    if distance is not None:
        d = _check_distance(distance)
        diff = grid.centres[:, None, :] - grid.centres[None, :, :]
        ok = visible & ((diff * diff).sum(axis=-1) <= (d + DISTANCE_TOL) ** 2)
    pool = np.argwhere(ok).astype(np.int64)
    if len(pool) == 0:
        raise ValueError(
            f"distance {distance!r}: no visible cell state of {_describe(grid)} has the evader "
            f"within {distance} of the pursuer"
        )
    return pool


def _check_distance(distance) -> float:
    if isinstance(distance, bool) or not isinstance(distance, int | float | np.integer | np.floating):
        raise ValueError(f"distance {distance!r}: must be a number >= 0 (unit cells)")
    d = float(distance)
    if not math.isfinite(d) or d < 0:
        raise ValueError(f"distance {distance!r}: must be a finite number >= 0 (unit cells)")
    return d


def _check_count(count) -> int:
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
        raise ValueError(f"count {count!r}: must be an integer >= 0")
    return int(count)


def sample_pool(
    grid: Grid,
    pool: np.ndarray,
    rng: np.random.Generator | int | None,
    count: int,
    replace: bool = True,
    what: str = "visible cell states",
) -> np.ndarray:
    """``count`` states drawn uniformly from a pool of ``(e, p)`` cell pairs, as ``(count, 4)``.

    Without replacement every drawn state is distinct; asking for more than the pool holds
    raises ``ValueError``.
    """
    count = _check_count(count)
    rng = np.random.default_rng(rng)
    if replace:
        rows = rng.integers(0, len(pool), size=count)
    else:
        if count > len(pool):
            raise ValueError(
                f"count {count}: {_describe(grid)} has only {len(pool)} distinct {what}; "
                "draw with replacement or ask for fewer games"
            )
        rows = rng.choice(len(pool), size=count, replace=False)
    pairs = pool[rows]
    return np.concatenate([grid.centres[pairs[:, 0]], grid.centres[pairs[:, 1]]], axis=1)


def visible_cell_states(
    source: Game | Solution, rng: np.random.Generator | int | None, count: int, replace: bool = True
) -> np.ndarray:
    """``(count, 4)`` visible cell states, uniform, with or without replacement."""
    grid, _ = _tables(source)
    return sample_pool(grid, cell_state_pool(source), rng, count, replace)


def distance_cell_states(
    source: Game | Solution,
    rng: np.random.Generator | int | None,
    count: int,
    distance: float,
    replace: bool = True,
) -> np.ndarray:
    """``(count, 4)`` visible cell states with evader-pursuer distance ``<= distance``, uniform."""
    grid, _ = _tables(source)
    pool = cell_state_pool(source, distance)
    return sample_pool(grid, pool, rng, count, replace, f"visible cell states within distance {distance}")


def default_sd(res: int) -> float:
    """The thesis' perturbation sd ``1 / (4 r)`` (unit coordinates)."""
    return 1.0 / (4 * res)


def perturb_states(
    game: Game,
    rng: np.random.Generator | int | None,
    states: np.ndarray,
    sd: float | None = None,
    require_visible: bool = False,
) -> np.ndarray:
    """States plus Gaussian noise ``N(0, sd^2)`` per coordinate (default sd ``1 / (4 r)``).

    A point (evader or pursuer) that falls outside the free space gets fresh noise until it lies
    inside (at most :data:`MAX_REDRAWS` times, then ``ValueError``). With ``require_visible``
    the whole state is redrawn, the same way, until the pursuer sees the evader.
    """
    states = np.array(states, dtype=np.float64).reshape(-1, 4)
    rng = np.random.default_rng(rng)
    if sd is None:
        sd = default_sd(game.res)
    if isinstance(sd, bool) or not isinstance(sd, int | float | np.integer | np.floating):
        raise ValueError(f"sd {sd!r}: must be a finite number >= 0 (unit coordinates)")
    sd = float(sd)
    if not math.isfinite(sd) or sd < 0:
        raise ValueError(f"sd {sd!r}: must be a finite number >= 0 (unit coordinates)")
    out = states + rng.normal(0.0, sd, size=states.shape)
    for _ in range(MAX_REDRAWS):
        bad_e = ~game.in_free_space(out[:, 0:2])
        bad_p = ~game.in_free_space(out[:, 2:4])
        if require_visible:
            blind = ~bad_e & ~bad_p & ~game.visible(out[:, 2:4], out[:, 0:2])
            bad_e |= blind
            bad_p |= blind
        if not (bad_e.any() or bad_p.any()):
            return out
        for bad, cols in ((bad_e, slice(0, 2)), (bad_p, slice(2, 4))):
            idx = np.flatnonzero(bad)
            out[idx, cols] = states[idx, cols] + rng.normal(0.0, sd, size=(len(idx), 2))
    raise ValueError(
        f"sd {sd}: after {MAX_REDRAWS} redraws some perturbed states still leave the free space"
        + (" or lose sight" if require_visible else "")
        + f" on {_describe(game.grid)}; use a smaller sd"
    )


def perturbed_cell_states(
    game: Game,
    rng: np.random.Generator | int | None,
    count: int,
    sd: float | None = None,
    replace: bool = True,
    require_visible: bool = False,
) -> np.ndarray:
    """``(count, 4)`` visible cell states (uniform) perturbed by :func:`perturb_states`.

    The cell states are drawn first, then the noise, both from ``rng``.
    """
    rng = np.random.default_rng(rng)
    cells = visible_cell_states(game, rng, count, replace)
    return perturb_states(game, rng, cells, sd, require_visible)


def check_states(game: Game, states, name: str = "state", require_visible: bool = True) -> np.ndarray:
    """Validate explicit states (``(4,)`` or ``(N, 4)``); returns ``(N, 4)`` float64.

    Every point must be finite, inside the map and in the free space (not inside an obstacle);
    with ``require_visible`` the pursuer must see the evader (otherwise the game is over before
    it starts: escape length 0).
    """
    try:
        arr = np.array(states, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} {states!r}: must be numbers [e_y, e_x, p_y, p_x]") from None
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 4 or len(arr) == 0:
        raise ValueError(f"{name} {states!r}: must be [e_y, e_x, p_y, p_x] or a list of such rows")
    m = game.map
    for who, cols in (("evader", slice(0, 2)), ("pursuer", slice(2, 4))):
        pts = arr[:, cols]
        finite = np.isfinite(pts).all(axis=1)
        inside = finite & (pts >= 0).all(axis=1) & (pts[:, 0] <= m.height) & (pts[:, 1] <= m.width)
        free = inside & game.in_free_space(np.where(inside[:, None], pts, 0.0))
        for ok, why in (
            (finite, "is not finite"),
            (inside, f"lies outside the map [0, {m.height}] x [0, {m.width}]"),
            (free, f"lies inside an obstacle of {m.name}"),
        ):
            if not ok.all():
                k = int(np.flatnonzero(~ok)[0])
                raise ValueError(f"{name} {arr[k].tolist()}: {who} position {pts[k].tolist()} {why}")
    if require_visible:
        seen = game.visible(arr[:, 2:4], arr[:, 0:2])
        if not seen.all():
            k = int(np.flatnonzero(~seen)[0])
            raise ValueError(
                f"{name} {arr[k].tolist()}: the pursuer does not see the evader "
                "(escape length 0: the game is over before it starts)"
            )
    return arr


def draw_states(
    game: Game,
    rng: np.random.Generator | int | None,
    count: int,
    options: dict | None = None,
    pools: dict | None = None,
) -> np.ndarray:
    """``(count, 4)`` initial states as an environment's reset options describe them.

    Options (at most one of ``state``, ``states``, ``init``):

    * ``{"state": [e_y, e_x, p_y, p_x]}`` -- this state (validated by :func:`check_states`);
    * ``{"states": [[...], ...]}`` -- uniformly (with replacement) from these states;
    * ``{"init": "visible-cells"}`` (the default) -- :func:`visible_cell_states`;
    * ``{"init": "perturbed", "sd": s}`` -- :func:`perturbed_cell_states` (sd default
      ``1 / (4 r)``), redrawn until the pursuer sees the evader;
    * ``{"init": "distance", "distance": d}`` -- :func:`distance_cell_states`.

    ``pools`` is an optional dict the caller keeps between calls to cache the state pools.
    Keys other than these are the caller's business (they are ignored here).
    """
    options = options or {}
    rng = np.random.default_rng(rng)
    chosen = [k for k in ("state", "states", "init") if options.get(k) is not None]
    if len(chosen) > 1:
        raise ValueError(f"reset options {chosen}: give only one of 'state', 'states' and 'init'")
    if "state" in chosen:
        state = check_states(game, options["state"], "state")
        if len(state) != 1:
            raise ValueError(f"state {options['state']!r}: one state [e_y, e_x, p_y, p_x]; use 'states' for several")
        return np.repeat(state, _check_count(count), axis=0)
    if "states" in chosen:
        pool = check_states(game, options["states"], "states")
        return pool[rng.integers(0, len(pool), size=_check_count(count))]
    init = options.get("init", "visible-cells")
    if init not in INITS:
        raise ValueError(f"init {init!r}: must be one of {', '.join(INITS)}")
    pools = {} if pools is None else pools
    if init == "distance":
        if "distance" not in options:
            raise ValueError("init 'distance': needs the option 'distance' (unit cells)")
        d = _check_distance(options["distance"])
        key = ("distance", d)
    else:
        d, key = None, ("visible", None)
    if key not in pools:
        pools[key] = cell_state_pool(game, d)
    what = "visible cell states" if d is None else f"visible cell states within distance {d}"
    states = sample_pool(game.grid, pools[key], rng, count, True, what)
    if init == "perturbed":
        states = perturb_states(game, rng, states, options.get("sd"), require_visible=True)
    return states
