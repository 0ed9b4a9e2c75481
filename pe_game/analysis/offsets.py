"""Exact exploitability off the cell centres: over shifted-lattice games from perturbed starts.

A start state perturbed off the cell centres (Gaussian noise, sd ``1 / (4 r)`` per coordinate,
as :func:`pe_game.states.perturbed_cell_states` draws them) fixes the evader's and the
pursuer's offsets from their subcell centres for the whole game, so the continuous game from it
is the exact discrete game on two shifted lattices (:mod:`pe_game.offset_game`). Each of ``N``
such starts defines one offset game; in it the policies are read at the shifted positions
(:func:`~pe_game.analysis.exploit.policy_table` with ``offset``) and measured exactly as on the
cell game (:func:`~pe_game.analysis.exploit.exploitability`): H-step NashConv, both mean gaps
and the horizon-free figures (:func:`~pe_game.analysis.exploit.horizon_free_figures`). The
aggregate gives mean / sd / min / max of each number over the games and the share of games in
which the pursuer holds at least :data:`HELD_ENOUGH` of the infinite-``E`` states.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pe_game.analysis.exploit import (
    DEFAULT_HORIZON,
    ExploitError,
    PolicyTable,
    check_horizon,
    exploitability,
    policy_table,
)
from pe_game.limits import MAX_GAMES
from pe_game.solver import INF, Solution
from pe_game.states import default_sd

#: A pursuer "holds" an offset game when it keeps at least this share of its infinite-E states.
HELD_ENOUGH = 0.99
#: Default number of offset games.
DEFAULT_GAMES = 32


class OffsetError(ExploitError):
    """Bad input to an offset-game exploitability computation."""


def check_games(n_games) -> int:
    """Validate a number of offset games (an integer >= 1)."""
    if isinstance(n_games, bool) or not isinstance(n_games, int | np.integer):
        raise OffsetError(f"offset games {n_games!r}: must be an integer >= 1")
    if n_games < 1:
        raise OffsetError(f"offset games {n_games}: must be at least 1")
    if n_games > MAX_GAMES:
        raise OffsetError(f"offset games {n_games}: more than the limit of {MAX_GAMES}")
    return int(n_games)


def perturbed_offsets(solution: Solution, n_games: int, seed: int | None = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(starts, offsets)``, both ``(N, 4)`` float64 in unit coordinates.

    ``starts``: visible cell states perturbed by Gaussian noise (sd ``1 / (4 r)``) that stay in
    the free space and in sight, drawn from ``seed``; ``offsets``: each start's evader and
    pursuer position minus the centre of the subcell holding it (``|d| <= 1 / (2 r)``).
    """
    from pe_game.game import Game
    from pe_game.states import perturbed_cell_states

    n_games = check_games(n_games)
    grid = solution.grid
    game = Game(grid.map, grid.res, solution.rule, solution.pursuer_stay, solution)
    starts = perturbed_cell_states(game, np.random.default_rng(seed), n_games, require_visible=True)
    offsets = np.empty_like(starts)
    for cols in (slice(0, 2), slice(2, 4)):
        cells = grid.points_to_cells(starts[:, cols])
        offsets[:, cols] = starts[:, cols] - grid.centres[cells]
    return starts, offsets


def check_offsets(solution: Solution, offsets) -> np.ndarray:
    """Validate explicit offsets: ``(N, 4)`` finite, each coordinate inside half a subcell."""
    d = np.asarray(offsets, dtype=np.float64)
    if d.ndim == 1:
        d = d.reshape(1, -1)
    if d.ndim != 2 or d.shape[1] != 4 or not len(d):
        raise OffsetError(
            f"offsets of shape {np.shape(offsets)}: need (N, 4) = evader (dy, dx), pursuer (dy, dx)"
        )
    half = 0.5 / solution.grid.res
    if not np.isfinite(d).all() or (np.abs(d) >= half).any():
        bad = d[~np.isfinite(d) | (np.abs(d) >= half)][0]
        raise OffsetError(
            f"offset {bad!r}: each coordinate must be finite and within +-{half:g} "
            f"(half a subcell at resolution {solution.grid.res})"
        )
    return d


@dataclass
class OffsetExploitability:
    """Exploitability of a policy pair in ``N`` offset games of one cell game.

    Attributes:
        solution: the cell game.
        horizon: ``H`` of the H-step NashConv (time steps).
        seed: the seed of the perturbed starts (and of the policies' ``reset``).
        starts: ``(N, 4)`` the perturbed start states (None when offsets were given).
        offsets: ``(N, 4)`` evader ``(dy, dx)``, pursuer ``(dy, dx)`` per game (unit coordinates).
        games: one flat dict per game: ``nash_conv`` (None unless both policies are given),
            ``evader_mean_gap``, ``pursuer_mean_gap`` (H-step, time steps per visible state),
            ``visible_states``, ``infinite_E_states`` and the keys of
            :func:`~pe_game.analysis.exploit.horizon_free_figures`.
        seconds: wall time: ``solve`` (offset games), ``read`` (policies), ``exploit``, ``total``.
    """

    solution: Solution
    horizon: int
    seed: int | None
    starts: np.ndarray | None
    offsets: np.ndarray
    games: list[dict]
    seconds: dict

    def values(self, key: str) -> np.ndarray:
        """``(N,)`` float64 per-game values of one key (NaN where a game has none)."""
        return np.array(
            [np.nan if g.get(key) is None else float(g[key]) for g in self.games], dtype=np.float64
        )

    def aggregate(self) -> dict[str, dict[str, float]]:
        """Per key: ``mean``, ``sd`` (population), ``min``, ``max`` over the games."""
        out = {}
        for key in self.games[0]:
            if key in ("offset", "start"):
                continue
            v = self.values(key)
            if np.isnan(v).all():
                continue
            out[key] = {
                "mean": float(np.nanmean(v)),
                "sd": float(np.nanstd(v)),
                "min": float(np.nanmin(v)),
                "max": float(np.nanmax(v)),
            }
        return out

    @property
    def held_enough_share(self) -> float | None:
        """Share of games where the pursuer holds >= :data:`HELD_ENOUGH` of infinite-E states."""
        v = self.values("pursuer_held_share")
        if np.isnan(v).all():
            return None
        return float((v >= HELD_ENOUGH).mean())

    def metrics(self, prefix: str = "offsets/") -> dict[str, float]:
        """Flat headline numbers: each key's mean over games, plus ``held_enough_share``."""
        out = {f"{prefix}{k}": a["mean"] for k, a in self.aggregate().items()}
        if self.held_enough_share is not None:
            out[f"{prefix}held_enough_share"] = self.held_enough_share
        return out

    def summary(self) -> dict:
        """JSON-able report: the game, the set-up, the aggregate and the per-game rows."""
        sol = self.solution
        return {
            "map": sol.grid.map.name,
            "map_digest": sol.grid.map.digest(),
            "res": sol.grid.res,
            "rule": sol.rule,
            "pursuer_stay": sol.pursuer_stay,
            "horizon": self.horizon,
            "seed": self.seed,
            "offset_games": len(self.games),
            "perturbation_sd": default_sd(sol.grid.res) if self.starts is not None else None,
            "held_enough": HELD_ENOUGH,
            "held_enough_share": self.held_enough_share,
            "aggregate": self.aggregate(),
            "games": self.games,
            "seconds": {k: round(v, 4) for k, v in self.seconds.items()},
        }


def offset_exploitability(
    solution: Solution,
    evader=None,
    pursuer=None,
    n_games: int = DEFAULT_GAMES,
    seed: int | None = 0,
    horizon: int = DEFAULT_HORIZON,
    offsets=None,
) -> OffsetExploitability:
    """Exact exploitability of ``evader`` and/or ``pursuer`` over ``n_games`` offset games.

    The policies are :class:`~pe_game.policies.Policy` objects (they are read at shifted
    positions, so cell tables do not qualify), as :func:`~pe_game.analysis.exploit.exploitability`
    takes them. The games come from ``n_games`` perturbed starts drawn from ``seed``
    (:func:`perturbed_offsets`), or from explicit ``offsets`` ``(N, 4)`` (then ``n_games`` is
    ignored). Same seed, same result.
    """
    from pe_game.offset_game import shared_offset_games

    horizon = check_horizon(horizon)
    if evader is None and pursuer is None:
        raise OffsetError("give an evader policy, a pursuer policy, or both")
    for agent, pol in (("evader", evader), ("pursuer", pursuer)):
        if isinstance(pol, PolicyTable):
            raise OffsetError(
                f"{agent} {pol.name!r}: a cell table cannot be read off the cell centres; "
                "give the policy itself"
            )
    if offsets is None:
        starts, d = perturbed_offsets(solution, n_games, seed)
    else:
        starts, d = None, check_offsets(solution, offsets)
    t0 = time.perf_counter()
    games_cache = shared_offset_games(solution)
    seconds = {"solve": 0.0, "read": 0.0, "exploit": 0.0}
    rows = []
    for k, off in enumerate(d):
        t = time.perf_counter()
        sol = games_cache.solution(off[:2], off[2:])
        seconds["solve"] += time.perf_counter() - t
        t = time.perf_counter()
        tables = {
            a: policy_table(p, sol, a, seed, offset=off)
            for a, p in (("evader", evader), ("pursuer", pursuer))
            if p is not None
        }
        seconds["read"] += time.perf_counter() - t
        t = time.perf_counter()
        res = exploitability(sol, tables.get("evader"), tables.get("pursuer"), horizon)
        seconds["exploit"] += time.perf_counter() - t
        row = {
            "offset": off.tolist(),
            "start": None if starts is None else starts[k].tolist(),
            "visible_states": sol.visible_states,
            "infinite_E_states": int((sol.visible & (sol.E == INF)).sum()),
            "nash_conv": res.nash_conv,
        }
        for x in (res.evader, res.pursuer):
            if x is not None:
                row[f"{x.agent}_mean_gap"] = float(x.gap[sol.visible].mean())
        row.update(res.figures())
        rows.append(row)
    seconds["total"] = time.perf_counter() - t0
    return OffsetExploitability(solution, horizon, seed, starts, d, rows, seconds)


__all__ = [
    "DEFAULT_GAMES",
    "HELD_ENOUGH",
    "OffsetError",
    "OffsetExploitability",
    "check_games",
    "check_offsets",
    "offset_exploitability",
    "perturbed_offsets",
]
