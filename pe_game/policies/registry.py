"""Policy kinds by name.

A kind is a factory ``factory(params: dict, ctx: PolicyContext) -> Policy``. Built-in kinds are
registered here; other packages (``learners`` among them) add theirs without ``pe_game``
importing them, through the entry-point group ``pe_game.policies`` in their ``pyproject.toml``::

    [project.entry-points."pe_game.policies"]
    smp = "learners.smp:make_smp_policy"

or at run time with :func:`register_policy_kind`. A spec is a dict ``{"kind": NAME, ...params}``
(a scenario file's ``[evader]`` / ``[pursuer]`` table) or just the kind name.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points

from pe_game.policies.base import AGENTS, Policy, PolicyContext, PolicyError

PolicyFactory = Callable[[dict, PolicyContext], Policy]

_KINDS: dict[str, PolicyFactory] = {}
_DESCRIPTIONS: dict[str, str] = {}
_ENTRY_POINTS_LOADED = False


def register_policy_kind(name: str, factory: PolicyFactory, description: str = "") -> None:
    """Register (or replace) a policy kind."""
    doc = (factory.__doc__ or "").strip()
    _KINDS[name] = factory
    _DESCRIPTIONS[name] = description or (doc.splitlines()[0] if doc else "")


def _register_builtin_and_plugin_kinds() -> None:
    """Add the built-in kinds and the entry-point kinds once; kinds registered earlier by name
    with :func:`register_policy_kind` keep their factory."""
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    from pe_game.policies.builtin import BUILTIN_KINDS

    for name, factory in BUILTIN_KINDS.items():
        if name not in _KINDS:
            register_policy_kind(name, factory)
    for ep in entry_points(group="pe_game.policies"):
        if ep.name in _KINDS:
            continue

        def lazy(params, ctx, _ep=ep):
            return _ep.load()(params, ctx)

        _KINDS[ep.name] = lazy
        _DESCRIPTIONS[ep.name] = f"from {ep.value}"


def policy_kinds() -> dict[str, str]:
    """Known kinds and a one-line description of each."""
    _register_builtin_and_plugin_kinds()
    return dict(sorted(_DESCRIPTIONS.items()))


def make_policy(spec: dict | str, ctx: PolicyContext) -> Policy:
    """Build the policy a spec describes, for ``ctx.agent``; clear errors for bad specs."""
    kinds = policy_kinds()
    if isinstance(spec, str):
        spec = {"kind": spec}
    if not isinstance(spec, dict) or "kind" not in spec:
        raise PolicyError(f"{ctx.source}: policy spec {spec!r} needs a 'kind' (one of {', '.join(kinds)})")
    if ctx.agent not in AGENTS:
        raise PolicyError(f"{ctx.source}: agent {ctx.agent!r} must be one of {', '.join(AGENTS)}")
    kind = spec["kind"]
    if kind not in _KINDS:
        raise PolicyError(f"{ctx.source}: field 'kind' = {kind!r}: unknown policy kind; known kinds: {', '.join(kinds)}")
    params = {k: v for k, v in spec.items() if k != "kind"}
    policy = _KINDS[kind](params, ctx)
    if getattr(policy, "agent", None) != ctx.agent:
        raise PolicyError(
            f"{ctx.source}: policy kind {kind!r} built a {getattr(policy, 'agent', '?')} policy, "
            f"but it was given to the {ctx.agent}"
        )
    return policy


def parse_policy_spec(text: str, option: str) -> dict | str:
    """A policy spec from the command line: a kind name, or a JSON object with a ``kind``."""
    import json

    text = text.strip()
    if not text:
        raise PolicyError(f"{option}: empty policy spec")
    if not text.startswith("{"):
        return text
    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PolicyError(f"{option} {text!r}: not valid JSON ({exc.msg} at column {exc.colno})") from None
    if not isinstance(spec, dict):
        raise PolicyError(f"{option} {text!r}: a JSON policy spec must be an object with a 'kind'")
    return spec
