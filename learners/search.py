"""Play-time search for a pair of networks: a full-width minimax over both players' next moves whose
leaves are valued by playing the two networks out.

**The lattice.** Moves are one subcell long, so play from a state at ``centre + d`` stays on the
lattice shifted by ``d`` (one offset per player). The search works on the tables of that lattice:
the game's visibility at the shifted positions, the move tables, and each network's greedy action
(and logits) at every state of the lattice, read once per offset pair and cached. It never reads
the escape table ``E`` or a best response: all it knows of the opponent is the opponent's network.

**Values** (escape lengths in time steps, states ``(e, p)`` before the evader's move, 0 where the
pursuer does not see the evader):

* the roll-out value ``T``: the steps to escape within ``rollout`` steps when both networks play
  greedily from ``(e, p)`` (``rollout`` where they do not escape);
* ``U_0 = T`` and ``U_{j+1}(e, p) = 1 + min over moves a of max over replies b of U_j(e_a, p_b)``.

With search depth ``d`` the evader plays ``argmin_a max_b U_{d-1}(e_a, p_b)`` and the pursuer, at
``(e', p)``, ``argmax_b U_{d-1}(e', p_b)``; ties go to the action of the higher logit, so where
the search sees no difference the network decides. Depth ``d`` enumerates ``d`` moves of the
player to act and every reply of the other in between. The result is a deterministic policy, so
the exact exploitability of :mod:`pe_game.analysis.exploit` measures it as any table.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from learners.batching import batched_logits
from pe_game.grid import Grid
from pe_game.offset_game import OFFSET_DECIMALS, shifted_visibility
from pe_game.policies.base import AGENTS, N_ACTIONS
from pe_game.solver import Solution, pursuer_replies
from pe_game.visibility import ContinuousVisibility

#: The depth the evaluations use at resolution 1: the best measured on held-out generated maps and
#: the thesis maps (deeper searches cost little more: the networks are read once per lattice).
DEFAULT_SEARCH = 4
#: Plies per unit of resolution above resolution 1. At res 2 the distilled pairs' cell-game
#: NashConv on env4 was 0.143 / 0.020 / 0.130 / 0.000 at depth 8 / 12 / 16 / 20, and 0.000 on env1
#: and env2 and 0.0001 on env3 at depth 20.
DEPTH_PER_RES = 10
#: Most search depth and roll-out length (time steps) a policy accepts.
MAX_DEPTH = 32
MAX_ROLLOUT = 1000
#: Memory the cached lattice tables of one pair may take (bytes; 2 bytes a state), and the most
#: lattices kept: a batch of games from perturbed starts has a lattice per game, and a cache
#: smaller than the batch would rebuild every lattice at every step.
CACHE_BYTES = 512 << 20
MAX_CACHED = 4096


def default_depth(res: int) -> int:
    """The evaluations' depth at resolution ``res``: :data:`DEFAULT_SEARCH` at res 1,
    :data:`DEPTH_PER_RES` plies per unit of resolution above (20 at res 2; a move is ``1 / res`` of
    a unit cell, so a look-ahead in distance needs more moves), at most :data:`MAX_DEPTH`."""
    return DEFAULT_SEARCH if int(res) <= 1 else min(MAX_DEPTH, DEPTH_PER_RES * int(res))


@dataclass(frozen=True)
class SearchSettings:
    """``depth``: moves of the player to act enumerated full-width (0 = the network alone);
    ``rollout``: time steps the networks play out from each leaf."""

    depth: int = 0
    rollout: int = 20

    def check(self, source: str = "search") -> SearchSettings:
        """One-line :class:`ValueError` naming the field for a depth or roll-out out of range."""
        for name, value, low, high in (("search", self.depth, 0, MAX_DEPTH), ("rollout", self.rollout, 1, MAX_ROLLOUT)):
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise ValueError(f"{source}: field {name!r} = {value!r}: must be an integer from {low} to {high}")
        return self


def _legal_masks(grid: Grid, pursuer_stay: bool) -> dict[str, np.ndarray]:
    return {"evader": grid.evader_next >= 0, "pursuer": pursuer_replies(grid, pursuer_stay) >= 0}


def rollout_values(visible: np.ndarray, e_next: np.ndarray, p_next: np.ndarray, steps: int) -> np.ndarray:
    """``T`` ``(n, n)`` float64: steps to escape within ``steps`` when the evader moves ``(e, p) ->
    e_next[e, p]`` and the pursuer then ``(e', p) -> p_next[e', p]`` (``steps`` where sight holds)."""
    n = len(visible)
    cols = np.arange(n)[None, :]
    e1 = e_next
    p1 = p_next[e1, cols]
    T = np.zeros((n, n))
    for _ in range(steps):
        T = np.where(visible, 1.0 + T[e1, p1], 0.0)
    return T


def search_actions(visible: np.ndarray, moves: np.ndarray, replies: np.ndarray, greedy: Mapping[str, np.ndarray],
                   logits: Mapping[str, np.ndarray], depth: int, rollout: int) -> dict[str, np.ndarray]:
    """Both players' search actions on one lattice (see the module docstring).

    ``moves`` ``(n, 4)`` / ``replies`` ``(n, 5)``: cell after each evader move / pursuer reply (-1
    where illegal); ``greedy[agent]`` ``(n, n)`` the networks' legal greedy actions;
    ``logits[agent]`` ``(n, n, A)`` their logits (tie-breaks).
    """
    n = len(visible)
    rows = np.arange(n)
    e_next = np.where(moves >= 0, moves, rows[:, None])[rows[:, None], greedy["evader"]]
    p_cell = np.where(replies >= 0, replies, rows[:, None])
    p_next = p_cell[rows[None, :], greedy["pursuer"]]
    U = rollout_values(visible, e_next, p_next, rollout)

    def after_reply(V: np.ndarray) -> np.ndarray:  # (n, n, 5) at (e', p): V after each reply, -inf if none
        return np.stack([np.where(replies[:, b][None, :] >= 0, V[:, p_cell[:, b]], -np.inf)
                         for b in range(replies.shape[1])], axis=-1)

    def after_move(P: np.ndarray) -> np.ndarray:  # (n, n, 4) at (e, p): P after each move, +inf if none
        return np.stack([np.where(moves[:, a][:, None] >= 0, P[np.maximum(moves[:, a], 0)], np.inf)
                         for a in range(moves.shape[1])], axis=-1)

    for _ in range(depth - 1):
        U = np.where(visible, 1.0 + after_move(after_reply(U).max(axis=-1)).min(axis=-1), 0.0)
    replied = after_reply(U)
    q = {"evader": -after_move(replied.max(axis=-1)), "pursuer": replied}  # both maximise q
    out = {}
    for agent in AGENTS:
        best = q[agent] == q[agent].max(axis=-1, keepdims=True)
        out[agent] = np.where(best, logits[agent], -np.inf).argmax(axis=-1)
    return out


class SearchPair:
    """Both players' networks on one map, with the lattice tables of the search.

    Args:
        nets: ``{"evader": net, "pursuer": net}``, each mapping the thesis observation ``(N, 4)``
            (unit coordinates; the evader's new position for the pursuer) to logits ``(N, A)``.
        grid: the map's grid (4 moves).
        visible: the cell game's ``(n, n)`` visibility ``[e, p]``.
        rule, sight_range: the game's visibility rule and range (for shifted lattices).
        pursuer_stay: whether the pursuer may stay.
        settings: depth and roll-out (:class:`SearchSettings`, depth >= 1).
    """

    def __init__(self, nets: Mapping[str, nn.Module], grid: Grid, visible: np.ndarray, rule: str, sight_range,
                 pursuer_stay: bool, settings: SearchSettings):
        if grid.moves != 4:
            raise ValueError(f"search plays the game of 4 moves (moves stay on a shifted lattice); this one has {grid.moves}")
        self.grid, self.settings = grid, settings.check()
        if settings.depth < 1:
            raise ValueError("search: depth 0 is the networks alone; a search needs depth >= 1")
        self.nets = {a: nets[a].eval() for a in AGENTS}
        self.visible = np.asarray(visible, dtype=bool)
        self.continuous = ContinuousVisibility(grid.map, rule, sight_range)
        self.moves, self.replies = grid.evader_next, pursuer_replies(grid, pursuer_stay)
        self.legal = _legal_masks(grid, pursuer_stay)
        self._cache: OrderedDict[tuple, dict[str, np.ndarray]] = OrderedDict()
        self.max_cached = int(min(MAX_CACHED, max(1, CACHE_BYTES // (2 * grid.n * grid.n))))

    def _network_tables(self, visible: np.ndarray, d_e: np.ndarray, d_p: np.ndarray) -> tuple[dict, dict]:
        """Each network's greedy actions and logits at every state of the lattice (evader: the visible ones)."""
        n, c = self.grid.n, self.grid.centres
        greedy, logits = {}, {}
        for agent in AGENTS:
            legal = self.legal[agent]
            A = N_ACTIONS[agent]
            where = visible if agent == "evader" else np.ones((n, n), dtype=bool)
            e, p = np.nonzero(where)
            obs = np.concatenate([c[e] + d_e, c[p] + d_p], axis=1).astype(np.float32)
            mask = legal[e] if agent == "evader" else legal[p]
            raw = batched_logits(self.nets[agent], torch.from_numpy(obs))
            lg = np.full((n, n, A), -np.inf)
            lg[e, p] = np.where(mask, raw, -np.inf)
            # unfilled rows (invisible evader states): any legal move, so the roll-out indices stay valid
            legal_rows = legal[:, None, :] if agent == "evader" else legal[None, :, :]
            lg = np.where(np.isneginf(lg) & legal_rows & ~where[..., None], 0.0, lg)
            logits[agent], greedy[agent] = lg, lg.argmax(axis=-1)
        return greedy, logits

    def lattice(self, d_e: np.ndarray, d_p: np.ndarray) -> dict[str, np.ndarray]:
        """Each player's search action ``(n, n)`` int8 on the lattice shifted by ``d_e`` / ``d_p``
        (unit coordinates; evader at ``(e, p)``, pursuer at ``(e', p)``; cached)."""
        key = tuple(np.round(np.concatenate([d_e, d_p]), OFFSET_DECIMALS).tolist())
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        d_e, d_p = np.asarray(key[:2]), np.asarray(key[2:])
        visible = self.visible if not any(key) else shifted_visibility(self.grid, self.continuous, d_e, d_p)
        greedy, logits = self._network_tables(visible, d_e, d_p)
        s = self.settings
        found = search_actions(visible, self.moves, self.replies, greedy, logits, s.depth, s.rollout)
        out = {a: found[a].astype(np.int8) for a in AGENTS}
        self._cache[key] = out
        if len(self._cache) > self.max_cached:
            self._cache.popitem(last=False)
        return out

    def act(self, agent: str, obs: np.ndarray) -> np.ndarray:
        """``(N,)`` search actions of ``agent`` for thesis observations ``obs`` ``(N, 4)``."""
        pts = np.asarray(obs, dtype=np.float64).reshape(-1, 2)
        cells = self.grid.points_to_cells(pts)
        if (cells < 0).any():
            raise ValueError("an observation lies outside the free space of the map")
        d = (pts - self.grid.centres[cells]).reshape(-1, 4)
        cells = cells.reshape(-1, 2)
        keys = np.round(d, OFFSET_DECIMALS)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        out = np.empty(len(cells), dtype=np.int64)
        for g, row in enumerate(uniq):
            sel = np.flatnonzero(inverse.reshape(-1) == g)
            table = self.lattice(row[:2], row[2:])[agent]
            out[sel] = table[cells[sel, 0], cells[sel, 1]]
        return out


class SearchNet(nn.Module):
    """One player of a :class:`SearchPair` read as a network: ``forward(obs (N, 4))`` -> logits
    ``(N, A)`` that are 1 at the search action and 0 elsewhere, so
    :class:`~learners.nets.NetPolicy` and the exact measurements read it as any network."""

    def __init__(self, pair: SearchPair, agent: str):
        super().__init__()
        self.pair, self.agent, self.n_actions = pair, agent, N_ACTIONS[agent]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        a = torch.from_numpy(self.pair.act(self.agent, obs.detach().numpy()))
        return nn.functional.one_hot(a, self.n_actions).float()


#: Search pairs kept for reuse: the evader and the pursuer of one game share one.
_PAIRS: OrderedDict[tuple, SearchPair] = OrderedDict()
_KEPT_PAIRS = 4


def search_settings(params: Mapping, source: str) -> SearchSettings:
    """The ``search`` / ``rollout`` fields of a policy spec (defaults 0 / 20); one-line ValueError when bad."""
    return SearchSettings(params.get("search", 0), params.get("rollout", 20)).check(source)


def checkpoint_files(root: Path, agent: str, both: bool) -> dict[str, Path]:
    """The checkpoint of each player that ``agent``'s policy reads: ``AGENT.safetensors`` in
    ``root`` (a folder) or ``root`` itself (a file); with ``both`` also the other player's,
    ``OTHER.safetensors`` beside it."""
    own = root / f"{agent}.safetensors" if root.is_dir() else root
    return {a: own if a == agent else own.with_name(f"{a}.safetensors") for a in AGENTS if both or a == agent}


def partner_hint(agent: str, player: str) -> str:
    """The words a missing-checkpoint error adds when ``agent``'s file is the partner of ``player``'s."""
    return "" if agent == player else f" (search reads the {agent}'s network, kept beside the {player}'s)"


def solution_players(nets: Mapping[str, nn.Module], sol: Solution, settings: SearchSettings) -> dict[str, SearchNet]:
    """Both players of ``nets`` playing the search on the game of ``sol`` (its grid, visibility and rules)."""
    pair = SearchPair(nets, sol.grid, sol.visible, sol.rule, sol.sight_range, sol.pursuer_stay, settings)
    return {a: SearchNet(pair, a) for a in AGENTS}


def shared_pair(nets: Mapping[str, nn.Module], key: tuple, grid: Grid, visible: np.ndarray, rules, pursuer_stay: bool,
                settings: SearchSettings) -> SearchPair:
    """The :class:`SearchPair` of ``nets`` on this game, reused while ``key`` (the networks'
    digests and the game) and ``settings`` are the same."""
    full = (key, grid.map.digest(), grid.res, rules.rule, rules.sight_range, bool(pursuer_stay), settings)
    pair = _PAIRS.get(full)
    if pair is None:
        pair = SearchPair(nets, grid, visible, rules.rule, rules.sight_range, bool(pursuer_stay), settings)
        _PAIRS[full] = pair
        if len(_PAIRS) > _KEPT_PAIRS:
            _PAIRS.popitem(last=False)
    _PAIRS.move_to_end(full)
    return pair
