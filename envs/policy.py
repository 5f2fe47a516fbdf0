"""The one interface every method implements, classical or learned, and the decorator that registers it.

Evaluation treats all methods alike: it resets a batched ``World`` on new scenarios, calls
``policy.reset(world, seeds)``, then ``policy.act(world)`` every step until the episodes end. A policy
reads what it needs from the world (``world.observations()`` for learned policies, ``world.snapshot()``
for planners) and must not change it. A method is one module that subclasses ``Policy`` and decorates
it with ``@register_policy``. The contract lives here, beside the world, so that planners need nothing
above their layer; looking methods up by name (``make_policy``) is ``toolkit/policy.py``'s job.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, ClassVar, TypeVar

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


POLICIES: dict[str, Callable[..., Policy]] = {}
"""Registered methods by name (filled by ``register_policy``)."""
T = TypeVar("T")


def register_policy(cls: T) -> T:
    """Class decorator: make a ``Policy`` subclass available to ``make_policy`` under its ``name``."""
    name = cls.name  # type: ignore[attr-defined]
    if name in POLICIES:
        raise ValueError(f"policy {name!r} registered twice")
    POLICIES[name] = cls  # type: ignore[assignment]
    return cls
