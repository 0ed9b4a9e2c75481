"""Game variants (pe_game.rules): 8-connectivity and sight range, each against its slow twin;
the default game keeps every identity it had; bad input is one line naming the key."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pe_game import cache
from pe_game.dmp import play_discrete
from pe_game.game import Game, play
from pe_game.grid import Grid
from pe_game.maps import MapError, parse_map
from pe_game.offset_game import OffsetGames
from pe_game.policies import PolicyContext, make_policy
from pe_game.rules import Rules, RulesError, rules_from_data
from pe_game.solver import INF, literal_move_tables, literal_solution, solve
from pe_game.spec import GameSpec
from pe_game.visibility import ContinuousVisibility, visibility_table
from tests.core.test_visibility import small_maps


def _id(rules: Rules) -> str:
    return rules.label() + ("" if rules.pursuer_stay else " no-stay")


VARIANTS = [
    Rules(moves=8),
    Rules(sight_range=3),
    Rules(moves=8, sight_range=2.5, rule="interior"),
    Rules(moves=8, pursuer_stay=False),
]


def _corner_map():
    """2 x 3 map: obstacles at cells (0, 1) and (1, 0) touch at the point (1, 1). The diagonal
    (0, 0) -> (1, 1) squeezes between them; (0, 2) -> (1, 1) cuts past the corner of one."""
    return parse_map(
        {"name": "corner", "height": 2, "width": 3,
         "obstacles": [[[0, 1], [0, 2], [1, 2], [1, 1]], [[1, 0], [1, 1], [2, 1], [2, 0]]]},
        "corner.toml",
    )


def test_corner_rule_squeeze_and_corner_cut_are_legal_blocked_targets_are_not():
    grid = Grid(_corner_map(), 1, moves=8)
    a, b, c = grid.index_of_cells(np.array([[0, 0], [1, 1], [0, 2]])).tolist()
    # evader actions: 4 up-right, 5 up-left, 6 down-left, 7 down-right
    assert grid.evader_next[a].tolist() == [-1, -1, -1, -1, -1, -1, -1, b]  # only the squeeze
    assert grid.evader_next[b, 4] == c and grid.evader_next[b, 5] == a  # back up, both diagonals
    assert grid.evader_next[c, 6] == b  # down-left past the corner of obstacle 0
    assert grid.pursuer_next[a].tolist() == [a, -1, -1, -1, -1, -1, -1, -1, b]
    ev, pu = literal_move_tables(grid)  # the exact open-interior test, move by move
    assert np.array_equal(ev, grid.evader_next) and np.array_equal(pu, grid.pursuer_next)
    assert Grid(_corner_map(), 1).evader_next.shape == (grid.n, 4)  # the default keeps 4 moves


@pytest.mark.parametrize("name,res", [("env1", 2), ("env4", 1), ("env2", 1)])
def test_diagonal_tables_equal_the_exact_interior_test(name, res):
    grid = Grid(name, res, moves=8)
    ev, pu = literal_move_tables(grid)
    assert np.array_equal(ev, grid.evader_next) and np.array_equal(pu, grid.pursuer_next)


@pytest.mark.parametrize("rules", VARIANTS, ids=_id)
@pytest.mark.parametrize("game_map", ["env1", "corner"])
def test_fast_solve_equals_the_literal_reference(game_map, rules):
    m = _corner_map() if game_map == "corner" else game_map
    fast = solve(m, 1, rules=rules, cache=False)
    slow = literal_solution(m, 1, rules)
    assert np.array_equal(fast.visible, slow.visible)
    assert np.array_equal(fast.E, slow.E)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(game_map=small_maps(), rules=st.sampled_from(VARIANTS))
def test_fast_solve_equals_the_literal_reference_on_random_maps(game_map, rules):
    fast = solve(game_map, 1, rules=rules, cache=False)
    slow = literal_solution(game_map, 1, rules)
    assert np.array_equal(fast.visible, slow.visible) and np.array_equal(fast.E, slow.E)


@pytest.mark.parametrize("rules", VARIANTS[:3], ids=_id)
def test_theorem1_dmp_vs_dmp_escapes_after_exactly_E(rules):
    sol = solve("env1", 2 if rules.moves == 8 else 1, rules=rules, cache=False)
    e, p = np.nonzero(sol.visible)
    esc = play_discrete(sol, e, p, sol.max_finite + 2)
    E = sol.E[e, p]
    assert np.array_equal(np.where(E == INF, -1, E), esc)
    # and through the Game at continuous positions, with the policy kinds of scenarios
    game = Game(sol.grid.map, sol.grid.res, solution=sol)
    pick = np.random.default_rng(0).choice(len(e), 200, replace=False)
    ev, pu = (make_policy("dmp", PolicyContext(a, game.map, game.res, game=game)) for a in ("evader", "pursuer"))
    c = sol.grid.centres
    res = play(game, ev, pu, c[e[pick]], c[p[pick]], sol.max_finite + 2, seed=0)
    assert np.array_equal(res.escape, esc[pick]) and not res.illegal.any()


def test_range_is_exact_and_the_continuous_test_agrees_at_centres():
    grid = Grid("env1", 2)
    for R in (1, 2.5, 3.25):
        table = visibility_table(grid, "thesis", R).visible
        full = visibility_table(grid, "thesis").visible
        d2 = ((grid.cells[:, None, :] - grid.cells[None, :, :]) ** 2).sum(-1)  # subcell units
        assert np.array_equal(table, full & (d2 <= (2 * R) ** 2))  # dist <= R r subcells, r = 2
        cv = ContinuousVisibility(grid.map, "thesis", R)
        e, p = np.meshgrid(np.arange(grid.n), np.arange(grid.n), indexing="ij")
        assert np.array_equal(cv.visible(grid.centres[p.ravel()], grid.centres[e.ravel()]).reshape(table.shape), table)
    # a pair at exactly the range is visible, a hair beyond is not
    cv = ContinuousVisibility(grid.map, "thesis", 2)
    assert cv.visible(np.array([[0.25, 0.25]]), np.array([[0.25, 2.25]]))[0]
    assert not cv.visible(np.array([[0.25, 0.25]]), np.array([[0.25, 2.2500001]]))[0]


def test_default_identities_are_unchanged():
    """Digests and names of the default game are those of the code before variants existed."""
    g = Grid("env1", 1)
    payload = {"geometry": g.map.geometry(), "res": 1, "rule": "thesis", "pursuer_stay": True,
               "solver_version": cache.SOLVER_VERSION}
    old = hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    assert cache.table_key(g, "thesis", True) == old
    assert cache.cache_path(g, "thesis", True).name == f"env1-r1-thesis-stay-{old[:20]}.npz"
    spec = GameSpec(g.map, 1)
    assert list(spec.identity()) == ["map", "map_digest", "res", "rule", "pursuer_stay"]
    assert GameSpec.of(g.map, 1, Rules()) == spec
    assert "moves" not in solve("env1", 1).summary()
    keys = {cache.table_key(Grid("env1", 1, m), "thesis", True, r) for m in (4, 8) for r in (None, 3)}
    assert len(keys) == 4
    assert GameSpec.of(g.map, 1, Rules(moves=8, sight_range=3)).identity()["range"] == 3
    assert cache.cache_path(Grid("env1", 1, 8), "thesis", True, 3).name.startswith("env1-r1-thesis-stay-m8-R3-")


def test_slip_and_pursuers_identities_and_defaults():
    """Slip and pursuers appear in identities, labels and suffixes only when they differ from the
    default; the deterministic table they build on keeps the default's cache key."""
    g = Grid("env1", 1)
    default = Rules()
    assert Rules(slip=0, pursuers=1) == default and Rules(slip=0).identity() == default.identity()
    assert default.is_default and default.label() == "thesis" and default.suffix() == ""
    slip = Rules(slip=0.1)
    assert not slip.is_default and slip.variant() == {"slip": 0.1} and slip.suffix() == "-s0.1"
    assert slip.label() == "thesis s0.1" and slip.table_rules == default
    two = Rules(moves=8, pursuers=2)
    assert two.variant() == {"moves": 8, "pursuers": 2} and two.suffix() == "-m8-p2"
    assert two.table_rules == Rules(moves=8)
    spec = GameSpec.of(g.map, 1, slip)
    assert spec.identity()["slip"] == 0.1 and spec.rules == slip
    assert list(GameSpec.of(g.map, 1, Rules(slip=0.0)).identity()) == list(GameSpec(g.map, 1).identity())
    assert rules_from_data({"rules": {"slip": 0.25}}, "f") == Rules(slip=0.25)
    assert rules_from_data({"rules": {"pursuers": 2}}, "f").pursuers == 2
    assert isinstance(Rules(slip=0).slip, float)
    m = parse_map({"height": 2, "width": 3, "rules": {"slip": 0.2}})
    assert m.rules == Rules(slip=0.2) and m.digest() == parse_map({"height": 2, "width": 3}).digest()
    assert Game(m).rules.slip == 0.2 and Game(m, solution=solve(m, 1)).rules == Rules()
    assert Game(m, solution=solve(m, 1), rules=m.rules).rules == m.rules  # a slip game on a solved table


def test_variant_tables_are_cached_by_their_own_key(tmp_path, monkeypatch):
    monkeypatch.setenv("PE_GAME_CACHE", str(tmp_path))
    a = solve("env1", 1, rules=Rules(sight_range=2))
    b = solve("env1", 1, rules=Rules(sight_range=2))
    assert not a.from_cache and b.from_cache and b.sight_range == 2
    assert np.array_equal(a.E, b.E)
    assert not solve("env1", 1).from_cache  # the default game is another file


@pytest.mark.parametrize(
    "data,match",
    [
        ({"rules": {"moves": 6}}, r"key 'rules.moves' = 6: must be 4 or 8"),
        ({"rules": {"range": -1}}, r"key 'rules.range' = -1: a sight range"),
        ({"rules": {"range": 0}}, r"key 'rules.range' = 0: a sight range"),
        ({"rules": {"range": 1.234}}, r"at most two decimals"),
        ({"rules": {"range": True}}, r"key 'rules.range' = True"),
        ({"rules": {"colour": 1}}, r"key 'rules.colour' = 1: unknown key"),
        ({"rules": {"slip": 1.0}}, r"key 'rules.slip' = 1.0: a slip is a probability in \[0, 1\)"),
        ({"rules": {"slip": -0.1}}, r"key 'rules.slip' = -0.1: a slip"),
        ({"rules": {"slip": True}}, r"key 'rules.slip' = True: a slip"),
        ({"rules": {"slip": "0.1"}}, r"key 'rules.slip' = '0.1': a slip"),
        ({"rules": {"pursuers": 0}}, r"key 'rules.pursuers' = 0: the number of pursuers is an integer >= 1"),
        ({"rules": {"pursuers": 1.5}}, r"key 'rules.pursuers' = 1.5: the number"),
        ({"rules": {"slip": 0.1, "pursuers": 2}}, r"key 'rules.slip' = 0.1 with pursuers = 2: a slip is supported "
                                                  r"with one pursuer only"),
        ({"rule": "thesis", "rules": {"rule": "interior"}}, r"conflicts with rule = 'thesis'"),
        ({"rules": 3}, r"key 'rules' = 3: must be a table"),
    ],
)
def test_bad_rules_are_one_line_naming_the_key(data, match):
    with pytest.raises(RulesError, match=match) as info:
        rules_from_data(data, "f.toml")
    assert "\n" not in str(info.value) and str(info.value).startswith("f.toml: ")


def test_rules_tables_in_map_and_flat_keys_agree():
    assert rules_from_data({"rule": "interior", "rules": {"rule": "interior", "moves": 8, "range": 3}}, "f") == Rules(
        "interior", True, 8, 3)
    m = parse_map({"height": 2, "width": 3, "rules": {"moves": 8}}, "m.toml")
    assert m.rules == Rules(moves=8) and m.digest() == parse_map({"height": 2, "width": 3}).digest()
    assert Game(m).n_actions == {"evader": 8, "pursuer": 9}  # the map's rules are its default
    assert Game(m, rules=Rules()).n_actions == {"evader": 4, "pursuer": 5}
    assert parse_map(__import__("tomllib").loads(m.to_toml())).rules == m.rules
    with pytest.raises(MapError, match=r"m.toml: key 'rules.moves' = 6"):
        parse_map({"height": 2, "width": 3, "rules": {"moves": 6}}, "m.toml")
    with pytest.raises(MapError, match="the grid given has moves = 4"):
        solve(Grid("env1", 1), rules=Rules(moves=8))


def test_offset_games_refuse_eight_moves_and_keep_the_range():
    with pytest.raises(ValueError, match="key 'moves' = 8: shifted-lattice"):
        OffsetGames(solve("env1", 1, rules=Rules(moves=8)))
    games = OffsetGames(solve("env1", 1, rules=Rules(sight_range=3)))
    assert games.solution(np.zeros(2), np.zeros(2)).sight_range == 3
    shifted = games.solution(np.array([0.1, 0.0]), np.zeros(2))
    assert shifted.sight_range == 3 and shifted.visible.sum() <= games.base.visible.sum() * 1.2


def test_a_pursuer_without_moves_stays_under_eight_moves():
    """A free subcell walled in on all eight sides: without the stay move its pursuer still stays
    (the replies' one special case), in the fast erosion as in the literal reference."""
    m = parse_map({"name": "cell", "height": 3, "width": 5, "obstacles": [
        [[0, 0], [0, 3], [1, 3], [1, 0]], [[2, 0], [2, 3], [3, 3], [3, 0]],
        [[1, 0], [1, 1], [2, 1], [2, 0]], [[1, 2], [1, 3], [2, 3], [2, 2]]]}, "cell.toml")
    rules = Rules(moves=8, pursuer_stay=False)
    lone = Grid(m, 1, 8).index_of_cells(np.array([1, 1]))
    assert (Grid(m, 1, 8).pursuer_next[lone, 1:] < 0).all()
    fast = solve(m, 1, rules=rules, cache=False)
    assert np.array_equal(fast.E, literal_solution(m, 1, rules).E)
    assert fast.E[lone, lone] == INF


@pytest.mark.parametrize("height,width", [(1, 4), (3, 1), (2, 2)])
def test_eight_moves_on_thin_maps(height, width):
    """Maps one subcell thin take the shifted-slice path, others the separable pass: both equal
    the literal reference."""
    m = parse_map({"height": height, "width": width}, "thin.toml")
    for rules in (Rules(moves=8), Rules(moves=8, pursuer_stay=False)):
        assert np.array_equal(solve(m, 1, rules=rules, cache=False).E, literal_solution(m, 1, rules).E)
