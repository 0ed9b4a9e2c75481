"""The policy kind ``generalist``: a map-conditioned network playing any map that fits its raster.

``{kind = "generalist", checkpoint = PATH}`` (a ``.safetensors`` file or a run's ``best/`` folder
holding ``AGENT.safetensors``; optional ``name``). The checkpoint must have the game's rule,
``pursuer_stay`` and resolution, and the map must fit its raster; nothing is trained for the map.

``search = D`` (default 0: the network alone) and ``rollout = R`` (default 20) play the search of
:mod:`learners.search` over both players' networks: the other player's checkpoint is
``OTHER.safetensors`` in the folder (or beside the file).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from learners.generalist.model import BoundNet, RasterError, check_fits, load_generalist
from learners.nets import KINDS, NetPolicy, game_visibility
from learners.search import SearchNet, checkpoint_files, partner_hint, search_settings, shared_pair
from pe_game.policies.base import AGENTS, PolicyContext, PolicyError

PARAMS = ("checkpoint", "name", "search", "rollout")


def _load(path: Path, given, ctx: PolicyContext, agent: str):
    """``(net, metadata)`` of ``agent``'s checkpoint at ``path``, checked against the game; one-line PolicyError."""
    if not path.exists():
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: {path} not found"
                          f"{partner_hint(agent, ctx.agent)}; train it with '{KINDS['generalist']['train']}'")
    expect = {"res": ctx.res, "rule": ctx.rule, "pursuer_stay": bool(ctx.pursuer_stay), "agent": agent}
    try:
        net, meta = load_generalist(path, expect)
        check_fits(ctx.grid, net.raster, str(path))
    except (ValueError, RasterError) as exc:
        raise PolicyError(f"{ctx.source}: field 'checkpoint' = {str(given)!r}: {exc}") from None
    return net, meta


def generalist_policy(params: Mapping, ctx: PolicyContext) -> NetPolicy:
    """The ``generalist`` player of ``ctx.agent`` on ``ctx``'s map (see the module docstring)."""
    extra = sorted(set(params) - set(PARAMS))
    if extra:
        raise PolicyError(f"{ctx.source}: policy kind 'generalist' has no parameter {extra[0]!r} "
                          f"(allowed: {', '.join(PARAMS)})")
    given = params.get("checkpoint")
    if not isinstance(given, str | Path):
        raise PolicyError(f"{ctx.source}: policy kind 'generalist' needs checkpoint = PATH (a .safetensors file or a folder)")
    try:
        settings = search_settings(params, ctx.source)
    except ValueError as exc:
        raise PolicyError(str(exc)) from None
    files = checkpoint_files(ctx.resolve(given), ctx.agent, bool(settings.depth))
    loaded = {a: _load(path, given, ctx, a) for a, path in files.items()}
    visible = game_visibility(ctx)
    bound = {a: BoundNet(net, ctx.grid, visible, bool(ctx.pursuer_stay)) for a, (net, _) in loaded.items()}
    name = params.get("name") or f"generalist-{ctx.agent}" + (f"-search{settings.depth}" if settings.depth else "")
    if not settings.depth:
        return NetPolicy(bound[ctx.agent], ctx.agent, name, KINDS["generalist"]["masked"])
    key = tuple(loaded[a][1]["sha256"] for a in AGENTS)
    try:
        pair = shared_pair(bound, key, ctx.grid, visible, ctx.game_rules, bool(ctx.pursuer_stay), settings)
    except ValueError as exc:
        raise PolicyError(f"{ctx.source}: field 'search' = {settings.depth}: {exc}") from None
    return NetPolicy(SearchNet(pair, ctx.agent), ctx.agent, name, KINDS["generalist"]["masked"])


def make_generalist_policy(params: dict, ctx: PolicyContext) -> NetPolicy:
    """A map-conditioned player (``checkpoint``, ``name``, ``search``, ``rollout``); see :mod:`learners.generalist.policy`."""
    return generalist_policy(params, ctx)
