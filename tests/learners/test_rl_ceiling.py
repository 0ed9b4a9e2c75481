"""The exact loop ceiling (best response to the loop evader) against played games."""

from __future__ import annotations

import pytest

from learners.nets import NetPolicy
from learners.rl.ceiling import CeilingPolicy, loop_ceiling
from learners.rl.evaluate import play_pursuer
from learners.rl.task import evaluation_states, load_task
from pe_game import thesis
from pe_game.policies import PolicyContext, make_policy
from tests.learners.rl_helpers import StayPolicy, net


@pytest.fixture(scope="module")
def env1():
    return load_task("env1")


@pytest.fixture(scope="module")
def env3():
    return load_task("env3")


def test_ceiling_on_cells_is_played_exactly_and_bounds_others(env1, env3):
    for task, n in ((env1, 80), (env3, 60)):
        states = evaluation_states(task, n=n, seed=5, positions="cells")
        ceil = loop_ceiling(task, states)
        assert play_pursuer(task, CeilingPolicy(task), states).tolist() == ceil.tolist()
        dmp = play_pursuer(
            task, make_policy("dmp", PolicyContext("pursuer", task.game.map, 1)), states
        )
        rnd = play_pursuer(task, NetPolicy(net(1), "pursuer", "net"), states)
        assert (ceil >= dmp).all() and (ceil >= rnd).all() and (ceil <= task.cap).all()


def test_ceiling_values(env1, env3):
    # env1 test states: the DMP pursuer scores 33, 33, 8, 8, 5, 33 (mean 20 = the thesis' footnote 6),
    # and nothing does better
    assert loop_ceiling(env1, env1.test_states).tolist() == [33, 33, 8, 8, 5, 33]
    dmp = make_policy("dmp", PolicyContext("pursuer", env1.game.map, 1))
    assert play_pursuer(env1, dmp, env1.test_states).mean() == pytest.approx(thesis.rl("env1")["dmp_test_mean"])
    assert loop_ceiling(env3, env3.test_states).tolist() == [101] * 7
    # every hand-picked state can be kept in view to the cap (the documented choice)
    assert (loop_ceiling(env1, env1.handpicked_states) == env1.cap).all()
    # env1 cell evaluation states all reach the cap; env3 (distance <= 3) averages about 94
    assert (loop_ceiling(env1, evaluation_states(env1, positions="cells")) == 33).all()
    assert 92 < loop_ceiling(env3, evaluation_states(env3, positions="cells")).mean() < 95


def test_ceiling_continuous_bounds_play(env1):
    states = evaluation_states(env1, n=40, seed=9)
    ceil = loop_ceiling(env1, states)
    for pol in (
        NetPolicy(net(2), "pursuer", "net"),
        make_policy("dmp", PolicyContext("pursuer", env1.game.map, 1)),
        StayPolicy(),
    ):
        assert (play_pursuer(env1, pol, states) <= ceil).all()
