"""The H-step pursuit-evasion game of a solved cell game as an OpenSpiel (pyspiel) Python game.

A chance node draws a start state uniformly from a given list of visible cell states; then the
evader (player 0) and the pursuer (player 1) alternate, the evader first, each with the moves
of the solved game (the evader must move; the pursuer picks among the replies). After each
pursuer move one time step has passed; the game ends when sight is lost or after ``H`` steps.
The pursuer receives ``min(T, H)`` (``T``: the time step in which sight is lost), the evader its
negative. Independent of ``pe_game.analysis.exploit``: only the solved tables are shared.

States (and information states: the game is perfect-information and Markov) are named by the
phase, both cells and the time, so tabular policies stay small.
"""

from __future__ import annotations

import numpy as np
import pyspiel
from open_spiel.python import policy as policy_lib

EVADER, PURSUER = 0, 1


def _legal(allowed_next: np.ndarray, grid_next: np.ndarray) -> list[list[int]]:
    """Per cell, the action ids whose grid result is a move of the solved game."""
    out = []
    for cell, row in enumerate(grid_next.tolist()):
        res = [c if c >= 0 else cell for c in row]
        allowed = set(allowed_next[cell][allowed_next[cell] >= 0].tolist())
        out.append([a for a, c in enumerate(res) if c in allowed])
    return out


class _Shared:
    """Tables every state of one game reads; copying a state shares them."""

    def __init__(self, **tables):
        self.__dict__.update(tables)

    def __deepcopy__(self, memo):
        return self


class PursuitGame(pyspiel.Game):
    """The H-step game of ``solution`` from the uniform distribution over ``starts`` ``[(e, p)]``."""

    def __init__(self, solution, starts: list[tuple[int, int]], horizon: int, params=None):
        grid = solution.grid
        self.tables = _Shared(
            starts=[(int(e), int(p)) for e, p in starts],
            horizon=int(horizon),
            visible=solution.visible.tolist(),
            evader_actions=_legal(solution.evader_next, grid.evader_next),
            pursuer_actions=_legal(solution.replies, grid.pursuer_next),
            evader_result=[[c if c >= 0 else i for c in r] for i, r in enumerate(grid.evader_next.tolist())],
            pursuer_result=[[c if c >= 0 else i for c in r] for i, r in enumerate(grid.pursuer_next.tolist())],
        )
        self.starts, self.horizon = self.tables.starts, self.tables.horizon
        game_type = pyspiel.GameType(
            short_name="python_pe_game_test",
            long_name="pe-game H-step pursuit-evasion (test wrapper)",
            dynamics=pyspiel.GameType.Dynamics.SEQUENTIAL,
            chance_mode=pyspiel.GameType.ChanceMode.EXPLICIT_STOCHASTIC,
            information=pyspiel.GameType.Information.PERFECT_INFORMATION,
            utility=pyspiel.GameType.Utility.ZERO_SUM,
            reward_model=pyspiel.GameType.RewardModel.TERMINAL,
            max_num_players=2,
            min_num_players=2,
            provides_information_state_string=True,
            provides_information_state_tensor=False,
            provides_observation_string=False,
            provides_observation_tensor=False,
            parameter_specification={},
        )
        info = pyspiel.GameInfo(
            num_distinct_actions=5,
            max_chance_outcomes=len(self.starts),
            num_players=2,
            min_utility=-float(horizon),
            max_utility=float(horizon),
            utility_sum=0.0,
            max_game_length=2 * self.horizon,
        )
        super().__init__(game_type, info, params or {})

    def new_initial_state(self):
        return PursuitState(self, self.tables)

    def make_py_observer(self, iig_obs_type=None, params=None):
        return _Observer()


class _Observer:
    """Information-state strings: the state's name (perfect information, Markov)."""

    def __init__(self):
        self.tensor = np.zeros(0, np.float32)
        self.dict = {}

    def set_from(self, state, player):
        pass

    def string_from(self, state, player):
        return str(state)


class PursuitState(pyspiel.State):
    def __init__(self, game: PursuitGame, tables: _Shared):
        super().__init__(game)
        self.g = tables
        self.e = self.p = -1
        self.t = 0
        self.phase = "chance"  # chance -> evader -> pursuer -> evader ... -> over
        self.payoff = 0.0

    def current_player(self):
        if self.phase == "over":
            return pyspiel.PlayerId.TERMINAL
        if self.phase == "chance":
            return pyspiel.PlayerId.CHANCE
        return EVADER if self.phase == "evader" else PURSUER

    def _legal_actions(self, player):
        if player == EVADER:
            return list(self.g.evader_actions[self.e])
        return list(self.g.pursuer_actions[self.p])

    def chance_outcomes(self):
        k = len(self.g.starts)
        return [(i, 1.0 / k) for i in range(k)]

    def _apply_action(self, action):
        if self.phase == "chance":
            self.e, self.p = self.g.starts[action]
            self.phase = "evader"
        elif self.phase == "evader":
            self.e = self.g.evader_result[self.e][action]
            self.phase = "pursuer"
        else:
            self.p = self.g.pursuer_result[self.p][action]
            self.t += 1
            if not self.g.visible[self.e][self.p] or self.t == self.g.horizon:
                self.payoff = float(self.t)
                self.phase = "over"
            else:
                self.phase = "evader"

    def _action_to_string(self, player, action):
        return f"{player}:{action}"

    def is_terminal(self):
        return self.phase == "over"

    def returns(self):
        return [-self.payoff, self.payoff] if self.phase == "over" else [0.0, 0.0]

    def __str__(self):
        return f"{self.phase} e={self.e} p={self.p} t={self.t}"


def tabular_policy(game: PursuitGame, evader_probs: np.ndarray, pursuer_probs: np.ndarray):
    """A ``TabularPolicy`` from cell tables ``evader[a, e, p]`` and ``pursuer[b, e', p]``.

    Decision states outside a table's support (pursuer states where every move loses sight)
    play uniformly over the legal actions.
    """
    from open_spiel.python.algorithms.get_all_states import get_all_states

    states = get_all_states(game, include_terminals=False, include_chance_states=False, to_string=str)
    pol = policy_lib.TabularPolicy(game, states=states)
    tab = game.tables
    for key, idx in pol.state_lookup.items():
        phase, e, p = key.split()[0], int(key.split()[1][2:]), int(key.split()[2][2:])
        table = evader_probs if phase == "evader" else pursuer_probs
        legal = tab.evader_actions[e] if phase == "evader" else tab.pursuer_actions[p]
        row = np.zeros(pol.action_probability_array.shape[1])
        row[legal] = table[legal, e, p]
        if row.sum() <= 0:
            row[legal] = 1.0
        pol.action_probability_array[idx] = row / row.sum()
    return pol
