"""Robot models behind one interface, chosen by name (``DYNAMICS``).

Every module in this package is imported here, so adding a model means adding one file that
decorates its class with ``@register_dynamics``.
"""

import importlib
import pkgutil

from envs.dynamics.base import ARRIVE_DISTANCE, Command, Dynamics, Turn, clip_speed, wrap_angle
from envs.dynamics.registry import DYNAMICS, make_dynamics, register_dynamics

for _module in pkgutil.iter_modules(__path__):
    if _module.name not in ("base", "registry"):
        importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["ARRIVE_DISTANCE", "Command", "Dynamics", "DYNAMICS", "Turn", "clip_speed", "make_dynamics",
           "register_dynamics", "wrap_angle"]
