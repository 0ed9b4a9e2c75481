"""What the learners see of the game: its simulator on the cell centres, self-play games, and the
minimax Bellman targets built from them.

Nothing here reads the escape table ``E``, a best response or a DMP: the simulator is the
visibility of every pair of cell centres (:func:`pe_game.visibility.visibility_table`) and the two
move tables (:func:`pe_game.solver.evader_moves`, :func:`pe_game.solver.pursuer_replies`), i.e.
the rules of the game.

**Values.** A state's value is ``u = 1 - gamma^T`` for escape length ``T`` (time steps; ``u = 1``
when sight is kept forever): one reward ``1 - gamma`` per time step in sight, discounted. ``u`` is
increasing in ``T``, so in this deterministic game of perfect information the min-max play of
``u`` is the min-max play of ``T``. The networks' outputs are action values:

* pursuer ``Q_p(e', p, b)``: the value after its move ``b`` (``-0.1`` for a move that is not a
  reply of the game, below every legal value ``>= 1 - gamma``);
* evader ``-Q_e(e, p, a)``: the negated value after its move ``a`` (``-1.1`` for an illegal
  move), so that the argmax of both networks is each player's choice.

**Targets** (minimax Bellman, pure actions: the evader moves first and the pursuer sees its move,
so no inner LP). With ``G(e, p)`` the value of an evader state read off the current networks,

* ``Q_p(e', p, b) <- (1 - gamma) + gamma * vis(e', p_b) * G(e', p_b)``,
* ``Q_e(e, p, a) <- max_b [(1 - gamma) + gamma * vis(e_a, p_b) * G(e_a, p_b)]``: the pursuer's
  reply to each evader move is enumerated with the simulator (one step of lookahead),

where ``G = min_a Q_e`` of the evader network (``nstep = 0``), or the return of ``nstep`` greedy
self-play steps of both networks, then that bootstrap (``nstep > 0``). The greedy choices along
those games are read off one forward pass of each network over all cell states, the same
actions the networks would take step by step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from learners.batching import batched_logits
from pe_game.grid import Grid
from pe_game.solver import evader_moves, pursuer_replies
from pe_game.visibility import ContinuousVisibility, visibility_table

#: Target of a pursuer output that is not a reply of the game, and of an illegal evader output.
PURSUER_OFF, EVADER_OFF = -0.1, -1.1


@dataclass
class CellModel:
    """The simulator on the cell centres, or on a shifted lattice, and its decision states.

    ``visible`` ``(n, n)`` bool (evader cell, pursuer cell); ``e_next`` ``(n, A_e)`` evader moves
    (-1 illegal); ``p_next`` ``(n, A_p)`` pursuer replies (-1 not a reply), ``A_e, A_p`` = 4, 5
    (8, 9 on a grid with ``moves = 8``: the tables are the grid's); ``evader_states``
    ``(N_e, 2)`` the visible pairs ``(e, p)``; ``pursuer_states`` ``(N_p, 2)`` the pairs
    ``(e', p)`` an evader move leads to from a visible pair; ``e_pos`` / ``p_pos`` float32
    ``(n, 2)`` each player's position in each cell: the centres, plus the player's offset in a
    shifted-lattice game (moves are one subcell long, so a game started off the centres stays on
    its shifted lattices; moves are legal exactly as between the cells, only visibility changes).
    """

    grid: Grid
    visible: np.ndarray
    e_next: np.ndarray
    p_next: np.ndarray
    evader_states: np.ndarray
    pursuer_states: np.ndarray
    e_pos: torch.Tensor
    p_pos: torch.Tensor

    @classmethod
    def of(cls, grid: Grid, rule: str, pursuer_stay: bool, offset: np.ndarray | None = None) -> CellModel:
        """The cell game, or with ``offset`` ``(4,)`` = evader ``(dy, dx)``, pursuer ``(dy, dx)``
        (each within half a subcell) the shifted-lattice game, its visibility by the continuous
        line-of-sight test (:class:`~pe_game.visibility.ContinuousVisibility`)."""
        e_pos = p_pos = grid.centres
        if offset is None:
            vis = visibility_table(grid, rule).visible
        else:
            e_pos, p_pos = grid.centres + offset[:2], grid.centres + offset[2:]
            n = grid.n
            ii, jj = np.repeat(np.arange(n), n), np.tile(np.arange(n), n)
            vis = ContinuousVisibility(grid.map, rule).visible(p_pos[jj], e_pos[ii]).reshape(n, n)
        e_next, p_next = evader_moves(grid), pursuer_replies(grid, pursuer_stay)
        ei, pi = np.nonzero(vis)
        reach = np.zeros_like(vis)
        for a in range(e_next.shape[1]):
            ok = e_next[ei, a] >= 0
            reach[e_next[ei[ok], a], pi[ok]] = True
        pos = [torch.tensor(x, dtype=torch.float32) for x in (e_pos, p_pos)]
        return cls(grid, vis, e_next, p_next, np.stack([ei, pi], 1), np.argwhere(reach), *pos)

    @property
    def n(self) -> int:
        return self.grid.n

    def obs(self, states: np.ndarray) -> torch.Tensor:
        """The thesis input ``[e_y, e_x, p_y, p_x]`` float32 ``(N, 4)`` of cell pairs ``(N, 2)``."""
        return torch.cat([self.e_pos[states[:, 0]], self.p_pos[states[:, 1]]], dim=1)


@dataclass
class Greedy:
    """Both networks read once on all decision states: greedy actions ``(n, n)`` int64 (evader on
    the evader states, pursuer on the pursuer states) and the evader network's value ``G_0``
    ``(n, n)`` in ``[0, 1]`` on the evader states (0 elsewhere)."""

    evader: np.ndarray
    pursuer: np.ndarray
    value: np.ndarray

    @classmethod
    def read(cls, model: CellModel, evader: nn.Module, pursuer: nn.Module) -> Greedy:
        n = model.n
        es, ps = model.evader_states, model.pursuer_states
        ge, gp = np.zeros((n, n), dtype=np.int64), np.zeros((n, n), dtype=np.int64)
        value = np.zeros((n, n))
        out = np.where(model.e_next[es[:, 0]] >= 0, batched_logits(evader, model.obs(es)), -np.inf)
        ge[es[:, 0], es[:, 1]] = out.argmax(1)
        value[es[:, 0], es[:, 1]] = np.clip(-out.max(1), 0.0, 1.0)
        out = np.where(model.p_next[ps[:, 1]] >= 0, batched_logits(pursuer, model.obs(ps)), -np.inf)
        gp[ps[:, 0], ps[:, 1]] = out.argmax(1)
        return cls(ge, gp, value)


def rollout_values(model: CellModel, greedy: Greedy, gamma: float, nstep: int) -> np.ndarray:
    """``G`` ``(n, n)`` on the evader states: ``nstep`` greedy self-play steps of both networks
    from every evader state (reward ``1 - gamma`` per step in sight), then ``gamma^nstep`` times
    the evader network's value where sight is still held; 0 off the evader states."""
    es = model.evader_states
    e, p = es[:, 0].copy(), es[:, 1].copy()
    alive = np.ones(len(e), dtype=bool)
    ret, disc = np.zeros(len(e)), 1.0
    for _ in range(nstep):
        e = model.e_next[e, greedy.evader[e, p]]
        p = model.p_next[p, greedy.pursuer[e, p]]
        ret += alive * disc * (1.0 - gamma)
        disc *= gamma
        alive &= model.visible[e, p]
    out = np.zeros((model.n, model.n))
    out[es[:, 0], es[:, 1]] = ret + alive * disc * greedy.value[e, p]
    return out


def _after_reply(model: CellModel, e: np.ndarray, p: np.ndarray, G: np.ndarray, gamma: float) -> np.ndarray:
    """``(..., A_p)`` value after each pursuer reply from cells ``p`` (evader at ``e``, already
    moved); ``-inf`` where the reply does not exist."""
    nxt = model.p_next[p]
    legal = nxt >= 0
    to = np.where(legal, nxt, p[..., None])
    ee = np.broadcast_to(e[..., None], to.shape)
    q = (1.0 - gamma) + gamma * model.visible[ee, to] * G[ee, to]
    return np.where(legal, q, -np.inf)


def targets(model: CellModel, G: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """The regression targets ``(evader (N_e, A_e), pursuer (N_p, A_p))`` float32 of all decision
    states (module docstring), in the networks' output orientation."""
    ps = model.pursuer_states
    qp = _after_reply(model, ps[:, 0], ps[:, 1], G, gamma)
    yp = np.where(np.isfinite(qp), qp, PURSUER_OFF)
    es = model.evader_states
    moves = model.e_next[es[:, 0]]
    legal = moves >= 0
    to = np.where(legal, moves, es[:, 0:1])
    qe = _after_reply(model, to, np.broadcast_to(es[:, 1:2], to.shape), G, gamma).max(axis=-1)
    ye = np.where(legal, -qe, EVADER_OFF)
    return ye.astype(np.float32), yp.astype(np.float32)


def train_offsets(res: int, count: int, seed: int) -> np.ndarray:
    """``(count, 4)`` offsets of the shifted-lattice games trained on: Gaussian, sd ``1 / (4 r)``
    per coordinate (as perturbed starts are drawn), clipped to 0.45 of a subcell, from
    ``default_rng([seed, 2**31])`` (a stream no round uses)."""
    d = np.random.default_rng([seed, 2**31]).normal(0.0, 0.25 / res, size=(count, 4))
    return np.clip(d, -0.45 / res, 0.45 / res)


def play(model: CellModel, greedy: Greedy, games: int, steps: int, explore: float,
         rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Self-play games from uniform visible cell states, each move uniform over the legal ones
    with probability ``explore``, else greedy; returns the indices into
    ``model.evader_states`` / ``model.pursuer_states`` of the decision states they visit."""
    n = model.n
    es_index = np.full((n, n), -1, dtype=np.int64)
    es_index[model.evader_states[:, 0], model.evader_states[:, 1]] = np.arange(len(model.evader_states))
    ps_index = np.full((n, n), -1, dtype=np.int64)
    ps_index[model.pursuer_states[:, 0], model.pursuer_states[:, 1]] = np.arange(len(model.pursuer_states))
    start = model.evader_states[rng.integers(len(model.evader_states), size=games)]
    e, p = start[:, 0].copy(), start[:, 1].copy()
    seen_e, seen_p = [], []
    for _ in range(steps):
        if not len(e):
            break
        seen_e.append(es_index[e, p])
        e = model.e_next[e, _choose(model.e_next[e] >= 0, greedy.evader[e, p], explore, rng)]
        seen_p.append(ps_index[e, p])
        p = model.p_next[p, _choose(model.p_next[p] >= 0, greedy.pursuer[e, p], explore, rng)]
        keep = model.visible[e, p]
        e, p = e[keep], p[keep]
    return np.unique(np.concatenate(seen_e)), np.unique(np.concatenate(seen_p))


def _choose(legal: np.ndarray, greedy: np.ndarray, explore: float, rng: np.random.Generator) -> np.ndarray:
    """Greedy actions, replaced with probability ``explore`` by a uniform legal one."""
    u = rng.random(legal.shape) * legal
    uniform = u.argmax(axis=1)
    return np.where(rng.random(len(greedy)) < explore, uniform, greedy)
