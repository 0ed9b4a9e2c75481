"""The ``cppo`` policy kind: a continuous PPO pursuer checkpoint (``pe-game train cppo``) as a player.

Registered through the ``pe_game.policies`` entry points (``pe_game`` never imports
``learners``). The greedy player takes the actor's mean displacement ``(dy, dx)`` and maps it into
the action box with :func:`pe_game.continuous.displacement_to_polar` (length capped at
``r_max``), as :func:`learners.rl.continuous.play` does without noise. It plays only in a game with
continuous actions (a scenario with ``actions = "continuous"``) whose ``r_max`` is the one the
checkpoint was trained with.

Parameters: ``checkpoint`` (a ``best.safetensors`` state file, or a run folder holding one;
default :data:`DEFAULT_CHECKPOINT`, where ``pe-game train cppo MAP`` writes with seed 0) and
``name``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from learners.nets import check_fields, game_fields
from learners.rl.continuous import load_actor
from learners.runs import RunDirError
from pe_game.continuous import default_r_max, displacement_to_polar
from pe_game.policies.base import PolicyContext, PolicyError
from pe_game.policies.continuous import CONTINUOUS_KINDS, continuous_r_max

PARAMS = ("checkpoint", "name")
#: The checkpoint a spec without one plays (``{map}``: the context's map name).
DEFAULT_CHECKPOINT = "{runs}/rl/{map}/cppo-s0/best.safetensors"


class CPPOPolicy:
    """The greedy continuous PPO pursuer (module docstring)."""

    actions = "continuous"

    def __init__(self, actor, r_max: float, name: str):
        self.actor = actor
        self.r_max = r_max
        self.agent = "pursuer"
        self.name = name

    def reset(self, n_games: int, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray, mask=None) -> np.ndarray:
        with torch.no_grad():
            loc, _ = self.actor(torch.as_tensor(np.asarray(obs, dtype=np.float32)))
        return displacement_to_polar(loc.numpy().astype(np.float64), self.r_max)


def make_cppo_policy(params: dict, ctx: PolicyContext) -> CPPOPolicy:
    """A continuous PPO pursuer (``checkpoint``, ``name``; continuous-action games only)."""
    extra = sorted(set(params) - set(PARAMS))
    if extra:
        raise PolicyError(f"{ctx.source}: policy kind 'cppo' has no parameter {extra[0]!r} (allowed: {', '.join(PARAMS)})")
    r_max = continuous_r_max(ctx, "cppo")
    given = params.get("checkpoint", DEFAULT_CHECKPOINT.replace("{map}", ctx.game_map.name))
    if not isinstance(given, str | Path):
        raise PolicyError(f"{ctx.source}: policy kind 'cppo' needs checkpoint = PATH (a best.safetensors file or a run folder)")
    path = ctx.resolve(given)
    if path.is_dir():
        path = path / "best.safetensors"
    if not path.exists():
        how = CONTINUOUS_KINDS["cppo"].format(map=ctx.game_map.name)
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: {path} not found; train it with '{how}'")
    try:
        actor, state = load_actor(path)
    except (RunDirError, KeyError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        first = first.split("; pass --overwrite")[0]  # the run folder's advice does not apply here
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: not a cppo checkpoint ({first})") from None
    if state.get("kind") != "cppo":
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: kind {state.get('kind')!r}, expected 'cppo'")
    check_fields(state, game_fields(ctx.game_map, ctx.res, rules=ctx.game_rules), f"{ctx.source}: {path}", PolicyError)
    trained = float(state.get("config", {}).get("r_max", 0.0)) or default_r_max(ctx.res)
    if not np.isclose(trained, r_max, rtol=0, atol=1e-12):
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: trained with r_max = {trained!r}, "
                          f"the game's r_max is {r_max!r} (set r_max = {trained!r})")
    return CPPOPolicy(actor, r_max, params.get("name") or "cppo-pursuer")
