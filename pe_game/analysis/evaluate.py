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

Game variants (``[rules]``), DMP vs DMP on cell states (:func:`pe_game.analysis.scenario.check_variant`
refuses other policy kinds):

* ``slip = q``: the slip DMPs (:mod:`pe_game.slip`, greedy on the capped values with the steps
  left) play seeded games (:func:`pe_game.slip.simulate`, generator ``default_rng(seed)``). The
  confusion matrix is against the deterministic game's ``E``; the claim is in expectation:
  :attr:`ScenarioResult.variant` holds the mean of ``min(T, H)`` beside the mean slip value
  ``V_H`` of the starts, with its tolerance (:data:`SLIP_TOLERANCE_SE` standard errors of the
  mean difference), and the starts where sight is kept whatever happens (never-escape
  probability 1), from which no game may escape.
* ``pursuers = 2``: the evader DMP against the joint pursuer DMP (:func:`pe_game.two_pursuers.play_two`)
  from seen cell triples ``(e, p0, p1)`` (``initial`` holds ``[e_y, e_x, p0_y, p0_x, p1_y, p1_x]``,
  ``origin`` the three cells); the truth is ``E2`` of the start triple, which the DMPs realise
  exactly (Theorem 1: ``Y = Z = 0``, escape length ``= E2``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pe_game.analysis.scenario import (
    Scenario,
    ScenarioError,
    check_variant,
    read_states_file,
    thesis_sample_size,
)
from pe_game.game import Game, play
from pe_game.policies import make_policy
from pe_game.solver import INF
from pe_game.states import cell_state_pool, check_states, default_sd, perturb_states, sample_pool

#: Tolerance of a slip scenario's mean escape time against the slip value, in standard errors of
#: the mean difference (a correct run is outside it with probability about 6e-5).
SLIP_TOLERANCE_SE = 4.0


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
    variant: dict | None = None  # a game variant's figures (slip, two pursuers), with a "text" line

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
    """Play every game of a scenario in one batch (a game variant: see the module docstring)."""
    if scn.rules.pursuers != 1 or scn.rules.slip > 0:
        key = "pursuers" if scn.rules.pursuers != 1 else "slip"
        if record:
            raise ScenarioError(f"{scn.source}: key 'rules.{key}' = {getattr(scn.rules, key)}: trajectories are not "
                                "recorded for this game variant (it cannot be replayed or watched)")
        return run_two_pursuers(scn) if key == "pursuers" else run_slip(scn)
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


# -- game variants ----------------------------------------------------------------------------


def run_slip(scn: Scenario) -> ScenarioResult:
    """A slip scenario: slip DMP vs slip DMP from cell states, seeded; the mean of ``min(T, H)``
    against the mean slip value ``V_H`` of the starts (see the module docstring)."""
    from pe_game.slip import simulate, solve_slip

    check_variant(scn)
    game = Game(scn.game_map, scn.res, rules=scn.rules)
    states, origin = initial_states(scn, game)
    e0, p0 = game.snap(states[:, 0:2]), game.snap(states[:, 2:4])
    if (e0 < 0).any() or (p0 < 0).any():
        raise ScenarioError(f"{scn.source}: key 'rules.slip' = {scn.rules.slip}: a slip scenario starts at subcell "
                            f"centres (initial.mode {scn.initial['mode']!r} gave other points)")
    t0 = time.perf_counter()
    sol = solve_slip(game.solution, scn.rules.slip, scn.horizon)
    escaped = np.zeros(len(e0), dtype=bool)
    capped = simulate(sol, e0, p0, np.random.default_rng(scn.seed), escaped=escaped)
    seconds = time.perf_counter() - t0
    escape = np.where(escaped, capped, -1).astype(np.int64)
    E = game.solution.E[origin[:, 0], origin[:, 1]]
    truth = np.where(E == INF, -1, E).astype(np.int64)
    value = sol.value[e0, p0]
    held = sol.hold.prob[e0, p0] >= 1.0
    diff = capped - value
    se = float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else 0.0
    tol = SLIP_TOLERANCE_SE * se
    mean, mean_value = float(capped.mean()), float(value.mean())
    within = bool(abs(mean - mean_value) <= tol + 1e-9)
    variant = {
        "slip": scn.rules.slip, "horizon": scn.horizon,
        "mean_escape": round(mean, 6), "mean_value": round(mean_value, 6),
        "difference": round(mean - mean_value, 6), "standard_error": round(se, 6),
        "tolerance": round(tol, 6), "tolerance_se": SLIP_TOLERANCE_SE, "within_tolerance": within,
        "never_escape_starts": int(held.sum()), "never_escape_escaped": int((held & escaped).sum()),
        "text": (f"slip q = {scn.rules.slip}: mean min(T, H) {mean:.3f} against the slip value V_H {mean_value:.3f} "
                 f"(difference {mean - mean_value:+.3f}, tolerance {SLIP_TOLERANCE_SE:g} standard errors = "
                 f"{tol:.3f}: {'within' if within else 'OUTSIDE'}); {int(held.sum())} starts keep sight whatever "
                 f"happens, {int((held & escaped).sum())} of them escaped; the confusion matrix is against the "
                 "deterministic game's E"),
    }
    return ScenarioResult(scn, "slip DMP", "slip DMP", states, origin, truth, escape,
                          np.zeros((len(e0), 2), dtype=np.int64), None, seconds, None, variant)


def two_pursuer_starts(scn: Scenario, sol) -> np.ndarray:
    """``(N, 3)`` int64 cell triples ``(e, p0, p1)`` drawn uniformly (seeded) from the seen ones."""
    seen = np.flatnonzero(sol.E.ravel() > 0)
    count = int(scn.games) if scn.games != "thesis" else thesis_sample_size(len(seen))
    replace = bool(scn.initial.get("replace", False))
    if not replace and count > len(seen):
        raise ScenarioError(f"{scn.source}: key 'games' = {scn.games!r}: only {len(seen)} distinct seen cell "
                            "triples; set initial.replace = true or ask for fewer games")
    rng = np.random.default_rng(scn.seed)
    rows = rng.integers(0, len(seen), size=count) if replace else rng.choice(len(seen), size=count, replace=False)
    return np.stack(np.unravel_index(seen[rows], sol.E.shape), axis=1).astype(np.int64)


def run_two_pursuers(scn: Scenario) -> ScenarioResult:
    """A two-pursuer scenario: the evader DMP against the joint pursuer DMP on seen cell triples;
    the truth is ``E2`` of the start triple (see the module docstring)."""
    from pe_game.two_pursuers import play_two, solve_two

    check_variant(scn)
    game = Game(scn.game_map, scn.res, rules=scn.rules)
    sol = solve_two(game.grid, single=game.solution)
    start = two_pursuer_starts(scn, sol)
    e, p0, p1 = start.T
    t0 = time.perf_counter()
    escape = play_two(sol, e, p0, p1, scn.horizon).astype(np.int64)
    seconds = time.perf_counter() - t0
    E2 = sol.E[e, p0, p1]
    truth = np.where(E2 == INF, -1, E2).astype(np.int64)
    centres = game.grid.centres
    initial = np.concatenate([centres[e], centres[p0], centres[p1]], axis=1)
    finite = (truth >= 0) & (truth <= scn.horizon)
    exact = int((escape[finite] == truth[finite]).sum())
    variant = {
        "pursuers": 2, "phase_order": "evader, then both pursuers at once",
        "truth": "E2 of the start triple", "exact_games": exact, "finite_games": int(finite.sum()),
        "text": (f"two pursuers (both move after the evader, at once): truth E2 of the start triple; the DMPs "
                 f"escape after exactly E2 in {exact} of the {int(finite.sum())} games with E2 <= the horizon"),
    }
    return ScenarioResult(scn, "DMP", "joint DMP (2 pursuers)", initial, start, truth, escape,
                          np.zeros((len(e), 2), dtype=np.int64), None, seconds, None, variant)
