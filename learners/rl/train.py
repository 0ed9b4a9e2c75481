"""The training loop of Algorithms 3 (RMP), 4 (IRMP) and 5 (MRMP), thesis 5.1.

Each update draws a batch of start states, plays it with the behaviour rule
(:class:`~learners.rl.episodes.Behaviour`: with probability ``eps`` a uniformly random legal move
for 3 and 4, the SMP pursuer's move for 5, else a sample of the training policy ``pi``), and
takes one Adam step (learning rate ``alpha``; the thesis names no optimiser) on the loss
``-sum_k log pi(a_k|s_k) G_k`` summed over an episode's steps and averaged over the batch's
episodes, ``G_k`` the discounted Monte-Carlo return. ``eps = eps_min + (eps_max - eps_min)
exp(-decay t)`` with ``t`` the 0-based episode index (each episode of a batch has its own
``t``). Algorithm 4 starts from the SMP pursuer's weights; Algorithm 5's master is the frozen
SMP pursuer (argmax over its five outputs, as the ``smp`` policy kind plays it; no importance
correction). Under ``moves = 8`` (``--moves 8`` or the task file's ``[rules]``) the network has
nine outputs, the warm start and the master are the 8-move game's SMP pursuer
(``runs/smp/MAP/resR-m8/``), and the checkpoint carries ``moves = 8``, so it plays only that game. After every update the greedy training policy (argmax of the masked logits) plays
the test states; a strictly better mean time in view copies its weights into the returned
policy (ties keep the earlier weights).

Decisions where the thesis is silent:

* The best test reward starts at ``-inf`` (the thesis: 0), so the returned weights always carry
  a measured test reward; this differs from the thesis only if every evaluation scores 0.
* Batches of the hand-picked and generalized set-ups are random subsets of the training states
  (thesis 5.2.1: "choosing, randomly again, a subset"), drawn without replacement; a batch
  larger than the set is an error.
* Random numbers come from one seeded ``numpy`` generator (sampling, exploration, PPO
  minibatches) and seeded torch forks (weight init), so a seed fixes the whole curve and a
  resumed run continues it exactly.

Beyond the thesis (:class:`~learners.rl.config.RLConfig`): the variants ``entropy`` (an entropy
bonus) and ``ppo`` (:mod:`learners.rl.ppo`), ``select_states`` extra random states that join the
test states in choosing the best weights (the thesis' 6 or 7 test states are a coarse,
early-saturating criterion), the input transform ``relative``, and every hyperparameter
(``eps_max = eps_min = 0`` trains on-policy).

A run folder (:class:`learners.runs.RunFolder`) holds ``run.json`` (identity), ``curve.csv`` and
``curve.png`` (one row per update; thesis Figs. 5.3-5.13), ``best.safetensors`` (best weights +
metadata, rewritten whenever the test reward improves), ``state.safetensors`` (the training
state to resume from) and ``summary.json``. A resumed run starts from the better of the state's
best and ``best.safetensors`` (a run killed between writing the two leaves the file ahead), so
later weights replace the file only when they beat it. A saved state is checked field by field
before use; an update that leaves a NaN or infinite loss or weight stops the run
(:class:`DivergedError`), the best checkpoint and the last saved state kept as they were.
"""

from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from learners.config import config_to_dict
from learners.nets import (
    NetPolicy,
    ThesisMLP,
    encoding,
    game_fields,
    load_checkpoint,
    read_metadata,
    save_checkpoint,
)
from learners.rl.config import RLConfig, hyperparameters, resolved, task_for, validate_config
from learners.rl.episodes import (
    ALGORITHMS,
    Behaviour,
    LoopEpisodes,
    Rollout,
    collect,
    discounted_returns,
    epsilon,
    evaluate_greedy,
    make_actor,
    policy_dist,
    reinforce_loss,
)
from learners.rl.ppo import make_ppo_loss, ppo_update
from learners.rl.task import (
    Hyperparameters,
    RLConfigError,
    RLTask,
    evaluation_states,
    load_task,
)
from learners.runs import (
    STATE_FILE,
    RunFolder,
    StopFlag,
    load_module,
    load_optimizer,
    module_tensors,
    optimizer_state,
    rng_state,
    set_rng_state,
    smp_checkpoint,
    state_rows,
    state_value,
)
from pe_game import thesis
from pe_game.atomic import write_text_atomic
from pe_game.grid import N_PURSUER_ACTIONS

CHECKPOINT_KIND = "pe-game/rl-pursuer"
#: Observation encoding and action encoding written into every checkpoint.
ENCODING = {
    "observation": "[e'_y, e'_x, p_y, p_x] float32 unit coordinates (evader already moved)",
    "actions": "pursuer: 0 stay, 1 right, 2 up, 3 left, 4 down",
    "greedy": "argmax of the logits over the legal moves (lowest index on ties)",
}
#: Seed offset of the extra selection states (``RLConfig.select_states``) from the evaluation seed.
SELECT_SEED_OFFSET = 7919
CURVE_FIELDS = ["update", "episodes", "epsilon", "batch_reward", "batch_reward_ma10", "test_reward",
                "best_test_reward", "loss", "other_fraction", "seconds"]
#: ``curve.png`` (thesis Figs. 5.3-5.13): legend label -> curve field, and its line style.
CURVE_SERIES = {"batch mean reward": "batch_reward", "10-update moving average": "batch_reward_ma10",
                "greedy test reward": "test_reward"}
CURVE_STYLES = {"batch mean reward": {"color": "tab:blue", "lw": 0.8},
                "10-update moving average": {"color": "black", "lw": 1.2},
                "greedy test reward": {"color": "tab:orange", "lw": 1.0}}


@dataclass
class TrainResult:
    """Outcome of :func:`train`. ``net`` holds the best weights (the RMP / IRMP / MRMP)."""

    net: torch.nn.Module
    best_test: float
    best_update: int
    curve: list[dict]
    seconds: float
    interrupted: bool = False
    out_dir: Path | None = None
    config: RLConfig | None = None  # the run's configuration, every hyperparameter filled in


@dataclass
class Learner:
    """The trained networks (policy, and the critic of the ``ppo`` variant) and their optimiser."""

    net: torch.nn.Module
    actor: object
    critic: torch.nn.Module | None
    ppo_loss: object | None
    params: list
    opt: torch.optim.Optimizer


# -- set-up -----------------------------------------------------------------------------------------


def pursuer_fields(task: RLTask) -> dict:
    """Checkpoint fields that must match the game the task's pursuer plays (``moves`` / ``range``
    only for a variant, as :func:`~learners.nets.game_fields` writes them)."""
    return game_fields(task.game.map, task.res, agent="pursuer", rules=task.game.rules)


def n_pursuer_actions(task: RLTask) -> int:
    """The pursuer's actions in the task's game: 5, or 9 with ``moves = 8``."""
    return task.game.n_actions["pursuer"]


def rl_encoding(task: RLTask) -> dict:
    """:data:`ENCODING` of the task's game (the diagonal actions named with ``moves = 8``)."""
    if task.moves == 4:
        return ENCODING
    names = encoding("pursuer", task.moves)
    return ENCODING | {"actions": "pursuer: " + ", ".join(f"{i} {n.replace('_', '-')}" for i, n in enumerate(names))}


def default_smp_path(task: RLTask) -> Path:
    """The default SMP pursuer of the task's game: :func:`learners.runs.smp_checkpoint`, in the
    variant's folder (``res1-m8``) for a variant."""
    path = smp_checkpoint(task.game.map.name, task.res, "pursuer")
    suffix = task.game.rules.table_rules.suffix()
    return path.parent.with_name(path.parent.name + suffix) / path.name if suffix else path


def smp_and_master(cfg: RLConfig, task: RLTask, smp_net: torch.nn.Module | None):
    """``(smp_net, smp_meta, master)``: the SMP pursuer the run needs (IRMP's start, MRMP's master;
    loaded from ``cfg.smp`` or :func:`default_smp_path` unless given), its metadata (None when
    given), and MRMP's master policy (None otherwise). An SMP with another number of outputs than
    the game's pursuer is one line."""
    smp_meta = None
    if cfg.needs_smp and smp_net is None:
        smp_net, smp_meta = load_smp(cfg.smp or default_smp_path(task), task)
    if cfg.needs_smp and getattr(smp_net, "n_actions", n_pursuer_actions(task)) != n_pursuer_actions(task):
        raise RLConfigError(f"the SMP pursuer has {smp_net.n_actions} outputs, the pursuer of this game "
                            f"{n_pursuer_actions(task)} (moves = {task.moves}): train one for this game")
    master = (NetPolicy(smp_net, "pursuer", "SMP-pursuer", masked=False, n_actions=n_pursuer_actions(task))
              if cfg.algo == "mrmp" else None)
    return smp_net, smp_meta, master


def load_smp(path: str | Path, task: RLTask) -> tuple[torch.nn.Module, dict]:
    """The SMP pursuer network of ``path``, checked against the task's map and resolution."""
    p = Path(path)
    if not p.exists():
        moves = f" --moves {task.moves}" if task.moves != 4 else ""
        raise RLConfigError(
            f"SMP checkpoint {p} not found: train it with 'pe-game train smp {task.game.map.name} --agent pursuer "
            f"--res {task.res}{moves}' or pass --smp PATH"
        )
    expect = pursuer_fields(task)
    if "pursuer_stay" not in read_metadata(p):  # written before checkpoints recorded it
        del expect["pursuer_stay"]
    return load_checkpoint(p, expect=expect)


def _fresh_net(cfg: RLConfig, task: RLTask, n_out: int, seed: int) -> ThesisMLP:
    extent = (float(task.game.map.height), float(task.game.map.width)) if cfg.inputs != "raw" else (1.0, 1.0)
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        return ThesisMLP(n_out, hidden=cfg.hidden, depth=cfg.depth, inputs=cfg.inputs, extent=extent)


def build_learner(cfg: RLConfig, task: RLTask, hp: Hyperparameters, smp_net: torch.nn.Module | None) -> Learner:
    """The policy network (a copy of the SMP for Algorithm 4, else seeded with ``seed``), the
    critic of the ``ppo`` variant (seeded with ``seed + 1``) and Adam over both."""
    if cfg.algo == "irmp":
        net = copy.deepcopy(smp_net).train()
    else:
        net = _fresh_net(cfg, task, n_pursuer_actions(task), cfg.seed)
    actor = make_actor(net)
    params = list(net.parameters())
    critic = ppo_loss = None
    if "ppo" in cfg.variants:
        critic = _fresh_net(cfg, task, 1, cfg.seed + 1)
        ppo_loss = make_ppo_loss(actor, critic, cfg)
        params += list(critic.parameters())
    return Learner(net, actor, critic, ppo_loss, params, torch.optim.Adam(params, lr=hp.alpha))


def selection_states(cfg: RLConfig, task: RLTask) -> np.ndarray:
    """The states that select the best weights: the set-up's test states plus ``select_states``."""
    test_states = task.test_states_for(cfg.states)
    if not cfg.select_states:
        return test_states
    extra = evaluation_states(task, n=cfg.select_states, seed=SELECT_SEED_OFFSET + task.evaluation_seed,
                              positions=cfg.select_positions)
    return np.concatenate([test_states, extra])


def run_identity(task: RLTask, cfg: RLConfig, smp_meta: dict | None) -> dict:
    """What makes two runs the same run (compared before writing into a run folder)."""
    return {
        "task": {
            "name": task.name, "map_digest": task.map_digest, "res": task.res, "cap": task.cap,
            "loop": task.loop, "s0": task.s0.tolist(), "test_states": task.test_states.tolist(),
            "handpicked_states": task.handpicked_states.tolist(),
            "generalized": [task.generalized_count, task.generalized_positions, task.generalized_seed],
            **task.game.rules.variant(),  # moves / range: only for a variant, so default identities stay
        },
        "settings": config_to_dict(replace(cfg, smp=None)),
        "smp_sha256": None if smp_meta is None else smp_meta.get("sha256"),
    }


# -- one update ------------------------------------------------------------------------------------


def reinforce_update(learner: Learner, roll: Rollout, gamma: float, cfg: RLConfig) -> float:
    """One Adam step on the thesis loss (plus the entropy bonus of the ``entropy`` variant)."""
    G = discounted_returns(roll.reward, gamma)
    v = roll.valid
    dist = policy_dist(learner.actor, roll.obs[v], roll.mask[v])
    lp = torch.zeros(v.shape).masked_scatter(v, dist.log_prob(roll.action[v]))
    loss = reinforce_loss(lp, G, v)
    if "entropy" in cfg.variants:
        loss = loss - cfg.entropy_coef * dist.entropy().mean()
    learner.opt.zero_grad()
    loss.backward()
    learner.opt.step()
    return float(loss.detach())


def update(learner: Learner, roll: Rollout, hp: Hyperparameters, cfg: RLConfig, rng: np.random.Generator) -> float:
    """The batch's update (REINFORCE, or PPO for the ``ppo`` variant); its loss (0 if no step was taken)."""
    if not roll.valid.any():
        return 0.0
    if learner.ppo_loss is not None:
        return ppo_update(learner.ppo_loss, learner.opt, learner.params, roll, learner.critic, cfg, hp.gamma, rng)
    return reinforce_update(learner, roll, hp.gamma, cfg)


class DivergedError(ValueError):
    """A training update left a non-finite loss or weights; the run stops, its best checkpoint kept."""


def check_finite(learner: Learner, loss: float, u: int, prog: Progress, folder: RunFolder | None) -> None:
    """Raise :class:`DivergedError` (one line) when ``loss`` or a trained weight is NaN or infinite;
    the best weights and the last saved training state are left as they are (both finite)."""
    if math.isfinite(loss) and all(bool(torch.isfinite(p).all()) for p in learner.params):
        return
    what = f"loss {loss}" if not math.isfinite(loss) else "the weights"
    kept = "no best weights yet" if prog.best_update < 0 else f"the best weights (update {prog.best_update}, test reward {prog.best:.2f})"
    where = "" if folder is None or prog.best_update < 0 else f" stay in {folder.path / 'best.safetensors'}"
    raise DivergedError(f"update {u}: {what} became NaN or infinite; training stopped, {kept}{where}; "
                        "lower hyper.alpha and start again with --overwrite")


def curve_row(rows: list[dict], u: int, episodes: int, eps: float, roll: Rollout, test: float, best: float,
              loss: float, elapsed: float) -> dict:
    """One ``curve.csv`` row (:data:`CURVE_FIELDS`)."""
    batch_reward = float(roll.in_view.mean())
    recent = [r["batch_reward"] for r in rows[-9:]] + [batch_reward]
    other = float(roll.other[roll.valid].float().mean()) if roll.valid.any() else 0.0
    return {"update": u, "episodes": episodes, "epsilon": round(eps, 6), "batch_reward": batch_reward,
            "batch_reward_ma10": float(np.mean(recent)), "test_reward": test, "best_test_reward": best,
            "loss": loss, "other_fraction": other, "seconds": round(elapsed, 3)}


# -- the run folder --------------------------------------------------------------------------------


@dataclass
class Progress:
    """What a run has reached: curve rows, best weights, the next update, the training seconds."""

    rows: list
    best_state: dict
    best: float = -math.inf
    best_update: int = -1
    start: int = 0
    elapsed: float = 0.0


def save_state(folder: RunFolder, learner: Learner, prog: Progress, rng: np.random.Generator, upto: int) -> None:
    """Write the training state (weights, optimiser, best weights, curve, random state)."""
    tensors = module_tensors("net", learner.net) | {f"best/{k}": v for k, v in prog.best_state.items()}
    if learner.critic is not None:
        tensors |= module_tensors("critic", learner.critic)
    opt_tensors, opt_json = optimizer_state("opt", learner.opt)
    state = {"rows": prog.rows, "best": None if prog.best == -math.inf else prog.best,
             "best_update": prog.best_update, "update": upto, "elapsed": prog.elapsed,
             "rng": rng_state(rng), "opt": opt_json}
    folder.save_state(tensors | opt_tensors, state)


def load_state(folder: RunFolder, learner: Learner, rng: np.random.Generator, n_updates: int) -> Progress:
    """The inverse of :func:`save_state`: restores the learner and the generator in place; a state
    whose fields, tensors or counters do not fit this run is one :class:`~learners.runs.RunDirError`."""
    tensors, state = folder.load_state()
    src = folder.file(STATE_FILE)
    upto = state_value(src, state, "update", int, 0, n_updates)
    rows = state_rows(src, state, "rows", CURVE_FIELDS, upto)
    best = state_value(src, state, "best", float, optional=True)
    best_update = state_value(src, state, "best_update", int, -1, upto - 1)
    elapsed = state_value(src, state, "elapsed", float, 0)
    load_module(learner.net, "net", tensors, src)
    if learner.critic is not None:
        load_module(learner.critic, "critic", tensors, src)
    best_net = copy.deepcopy(learner.net)
    load_module(best_net, "best", tensors, src)
    load_optimizer(learner.opt, "opt", tensors, state_value(src, state, "opt", dict), src)
    set_rng_state(rng, state_value(src, state, "rng", dict), src)
    return Progress(rows, best_net.state_dict(), -math.inf if best is None else float(best), best_update, upto,
                    float(elapsed))


def adopt_saved_best(folder: RunFolder, prog: Progress) -> Progress:
    """``prog`` with the weights of ``best.safetensors`` when they carry a better test reward than
    the saved state's best (a run killed after writing them and before its next state): a resumed
    run then replaces them only with better weights."""
    path = folder.path / "best.safetensors"
    if not path.exists():
        return prog
    net, meta = load_checkpoint(path)
    reward, upd = meta.get("best_test_reward"), meta.get("best_update")
    if not isinstance(reward, int | float) or not math.isfinite(reward) or reward <= prog.best:
        return prog
    state = net.state_dict()
    if set(state) != set(prog.best_state) or any(state[k].shape != v.shape for k, v in prog.best_state.items()):
        return prog
    return replace(prog, best_state=state, best=float(reward), best_update=int(upd) if isinstance(upd, int) else -1)


def save_best(folder: RunFolder, task: RLTask, cfg: RLConfig, learner: Learner, prog: Progress, batch: int,
              smp_meta: dict | None) -> None:
    """``best.safetensors``: the best weights with the game, encoding and run metadata."""
    snap = copy.deepcopy(learner.net)
    snap.load_state_dict(prog.best_state)
    meta = {
        "kind": CHECKPOINT_KIND, "map": task.game.map.name, **pursuer_fields(task),
        "rl_encoding": rl_encoding(task), "architecture": snap.architecture(), "algo": cfg.algo,
        "settings": config_to_dict(cfg), "task": {"name": task.name, "cap": task.cap, "loop": task.loop},
        "best_test_reward": prog.best, "best_update": prog.best_update,
        "episodes_seen": (prog.best_update + 1) * batch, "smp": smp_meta,
    }
    save_checkpoint(folder.path / "best.safetensors", snap, meta)


def curve_title(task: RLTask, cfg: RLConfig) -> str:
    """``env1: Algorithm 3 (RMP), generalized states[ + variants]`` for the training plot."""
    number = {"rmp": 3, "irmp": 4, "mrmp": 5}[cfg.algo]
    extra = cfg.label.split("+", 1)[1].replace("+", ", ") if "+" in cfg.label else ""
    return f"{task.name}: Algorithm {number} ({cfg.algo.upper()}), {cfg.states} states" + (f" + {extra}" if extra else "")


def finish_run(folder: RunFolder, task: RLTask, cfg: RLConfig, prog: Progress, interrupted: bool) -> None:
    """``curve.csv`` / ``curve.png`` and, for a finished run, ``summary.json``."""
    folder.write_curve(prog.rows, CURVE_FIELDS, curve_title(task, cfg), CURVE_SERIES, "episodes",
                       "reward (time steps in view)", CURVE_STYLES)
    if interrupted:
        return
    hours = thesis.rl(task.name).get("training_hours", {}).get(cfg.states, {}).get(cfg.algo)
    variant = task.game.rules.variant()
    hours = None if variant else hours  # the thesis trained for the 4-move game
    summary = {"task": task.name, "label": cfg.label, **variant, "algo": cfg.algo, "states": cfg.states,
               "settings": config_to_dict(cfg), "best_test_reward": prog.best, "best_update": prog.best_update,
               "updates": len(prog.rows), "episodes": prog.rows[-1]["episodes"] if prog.rows else 0,
               "training_seconds": round(prog.elapsed, 2), "thesis_training_hours": hours, "torch_threads": 1}
    write_text_atomic(folder.path / "summary.json", json.dumps(summary, indent=1))


def progress_bar(enabled: bool, hp: Hyperparameters, start_episodes: int, desc: str):
    """A tqdm bar over the training episodes, or None."""
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=hp.episodes, initial=min(start_episodes, hp.episodes), unit="ep", desc=desc, dynamic_ncols=True)


# -- the loop --------------------------------------------------------------------------------------


def train(
    task: RLTask,
    cfg: RLConfig,
    out_dir: str | Path | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    smp_net: torch.nn.Module | None = None,
    stop_after: int | None = None,
    save_every_s: float = 30.0,
) -> TrainResult:
    """Run Algorithm 3, 4 or 5 (``cfg.algo``) on ``task``; see the module docstring.

    ``out_dir`` None trains in memory only; ``resume`` / ``overwrite`` continue / replace the run
    it holds. ``smp_net`` is the SMP pursuer (else loaded from ``cfg.smp`` or its default path
    when needed); ``stop_after`` behaves as if interrupted after this many updates in this call;
    the training state is saved every ``save_every_s`` seconds, at the end and on Ctrl-C.
    Returns the best network (by greedy test reward), its reward and update, the curve rows
    (:data:`CURVE_FIELDS`) and the training seconds (summed over resumed sessions).
    """
    # -- configuration, task, SMP, states
    task = task_for(validate_config(cfg), task)
    hp = hyperparameters(cfg, task)
    cfg = resolved(cfg, task)
    smp_net, smp_meta, master = smp_and_master(cfg, task, smp_net)
    train_states = task.training_states(cfg.states)
    test_states = selection_states(cfg, task)
    B = hp.batch_size
    if cfg.states != "fixed" and B > len(train_states):
        raise RLConfigError(f"batch_size {B} is larger than the {len(train_states)} {cfg.states} training states, "
                            "and batches are drawn without replacement: lower hyper.batch_size")
    n_updates = math.ceil(hp.episodes / B)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        # -- networks, optimiser, random stream; the run folder and its saved state
        learner = build_learner(cfg, task, hp, smp_net)
        rng = np.random.default_rng(cfg.seed)
        env = LoopEpisodes(task)
        prog = Progress([], copy.deepcopy(learner.net.state_dict()))
        folder = None
        if out_dir is not None:
            folder = RunFolder(out_dir, CHECKPOINT_KIND)
            if folder.claim(run_identity(task, cfg, smp_meta), resume=resume, overwrite=overwrite):
                prog = adopt_saved_best(folder, load_state(folder, learner, rng, n_updates))
        bar = progress_bar(progress, hp, prog.start * B, f"{task.name} {cfg.label}")
        interrupted, last_save, u = False, time.perf_counter(), prog.start
        with StopFlag() as flag:
            for u in range(prog.start, n_updates):
                # -- a batch of episodes under the behaviour rule, then the update
                t_upd = time.perf_counter()
                t0 = u * B
                nb = min(B, hp.episodes - t0)
                idx = np.zeros(nb, np.int64) if cfg.states == "fixed" else rng.choice(len(train_states), nb, replace=False)
                eps = epsilon(t0 + np.arange(nb), hp)
                learner.net.train()
                roll = collect(env, train_states[idx], Behaviour(cfg.algo, learner.actor, eps, rng, master))
                loss = update(learner, roll, hp, cfg, rng)
                check_finite(learner, loss, u, prog, folder)
                # -- greedy test; a strictly better reward keeps these weights
                learner.net.eval()
                test = float(evaluate_greedy(task, learner.net, test_states).mean())
                if test > prog.best:
                    prog.best, prog.best_update = test, u
                    prog.best_state = copy.deepcopy(learner.net.state_dict())
                    if folder is not None:
                        save_best(folder, task, cfg, learner, prog, B, smp_meta)
                prog.elapsed += time.perf_counter() - t_upd
                prog.rows.append(curve_row(prog.rows, u, t0 + nb, float(eps[-1]), roll, test, prog.best, loss,
                                           prog.elapsed))
                if bar is not None:
                    bar.update(nb)
                    bar.set_postfix(eps=f"{eps[-1]:.3f}", test=f"{test:.1f}", best=f"{prog.best:.1f}", refresh=False)
                # -- stop on Ctrl-C (or stop_after); save the state now and then
                if flag.stop or (stop_after is not None and u + 1 - prog.start >= stop_after and u + 1 < n_updates):
                    interrupted = True
                    break
                if folder is not None and time.perf_counter() - last_save > save_every_s:
                    save_state(folder, learner, prog, rng, u + 1)
                    last_save = time.perf_counter()
        if bar is not None:
            bar.close()
        # -- the state (training weights), then the best weights into the returned net
        if folder is not None:
            save_state(folder, learner, prog, rng, u + 1 if prog.rows and prog.rows[-1]["update"] == u else prog.start)
            finish_run(folder, task, cfg, prog, interrupted)
        learner.net.load_state_dict(prog.best_state)
        learner.net.eval()
        return TrainResult(learner.net, prog.best, prog.best_update, prog.rows, prog.elapsed, interrupted,
                           None if folder is None else folder.path, cfg)
    finally:
        torch.set_num_threads(old_threads)


def bench(args) -> dict:
    """``pe-game bench rl``: training time of Algorithms 3, 4, 5 with the task files' hyperparameters.

    Full: env1 and env3, generalized states. Quick (``args.quick``): 120 env1 episodes per
    algorithm (a smoke test). Algorithms 4 and 5 use a freshly initialised network in place of
    the SMP when no SMP checkpoint exists (same cost). Times are wall seconds, one torch thread.
    """
    quick = bool(getattr(args, "quick", False))
    out: dict = {"quick": quick, "rows": [], "note": "wall seconds, one torch thread, shared CPU"}
    for name in ["env1"] if quick else ["env1", "env3"]:
        task = load_task(name)
        episodes = 120 if quick else task.hyperparameters.episodes
        smp_path = smp_checkpoint(task.game.map.name, task.res, "pursuer")
        if smp_path.exists():
            smp_net, smp_source = load_smp(smp_path, task)[0], str(smp_path)
        else:
            with torch.random.fork_rng():
                torch.manual_seed(0)
                smp_net = ThesisMLP(N_PURSUER_ACTIONS)
            smp_source = "fresh ThesisMLP (no SMP checkpoint found)"
        for algo in ALGORITHMS:
            cfg = RLConfig(algo=algo, hyper=replace(RLConfig().hyper, episodes=episodes))
            res = train(task, cfg, None, progress=False, smp_net=smp_net)
            hours = thesis.rl(name).get("training_hours", {}).get("generalized", {}).get(algo)
            out["rows"].append({
                "task": name, "algo": algo, "episodes": episodes, "batch_size": task.hyperparameters.batch_size,
                "seconds": round(res.seconds, 2), "episodes_per_s": round(episodes / res.seconds, 1),
                "best_test_reward": res.best_test, "thesis_hours": hours,
                "speedup_vs_thesis": None if hours is None or quick else round(hours * 3600 / res.seconds, 1),
                "smp": smp_source,
            })
    return out
