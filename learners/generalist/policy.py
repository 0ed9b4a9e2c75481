"""The policy kind ``generalist``: a map-conditioned network playing any map that fits its raster.

``{kind = "generalist", checkpoint = PATH}`` (a ``.safetensors`` file or a run's ``best/`` folder
holding ``AGENT.safetensors``; optional ``name``). The checkpoint must have the game's rule,
``pursuer_stay`` and resolution, and the map must fit its raster; nothing is trained for the map.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from learners.generalist.model import BoundNet, RasterError, check_fits, load_generalist
from learners.nets import KINDS, NetPolicy
from pe_game.policies.base import PolicyContext, PolicyError
from pe_game.visibility import visibility_table

PARAMS = ("checkpoint", "name")


def generalist_policy(params: Mapping, ctx: PolicyContext) -> NetPolicy:
    """The ``generalist`` player of ``ctx.agent`` on ``ctx``'s map (see the module docstring)."""
    spec = KINDS["generalist"]
    extra = sorted(set(params) - set(PARAMS))
    if extra:
        raise PolicyError(f"{ctx.source}: policy kind 'generalist' has no parameter {extra[0]!r} "
                          f"(allowed: {', '.join(PARAMS)})")
    given = params.get("checkpoint")
    if not isinstance(given, str | Path):
        raise PolicyError(f"{ctx.source}: policy kind 'generalist' needs checkpoint = PATH (a .safetensors file or a folder)")
    path = ctx.resolve(given)
    if path.is_dir():
        path = path / f"{ctx.agent}.safetensors"
    if not path.exists():
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: {path} not found; train it with "
                          f"'{spec['train']}'")
    expect = {"res": ctx.res, "rule": ctx.rule, "pursuer_stay": bool(ctx.pursuer_stay), "agent": ctx.agent}
    try:
        net, _ = load_generalist(path, expect)
        check_fits(ctx.grid, net.raster, str(path))
    except (ValueError, RasterError) as exc:
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: {exc}") from None
    visible = ctx.game.solution.visible if ctx.game is not None else visibility_table(ctx.grid, ctx.rule).visible
    bound = BoundNet(net, ctx.grid, visible, bool(ctx.pursuer_stay))
    return NetPolicy(bound, ctx.agent, params.get("name") or f"generalist-{ctx.agent}", spec["masked"])


def make_generalist_policy(params: dict, ctx: PolicyContext) -> NetPolicy:
    """A map-conditioned player (``checkpoint``, ``name``); see :mod:`learners.generalist.policy`."""
    return generalist_policy(params, ctx)
