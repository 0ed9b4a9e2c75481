"""The slip game: q = 0 is the deterministic game, the fast sweeps equal the literal Bellman
equation, the never-escape bounds hold, and DMP play realises the value in expectation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pe_game.maps import parse_map
from pe_game.slip import (
    SlipError,
    SlipGame,
    SlipSolution,
    check_slip,
    evader_dmp,
    expected_escape,
    literal_values,
    never_escape,
    pursuer_dmp,
    safe_set,
    simulate,
    slipped_actions,
    slipped_probs,
    solve_slip,
    value_vectors,
)
from pe_game.solver import INF, solve
from tests.core.test_visibility import small_maps

#: Two rooms split by a wall: the left one open (every state in it is safe), the right one with a
#: pillar (the pursuer keeps sight forever there only without slips).
ROOMS = {"name": "rooms", "height": 4, "width": 9,
         "obstacles": [[[0, 4], [0, 5], [4, 5], [4, 4]], [[1, 6], [1, 7], [3, 7], [3, 6]]]}
TINY = [
    {"name": "pillar", "height": 3, "width": 4, "obstacles": [[[1, 1], [1, 2], [2, 2], [2, 1]]]},
    {"name": "ell", "height": 4, "width": 4, "obstacles": [[[0, 1], [0, 3], [2, 3], [2, 2], [3, 2], [3, 1]]]},
    ROOMS,
]


def _close(a, b) -> bool:
    return bool(np.allclose(a, b, rtol=1e-12, atol=1e-12))


@pytest.mark.parametrize("name", ["env1", "env2", "env3", "env4"])
def test_q0_is_the_deterministic_game(name):
    sol = solve(name, 1)
    game = SlipGame.from_solution(sol, 0.0)
    for horizon in (5, 100):  # below and above the longest finite E
        assert np.array_equal(expected_escape(game, horizon), np.minimum(sol.E, horizon).astype(np.float64))
    hold = never_escape(game)
    assert np.array_equal(hold.prob, (sol.E == INF).astype(np.float64))
    assert (hold.method, hold.sweeps, hold.gap) == ("fixed point", sol.max_finite + 1, 0.0)


def test_q0_without_pursuer_stay():
    sol = solve("env1", 1, pursuer_stay=False)
    game = SlipGame.from_solution(sol, 0.0)
    assert np.array_equal(expected_escape(game, 40), np.minimum(sol.E, 40).astype(np.float64))
    assert np.array_equal(never_escape(game).prob, (sol.E == INF).astype(np.float64))


@pytest.mark.parametrize("q", [0.15, 0.5])
@pytest.mark.parametrize("data", TINY, ids=lambda d: d["name"])
def test_fast_equals_literal_on_tiny_maps(data, q):
    game = SlipGame.from_solution(solve(parse_map(data), 1, cache=False), q)
    assert _close(expected_escape(game, 6), literal_values(game.visible, game.moves, game.replies, q, 6))


@pytest.mark.parametrize("stay", [True, False])
def test_fast_equals_literal_on_env1(stay):
    game = SlipGame.from_solution(solve("env1", 1, pursuer_stay=stay), 0.3)
    assert _close(expected_escape(game, 5), literal_values(game.visible, game.moves, game.replies, 0.3, 5))


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(game_map=small_maps(), q=st.floats(0.0, 0.95), stay=st.booleans())
def test_fast_equals_literal_on_random_maps(game_map, q, stay):
    game = SlipGame.from_solution(solve(game_map, 1, pursuer_stay=stay, cache=False), q)
    assert _close(expected_escape(game, 4), literal_values(game.visible, game.moves, game.replies, q, 4))
    start = game.visible.astype(np.float64)  # the never-escape sweeps: reward 0 from 1 on visible states
    hold = never_escape(game, max_sweeps=3, certificate=False)
    assert _close(hold.upper, literal_values(game.visible, game.moves, game.replies, q, hold.sweeps, 0.0, start))


def _swept(game: SlipGame, horizon: int) -> np.ndarray:
    """``V_0 .. V_H`` by plain sweeps, each into a new vector (no early stop)."""
    rows = [np.zeros(game.sweep.length)]
    for _ in range(horizon):
        rows.append(game.sweep.step(rows[-1], 1.0))
    return np.array(rows)


@pytest.mark.parametrize("q", [0.3, 0.6])
def test_early_stop_at_an_exact_fixed_point_changes_no_value(q):
    """With slips every state of the pillar room escapes: the sweeps reach an exact fixed point
    well before the horizon, and stopping there gives the same numbers."""
    game = SlipGame.from_solution(solve(parse_map(TINY[0]), 1, cache=False), q)
    full = _swept(game, 600)
    assert np.array_equal(full[-1], full[-2])  # the fixed point is reached: the stop is used
    assert np.array_equal(value_vectors(game, 600), full)
    assert np.array_equal(expected_escape(game, 600), game.sweep.expand(full[-1]))
    assert np.array_equal(expected_escape(game, 7), game.sweep.expand(full[7]))


def test_one_sweep_equals_literal_on_any_table():
    game = SlipGame.from_solution(solve("env1", 1), 0.2)
    V = np.random.default_rng(0).random((game.n, game.n)) * game.visible
    assert _close(game.bellman(V, 1.0), literal_values(game.visible, game.moves, game.replies, 0.2, 1, 1.0, V))


def test_never_escape_bounds_and_certificate():
    sol = solve(parse_map(ROOMS), 1, cache=False)
    left = sol.grid.cells[:, 1] < 4
    in_left = left[:, None] & left[None, :]
    game = SlipGame.from_solution(sol, 0.2)
    safe, _ = safe_set(game)
    assert np.array_equal(safe, in_left & sol.visible)  # the open room, and only it
    cert = never_escape(game)
    assert cert.method == "certificate" and cert.gap == 0.0
    assert np.array_equal(cert.prob, safe.astype(np.float64))  # with slips the pillar room leaks
    assert ((sol.E == INF) & ~safe).any()
    plain = never_escape(game, tol=1e-6, certificate=False)
    assert plain.method == "tolerance" and plain.sweeps > 10
    assert (plain.lower <= cert.prob).all() and (cert.prob <= plain.upper).all()
    assert (plain.upper - plain.lower).max() <= 1e-6
    short = never_escape(game, max_sweeps=2, certificate=False)
    assert not short.converged and short.sweeps == 2


def test_dmp_play_at_q0_is_exactly_min_E_H():
    for name in ("env1", "env4"):
        sol = solve(name, 1)
        slip = solve_slip(sol, 0.0, horizon=30)
        e, p = np.nonzero(sol.visible)
        played = simulate(slip, e, p, np.random.default_rng(0))
        assert np.array_equal(played, np.minimum(sol.E[e, p], 30))


def _z(played: np.ndarray, value: np.ndarray) -> float:
    diff = played - value
    return float(diff.mean() / (diff.std(ddof=1) / np.sqrt(len(diff))))


def test_dmp_play_realises_the_value_in_expectation():
    """Mean capped escape time of DMP vs DMP within 4 standard errors of the mean value (4 games
    from every visible state of env1, q = 0.3, H = 15); the same statistic rejects the values of
    one step less, so an off-by-one in the horizon fails it."""
    slip = solve_slip(solve("env1", 1), 0.3, horizon=15)
    e, p = np.nonzero(slip.game.visible)
    e, p = np.repeat(e, 4), np.repeat(p, 4)
    played = simulate(slip, e, p, np.random.default_rng(7))
    assert abs(_z(played, slip.value[e, p])) < 4
    assert abs(_z(played, slip.values(14)[e, p])) > 4
    assert np.array_equal(played, simulate(slip, e, p, np.random.default_rng(7)))  # same seed, same games


def test_dmp_actions_are_greedy_on_the_values_with_one_step_less():
    """With k steps left each player's action attains the best one-step look-ahead on ``V_{k-1}``
    (computed here from the full tables, to float rounding)."""
    slip = solve_slip(solve("env1", 1), 0.3, horizon=6)
    game, q = slip.game, 0.3
    e, p = np.nonzero(game.visible)
    for k in (1, 3, 6):
        V = slip.values(k - 1)
        reps = game.replies[p]
        G = np.where(reps[:, None, :] >= 0, V[np.maximum(game.moves[e], 0)[:, :, None], np.maximum(reps, 0)[:, None, :]], np.nan)
        W = (1 - q) * np.nanmax(G, axis=2) + q * np.nanmean(G, axis=2)
        W = np.where(game.moves[e] >= 0, W, np.inf)
        a = evader_dmp(slip, e, p, k)
        assert np.allclose(W[np.arange(len(e)), a], W.min(axis=1), rtol=0, atol=1e-12)
        e2 = game.moves[e, a]
        Y = np.where(reps >= 0, V[e2[:, None], np.maximum(reps, 0)], -np.inf)
        b = pursuer_dmp(slip, e2, p, k)
        assert np.allclose(Y[np.arange(len(e)), b], Y.max(axis=1), rtol=0, atol=1e-12)


def _flat(game: SlipGame, horizon: int) -> SlipSolution:
    vectors = np.zeros((horizon + 1, game.sweep.length))
    return SlipSolution(game, horizon, vectors, never_escape(game), 0.0, 0.0)


def test_dmp_ties():
    """All values equal: the evader takes its lowest legal action, the pursuer the reply closest to
    the evader, then the lowest action index."""
    sol = solve("env1", 1)
    slip = _flat(SlipGame.from_solution(sol, 0.1), 3)
    e, p = np.nonzero(sol.visible)
    assert np.array_equal(evader_dmp(slip, e, p, 2), np.argmax(slip.game.moves[e] >= 0, axis=1))
    b = pursuer_dmp(slip, e, p, 2)
    reps = slip.game.replies[p]
    d = sol.grid.cells[np.maximum(reps, 0)] - sol.grid.cells[e][:, None, :]
    dist = np.where(reps >= 0, (d * d).sum(axis=-1), 10**9)
    assert np.array_equal(b, np.argmin(dist, axis=1))
    with pytest.raises(SlipError, match="slip steps left 4"):
        evader_dmp(slip, e, p, 4)


def test_slipped_actions():
    legal = np.array([[True, False, True, True], [False, True, False, False], [False] * 4])
    chosen = np.array([3, 1, 2])
    u = np.array([[0.05, 0.05, 0.05], [0.5, 0.99, 0.1]])
    assert slipped_actions(legal, chosen, u, 0.1).tolist() == [2, 1, 2]  # 2nd of 3 legal; the only one; none
    assert slipped_actions(legal, chosen, u, 0.05).tolist() == [3, 1, 2]  # u >= q: the chosen action
    assert slipped_actions(legal, chosen, np.array([[0.0] * 3, [0.0, 0.0, 0.0]]), 0.5).tolist() == [0, 1, 2]


def test_slipped_probs():
    legal = np.array([[True, False, True], [True, True, True]])
    probs = np.zeros((3, 2, 2))
    probs[2] = 1.0  # always action 2
    ev = slipped_probs(probs, legal, 0.3, cell_axis=1)  # the mover's cell on axis 1
    assert np.allclose(ev[:, 0, :].T, [[0.15, 0.0, 0.85]] * 2) and np.allclose(ev[:, 1, :].T, [[0.1, 0.1, 0.8]] * 2)
    pu = slipped_probs(probs, legal, 0.3, cell_axis=2)
    assert np.allclose(pu[:, :, 0], ev[:, 0, :][:, [0]]) and np.allclose(pu.sum(axis=0), 1.0)


@pytest.mark.parametrize("q", [1.0, -0.1, float("nan"), 2, "0.1", True, None])
def test_bad_slip_is_one_line_naming_slip(q):
    with pytest.raises(SlipError) as err:
        check_slip(q)
    assert str(err.value).startswith("slip ") and "\n" not in str(err.value)
    with pytest.raises(SlipError, match="^slip "):
        SlipGame.from_solution(solve("env1", 1), q)


def test_bad_horizon_and_tolerance():
    game = SlipGame.from_solution(solve("env1", 1), 0.1)
    for bad in (-1, 1.5, True):
        with pytest.raises(SlipError, match="^slip horizon"):
            expected_escape(game, bad)
    with pytest.raises(SlipError, match="^slip tolerance"):
        never_escape(game, tol=0)


def test_bench_slip_quick(capsys):
    import json

    from pe_game.cli import main

    assert main(["bench", "slip", "--quick", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["rows"]
    assert row["map"] == "env1" and row["q0_equal"] and row["hold_method"] == "certificate"
    assert out["literal"]["max_abs_difference"] < 1e-12
