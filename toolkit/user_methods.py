"""Methods from outside the toolkit: a ``module:Class`` spec, or an installed package's entry point.

A method name handed to ``evaluate.compare`` or ``evaluate.watch`` is resolved (``resolve_method``) as

1. a registered method (``toolkit.policy.available_policies()``: the table of methods, ``toolkit/methods.py``);
2. an entry point of the group ``unlabeled_nav.methods`` of an installed distribution (``importlib.metadata``):
   the entry point's name is the method name, its value a ``module:Class``; a package declares it with
   ``[project.entry-points."unlabeled_nav.methods"] my-planner = "mypkg.planner:MyPolicy"``;
3. ``module:Class``: the class ``Class`` of the module ``module``, importable from the current directory or
   ``PYTHONPATH`` (the current directory is put on ``sys.path`` first).

The class must subclass ``envs.policy.Policy`` (``toolkit.policy.Policy``); it need not be registered.
Every failure is a ``MethodError`` (a ``ValueError``) naming the spec and what is wrong.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from importlib import metadata
from typing import Any

from toolkit.policy import Policy, available_policies, policy_class

ENTRY_POINT_GROUP = "unlabeled_nav.methods"


class MethodError(ValueError):
    """A method name or ``module:Class`` spec that does not give a ``Policy`` class."""


def entry_point_methods() -> dict[str, metadata.EntryPoint]:
    """The entry points of ``ENTRY_POINT_GROUP`` by name (a name registered in the toolkit is left out)."""
    builtin = set(available_policies())
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name not in builtin}


def available_methods() -> list[str]:
    """Registered methods, then entry-point methods of installed packages (``module:Class`` specs come on top)."""
    return available_policies() + sorted(entry_point_methods())


def _checked(cls: Any, spec: str) -> type[Policy]:
    if not (inspect.isclass(cls) and issubclass(cls, Policy)):
        what = f"class {cls.__module__}.{cls.__qualname__}" if inspect.isclass(cls) else type(cls).__name__
        raise MethodError(f"method {spec!r}: {what} is not a subclass of envs.policy.Policy "
                          "(subclass it and implement act(world))")
    return cls


def load_spec(spec: str) -> type[Policy]:
    """The ``Policy`` subclass named by ``spec = "module:Class"`` (``Class`` may be dotted: ``Outer.Inner``)."""
    module_name, sep, class_name = spec.partition(":")
    if not sep or not module_name.strip() or not class_name.strip():
        raise MethodError(f"method {spec!r}: expected module:Class, e.g. mypkg.planner:MyPolicy")
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.insert(0, cwd)
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise MethodError(f"method {spec!r}: cannot import module {module_name!r} ({error}); it must be importable "
                          "from the current directory or PYTHONPATH") from None
    target: Any = module
    for part in class_name.split("."):
        if not hasattr(target, part):
            where = getattr(module, "__file__", None) or module_name
            raise MethodError(f"method {spec!r}: module {module_name!r} ({where}) has no attribute {class_name!r}")
        target = getattr(target, part)
    return _checked(target, spec)


def resolve_method(name: str) -> type[Policy]:
    """The ``Policy`` class of a registered name, an entry-point name or a ``module:Class`` spec (module docstring)."""
    if not isinstance(name, str) or not name.strip():
        raise MethodError(f"method {name!r}: empty name")
    if name in available_policies():
        return policy_class(name)
    points = entry_point_methods()
    if name in points:
        try:
            loaded = points[name].load()
        except (ImportError, AttributeError) as error:
            raise MethodError(f"method {name!r}: entry point {points[name].value!r} of group {ENTRY_POINT_GROUP} "
                              f"cannot be loaded ({error})") from None
        return _checked(loaded, name)
    if ":" in name:
        return load_spec(name)
    raise MethodError(f"unknown method {name!r}; valid: {available_methods()}, or a user Policy class as module:Class")


def accepts_checkpoint(cls: type[Policy]) -> bool:
    """Whether ``cls(checkpoint=...)`` is possible (a learned method: ``toolkit.learned.LearnedPolicy`` and kin)."""
    try:
        parameters = inspect.signature(cls.__init__).parameters
    except (TypeError, ValueError):
        return False
    return "checkpoint" in parameters


def build_policy(name: str, **kwargs: Any) -> Policy:
    """An instance of the method ``name`` (``resolve_method``) built with ``kwargs``."""
    return resolve_method(name)(**kwargs)
