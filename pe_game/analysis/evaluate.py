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

Game variants (``[rules]``) on cell states (:func:`pe_game.analysis.scenario.check_variant`
says what each plays):

* ``slip = q``, DMP vs DMP: the slip DMPs (:mod:`pe_game.slip`, greedy on the capped values with
  the steps left) play seeded games (:func:`pe_game.slip.simulate`, generator
  ``default_rng(seed)``). The confusion matrix is against the deterministic game's ``E``; the
  claim is in expectation: :attr:`ScenarioResult.variant` holds the mean of ``min(T, H)`` beside
  the mean slip value ``V_H`` of the starts, with its tolerance (:data:`SLIP_TOLERANCE_SE`
  standard errors of the mean difference), and the starts where sight is kept whatever happens
  (never-escape probability 1), from which no game may escape.
* ``slip = q``, any other pair (:func:`run_slip_policies`): each policy chooses, the game's
  seeded slip replaces the move (:func:`play_slip`: :meth:`pe_game.game.Game.slip_actions` with
  the generator :func:`slip_rng`, a stream of its own, so a seeded random policy and the slips
  never share draws); a ``dmp`` side plays the slip DMP
  (:class:`~pe_game.policies.slip_dmp.SlipDMPPolicy`, told the steps left). The report is the
  deterministic scenario's (confusion matrix against ``E``, mean escape) with no claim of exact
  truth; :attr:`ScenarioResult.variant` sets the mean of ``min(T, H)`` beside the mean slip value
  ``V_H`` of the starts (the minimax value, which only a pair of optimal players is held to). At
  ``q = 0`` it is the deterministic scenario game for game (no draw is made).
* ``pursuers = 2``: the evader DMP against the joint pursuer DMP (:func:`pe_game.two_pursuers.play_two`)
  from seen cell triples ``(e, p0, p1)`` (``initial`` holds ``[e_y, e_x, p0_y, p0_x, p1_y, p1_x]``,
  ``origin`` the three cells); the truth is ``E2`` of the start triple, which the DMPs realise
  exactly (Theorem 1: ``Y = Z = 0``, escape length ``= E2``).

Continuous actions (scenario key ``actions = "continuous"``, :func:`run_continuous`): the
evader moves discretely (any discrete kind), the pursuer plays ``(r, phi)`` actions, moved by the
motion rule of :mod:`pe_game.continuous` (an action outside the box ``[0, r_max] x [0, 2 pi]``
is refused in one line, not clipped). The truth column is ``E`` of the start cells, a reference
only; :attr:`ScenarioResult.variant` holds the mean *time in view* (the chapter-5 score of the
RL pursuers: an escape at time step ``t`` scores ``t - 1``, a game kept in sight to the horizon
scores the horizon), and ``illegal`` counts the pursuer's moves that stopped short at a wall.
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
from pe_game.continuous import PHI_HIGH, move_polar
from pe_game.game import BatchResult, Game, evader_observation, play, pursuer_observation
from pe_game.policies import PolicyError, make_policy
from pe_game.policies.continuous import is_continuous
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
    check_action_kinds(scn, evader, pursuer)
    states, origin = initial_states(scn, game)
    return game, evader, pursuer, states, origin


def check_action_kinds(scn: Scenario, evader, pursuer) -> None:
    """Built policies against the scenario's actions (a ``python`` kind says only once built): a
    continuous pursuer in a continuous-action scenario, discrete players everywhere else."""
    continuous = scn.actions == "continuous"
    for agent, policy in (("evader", evader), ("pursuer", pursuer)):
        want = continuous and agent == "pursuer"
        if is_continuous(policy) != want:
            kind = getattr(scn, agent)["kind"]
            raise ScenarioError(f"{scn.source}: key '{agent}.kind' = {kind!r}: built {policy.name}, which plays "
                                f"{'continuous' if is_continuous(policy) else 'discrete'} actions; this scenario's "
                                f"{agent} plays {'continuous' if want else 'discrete'} ones")


def run_scenario(scn: Scenario, progress: bool = False, record: bool | None = None) -> ScenarioResult:
    """Play every game of a scenario in one batch (a game variant: see the module docstring)."""
    if scn.actions == "continuous":
        return run_continuous(scn, progress, record)
    if scn.rules.pursuers != 1 or scn.rules.slip > 0:
        key = "pursuers" if scn.rules.pursuers != 1 else "slip"
        if record:
            raise ScenarioError(f"{scn.source}: key 'rules.{key}' = {getattr(scn.rules, key)}: trajectories are not "
                                "recorded for this game variant (it cannot be replayed or watched)")
        if key == "pursuers":
            return run_two_pursuers(scn)
        both_dmp = scn.evader["kind"] == scn.pursuer["kind"] == "dmp"
        return run_slip(scn) if both_dmp else run_slip_policies(scn)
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
    states, origin, e0, p0 = _slip_starts(scn, game)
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


# -- slip with any policies --------------------------------------------------------------------

#: Spawn key of the slip draws' stream (:func:`slip_rng`) beside the policies' seeds.
SLIP_STREAM = 1


def slip_rng(seed: int) -> np.random.Generator:
    """The generator of a slip scenario's slips: ``default_rng([seed, SLIP_STREAM])``, a stream of
    its own (a random policy seeded ``seed`` draws from ``default_rng(seed)``)."""
    return np.random.default_rng([int(seed), SLIP_STREAM])


def play_slip(game: Game, evader, pursuer, e0: np.ndarray, p0: np.ndarray, horizon: int,
              rng: np.random.Generator, seed: int | None = None) -> BatchResult:
    """:func:`pe_game.game.play` with the game's action slip: each phase the policy chooses, then
    :meth:`~pe_game.game.Game.slip_actions` (drawing from ``rng`` for every game of the batch)
    replaces the move. Before each time step ``t`` a policy with ``set_steps_left`` is told
    ``horizon - t + 1``. Policies are reset as :func:`~pe_game.game.play` resets them
    (``seed``, ``seed + 1``); illegal counts the actions carried out that were illegal (a chosen
    illegal move that did not slip). At slip 0 nothing is drawn and the games are ``play``'s."""
    e = np.array(e0, dtype=np.float64).reshape(-1, 2)
    p = np.array(p0, dtype=np.float64).reshape(-1, 2)
    n = len(e)
    ce, cp = game.snap(e), game.snap(p)
    evader.reset(n, seed)
    pursuer.reset(n, None if seed is None else seed + 1)
    escape = np.where(game.visible(p, e, cp, ce), -1, 0).astype(np.int64)
    alive = escape < 0
    illegal = np.zeros((n, 2), dtype=np.int64)
    for t in range(1, horizon + 1):
        if not alive.any():
            break
        for policy in (evader, pursuer):
            if hasattr(policy, "set_steps_left"):
                policy.set_steps_left(horizon - t + 1)
        mask = game.masks(e, "evader", ce).astype(np.int8)
        a = np.asarray(evader.act(evader_observation(e, p), mask), dtype=np.int64)
        a = game.slip_actions(e, ce, a, "evader", rng)
        e_new, ce_new, bad_e = game.advance(e, ce, a, "evader")
        e, ce = np.where(alive[:, None], e_new, e), np.where(alive, ce_new, ce)
        mask = game.masks(p, "pursuer", cp).astype(np.int8)
        b = np.asarray(pursuer.act(pursuer_observation(e, p), mask), dtype=np.int64)
        b = game.slip_actions(p, cp, b, "pursuer", rng)
        p_new, cp_new, bad_p = game.advance(p, cp, b, "pursuer")
        p, cp = np.where(alive[:, None], p_new, p), np.where(alive, cp_new, cp)
        illegal[:, 0] += bad_e & alive
        illegal[:, 1] += bad_p & alive
        lost = alive & ~game.visible(p, e, cp, ce)
        escape[lost] = t
        alive &= ~lost
    return BatchResult(escape, None, illegal)


def _slip_starts(scn: Scenario, game: Game) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(states, origin, e0, p0)`` of a slip scenario: its starts, which must be subcell centres."""
    states, origin = initial_states(scn, game)
    e0, p0 = game.snap(states[:, 0:2]), game.snap(states[:, 2:4])
    if (e0 < 0).any() or (p0 < 0).any():
        raise ScenarioError(f"{scn.source}: key 'rules.slip' = {scn.rules.slip}: a slip scenario starts at subcell "
                            f"centres (initial.mode {scn.initial['mode']!r} gave other points)")
    return states, origin, e0, p0


def run_slip_policies(scn: Scenario, rng: np.random.Generator | None = None) -> ScenarioResult:
    """A slip scenario with any discrete policies (module docstring): ``dmp`` sides as the slip
    DMPs, the slips drawn from ``rng`` (default :func:`slip_rng` of the scenario's seed)."""
    from pe_game.policies.slip_dmp import SlipDMPPolicy
    from pe_game.slip import solve_slip

    check_variant(scn)
    game = Game(scn.game_map, scn.res, rules=scn.rules)
    states, origin, e0, p0 = _slip_starts(scn, game)
    sol = solve_slip(game.solution, scn.rules.slip, scn.horizon)
    players = {}
    for agent in ("evader", "pursuer"):
        spec = getattr(scn, agent)
        players[agent] = (SlipDMPPolicy(sol, agent, game.grid) if spec["kind"] == "dmp"
                          else make_policy(spec, scn.context(agent, game)))
    check_action_kinds(scn, players["evader"], players["pursuer"])
    t0 = time.perf_counter()
    result = play_slip(game, players["evader"], players["pursuer"], states[:, 0:2], states[:, 2:4], scn.horizon,
                       slip_rng(scn.seed) if rng is None else rng, seed=scn.seed)
    seconds = time.perf_counter() - t0
    E = game.solution.E[origin[:, 0], origin[:, 1]]
    truth = np.where(E == INF, -1, E).astype(np.int64)
    capped = np.where(result.escape >= 0, result.escape, scn.horizon)
    mean, mean_value = float(capped.mean()), float(sol.value[e0, p0].mean())
    names = f"{players['evader'].name} vs {players['pursuer'].name}"
    variant = {
        "slip": scn.rules.slip, "horizon": scn.horizon, "players": names,
        "mean_escape": round(mean, 6), "mean_value": round(mean_value, 6),
        "difference": round(mean - mean_value, 6), "exact_truth": False,
        "text": (f"slip q = {scn.rules.slip}: {names}, each move chosen and then slipped (seeded); mean min(T, H) "
                 f"{mean:.3f} beside the slip value V_H {mean_value:.3f} of optimal play (difference "
                 f"{mean - mean_value:+.3f}; no exact claim for this pair); the confusion matrix is against the "
                 "deterministic game's E"),
    }
    return ScenarioResult(scn, players["evader"].name, players["pursuer"].name, states, origin, truth,
                          result.escape, result.illegal, None, seconds, None, variant)


# -- continuous actions ------------------------------------------------------------------------


def check_polar_actions(actions, n: int, r_max: float, who: str) -> np.ndarray:
    """``(n, 2)`` float64 ``(r, phi)`` actions of a continuous policy, each inside the box
    ``[0, r_max] x [0, 2 pi]`` (``r_max`` and ``2 pi`` rounded up to float32 allowed); else a
    one-line :class:`~pe_game.policies.PolicyError` naming the policy and the first bad action."""
    arr = np.asarray(actions, dtype=np.float64)
    if arr.shape != (n, 2):
        raise PolicyError(f"{who}: returned actions of shape {arr.shape}, expected ({n}, 2) (r, phi)")
    limit = max(float(np.float32(r_max)), r_max)
    ok = np.isfinite(arr).all(axis=1) & (arr[:, 0] >= 0) & (arr[:, 0] <= limit)
    ok &= (arr[:, 1] >= 0) & (arr[:, 1] <= PHI_HIGH)
    if not ok.all():
        i = int(np.argmin(ok))
        raise PolicyError(f"{who}: action {arr[i].tolist()} of game {i} is outside the box r in [0, {r_max!r}], "
                          "phi in [0, 2 pi] (refused, not clipped)")
    return arr


def play_continuous(game: Game, evader, pursuer, e0: np.ndarray, p0: np.ndarray, horizon: int, r_max: float,
                    record: bool = False, seed: int | None = None) -> BatchResult:
    """A batch of games of a discrete evader against a continuous pursuer (``act(obs, None)`` ->
    ``(N, 2)`` ``(r, phi)``, checked by :func:`check_polar_actions`), the pursuer moved by
    :func:`pe_game.continuous.move_polar`; otherwise :func:`pe_game.game.play` (resets, escape
    lengths, trajectories). ``illegal[:, 1]`` counts the pursuer moves that stopped short."""
    e = np.array(e0, dtype=np.float64).reshape(-1, 2)
    p = np.array(p0, dtype=np.float64).reshape(-1, 2)
    n = len(e)
    evader.reset(n, seed)
    pursuer.reset(n, None if seed is None else seed + 1)
    escape = np.where(game.visible(p, e), -1, 0).astype(np.int64)
    alive = escape < 0
    illegal = np.zeros((n, 2), dtype=np.int64)
    frames = [np.concatenate([e, p], axis=1)] if record else None
    for t in range(1, horizon + 1):
        if not alive.any():
            break
        a = np.asarray(evader.act(evader_observation(e, p), game.masks(e, "evader").astype(np.int8)), dtype=np.int64)
        e_new, bad_e = game.move(e, a, "evader")
        e = np.where(alive[:, None], e_new, e)
        polar = check_polar_actions(pursuer.act(pursuer_observation(e, p), None), n, r_max, pursuer.name)
        idx = np.flatnonzero(alive)
        moved, short = move_polar(game.continuous, game.bounds, p[idx], polar[idx, 0], polar[idx, 1])
        p = p.copy()
        p[idx] = moved
        illegal[:, 0] += bad_e & alive
        illegal[idx, 1] += short
        lost = alive & ~game.visible(p, e)
        escape[lost] = t
        alive &= ~lost
        if record:
            frames.append(np.concatenate([e, p], axis=1))
    return BatchResult(escape, np.stack(frames) if record else None, illegal)


def time_in_view(escape: np.ndarray, horizon: int) -> np.ndarray:
    """The chapter-5 score per game: an escape at time step ``t`` scores ``t - 1`` (0 for a start
    out of sight), a game kept in sight to the horizon (``-1``) scores the horizon."""
    esc = np.asarray(escape, dtype=np.int64)
    return np.where(esc < 0, horizon, np.maximum(esc - 1, 0))


def run_continuous(scn: Scenario, progress: bool = False, record: bool | None = None) -> ScenarioResult:
    """A continuous-action scenario (module docstring): a discrete evader against a continuous
    pursuer; the mean time in view beside the report's usual figures."""
    check_variant(scn)
    game, evader, pursuer, states, origin = prepare(scn)
    record = bool(scn.output.get("trajectories", False)) if record is None else record
    t0 = time.perf_counter()
    result = play_continuous(game, evader, pursuer, states[:, 0:2], states[:, 2:4], scn.horizon, scn.r_max,
                             record=record, seed=scn.seed)
    seconds = time.perf_counter() - t0
    E = game.solution.E[origin[:, 0], origin[:, 1]]
    truth = np.where(E == INF, -1, E).astype(np.int64)
    view = time_in_view(result.escape, scn.horizon)
    kept = int((result.escape < 0).sum())
    variant = {
        "actions": "continuous", "r_max": scn.r_max, "horizon": scn.horizon,
        "mean_time_in_view": round(float(view.mean()), 6), "kept_to_horizon": kept,
        "stopped_short": int(result.illegal[:, 1].sum()),
        "text": (f"continuous pursuer actions (r <= {scn.r_max:g} unit cells): mean time in view "
                 f"{float(view.mean()):.3f} of {scn.horizon} (an escape at step t scores t - 1), {kept} of "
                 f"{len(view)} games kept in sight to the horizon; the confusion matrix is against E of the "
                 "start cells (a reference, not the continuous game's value)"),
    }
    return ScenarioResult(scn, evader.name, pursuer.name, states, origin, truth, result.escape, result.illegal,
                          result.trajectory, seconds, None, variant)
