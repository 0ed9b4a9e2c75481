"""Players: the :class:`Policy` protocol, the kind registry and the built-in kinds."""

from pe_game.policies.base import (
    AGENTS,
    N_ACTIONS,
    Policy,
    PolicyContext,
    PolicyError,
)
from pe_game.policies.registry import make_policy, policy_kinds, register_policy_kind

__all__ = [
    "AGENTS",
    "N_ACTIONS",
    "Policy",
    "PolicyContext",
    "PolicyError",
    "make_policy",
    "policy_kinds",
    "register_policy_kind",
]
