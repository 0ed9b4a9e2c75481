"""Play-time search: the lattice tables against a literal recursive minimax with play-outs in
continuous coordinates (cell centres and a shifted lattice), the policy fields on the learned
kinds, and the one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from learners.distill.measure import measure
from learners.distill.targets import cell_game
from learners.nets import ThesisMLP, save_checkpoint
from learners.search import MAX_DEPTH, SearchNet, SearchPair, SearchSettings, default_depth
from pe_game import mapgen
from pe_game.grid import Grid
from pe_game.policies import PolicyContext, make_policy
from pe_game.policies.base import AGENTS, N_ACTIONS, PolicyError
from pe_game.solver import INF, pursuer_replies, solve
from pe_game.visibility import ContinuousVisibility, visibility_table


def _nets(seed: int) -> dict[str, nn.Module]:
    torch.manual_seed(seed)
    out = {}
    for a in AGENTS:
        net = nn.Sequential(nn.Linear(4, 16), nn.Tanh(), nn.Linear(16, N_ACTIONS[a]))
        net.n_actions = N_ACTIONS[a]
        out[a] = net
    return out


class Literal:
    """The search read literally: recursion over positions, one network call per state."""

    def __init__(self, nets, grid: Grid, stay: bool):
        self.nets, self.grid = nets, grid
        self.sight = ContinuousVisibility(grid.map)
        self.replies = pursuer_replies(grid, stay)

    def sees(self, e, p) -> bool:
        return bool(self.sight.visible(np.array([p]), np.array([e]))[0])

    def cell(self, x) -> int:
        return int(self.grid.points_to_cells(np.array([x]))[0])

    def moves(self, agent, x):
        table = self.grid.evader_next if agent == "evader" else self.replies
        deltas = self.grid.evader_deltas if agent == "evader" else self.grid.pursuer_deltas
        c = self.cell(x)
        return [(a, x + deltas[a] / self.grid.res) for a in range(table.shape[1]) if table[c, a] >= 0]

    def logits(self, agent, e, p) -> np.ndarray:
        with torch.no_grad():
            return self.nets[agent](torch.tensor([[*e, *p]], dtype=torch.float32))[0].double().numpy()

    def greedy(self, agent, e, p):
        x = e if agent == "evader" else p
        lg = self.logits(agent, e, p)
        return max(self.moves(agent, x), key=lambda m: lg[m[0]])[1]

    def play_out(self, e, p, steps) -> float:
        if steps == 0 or not self.sees(e, p):
            return 0.0
        e1 = self.greedy("evader", e, p)
        return 1.0 + self.play_out(e1, self.greedy("pursuer", e1, p), steps - 1)

    def value(self, e, p, depth, rollout) -> float:
        if depth == 0:
            return self.play_out(e, p, rollout)
        if not self.sees(e, p):
            return 0.0
        return 1.0 + min(max(self.value(ea, pb, depth - 1, rollout) for _, pb in self.moves("pursuer", p))
                         for _, ea in self.moves("evader", e))

    def act(self, agent, e, p, depth, rollout) -> int:
        if agent == "evader":
            q = {a: -max(self.value(ea, pb, depth - 1, rollout) for _, pb in self.moves("pursuer", p))
                 for a, ea in self.moves("evader", e)}
        else:
            q = {b: self.value(e, pb, depth - 1, rollout) for b, pb in self.moves("pursuer", p)}
        lg = self.logits(agent, e, p)
        best = max(q.values())
        return max((a for a in q if q[a] == best), key=lambda a: lg[a])


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0, 0.0), (0.21, -0.13, -0.3, 0.08)])
@pytest.mark.parametrize("depth, rollout", [(1, 4), (2, 3)])
def test_lattice_search_matches_a_literal_recursion(offset, depth, rollout):
    grid = Grid("env1")
    nets = _nets(3)
    vis = visibility_table(grid).visible
    pair = SearchPair(nets, grid, vis, "thesis", None, True, SearchSettings(depth, rollout))
    ref = Literal(nets, grid, True)
    rng = np.random.default_rng(0)
    d = np.array(offset)
    for agent in AGENTS:
        for _ in range(6):
            e, p = rng.integers(0, grid.n, 2)
            pos_e, pos_p = grid.centres[e] + d[:2], grid.centres[p] + d[2:]
            if agent == "evader" and not ref.sees(pos_e, pos_p):
                continue
            got = pair.act(agent, np.array([[*pos_e, *pos_p]]))[0]
            assert got == ref.act(agent, pos_e, pos_p, depth, rollout), (agent, e, p)


def test_a_search_as_deep_as_the_longest_escape_plays_the_evader_optimally():
    # Escapes within d plies are found exactly whatever the leaves say (every leaf is >= 1 and
    # deeper than d), so with d >= the largest finite E the evader is optimal at every state.
    sol = solve(mapgen.generate_map(9, 1, sizes=[(5, 6)], density=0.2))
    longest = int(sol.E[sol.visible & (sol.E < INF)].max())
    assert longest == 6
    nets = _nets(5)
    plain = measure(cell_game(sol), nets, 100)
    figures = {}
    for depth in (longest - 1, longest):
        pair = SearchPair(nets, sol.grid, sol.visible, sol.rule, None, sol.pursuer_stay, SearchSettings(depth, 5))
        figures[depth] = measure(cell_game(sol), {a: SearchNet(pair, a) for a in AGENTS}, 100)
    assert plain["evader_gap"] > 0.5  # random networks are far from the value
    assert figures[longest]["evader_gap"] == 0.0
    assert figures[longest - 1]["evader_gap"] > 0.0  # one ply less is not enough here


@pytest.fixture()
def distill_pair(tmp_path):
    for a in AGENTS:
        torch.manual_seed(1)
        save_checkpoint(tmp_path / f"{a}.safetensors", ThesisMLP(N_ACTIONS[a], 8, 1),
                        {"map": "env1", "map_digest": Grid("env1").map.digest(), "res": 1, "rule": "thesis",
                         "pursuer_stay": True, "agent": a})
    return tmp_path


def test_search_field_plays_a_distilled_pair(distill_pair):
    sol = solve("env1")
    pols = {a: make_policy({"kind": "distill", "checkpoint": str(distill_pair), "search": 2},
                           PolicyContext(a, "env1", 1)) for a in AGENTS}
    assert pols["evader"].name == "distill-evader-search2"
    obs = np.array([[*sol.grid.centres[0], *sol.grid.centres[3]]], dtype=np.float32)
    mask = np.ones((1, 4), dtype=np.int8)
    assert pols["evader"].act(obs, mask).shape == (1,)
    # both players share one search pair
    assert pols["evader"].net.pair is pols["pursuer"].net.pair


@pytest.mark.parametrize("fields, match", [
    ({"search": -1}, "field 'search' = -1: must be an integer from 0 to 32"),
    ({"search": "3"}, "field 'search' = '3'"),
    ({"search": 33}, "from 0 to 32"),
    ({"search": 2, "rollout": 0}, "field 'rollout' = 0: must be an integer from 1 to 1000"),
])
def test_bad_search_fields_are_one_line(distill_pair, fields, match):
    with pytest.raises(PolicyError, match=match):
        make_policy({"kind": "distill", "checkpoint": str(distill_pair), **fields}, PolicyContext("evader", "env1", 1))


def test_search_without_the_partner_network_names_it(distill_pair):
    (distill_pair / "pursuer.safetensors").unlink()
    with pytest.raises(PolicyError, match=r"pursuer.safetensors not found \(search reads the pursuer's network"):
        make_policy({"kind": "distill", "checkpoint": str(distill_pair / "evader.safetensors"), "search": 1},
                    PolicyContext("evader", "env1", 1))
    # without search the evader alone plays
    make_policy({"kind": "distill", "checkpoint": str(distill_pair / "evader.safetensors")}, PolicyContext("evader", "env1", 1))


def test_rl_pursuer_has_no_partner_for_search(tmp_path):
    with pytest.raises(PolicyError, match="kind 'rl' has no network for both players"):
        make_policy({"kind": "rl", "checkpoint": str(tmp_path), "search": 1}, PolicyContext("pursuer", "env1", 1))


def test_the_evaluation_depth_grows_with_the_resolution_within_the_limit():
    """Depth 4 at res 1 and 20 at res 2 (a move is half a cell there); never above the most a policy accepts."""
    assert [default_depth(r) for r in (1, 2)] == [4, 20]
    assert all(SearchSettings(default_depth(r)).check() for r in range(1, 9)) and default_depth(8) == MAX_DEPTH
