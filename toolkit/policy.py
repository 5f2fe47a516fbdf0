"""Looking methods up by name: ``policy_class``, ``make_policy``, ``available_policies``.

The ``Policy`` contract and the ``register_policy`` decorator live in the world's layer
(``envs/policy.py``) so that planners import nothing above themselves; they are re-exported here for
compatibility. Methods register themselves on import; ``METHOD_MODULES`` lists the modules imported
before a lookup.
"""

from __future__ import annotations

import importlib
from typing import Any

from envs.policy import POLICIES, Policy, register_policy
from toolkit.methods import policy_modules

__all__ = ["METHOD_MODULES", "POLICIES", "Policy", "available_policies", "make_policy", "policy_class",
           "register_policy"]

METHOD_MODULES: tuple[str, ...] = policy_modules()  # from the table of methods (toolkit/methods.py)
"""Every module listed here is one method family; importing it registers its methods."""


def policy_class(name: str) -> type[Policy]:
    """The class registered as ``name`` (importing the modules that register methods)."""
    _import_methods()
    try:
        return POLICIES[name]  # type: ignore[return-value]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; valid: {sorted(POLICIES)}") from None


def make_policy(name: str, **kwargs: Any) -> Policy:
    """Build the method registered as ``name``."""
    return policy_class(name)(**kwargs)


def available_policies() -> list[str]:
    """Names of every registered method, sorted."""
    _import_methods()
    return sorted(POLICIES)


def _import_methods() -> None:
    """Import every module of ``METHOD_MODULES`` (each registers its methods)."""
    for module in METHOD_MODULES:
        importlib.import_module(module)
