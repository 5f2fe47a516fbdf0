"""Registry of robot models by name; a new model is one new module in this package."""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    from envs.config import WorldConfig
    from envs.dynamics.base import Dynamics

DYNAMICS: dict[str, type["Dynamics"]] = {}
T = TypeVar("T")


def register_dynamics(cls: T) -> T:
    """Class decorator: make a ``Dynamics`` subclass available under its ``name``."""
    if cls.name in DYNAMICS:  # type: ignore[attr-defined]
        raise ValueError(f"dynamics {cls.name!r} registered twice")  # type: ignore[attr-defined]
    DYNAMICS[cls.name] = cls  # type: ignore[attr-defined]
    return cls


def make_dynamics(config: "WorldConfig") -> "Dynamics":
    """Instantiate the model named by ``config.dynamics``."""
    try:
        return DYNAMICS[config.dynamics](config)
    except KeyError:
        raise ValueError(f"dynamics: unknown {config.dynamics!r}; valid: {sorted(DYNAMICS)}") from None
