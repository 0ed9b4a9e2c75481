"""The settings of a min-max RL run: one frozen dataclass, checked field by field."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from learners.config import check_integer
from learners.nets import INPUT_MODES
from pe_game.analysis.exploit import DEFAULT_HORIZON
from pe_game.rules import Rules, RulesError
from pe_game.solver import resolve_rules


class MinimaxError(ValueError):
    """Bad min-max settings, network or run folder; the message says what to fix."""


@dataclass(frozen=True)
class MinimaxConfig:
    """Settings of a min-max RL run (the defaults are the reported ones).

    Attributes:
        map: built-in map name or map TOML path (the command's MAP argument).
        res: grid resolution of the game.
        rule: visibility rule of the game (thesis or interior).
        pursuer_stay: the pursuer may stay in place.
        moves: connectivity of both players, 4 or 8 (None = the map file's [rules], else 4); with 8 the networks have 8 / 9 outputs, the shifted-lattice games (train_offsets, offset_games) are not played (they are exact for 4 moves only).
        rounds: total rounds (>= 1); a resumed run continues up to this many.
        max_seconds: stop after this much training time (seconds, the oracle's measuring time not counted) even before rounds; None = no limit (a run stopped by time is not reproducible to the round).
        games: self-play games per round that add visited states to the training set.
        game_steps: longest such game (time steps).
        train_offsets: shifted-lattice games (offsets drawn as perturbed starts are, from the run's seed) trained on beside the cell game; 0 = the cell game only.
        explore: probability that a player's move in those games is uniform over its legal moves instead of greedy.
        gamma: discount per time step: a network's output is the value 1 - gamma^T of escape length T (pursuer as it is, evader negated).
        nstep: greedy self-play steps before a target bootstraps from the evader network (0 = plain one-step targets).
        steps: Adam steps per network per round.
        minibatch: states per Adam step.
        lr: Adam learning rate of both networks.
        hidden, depth: width and number of hidden layers of both networks.
        inputs: network input mode (raw = thesis inputs; relative = scaled coordinates plus the evader-minus-pursuer offset; subcell = relative plus each coordinate's offset inside its subcell).
        measure_every: rounds between two exact measurements (curve points, checkpoint choice).
        horizon: H in time steps of the measured exploitability (the H-step game).
        offset_games: shifted-lattice games (perturbed starts, never trained on) the greedy pair is also measured in, exactly; 0 = none.
        offset_every: measurements between two off-centre ones (the last measurement always has one).
        offset_seed: seed of the perturbed starts of the off-centre games.
        seed: seed of every random number (round k draws from numpy default_rng([seed, k])).
        threads: torch CPU threads during the run (1 is fastest for these small batches).
    """

    map: str = "env1"
    res: int = 1
    rule: str = "thesis"
    pursuer_stay: bool = True
    moves: int | None = None
    rounds: int = 150
    max_seconds: float | None = None
    games: int = 256
    game_steps: int = 20
    train_offsets: int = 0
    explore: float = 0.3
    gamma: float = 0.9
    nstep: int = 0
    steps: int = 30
    minibatch: int = 256
    lr: float = 1e-3
    hidden: int = 256
    depth: int = 4
    inputs: str = "relative"
    measure_every: int = 10
    horizon: int = DEFAULT_HORIZON
    offset_games: int = 32
    offset_every: int = 5
    offset_seed: int = 0
    seed: int = 0
    threads: int = 1

    def validate(self) -> MinimaxConfig:
        """Check every field; raises :class:`MinimaxError` naming the field and its value."""
        for name in ("res", "rounds", "games", "game_steps", "steps", "minibatch", "hidden", "depth",
                     "measure_every", "horizon", "threads", "offset_every"):
            check_integer(self, name, 1, None, MinimaxError)
        for name in ("seed", "nstep", "offset_games", "offset_seed", "train_offsets"):
            check_integer(self, name, 0, None, MinimaxError)
        _number(self, "explore", 0.0, 1.0, True)
        _number(self, "gamma", 0.0, 1.0, False)
        if self.lr is None or _bad_number(self.lr) or self.lr <= 0:
            raise MinimaxError(f"lr {self.lr!r}: must be a positive number")
        if self.max_seconds is not None and (_bad_number(self.max_seconds) or self.max_seconds <= 0):
            raise MinimaxError(f"max_seconds {self.max_seconds!r}: must be a positive number of seconds or none")
        if self.moves is not None and (isinstance(self.moves, bool) or self.moves not in (4, 8)):
            raise MinimaxError(f"moves {self.moves!r}: must be 4 or 8 (or none: the map file's)")
        if self.inputs not in INPUT_MODES:
            raise MinimaxError(f"inputs {self.inputs!r}: must be one of {', '.join(INPUT_MODES)}")
        return self

    def identity(self) -> dict:
        """The settings a resumed run must share: all but ``rounds``, ``max_seconds`` and ``threads``
        (``moves`` only when given, so the default game's identity is what it was without it)."""
        d = asdict(self)
        for k in ("rounds", "max_seconds", "threads"):
            d.pop(k)
        if d["moves"] is None:
            d.pop("moves")
        return d

    def rules(self, game_map) -> Rules:
        """The rules played on ``game_map``: the map file's ``[rules]`` with ``rule``,
        ``pursuer_stay`` and ``moves`` applied; a slip, several pursuers or a sight range are one
        :class:`MinimaxError` line."""
        rules = resolve_rules(game_map, None, self.rule, self.pursuer_stay)
        if self.moves is not None:
            rules = rules.with_(moves=self.moves)
        try:
            rules.require_table_game("min-max players", f"map {game_map.name}")
        except RulesError as exc:
            raise MinimaxError(str(exc)) from None
        if rules.sight_range is not None:
            raise MinimaxError(f"map {game_map.name}: key 'range' = {rules.sight_range}: min-max players are "
                               "trained without a sight range")
        return rules


def _bad_number(v) -> bool:
    return isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)


def _number(cfg: MinimaxConfig, name: str, low: float, high: float, closed: bool) -> None:
    v = getattr(cfg, name)
    inside = (low <= v <= high) if closed else (low < v < high)
    if _bad_number(v) or not inside:
        where = f"[{low:g}, {high:g}]" if closed else f"({low:g}, {high:g})"
        raise MinimaxError(f"{name} {v!r}: must be a number in {where}")
