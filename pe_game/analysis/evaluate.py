"""Play a scenario's games in one batch and score them against the exact game value.

Per game the runner records the initial state, the cells it was drawn from, the ground truth
``E[e0, p0]`` of those cells (the DMP-vs-DMP escape length, Theorem 1), the escape length the
scenario's policies achieved within the horizon, and optionally the trajectory.

Confusion matrix (thesis Table 4.6), escape meaning "within the horizon" for the policies:

* ``X``: the DMPs escape (``E`` finite) and the evaluated policies escape;
* ``Y``: the DMPs escape but the evaluated policies do not;
* ``Z``: the evaluated policies escape but the DMPs do not (``E`` infinite);
* ``W``: neither escapes.

With ``[output] exact_truth = true`` the runner also records the exact escape length of the
continuous game from each start (:func:`pe_game.offset_game.exact_escape_lengths`; beyond the
thesis) and :meth:`ScenarioResult.confusion_exact` scores the games against it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pe_game.analysis.scenario import Scenario, ScenarioError, read_states_file, thesis_sample_size
from pe_game.game import Game, play
from pe_game.policies import make_policy
from pe_game.solver import INF
from pe_game.states import cell_state_pool, check_states, default_sd, perturb_states, sample_pool


@dataclass
class ScenarioResult:
    """Everything measured in one scenario run (arrays over games)."""

    scenario: Scenario
    evader_name: str
    pursuer_name: str
    initial: np.ndarray  # (N, 4) float64 initial states
    origin: np.ndarray  # (N, 2) int64 (evader cell, pursuer cell) the state was drawn from
    truth: np.ndarray  # (N,) int64 E[e0, p0] of the origin cells, -1 = infinite
    escape: np.ndarray  # (N,) int64 escape length within the horizon, -1 = none
    illegal: np.ndarray  # (N, 2) illegal moves (evader, pursuer)
    trajectory: np.ndarray | None  # (T + 1, N, 4) or None
    seconds: float
    exact_truth: np.ndarray | None = None  # (N,) int64 exact value from the actual start, -1 = infinite

    @property
    def games(self) -> int:
        return len(self.escape)

    def confusion(self) -> dict[str, int]:
        """Thesis Table 4.6 against ``E`` of the origin cells."""
        return confusion_matrix(self.truth, self.escape)

    def confusion_exact(self) -> dict[str, int] | None:
        """Table 4.6 against the exact value of each actual start (``None`` unless recorded)."""
        return None if self.exact_truth is None else confusion_matrix(self.exact_truth, self.escape)

    def differences(self) -> np.ndarray:
        """Escape length minus ``E`` for the games where both escape (the X games)."""
        both = (self.truth >= 0) & (self.escape >= 0)
        return self.escape[both] - self.truth[both]

    def capped_escape(self) -> np.ndarray:
        """Escape lengths with "no escape" counted as the horizon (for means and plots)."""
        return np.where(self.escape >= 0, self.escape, self.scenario.horizon)

    def capped_truth(self) -> np.ndarray:
        return np.where(self.truth >= 0, self.truth, self.scenario.horizon)


def confusion_matrix(truth: np.ndarray, escape: np.ndarray) -> dict[str, int]:
    """``X, Y, Z, W`` of thesis Table 4.6; ``truth`` and ``escape`` use ``-1`` for "no escape"."""
    dmp_escapes = np.asarray(truth) >= 0
    ours = np.asarray(escape) >= 0
    return {
        "X": int((dmp_escapes & ours).sum()),
        "Y": int((dmp_escapes & ~ours).sum()),
        "Z": int((~dmp_escapes & ours).sum()),
        "W": int((~dmp_escapes & ~ours).sum()),
    }


def resolve_games(scn: Scenario, game: Game) -> int:
    """The number of games: the scenario's integer, or eq. 4.1 over the visible states."""
    if scn.games == "thesis":
        return thesis_sample_size(game.solution.visible_states)
    return int(scn.games)


def initial_states(scn: Scenario, game: Game) -> tuple[np.ndarray, np.ndarray]:
    """``(states (N, 4), origin cells (N, 2))`` as the scenario's ``[initial]`` table asks."""
    init = scn.initial
    mode = init["mode"]
    rng = np.random.default_rng(scn.seed)
    replace = bool(init.get("replace", False))
    try:
        if mode in ("list", "file"):
            raw = init["states"] if mode == "list" else read_states_file(scn.base_dir / init["file"])
            states = check_states(game, raw, "initial state", require_visible=False)
            if scn.games != "thesis" and int(scn.games) != len(states):
                raise ScenarioError(
                    f"{scn.source}: key 'games' = {scn.games!r}: the {mode} holds {len(states)} states; "
                    "set games to that number (or leave it out)"
                )
        else:
            count = resolve_games(scn, game)
            pool = cell_state_pool(game, init["distance"] if mode == "distance" else None)
            if mode == "distance":  # "within distance d" means two distinct cells
                pool = pool[pool[:, 0] != pool[:, 1]]
                if len(pool) == 0:
                    raise ValueError(f"no two distinct cells of {game.map.name} at res {game.res} lie within "
                                     f"distance {init['distance']} of each other")
            what = "visible cell states" + (f" within distance {init['distance']}" if mode == "distance" else "")
            states = sample_pool(game.grid, pool, rng, count, replace, what)
        origin_states = states
        if mode == "perturbed":
            sd = init.get("sd", default_sd(scn.res))
            states = perturb_states(game, rng, states, sd)
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(f"{scn.source}: [initial] {init}: {exc}") from None
    origin = np.stack([game.grid.points_to_cells(origin_states[:, 0:2]),
                       game.grid.points_to_cells(origin_states[:, 2:4])], axis=1)
    return states, origin


def prepare(scn: Scenario) -> tuple[Game, object, object, np.ndarray, np.ndarray]:
    """Build the game, both policies and the initial states; every error surfaces here,
    before any game is played."""
    game = Game(scn.game_map, scn.res, rules=scn.rules)
    evader = make_policy(scn.evader, scn.context("evader", game))
    pursuer = make_policy(scn.pursuer, scn.context("pursuer", game))
    states, origin = initial_states(scn, game)
    return game, evader, pursuer, states, origin


def run_scenario(scn: Scenario, progress: bool = False, record: bool | None = None) -> ScenarioResult:
    """Play every game of a scenario in one batch."""
    game, evader, pursuer, states, origin = prepare(scn)
    record = bool(scn.output.get("trajectories", False)) if record is None else record
    t0 = time.perf_counter()
    result = play(game, evader, pursuer, states[:, 0:2], states[:, 2:4], scn.horizon, record=record,
                  seed=scn.seed, progress=progress)
    seconds = time.perf_counter() - t0
    E = game.solution.E[origin[:, 0], origin[:, 1]]
    truth = np.where(E == INF, -1, E).astype(np.int64)
    exact = None
    if scn.output.get("exact_truth", False):
        from pe_game.offset_game import exact_escape_lengths

        exact = exact_escape_lengths(game.solution, states[:, 0:2], states[:, 2:4])
    return ScenarioResult(scn, evader.name, pursuer.name, states, origin, truth, result.escape,
                          result.illegal, result.trajectory, seconds, exact)
