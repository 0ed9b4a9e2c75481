"""Built-in policy kinds: ``dmp``, ``random``, ``loop``, ``python`` (and ``human``, in
:mod:`pe_game.policies.human`, which needs pygame; ``towards``, the scripted continuous-action
pursuer of :mod:`pe_game.policies.continuous`)."""

from __future__ import annotations

import importlib
import importlib.util
from collections import deque

import numpy as np

from pe_game.dmp import evader_dmp, pursuer_dmp
from pe_game.grid import EVADER_DELTAS, Grid
from pe_game.policies.base import PolicyContext, PolicyError
from pe_game.policies.continuous import make_towards


def _reject_unknown(params: dict, allowed: set[str], ctx: PolicyContext, kind: str) -> None:
    extra = sorted(set(params) - allowed)
    if extra:
        raise PolicyError(
            f"{ctx.source}: policy kind {kind!r} has no parameter {extra[0]!r} "
            f"(allowed: {', '.join(sorted(allowed)) or 'none'})"
        )


class DMPPolicy:
    """The deterministic motion policy of the solved table (see :mod:`pe_game.dmp`).

    ``offsets="cell"`` (default, the thesis): continuous positions are mapped to the free subcell
    that contains them (:meth:`~pe_game.grid.Grid.points_to_cells`), so off-centre states play
    the DMP of their cell. ``offsets="exact"`` (beyond the thesis): off-centre states play the DMP
    of their own shifted-lattice game (:mod:`pe_game.offset_game`), which is optimal in the
    continuous game; one small solve per offset pair, so meant for resolution-1 maps.
    """

    def __init__(self, ctx: PolicyContext, offsets: str = "cell"):
        if offsets not in ("cell", "exact"):
            raise PolicyError(f"{ctx.source}: dmp parameter 'offsets' = {offsets!r}: must be 'cell' or 'exact'")
        self.agent = ctx.agent
        self.name = f"DMP-{ctx.agent}" + ("-exact-offsets" if offsets == "exact" else "")
        self.solution = ctx.solution
        self.grid = self.solution.grid
        self.offset_games = None
        self._table: np.ndarray | None = None  # (G, n, n) actions per offset game, grown on demand
        if offsets == "exact":
            from pe_game.offset_game import shared_offset_games

            self.offset_games = shared_offset_games(self.solution)

    def reset(self, n_games: int, seed: int | None = None) -> None:
        pass

    def _decide(self, sol, e: np.ndarray, p: np.ndarray) -> np.ndarray:
        return evader_dmp(sol, e, p) if self.agent == "evader" else pursuer_dmp(sol, e, p)

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        e = self.grid.points_to_cells(obs[:, 0:2])
        p = self.grid.points_to_cells(obs[:, 2:4])
        if (e < 0).any() or (p < 0).any():
            bad = obs[(e < 0) | (p < 0)][0]
            raise PolicyError(f"{self.name}: observation {bad.tolist()} lies outside the free space")
        if self.offset_games is None:
            return self._decide(self.solution, e, p)
        groups = self.offset_games.group_ids(obs[:, 0:2], obs[:, 2:4], e, p)
        return self._action_table(groups)[groups, e, p]

    def _action_table(self, groups: np.ndarray) -> np.ndarray:
        """``(G, n, n)`` int8: this agent's DMP action in every state of each offset game."""
        count = self.offset_games.count
        table = self._table
        if table is None or len(table) < count:
            n = self.grid.n
            e_all, p_all = np.repeat(np.arange(n), n), np.tile(np.arange(n), n)
            start = 0 if table is None else len(table)
            new = [self._decide(self.offset_games.by_id(g), e_all, p_all).reshape(n, n).astype(np.int8)
                   for g in range(start, count)]
            table = np.concatenate(([table] if table is not None else []) + [np.stack(new)])
            self._table = table
        return table


class RandomPolicy:
    """Uniform over the legal actions (the mask), seeded by ``reset(seed=...)``."""

    def __init__(self, ctx: PolicyContext, seed: int | None = None):
        self.agent = ctx.agent
        self.name = f"random-{ctx.agent}"
        self._seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, n_games: int, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(self._seed if seed is None else seed)

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        legal = np.asarray(mask) > 0
        legal = np.where(legal.any(axis=1, keepdims=True), legal, True)
        u = self.rng.random(legal.shape)
        return np.argmax(np.where(legal, u, -1.0), axis=1).astype(np.int64)

    def action_probs(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """``(N, A)`` float64: uniform over the legal actions (over all if none is legal), as ``act`` samples."""
        legal = np.asarray(mask) > 0
        legal = np.where(legal.any(axis=1, keepdims=True), legal, True)
        return legal / legal.sum(axis=1, keepdims=True)


def validate_loop(grid: Grid, loop, source: str) -> np.ndarray:
    """Check a closed evader loop of ``[row, col]`` subcells; returns cell numbers."""
    if not isinstance(loop, list) or len(loop) < 2:
        raise PolicyError(f"{source}: field 'loop' = {loop!r}: a list of at least 2 [row, col] cells")
    cells = []
    for i, c in enumerate(loop):
        if not (isinstance(c, list | tuple) and len(c) == 2 and all(isinstance(v, int) for v in c)):
            raise PolicyError(f"{source}: field 'loop[{i}]' = {c!r}: a cell is [row, col] integers")
        idx = int(grid.index_of_cells(np.array(c)))
        if idx < 0:
            raise PolicyError(f"{source}: field 'loop[{i}]' = {list(c)}: not a free cell of {grid.map.name} at res {grid.res}")
        cells.append(idx)
    for i in range(len(loop)):
        a, b = np.array(loop[i]), np.array(loop[(i + 1) % len(loop)])
        if np.abs(a - b).sum() != 1:
            raise PolicyError(
                f"{source}: field 'loop[{(i + 1) % len(loop)}]' = {list(b)}: not 4-adjacent to loop[{i}] = {list(a)} "
                "(the loop must be 4-connected and closed)"
            )
    return np.array(cells, dtype=np.int64)


class LoopPolicy:
    """An evader that walks a fixed closed loop of cells, one cell per time step (thesis ch. 5).

    Each game keeps its place on the loop; it starts at the first occurrence of its cell. An
    evader that is off the loop walks a shortest path to the nearest loop cell first.
    """

    def __init__(self, ctx: PolicyContext, loop):
        if ctx.agent != "evader":
            raise PolicyError(f"{ctx.source}: policy kind 'loop' plays the evader only, not the {ctx.agent}")
        self.agent = "evader"
        self.name = "loop-evader"
        self.grid = ctx.grid
        self.loop = validate_loop(self.grid, loop, ctx.source)
        first = {}
        for i, c in enumerate(self.loop.tolist()):
            first.setdefault(c, i)
        self.first_index = np.full(self.grid.n, -1, dtype=np.int64)
        for c, i in first.items():
            self.first_index[c] = i
        self.toward_loop = self._toward_loop()
        self.phase = np.zeros(0, dtype=np.int64)

    def _toward_loop(self) -> np.ndarray:
        """Per cell, the evader action that starts a shortest path to the loop (-1 on it)."""
        g = self.grid
        action = np.full(g.n, -1, dtype=np.int64)
        dist = np.full(g.n, -1, dtype=np.int64)
        queue = deque()
        for c in set(self.loop.tolist()):
            dist[c] = 0
            queue.append(c)
        while queue:
            c = queue.popleft()
            for a, nb in enumerate(g.evader_next[c]):
                if nb >= 0 and dist[nb] < 0:
                    dist[nb] = dist[c] + 1
                    # from nb, step back to c: the opposite of action a
                    action[nb] = (a + 2) % 4
                    queue.append(nb)
        return action

    def reset(self, n_games: int, seed: int | None = None) -> None:
        self.phase = np.full(n_games, -1, dtype=np.int64)

    def act(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        if len(self.phase) != len(obs):
            self.reset(len(obs))
        cells = self.grid.points_to_cells(obs[:, 0:2])
        L = len(self.loop)
        on_phase = (self.phase >= 0) & (self.loop[np.maximum(self.phase, 0)] == cells)
        resync = ~on_phase
        self.phase[resync] = self.first_index[np.maximum(cells[resync], 0)]
        on_loop = self.phase >= 0
        target = self.loop[(np.maximum(self.phase, 0) + 1) % L]
        delta = self.grid.cells[target] - self.grid.cells[np.maximum(cells, 0)]
        match = (delta[:, None, :] == EVADER_DELTAS[None]).all(axis=-1)
        loop_action = np.argmax(match, axis=1)
        actions = np.where(on_loop, loop_action, self.toward_loop[np.maximum(cells, 0)])
        self.phase = np.where(on_loop, (self.phase + 1) % L, -1)
        return np.maximum(actions, 0).astype(np.int64)


def make_dmp(params: dict, ctx: PolicyContext):
    """Deterministic motion policy of the exact table (thesis eqs. 3.1-3.5)."""
    _reject_unknown(params, {"offsets"}, ctx, "dmp")
    return DMPPolicy(ctx, params.get("offsets", "cell"))


def make_random(params: dict, ctx: PolicyContext):
    """Uniform random over legal actions; parameter ``seed`` (optional)."""
    _reject_unknown(params, {"seed"}, ctx, "random")
    seed = params.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise PolicyError(f"{ctx.source}: field 'seed' = {seed!r}: policy kind 'random' needs a non-negative integer seed")
    return RandomPolicy(ctx, seed)


def make_loop(params: dict, ctx: PolicyContext):
    """Evader on a fixed closed loop; parameter ``loop`` = list of [row, col] cells at the game's res."""
    _reject_unknown(params, {"loop"}, ctx, "loop")
    if "loop" not in params:
        raise PolicyError(f"{ctx.source}: policy kind 'loop' needs a 'loop' list of [row, col] cells")
    return LoopPolicy(ctx, params["loop"])


def make_python(params: dict, ctx: PolicyContext):
    """Any Python factory: ``callable = "package.module:function"`` or ``"path/file.py:function"``,
    called as ``function(params, ctx)``; the other parameters are passed in ``params``."""
    target = params.get("callable")
    if not isinstance(target, str) or ":" not in target:
        raise PolicyError(f"{ctx.source}: policy kind 'python' needs callable = 'module:function', got {target!r}")
    if not ctx.allow_code:
        raise PolicyError(
            f"{ctx.source}: policy kind 'python' would import and run {target!r}; a scenario file runs "
            "code only when allowed: pass --allow-python or set PE_GAME_ALLOW_PYTHON=1"
        )
    mod_name, _, func_name = target.rpartition(":")
    try:
        if mod_name.endswith(".py"):
            path = ctx.resolve(mod_name)
            if not path.exists():
                raise PolicyError(f"{ctx.source}: field 'callable' = {target!r}: file {path} not found")
            spec = importlib.util.spec_from_file_location(path.stem, path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        else:
            module = importlib.import_module(mod_name)
        func = getattr(module, func_name)
    except (ImportError, AttributeError) as exc:
        raise PolicyError(f"{ctx.source}: field 'callable' = {target!r}: {exc}") from None
    rest = {k: v for k, v in params.items() if k != "callable"}
    if not callable(func):
        raise PolicyError(f"{ctx.source}: field 'callable' = {target!r}: {func_name} is not a function")
    try:
        policy = func(rest, ctx)
    except TypeError as exc:
        raise PolicyError(
            f"{ctx.source}: field 'callable' = {target!r}: calling it as factory(params, ctx) failed ({exc})"
        ) from None
    for attr in ("act", "reset", "agent", "name"):
        if not hasattr(policy, attr):
            raise PolicyError(f"{ctx.source}: {target} returned {policy!r}, which has no {attr!r} (see pe_game.policies.Policy)")
    return policy


def _make_human(params: dict, ctx: PolicyContext):
    """A person at the keyboard of the pygame window (arrow keys; space = stay)."""
    from pe_game.policies.human import make_human

    return make_human(params, ctx)


#: The built-in policy kinds by name (the registry starts from this table).
BUILTIN_KINDS = {
    "dmp": make_dmp,
    "random": make_random,
    "loop": make_loop,
    "python": make_python,
    "human": _make_human,
    "towards": make_towards,
}
