"""The two-pursuer game: fast E2 equals the literal recursion; symmetry, E2 >= E, Theorem 1."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pe_game import two_pursuers as tp
from pe_game.limits import SizeError, set_memory_limit
from pe_game.maps import MapError, parse_map
from pe_game.solver import INF, solve
from pe_game.two_pursuers import (
    PursuersError,
    added_region,
    check_pursuers,
    joint_values,
    literal_escape_two,
    play_two,
    solve_two,
)

#: Small maps with finite and infinite E2 (a block, an L, two blocks, two pillars).
SMALL = [
    {"height": 3, "width": 4, "obstacles": [[[1, 1], [1, 2], [2, 2], [2, 1]]]},
    {"height": 4, "width": 4, "obstacles": [[[1, 1], [1, 3], [2, 3], [2, 2], [3, 2], [3, 1]]]},
    {"height": 3, "width": 5, "obstacles": [[[1, 1], [1, 2], [2, 2], [2, 1]], [[0, 3], [0, 4], [2, 4], [2, 3]]]},
    {"height": 4, "width": 5, "obstacles": [[[1, 1], [1, 2], [3, 2], [3, 1]], [[1, 3], [1, 4], [3, 4], [3, 3]]]},
]


def _pair(game_map, stay: bool = True, rule: str = "thesis"):
    single = solve(game_map, 1, rule=rule, pursuer_stay=stay, cache=False)
    fast = solve_two(single.grid, single=single)
    slow = literal_escape_two(single.visible, single.evader_next, single.replies)
    return fast, slow


@pytest.mark.parametrize("rule", ["thesis", "interior"])
@pytest.mark.parametrize("stay", [True, False])
@pytest.mark.parametrize("index", range(len(SMALL)))
def test_fast_equals_literal_on_small_maps(index, stay, rule):
    fast, slow = _pair(parse_map(SMALL[index], source="small"), stay, rule)
    assert np.array_equal(fast.E, slow)
    E = fast.E
    assert (E == 0).any() and (E == INF).any() and ((E > 1) & (E < INF)).any()  # all kinds of state


@st.composite
def tiny_maps(draw):
    """Random maps of at most 4 x 5 cells with one or two rectangles (the literal is O(n^3) per level)."""
    h, w = draw(st.integers(2, 4)), draw(st.integers(3, 5))
    rects = []
    for _ in range(draw(st.integers(1, 2))):
        y0, x0 = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
        y1, x1 = draw(st.integers(y0 + 1, h)), draw(st.integers(x0 + 1, w))
        rects.append([[y0, x0], [y0, x1], [y1, x1], [y1, x0]])
    for obstacles in (rects, rects[:1]):
        try:
            return parse_map({"height": h, "width": w, "obstacles": obstacles}, source="hypothesis")
        except MapError:
            pass
    return parse_map({"height": h, "width": w, "obstacles": []}, source="hypothesis")


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(game_map=tiny_maps(), stay=st.booleans())
def test_fast_equals_literal_on_random_maps(game_map, stay):
    fast, slow = _pair(game_map, stay)
    assert np.array_equal(fast.E, slow)


@pytest.fixture(scope="module")
def env1():
    return solve_two("env1")


def test_symmetric_in_the_pursuers_and_at_least_single_E(env1):
    E2, E = env1.E, env1.single.E
    assert np.array_equal(E2, E2.transpose(0, 2, 1))
    assert (E2 >= np.maximum(E[:, :, None], E[:, None, :])).all()
    assert (E2 > E[:, :, None]).any()  # the second pursuer does add something


def test_table_satisfies_its_recursion(env1):
    """E2 = 0 unseen, else 1 + min over e' of max over joint replies (INF absorbing), everywhere;
    and the split max of reply_value equals the max over the 25 joint replies."""
    n = env1.n
    rng = np.random.default_rng(0)
    idx = rng.integers(0, n, (5000, 3))
    brute = joint_values(env1, idx[:, 0], idx[:, 1], idx[:, 2]).max(axis=(1, 2))
    assert np.array_equal(brute, env1.reply_value[idx[:, 0], idx[:, 1], idx[:, 2]])
    moves = env1.evader_next
    rv = env1.reply_value.astype(np.int64)
    best = np.full((n, n, n), np.iinfo(np.int64).max)
    for a in range(moves.shape[1]):
        ok = moves[:, a] >= 0
        best[ok] = np.minimum(best[ok], rv[moves[ok, a]])
    want = np.where(best >= INF, INF, best + 1)
    seen = env1.visible[:, :, None] | env1.visible[:, None, :]
    assert np.array_equal(env1.E, np.where(seen, want, 0))


def test_chunked_sweeps_equal_one_chunk(env1, monkeypatch):
    monkeypatch.setattr(tp, "CHUNK_BYTES", 3 * 46 * 46)  # three evader cells per chunk
    chunked = solve_two("env1")
    assert np.array_equal(chunked.E, env1.E) and chunked.levels == env1.levels


@pytest.mark.parametrize("stay", [True, False])
def test_dmp_against_dmp_escapes_after_exactly_E2(stay):
    """Theorem 1 on env1 res 1: every finite seen state, and a sample of the infinite ones."""
    sol = solve_two("env1", pursuer_stay=stay)
    E = sol.E
    e, p0, p1 = np.nonzero((E > 0) & (E < INF))
    esc = play_two(sol, e, p0, p1, horizon=sol.levels + 1)
    assert np.array_equal(esc, E[e, p0, p1])
    e, p0, p1 = (x[::40] for x in np.nonzero(E == INF))
    assert (play_two(sol, e, p0, p1, horizon=3 * sol.levels) == -1).all()


def test_dmp_on_a_small_map_every_state():
    sol, _ = _pair(parse_map(SMALL[1], source="small"))
    e, p0, p1 = (x.ravel() for x in np.indices(sol.E.shape))
    esc = play_two(sol, e, p0, p1, horizon=20)
    truth = np.where(sol.E == INF, -1, sol.E).ravel()
    assert np.array_equal(esc, truth)


def test_added_region_env1(env1):
    r = added_region(env1)
    assert r["single_superset_ok"] and r["states"] == 45**3
    assert r["single_infinite_states"] + r["added_states"] == r["two_infinite_states"]
    assert (r["two_infinite_states"], r["added_states"]) == (66675, 19132)


@pytest.mark.parametrize("value", [3, 4, 10])
def test_more_than_two_pursuers_is_one_line_naming_pursuers(value):
    with pytest.raises(PursuersError, match=rf"^pursuers {value}: the exact solver handles at most 2") as info:
        solve_two("env1", pursuers=value)
    assert "\n" not in str(info.value) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("value", [0, -1, True, 2.0, "2"])
def test_pursuers_must_be_a_positive_integer(value):
    with pytest.raises(PursuersError, match=r"^pursuers .*: must be an integer >= 1$"):
        check_pursuers(value)
    assert check_pursuers(5, exact=False) == 5


def test_memory_limit_refuses_before_allocating():
    set_memory_limit(64 << 20)  # enough for the single-pursuer solve, not for E2
    try:
        with pytest.raises(SizeError, match="with 2 pursuers"):
            solve_two("env3")
    finally:
        set_memory_limit(None)


@pytest.mark.parametrize(
    ("moves", "sight", "index"), [(8, None, 0), (8, None, 3), (4, 1.5, 1), (4, 2, 3), (8, 2.5, 2)]
)
def test_fast_equals_literal_under_moves_8_and_a_range(moves, sight, index):
    """E2 follows the grid's move tables and the bounded visibility table (the single game's)."""
    from pe_game.rules import Rules

    rules = Rules(moves=moves, sight_range=sight, pursuers=2)
    game_map = parse_map(SMALL[index], source="small")
    fast = solve_two(game_map, rules=rules)
    single = fast.single
    assert single.grid.moves == moves and single.sight_range == sight and fast.evader_next.shape[1] == moves
    slow = literal_escape_two(single.visible, single.evader_next, single.replies)
    assert np.array_equal(fast.E, slow)
    default = solve_two(game_map)
    assert not np.array_equal(fast.E, default.E)  # the variant is a different game
    e, p0, p1 = (x.ravel() for x in np.indices(fast.E.shape))  # Theorem 1, every state
    assert np.array_equal(play_two(fast, e, p0, p1, horizon=30), np.where(fast.E == INF, -1, fast.E).ravel())
    assert fast.summary()["moves" if moves == 8 else "range"] == (moves if moves == 8 else sight)
