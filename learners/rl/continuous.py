"""A PPO pursuer with continuous actions ``(r, phi)`` against the loop evader (``pe-game train cppo``).

The pursuer's policy is a Gaussian on the 2-D displacement ``(dy, dx)`` (unit cells): mean
``net(obs)`` (a :class:`~learners.nets.ThesisMLP` with 2 outputs, ``relative`` inputs), a
state-independent standard deviation ``exp(log_std)`` per coordinate. A sampled displacement is
mapped into the action box by :func:`pe_game.continuous.displacement_to_polar` (length capped at
``r_max``, default the discrete step ``1 / res``) and moved by the motion rule of
:mod:`pe_game.continuous`; the greedy policy plays the mean.

Training, all seeded by ``seed``:

1. **Warm start.** The mean network is fitted (mean squared error, Adam, full batch,
   ``warm_steps`` steps) on the pursuer DMP labels of the task's map under 8-connectivity
   (:func:`learners.datasets.build_dataset` of the ``moves = 8`` game): each label's displacement
   ``delta / res`` is the target (``(0, 0)`` for stay).
2. **PPO.** Each update plays ``batch`` episodes from start states drawn from the task's
   generalized training states against its loop evader, capped at the task's cap, reward ``+1``
   per time step in sight; torchrl's :class:`~torchrl.objectives.ClipPPOLoss` (GAE
   ``gamma`` / ``gae_lambda``, a :class:`ThesisMLP` critic, losing sight terminal, the cap a
   truncation) for ``epochs`` passes of ``minibatches`` minibatches.
3. **Selection.** After every ``eval_every`` updates the greedy policy plays ``select_states``
   states drawn like the evaluation states but with another seed; the best mean time in view is
   kept (``best.safetensors``, a state file: ``mean/*`` and ``log_std`` tensors plus JSON).

**Run folder.** ``pe-game train cppo`` saves the training state (actor, critic, best actor, Adam
moments, the numpy and torch random states, the curve) in the run folder's
``state.safetensors`` after the warm start and after every block of ``eval_every`` updates;
``--resume`` continues from the last block exactly as the uninterrupted run goes on (Ctrl-C
stops at the end of the current block; the products are written as at the end of a run).

The score is the time in view of :mod:`learners.rl.evaluate`; the evaluation states are
:func:`learners.rl.task.evaluation_states` (``continuous``), the set the discrete pursuers are
compared on.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value.functional import generalized_advantage_estimate

from learners.config import (
    ConfigError,
    add_config_arguments,
    add_run_arguments,
    config_from_args,
    config_to_dict,
)
from learners.datasets import build_dataset
from learners.nets import ThesisMLP, game_fields
from learners.rl.evaluate import loop_evader
from learners.rl.task import RLTask, evaluation_states, generalized_states, load_task
from learners.runs import (
    STATE_FILE,
    RunFolder,
    StopFlag,
    bad_state,
    load_module,
    load_optimizer,
    module_tensors,
    optimizer_state,
    read_state_file,
    rng_state,
    set_rng_state,
    state_rows,
    state_value,
    write_state_file,
)
from pe_game.continuous import default_r_max, displacement_to_polar, move_polar
from pe_game.game import Game, evader_observation, pursuer_observation
from pe_game.rules import Rules

#: Seed of the selection states (the evaluation states use the task's own seed).
SELECT_SEED = 12345


@dataclass(frozen=True)
class CPPOConfig:
    """Settings of a continuous PPO run.

    Attributes:
        seed: seed of every draw (start states, noise, network initialisation).
        updates: PPO updates.
        batch: episodes per update.
        lr: Adam learning rate of PPO (actor and critic).
        epochs: passes over an update's steps.
        minibatches: minibatches per pass.
        clip: PPO ratio clip.
        gamma: discount.
        gae_lambda: GAE lambda.
        entropy: entropy bonus coefficient (0: none).
        log_std: initial log standard deviation of the displacement, unit cells.
        hidden: hidden width of the actor and the critic.
        depth: hidden layers of the actor and the critic.
        warm_steps: Adam steps of the warm-start regression (0: no warm start).
        warm_lr: learning rate of the warm-start regression.
        r_max: largest step length in unit cells (0: the discrete step 1 / res).
        eval_every: updates between greedy selection tests.
        select_states: selection states of the greedy tests.
    """

    seed: int = 0
    updates: int = 200
    batch: int = 128
    lr: float = 3e-4
    epochs: int = 4
    minibatches: int = 4
    clip: float = 0.2
    gamma: float = 0.98
    gae_lambda: float = 0.95
    entropy: float = 0.0
    log_std: float = -2.0
    hidden: int = 128
    depth: int = 3
    warm_steps: int = 1500
    warm_lr: float = 1e-3
    r_max: float = 0.0
    eval_every: int = 5
    select_states: int = 200

    def validated(self) -> CPPOConfig:
        checks = [("updates", self.updates >= 0), ("batch", self.batch >= 1), ("lr", self.lr > 0),
                  ("epochs", self.epochs >= 1), ("minibatches", self.minibatches >= 1),
                  ("clip", self.clip > 0), ("gamma", 0 <= self.gamma <= 1),
                  ("gae_lambda", 0 <= self.gae_lambda <= 1), ("entropy", self.entropy >= 0),
                  ("hidden", self.hidden >= 1), ("depth", self.depth >= 1),
                  ("warm_steps", self.warm_steps >= 0), ("warm_lr", self.warm_lr > 0),
                  ("r_max", self.r_max >= 0), ("eval_every", self.eval_every >= 1),
                  ("select_states", self.select_states >= 1)]
        for name, ok in checks:
            if not ok:
                raise ConfigError(f"setting {name} = {getattr(self, name)!r}: out of its range (see --help)")
        return self


class GaussianHead(torch.nn.Module):
    """``obs -> (loc, scale)``: the mean network and a state-independent ``exp(log_std)``."""

    def __init__(self, mean: ThesisMLP, log_std: float):
        super().__init__()
        self.mean = mean
        self.log_std = torch.nn.Parameter(torch.full((2,), float(log_std)))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.mean(obs)
        return loc, self.log_std.exp().expand_as(loc)


def make_net(task: RLTask, cfg: CPPOConfig, outputs: int) -> ThesisMLP:
    g = task.game.map
    return ThesisMLP(outputs, cfg.hidden, cfg.depth, inputs="relative", extent=(g.height, g.width))


def warm_targets(task: RLTask) -> tuple[np.ndarray, np.ndarray]:
    """Features ``(N, 4)`` and displacement targets ``(N, 2)`` (unit cells) of the 8-connectivity
    pursuer DMP labels of the task's map and resolution."""
    game = Game(task.game.map, task.res, rules=Rules(moves=8))
    ds = build_dataset(game.solution, "pursuer")
    deltas = game.grid.pursuer_deltas[ds.labels] / task.res
    return ds.features, deltas.astype(np.float32)


def warm_start(net: ThesisMLP, task: RLTask, cfg: CPPOConfig) -> float:
    """Fit ``net`` to :func:`warm_targets` (full batch MSE); returns the final loss."""
    x, y = (torch.as_tensor(a) for a in warm_targets(task))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.warm_lr)
    loss = torch.zeros(())
    for _ in range(cfg.warm_steps):
        loss = torch.nn.functional.mse_loss(net(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return float(loss.detach())


@dataclass
class Episodes:
    """A batch of episodes, ``(N, T)`` arrays (``T`` = cap); ``valid`` marks steps played."""

    obs: np.ndarray  # (N, T, 4) float32 pursuer inputs
    action: np.ndarray  # (N, T, 2) float32 sampled displacements
    reward: np.ndarray  # (N, T) float32, 1 = in sight after the move
    valid: np.ndarray  # (N, T) bool
    score: np.ndarray  # (N,) int64 time in view


def play(task: RLTask, actor: GaussianHead, states: np.ndarray, r_max: float,
         rng: np.random.Generator | None = None) -> Episodes:
    """Episodes of the pursuer (greedy when ``rng`` is None, else sampled) against the loop
    evader from ``states`` ``(N, 4)``; ended games stay put."""
    game = task.game
    st = task.check_states(states, "states")
    n, cap = len(st), task.cap
    e, p = st[:, :2].copy(), st[:, 2:].copy()
    evader = loop_evader(task)
    evader.reset(n, 0)
    alive = game.visible(p, e)
    out = Episodes(np.zeros((n, cap, 4), np.float32), np.zeros((n, cap, 2), np.float32),
                   np.zeros((n, cap), np.float32), np.zeros((n, cap), bool), np.zeros(n, np.int64))
    for t in range(cap):
        if not alive.any():
            break
        a = np.asarray(evader.act(evader_observation(e, p), game.masks(e, "evader").astype(np.int8)))
        e = np.where(alive[:, None], game.move(e, a, "evader")[0], e)
        obs = pursuer_observation(e, p)
        with torch.no_grad():
            loc, scale = actor(torch.as_tensor(obs))
        d = loc.numpy().astype(np.float64)
        if rng is not None:
            d = d + scale.numpy() * rng.standard_normal(d.shape)
        idx = np.flatnonzero(alive)
        polar = displacement_to_polar(d[idx], r_max)
        p[idx] = move_polar(game.continuous, game.bounds, p[idx], polar[:, 0], polar[:, 1])[0]
        seen = alive & game.visible(p, e)
        out.obs[:, t], out.action[:, t], out.valid[:, t] = obs, d, alive
        out.reward[:, t] = seen
        out.score += seen
        alive = seen
    return out


def make_loss(actor: GaussianHead, critic: ThesisMLP, cfg: CPPOConfig) -> ClipPPOLoss:
    policy = ProbabilisticActor(
        TensorDictModule(actor, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], distribution_class=IndependentNormal, return_log_prob=True,
    )
    loss = ClipPPOLoss(
        actor_network=policy,
        critic_network=ValueOperator(critic, in_keys=["observation"], out_keys=["state_value"]),
        clip_epsilon=cfg.clip, entropy_bonus=cfg.entropy > 0,
        entropy_coeff=cfg.entropy if cfg.entropy > 0 else None,
        critic_coeff=0.5, loss_critic_type="l2", normalize_advantage=True, functional=False,
    )
    loss.set_keys(sample_log_prob="sample_log_prob", value="state_value", advantage="advantage",
                  value_target="value_target", action="action")
    return loss


def update(loss_mod: ClipPPOLoss, opt, actor: GaussianHead, critic: ThesisMLP, ep: Episodes,
           cfg: CPPOConfig, rng: np.random.Generator) -> float:
    """One PPO update on a batch of sampled episodes; the last minibatch's loss."""
    obs = torch.as_tensor(ep.obs)
    act = torch.as_tensor(ep.action)
    v = torch.as_tensor(ep.valid)
    rew = torch.as_tensor(ep.reward)[..., None]
    n, t = v.shape
    with torch.no_grad():
        val = critic(obs.reshape(-1, 4)).reshape(n, t, 1)
        nxt = torch.cat([obs[:, 1:], obs[:, -1:]], dim=1)  # the next pursuer input (unused when done)
        nval = critic(nxt.reshape(-1, 4)).reshape(n, t, 1)
        loc, scale = actor(obs.reshape(-1, 4))
        logp = torch.distributions.Normal(loc, scale).log_prob(act.reshape(-1, 2)).sum(-1).reshape(n, t)
    terminated = ((rew[..., 0] == 0) & v) | ~v
    last = torch.zeros_like(v)
    last[:, -1] = True
    done = terminated | last
    adv, target = generalized_advantage_estimate(
        cfg.gamma, cfg.gae_lambda, val, nval, rew, done[..., None], terminated[..., None], time_dim=-2)
    td = TensorDict(observation=obs[v], action=act[v], sample_log_prob=logp[v], advantage=adv[v],
                    value_target=target[v], batch_size=[int(v.sum())])
    params = list(actor.parameters()) + list(critic.parameters())
    total = 0.0
    for _ in range(cfg.epochs):
        perm = torch.as_tensor(rng.permutation(td.batch_size[0]))
        for idx in perm.chunk(cfg.minibatches):
            out = loss_mod(td[idx])
            loss = out["loss_objective"] + out["loss_critic"] + (
                out["loss_entropy"] if "loss_entropy" in out.keys() else 0)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()
            total = float(loss.detach())
    return total


@dataclass
class CPPOResult:
    actor: GaussianHead
    curve: list[dict]
    best: float
    best_update: int
    seconds: float
    interrupted: bool = False


CURVE_FIELDS = ("update", "episodes", "train_mean", "select_mean", "loss", "seconds")


@dataclass
class _Learner:
    """What a run carries from one update block to the next (all of it is in the saved state)."""

    actor: GaussianHead
    critic: ThesisMLP
    opt: torch.optim.Optimizer
    rng: np.random.Generator
    curve: list[dict]
    best: float
    best_update: int
    best_state: dict

    @property
    def done(self) -> int:
        """Updates completed."""
        return self.curve[-1]["update"]


def save_state(folder: RunFolder, run: _Learner, seconds: float) -> None:
    """The training state after ``run.done`` updates: actor, critic, best actor, optimiser, the
    numpy and torch random states, curve and best so far, training seconds."""
    opt_tensors, opt_json = optimizer_state("opt", run.opt)
    tensors = (module_tensors("actor", run.actor) | module_tensors("critic", run.critic) | opt_tensors
               | {f"best/{k}": v for k, v in run.best_state.items()} | {"torch_rng": torch.get_rng_state()})
    folder.save_state(tensors, {"curve": run.curve, "best": run.best, "best_update": run.best_update,
                                "seconds": seconds, "rng": rng_state(run.rng), "opt": opt_json})


def load_state(folder: RunFolder, run: _Learner, updates: int) -> float:
    """Restore ``run`` in place from :func:`save_state`'s file; returns its training seconds. A
    state that does not fit this run is one :class:`~learners.runs.RunDirError`."""
    tensors, state = folder.load_state()
    src = folder.file(STATE_FILE)
    curve = state_rows(src, state, "curve", CURVE_FIELDS)
    if not curve or not all(isinstance(r["update"], int) and r["update"] == i for i, r in enumerate(curve)) \
            or len(curve) > updates + 1:
        raise bad_state(src, f"field 'curve': not the rows of updates 0 .. k <= {updates}")
    best_update = state_value(src, state, "best_update", int, 0, len(curve) - 1)
    best = state_value(src, state, "best", float)
    seconds = state_value(src, state, "seconds", float, 0)
    load_module(run.actor, "actor", tensors, src)
    load_module(run.critic, "critic", tensors, src)
    best_actor = GaussianHead(copy.deepcopy(run.actor.mean), 0.0)
    load_module(best_actor, "best", tensors, src)
    load_optimizer(run.opt, "opt", tensors, state_value(src, state, "opt", dict), src)
    set_rng_state(run.rng, state_value(src, state, "rng", dict), src)
    torch_rng = tensors.get("torch_rng")
    if torch_rng is None or torch_rng.dtype != torch.uint8 or torch_rng.shape != torch.get_rng_state().shape:
        raise bad_state(src, "tensor torch_rng is missing or not a torch random state")
    torch.set_rng_state(torch_rng)
    run.curve, run.best, run.best_update = curve, float(best), best_update
    run.best_state = {k: v.clone() for k, v in best_actor.state_dict().items()}
    return float(seconds)


def _start(task: RLTask, cfg: CPPOConfig, select: np.ndarray, r_max: float, t0: float) -> _Learner:
    """A new run's networks (warm-started), optimiser, generator and the update-0 selection test."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    actor = GaussianHead(make_net(task, cfg, 2), cfg.log_std)
    critic = make_net(task, cfg, 1)
    warm = warm_start(actor.mean, task, cfg) if cfg.warm_steps else None
    opt = torch.optim.Adam(list(actor.parameters()) + list(critic.parameters()), lr=cfg.lr)
    best = float(play(task, actor, select, r_max).score.mean())
    curve = [{"update": 0, "episodes": 0, "train_mean": float("nan"), "select_mean": best,
              "loss": float("nan"), "seconds": round(time.perf_counter() - t0, 2), "warm_loss": warm}]
    return _Learner(actor, critic, opt, rng, curve, best, 0, {k: v.clone() for k, v in actor.state_dict().items()})


def train(task: RLTask, cfg: CPPOConfig, log=None, folder: RunFolder | None = None, resume: bool = False,
          stop_after: int | None = None) -> CPPOResult:
    """Warm start, then ``cfg.updates`` PPO updates (see the module docstring); the best actor.

    With a ``folder`` the training state is saved after every block of ``eval_every`` updates
    (and after the warm start); ``resume`` continues from it, exactly as the uninterrupted run
    goes on (same weights, curve and draws; only the seconds differ). ``stop_after`` stops as if
    interrupted after this many blocks of this call (so does Ctrl-C, at the end of its block).
    """
    cfg = cfg.validated()
    r_max = cfg.r_max or default_r_max(task.res)
    t0 = time.perf_counter()
    pool = generalized_states(task, task.generalized_count, task.generalized_seed, "continuous")
    select = evaluation_states(task, cfg.select_states, SELECT_SEED, positions="continuous")
    if resume and folder is not None:
        torch.manual_seed(cfg.seed)
        run = _Learner(GaussianHead(make_net(task, cfg, 2), cfg.log_std), make_net(task, cfg, 1), None,
                       np.random.default_rng(cfg.seed), [], -math.inf, 0, {})
        run.opt = torch.optim.Adam(list(run.actor.parameters()) + list(run.critic.parameters()), lr=cfg.lr)
        t0 -= load_state(folder, run, cfg.updates)
    else:
        run = _start(task, cfg, select, r_max, t0)
        if folder is not None:
            save_state(folder, run, time.perf_counter() - t0)
    loss_mod = make_loss(run.actor, run.critic, cfg)
    blocks, interrupted = 0, False
    with StopFlag("update block") as flag:
        for u in range(run.done + 1, cfg.updates + 1):
            states = pool[run.rng.integers(0, len(pool), cfg.batch)]
            ep = play(task, run.actor, states, r_max, run.rng)
            loss = update(loss_mod, run.opt, run.actor, run.critic, ep, cfg, run.rng)
            row = {"update": u, "episodes": u * cfg.batch, "train_mean": float(ep.score.mean()),
                   "select_mean": float("nan"), "loss": loss, "seconds": round(time.perf_counter() - t0, 2)}
            block_end = u % cfg.eval_every == 0 or u == cfg.updates
            if block_end:
                row["select_mean"] = float(play(task, run.actor, select, r_max).score.mean())
                if row["select_mean"] > run.best:
                    run.best, run.best_update = row["select_mean"], u
                    run.best_state = {k: v.clone() for k, v in run.actor.state_dict().items()}
            run.curve.append(row)
            if log is not None:
                log(row)
            if block_end:
                blocks += 1
                if folder is not None:
                    save_state(folder, run, time.perf_counter() - t0)
                if u < cfg.updates and (flag.stop or (stop_after is not None and blocks >= stop_after)):
                    interrupted = True
                    break
    run.actor.load_state_dict(run.best_state)
    return CPPOResult(run.actor, run.curve, run.best, run.best_update, time.perf_counter() - t0, interrupted)


def save_actor(path: Path, actor: GaussianHead, task: RLTask, cfg: CPPOConfig, extra: dict) -> Path:
    """The actor as one safetensors + JSON state file (no pickle)."""
    tensors = module_tensors("mean", actor.mean) | {"log_std": actor.log_std.detach().clone()}
    state = {"kind": "cppo", "agent": "pursuer", "task": task.name, **game_fields(task.game.map, task.res),
             "architecture": actor.mean.architecture(), "config": config_to_dict(cfg), **extra}
    return write_state_file(path, tensors, state)


def load_actor(path: str | Path) -> tuple[GaussianHead, dict]:
    """An actor written by :func:`save_actor`, and its JSON state."""
    from learners.nets import build_model

    tensors, state = read_state_file(Path(path))
    mean = build_model(state["architecture"])
    load_module(mean, "mean", tensors, path)
    actor = GaussianHead(mean, 0.0)
    actor.log_std.data.copy_(tensors["log_std"])
    return actor.eval(), state


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", metavar="MAP", help="RL task: env1, env3 (scenarios/rl/*.toml) or a task .toml path")
    add_config_arguments(parser, CPPOConfig, flags=("seed", "updates", "batch"))
    add_run_arguments(parser, "run folder (default runs/rl/MAP/cppo-sSEED)")


def run(args: argparse.Namespace) -> int:
    """``pe-game train cppo``: train (the state saved after every block of ``eval_every`` updates,
    ``--resume`` continues it), write ``best.safetensors``, ``curve.csv/png``, ``summary.json``."""
    task = load_task(args.task)
    cfg = config_from_args(CPPOConfig, args).validated()
    out = RunFolder(args.out or Path("runs") / "rl" / task.name / f"cppo-s{cfg.seed}", "cppo")
    resume = out.claim({"task": task.name, "config": config_to_dict(cfg)}, resume=args.resume, overwrite=args.overwrite)

    def log(row):
        if not args.no_progress and (row["update"] % cfg.eval_every == 0):
            print(json.dumps(row), flush=True)

    res = train(task, cfg, log, out, resume)
    r_max = cfg.r_max or default_r_max(task.res)
    ev = play(task, res.actor, evaluation_states(task, positions="continuous"), r_max).score
    summary = {"task": task.name, "config": asdict(cfg), "best_select_mean": res.best, "best_update": res.best_update,
               "evaluation_mean": round(float(ev.mean()), 3), "evaluation_states": len(ev),
               "training_seconds": round(res.seconds, 1), "checkpoint": str(out.file("best.safetensors"))}
    if res.interrupted:
        summary["interrupted_after_update"] = res.curve[-1]["update"]
    save_actor(out.file("best.safetensors"), res.actor, task, cfg, {"evaluation_mean": summary["evaluation_mean"]})
    out.write_curve(res.curve, list(CURVE_FIELDS), f"{task.name}: continuous PPO pursuer", {
                    "train (sampled)": "train_mean", "selection (greedy)": "select_mean"}, "update", "mean time in view")
    from pe_game.atomic import write_text_atomic

    write_text_atomic(out.file("summary.json"), json.dumps(summary, indent=1))
    stopped = f"; interrupted after update {res.curve[-1]['update']}, pass --resume to continue" if res.interrupted else ""
    print(json.dumps(summary, indent=1) if args.json else
          f"{task.name} cppo: evaluation mean time in view {summary['evaluation_mean']:.2f} of {task.cap} "
          f"({len(ev)} continuous states); best selection {res.best:.2f} (update {res.best_update}); "
          f"{res.seconds:.1f} s; checkpoint {summary['checkpoint']}{stopped}")
    return 0
