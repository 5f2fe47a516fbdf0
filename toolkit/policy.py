"""The one interface every method implements, classical or learned, and the registry of methods.

Evaluation treats all methods alike: it resets a batched ``World`` on new scenarios, calls
``policy.reset(world, seeds)``, then ``policy.act(world)`` every step until the episodes end. A policy
reads what it needs from the world (``world.observations()`` for learned policies, ``world.snapshot()``
for planners) and must not change it. A method is one module that subclasses ``Policy`` and decorates
it with ``@register_policy``; ``make_policy(name, ...)`` builds it by name.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Callable, ClassVar, TypeVar

import numpy as np

if TYPE_CHECKING:
    from envs.config import WorldConfig
    from envs.world import World


class Policy:
    """A team policy over a batch of ``B`` episodes of ``N`` robots.

    ``safety`` is the world safety mode the method is evaluated with (``"min"`` for methods whose
    safety is the velocity-obstacle layer, ``"none"`` for methods that must be safe on their own or,
    like MARL, are not). ``planning_time_s`` ``(B,)`` holds one-off planning time per episode (0 for
    purely reactive methods); per-step time is measured by the caller around ``act``.
    """

    name: ClassVar[str]
    safety: ClassVar[str] = "none"

    def __init__(self) -> None:
        self.planning_time_s = np.zeros(0)

    def reset(self, world: "World", seeds: np.ndarray) -> None:
        """New episodes started in every environment of ``world``; ``seeds`` ``(B,)`` seed any randomness."""
        self.planning_time_s = np.zeros(world.num_envs)

    def act(self, world: "World") -> np.ndarray:
        """Actions ``(B, N, action_dim)`` in [-1, 1] for the world's current state."""
        raise NotImplementedError

    @classmethod
    def not_applicable(cls, config: "WorldConfig") -> str | None:
        """Why the method cannot run on worlds of ``config`` (``None`` when it can)."""
        return None

    def failures(self) -> list[str | None]:
        """Per-episode planning failure reasons (``None`` = no failure); planners override."""
        return [None] * len(self.planning_time_s)


class Timer:
    """Context manager accumulating wall time in seconds (``elapsed``)."""

    def __enter__(self) -> "Timer":
        self._start = time.perf_counter()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.elapsed = time.perf_counter() - self._start


POLICIES: dict[str, Callable[..., Policy]] = {}
T = TypeVar("T")


def register_policy(cls: T) -> T:
    """Class decorator: make a ``Policy`` subclass available to ``make_policy`` under its ``name``."""
    name = cls.name  # type: ignore[attr-defined]
    if name in POLICIES:
        raise ValueError(f"policy {name!r} registered twice")
    POLICIES[name] = cls  # type: ignore[assignment]
    return cls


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
    _import_methods()
    return sorted(POLICIES)


def _import_methods() -> None:
    """Methods register themselves on import; every module listed here is one method family."""
    import importlib

    for module in METHOD_MODULES:
        importlib.import_module(module)


METHOD_MODULES: tuple[str, ...] = ("planners.rvo", "planners.gap_policy", "planners.capt", "toolkit.learned")
