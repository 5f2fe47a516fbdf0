"""The learners: the ``Trainer`` protocol and ``ALGORITHMS``, one ``Algorithm`` record per training algorithm.

``ALGORITHMS`` maps an ``algorithm`` of the table of methods (``toolkit/methods.py``) to the algorithm's three
pieces: its config dataclass (a ``DictConfig``, the YAML's ``algo`` section), its trainer class (a
``Trainer``, what ``toolkit.train`` drives) and the checkpoint-backed ``Policy`` base that runs its
checkpoints (``toolkit.learned`` registers one subclass of it per learned row of the table). It is the only
per-algorithm list: ``toolkit.train`` and ``toolkit.learned`` both read it. Adding a learner is its module,
its YAML (``toolkit/configs/<method>.yaml``) and one line here.

Each piece is named ``"module:attribute"`` and imported on first use, so this module imports neither the
learners nor ``toolkit.learned``: both of them import it without an import cycle, and looking up a planner by
name does not import every learner.
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np
    import torch

    from envs.policy import Policy
    from toolkit.dataclass_io import DictConfig


@runtime_checkable
class Trainer(Protocol):
    """What ``toolkit.train.Run`` drives: one learner on one batched training world (``trainer_class(config, world)``).

    ``steps`` counts environment transitions (``B`` per batched world step); ``learn`` runs until
    ``steps >= total_timesteps`` (stopping at the first batched step that reaches it) and calls
    ``hook(trainer)`` after every batched step. ``finished`` collects the training episodes that ended
    since ``Run`` last cleared it, each ``{"return", "length", "success", "collisions"}``
    (``toolkit.train.EPISODE_KEYS``: undiscounted world return, steps, 1.0 when every goal was covered with
    no collision in the episode, new contacts), the same meanings for every learner. ``obs_dim`` and
    ``action_dim`` are per robot.
    """

    config: DictConfig  # the algorithm's config dataclass (``to_dict()``, ``seed``)
    steps: int
    obs_dim: int
    action_dim: int
    updates: int | None  # gradient update rounds so far (None where the learner does not count them)
    finished: list[dict[str, float]]

    def scalars(self) -> dict[str, float]:
        """TensorBoard scalars of the learner at this step (tag -> value): latest losses, schedules."""

    def set_logger(self, folder: str) -> None:
        """Send the learner's own logs (if it has any beyond ``scalars``) to TensorBoard in ``folder``."""

    def learn(self, total_timesteps: int, hook: Callable[[Any], None] | None = None) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic team actions ``(B, N, action_dim)`` for observations ``(B, N, obs_dim)``."""

    def model_state(self) -> dict[str, torch.Tensor]: ...

    def training_state(self) -> dict[str, Any]: ...

    def replay_state(self) -> dict[str, torch.Tensor] | None: ...

    def load(self, model: Mapping[str, torch.Tensor], training: Mapping[str, Any] | None,
             replay: Mapping[str, torch.Tensor] | None = None) -> None: ...

    def warm_start(self, model: Mapping[str, torch.Tensor], parent_meta: Mapping[str, Any]) -> None:
        """Load a parent checkpoint's networks (its ``model`` and ``meta``) to start a new run."""


@dataclass(frozen=True)
class Algorithm:
    """One learner: where its config dataclass, its trainer class and its checkpoint-backed policy base live."""

    config: str  # "module:Class" of its DictConfig dataclass (the YAML's algo section)
    trainer: str  # "module:Class" following ``Trainer``, built as ``Class(config, training_world)``
    policy: str  # "module:Class" of its ``toolkit.learned.LearnedPolicy`` subclass (loads and runs checkpoints)

    def config_class(self) -> type[DictConfig]:
        return _resolve(self.config)

    def trainer_class(self) -> type[Trainer]:
        return _resolve(self.trainer)

    def policy_base(self) -> type[Policy]:
        return _resolve(self.policy)


ALGORITHMS: dict[str, Algorithm] = {
    "maddpg": Algorithm("toolkit.maddpg:MADDPGConfig", "toolkit.maddpg:MADDPGTrainer", "toolkit.learned:MADDPGPolicy"),
    "ppo": Algorithm("toolkit.cppo:CPPOConfig", "toolkit.cppo:CPPOTrainer", "toolkit.learned:CPPOPolicy"),
}
"""Learner registry: algorithm name (the table of methods' ``algorithm``) -> its ``Algorithm``."""


def algorithm(name: str) -> Algorithm:
    """The record of ``name`` (``ValueError`` naming the known algorithms otherwise)."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}; valid: {sorted(ALGORITHMS)}") from None


@functools.cache
def _resolve(reference: str) -> Any:
    """The attribute named by ``"module:attribute"`` (its module imported on first use)."""
    module, _, attribute = reference.partition(":")
    return getattr(importlib.import_module(module), attribute)
