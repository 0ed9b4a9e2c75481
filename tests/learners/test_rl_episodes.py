"""Pursuer RL (thesis chapter 5): schedule, returns, loss, batched episodes, behaviour rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from learners.nets import NetPolicy, greedy_actions
from learners.rl.episodes import (
    Behaviour,
    LoopEpisodes,
    collect,
    discounted_returns,
    epsilon,
    evaluate_greedy,
    make_actor,
    reinforce_loss,
)
from learners.rl.evaluate import play_pursuer, time_in_view
from learners.rl.task import evaluation_states, load_task
from pe_game.game import play
from pe_game.policies import PolicyContext, make_policy
from tests.learners.rl_helpers import StayPolicy, net, stay


@pytest.fixture(scope="module")
def env1():
    return load_task("env1")


def test_epsilon_schedule_matches_thesis_formula(env1):
    hp = env1.hyperparameters  # eps_max 1, eps_min 0.1, decay 0.001
    assert epsilon(0, hp) == pytest.approx(1.0)
    assert epsilon(1000, hp) == pytest.approx(0.431091, abs=1e-6)  # 0.1 + 0.9 / e
    e = epsilon(np.arange(0, 20000, 500), hp)
    assert np.all(np.diff(e) < 0) and e[-1] == pytest.approx(0.1, abs=1e-4)


def test_returns_by_hand():
    # two padded episodes: rewards 1, 1, 1, 0 (escape at the 4th step) and 1, 0
    r = torch.tensor([[1.0, 1.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    assert torch.allclose(discounted_returns(r, 0.5), torch.tensor([[1.75, 1.5, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0]]))
    assert discounted_returns(r, 0.99)[0, 0].item() == pytest.approx(1 + 0.99 + 0.99**2)


def test_loss_and_gradient_by_hand():
    # one decision, two legal actions with equal logits, action 0 taken, G = 2:
    # loss = -log(0.5) * 2, d loss / d logits = -G (onehot - p) = [-1, 1]
    z = torch.zeros(1, 2, requires_grad=True)
    lp = torch.log_softmax(z, dim=1)[:, :1]
    loss = reinforce_loss(lp, torch.tensor([[2.0]]), torch.tensor([[True]]))
    assert loss.item() == pytest.approx(2 * math.log(2))
    loss.backward()
    assert torch.allclose(z.grad, torch.tensor([[-1.0, 1.0]]))
    # padded steps contribute nothing; the batch mean divides by the number of episodes
    lp2 = torch.tensor([[-1.0, -2.0], [-3.0, -4.0]])
    G2 = torch.tensor([[1.0, 1.0], [2.0, 5.0]])
    valid = torch.tensor([[True, True], [True, False]])
    assert reinforce_loss(lp2, G2, valid).item() == pytest.approx(-(-1 - 2 - 6) / 2)


def test_tiny_episode_rewards_returns_loss(env1):
    """s0 with a pursuer that stays in its corner: in view after steps 1, 2, lost at step 3."""
    roll = collect(LoopEpisodes(env1), env1.s0[None], stay)
    assert roll.reward.tolist() == [[1.0, 1.0, 0.0]]
    assert roll.obs[0, 0].tolist() == [2.5, 1.5, 0.5, 0.5]  # evader already moved to the next loop cell
    G = discounted_returns(roll.reward, 0.99)
    assert G.tolist()[0] == pytest.approx([1.99, 1.0, 0.0])
    # the same game through pe_game.game.play: escape at step 3 = time in view 2
    loop = make_policy({"kind": "loop", "loop": env1.loop}, PolicyContext("evader", env1.game.map, 1))
    res = play(env1.game, loop, StayPolicy(), env1.s0[None, :2], env1.s0[None, 2:], env1.cap)
    assert res.escape.tolist() == [3] and time_in_view(res.escape, env1.cap).tolist() == [2]
    # loss of a uniform policy over the legal moves (stay, right, down at the corner): log(1/3)
    lin = torch.nn.Linear(4, 5)
    torch.nn.init.zeros_(lin.weight)
    torch.nn.init.zeros_(lin.bias)
    dist = make_actor(lin).get_dist(TensorDict(observation=roll.obs[0], action_mask=roll.mask[0], batch_size=[3]))
    lp = dist.log_prob(roll.action[0])[None]
    assert lp[0].tolist() == pytest.approx([math.log(1 / 3)] * 3)
    assert reinforce_loss(lp, G, roll.valid).item() == pytest.approx(-math.log(1 / 3) * 2.99)


@pytest.mark.parametrize("positions", ["continuous", "cells"])
def test_batched_episodes_match_play(env1, positions):
    """The training rollout (LoopEpisodes) is the fast twin of pe_game.game.play + LoopPolicy."""
    states = evaluation_states(env1, n=60, seed=3, positions=positions)
    n = net(7)
    fast = evaluate_greedy(env1, n, states)
    slow = play_pursuer(env1, NetPolicy(n, "pursuer", "net"), states)
    assert fast.tolist() == slow.tolist()


def test_alg3_explores_uniformly_over_legal_moves(env1):
    states = np.repeat(env1.s0[None], 400, axis=0)
    b = Behaviour("rmp", make_actor(net(0)), np.ones(400), np.random.default_rng(1))
    env = LoopEpisodes(env1)
    env.start(states)
    obs, mask = env.observe()
    a, mu, other = b(obs, mask)
    assert other.all() and set(a.tolist()) == {0, 1, 4}  # corner (0, 0): stay, right, down
    assert np.allclose(mu, 1 / 3)
    assert min(np.bincount(a, minlength=5)[[0, 1, 4]]) > 100


def test_alg5_with_eps_one_plays_the_master(env1):
    master = make_policy("dmp", PolicyContext("pursuer", env1.game.map, 1))
    states = evaluation_states(env1, n=30, seed=2)
    roll = collect(LoopEpisodes(env1), states, Behaviour("mrmp", make_actor(net(3)), np.ones(30),
                                                         np.random.default_rng(0), master))
    v = roll.valid
    want = master.act(roll.obs[v].numpy(), roll.mask[v].numpy().astype(np.int8))
    assert roll.action[v].tolist() == want.tolist() and roll.other[v].all()
    assert np.allclose(roll.behaviour[v].numpy(), 1.0)


def test_behaviour_random_stream_is_the_same_for_every_algorithm(env1):
    """Each call draws u (N,), x (N,), v (N, 5) whatever the algorithm: the stream after a batch
    depends on the number of decisions only, and sampling pi at eps = 0 picks by u alone."""
    states = evaluation_states(env1, n=40, seed=4)
    env = LoopEpisodes(env1)
    env.start(states)
    obs, mask = env.observe()
    ends = []
    for algo in ("rmp", "irmp", "mrmp"):
        rng = np.random.default_rng(9)
        Behaviour(algo, make_actor(net(1)), np.full(40, 0.5), rng, StayPolicy())(obs, mask)
        ends.append(rng.random())
    ref = np.random.default_rng(9)
    ref.random(40), ref.random(40), ref.random((40, 5))
    assert ends == [ref.random()] * 3
    # eps = 0: the action is the inverse-CDF sample of pi with u, the first draw
    a, mu, other = Behaviour("rmp", make_actor(net(1)), np.zeros(40), np.random.default_rng(9))(obs, mask)
    u = np.random.default_rng(9).random(40)
    with torch.no_grad():
        logits = net(1)(torch.as_tensor(obs)).double().numpy()
    p = np.where(mask, np.exp(logits - logits.max(1, keepdims=True)), 0.0)
    p /= p.sum(1, keepdims=True)
    want = (np.cumsum(p, 1) <= u[:, None]).sum(1)
    assert not other.any() and a.tolist() == want.tolist()
    assert np.allclose(mu, p[np.arange(40), a], atol=1e-6)
    assert (greedy_actions(net(1), obs, mask) == np.argmax(p, 1)).all()
