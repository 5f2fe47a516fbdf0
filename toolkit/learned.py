"""Learned methods behind the ``Policy`` interface: ``"marl"``, ``"marl-rvo"`` (MADDPG) and ``"cppo"`` (SB3 PPO).

Each loads a checkpoint (``toolkit/checkpoint.py``) and acts deterministically on ``world.observations()``:
MADDPG robots each run their own actor on their own observation (decentralized execution); C-PPO runs one
centralized policy on the concatenated observations (its Gaussian's mean).

Checkpoint location: the ``checkpoint`` argument (a checkpoint directory or a training run folder, whose
``best/`` then ``latest/`` is used), or by default ``checkpoints/<method>/N<robots>_K<obstacles>_<dynamics>/``
under the repository root, resolved at ``reset`` from the world's config. A missing default checkpoint
raises ``FileNotFoundError`` naming the path and the command that trains it.

Inference safety (``Policy.safety``, the ``eval_safety`` of the table of methods, ``toolkit/methods.py``):
``"min"`` for MARL+RVO and C-PPO (paper: the min projection replaces the training-time sigmoid projection),
``"none"`` for MARL.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, ClassVar

import numpy as np
import torch

from toolkit.algorithms import algorithm as algorithm_of
from toolkit.checkpoint import Checkpoint, CheckpointError, load_checkpoint, load_state_dict_checked, prefixed
from toolkit.methods import CHECKPOINT_ROOT, METHODS, ROOT, ConfigKey
from toolkit.policy import Policy, register_policy


def default_checkpoint(method: str, robots: int, obstacles: int, dynamics: str) -> Path:
    """``checkpoints/<method>/N<robots>_K<obstacles>_<dynamics>/`` under the repository root."""
    return CHECKPOINT_ROOT / method / ConfigKey(robots, obstacles, dynamics).name


def shown_path(path: Path) -> str:
    """``path`` relative to the repository root where it lies inside it (so records read the same on every
    clone), else as given."""
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def train_command(method: str, robots: int, obstacles: int, dynamics: str) -> str:
    """The commands that train a checkpoint and ship it where ``default_checkpoint`` looks."""
    run = f"runs/{method}_{ConfigKey(robots, obstacles, dynamics).name}"
    return (f"python -m toolkit.train {method} --robots {robots} --obstacles {obstacles} --dynamics {dynamics} "
            f"--out {run} && python -m toolkit.ship {run}")


class CallablePolicy(Policy):
    """A policy from a function ``observations (B, N, obs_dim) -> actions (B, N, A)`` (used during training)."""

    name = "callable"

    def __init__(self, act_fn: Callable[[np.ndarray], np.ndarray], safety: str) -> None:
        super().__init__()
        self._act_fn = act_fn
        self.safety = safety  # type: ignore[misc]  # instance-level: the training method decides

    def act(self, world: Any) -> np.ndarray:
        return np.asarray(self._act_fn(world.observations()), dtype=np.float64)


class LearnedPolicy(Policy):
    """Base of the checkpoint-backed policies: one subclass per algorithm (``_build``, its base in
    ``toolkit.algorithms.ALGORITHMS``), subclassed per method with ``name``, ``safety`` and ``algorithm``."""

    algorithm: ClassVar[str]  # the method's algorithm (set with its row, by _register_learned_methods)

    def __init__(self, checkpoint: str | Path | None = None) -> None:
        super().__init__()
        self.checkpoint_path = None if checkpoint is None else Path(checkpoint)
        self.checkpoint: Checkpoint | None = None
        self._act_fn: Callable[[np.ndarray], np.ndarray] | None = None
        self._structure: tuple[int, int, str] | None = None
        if self.checkpoint_path is not None:
            self.load(self.checkpoint_path)

    # loading
    def load(self, path: str | Path, world: Any = None) -> None:
        """Load the checkpoint at ``path`` (validated against ``world`` if given)."""
        kwargs = {}
        if world is not None:
            kwargs = {"world_config": world.config, "obs_dim": world.obs_dim, "action_dim": world.action_dim}
        checkpoint = load_checkpoint(path, method=self.name, **kwargs)
        self._act_fn = self._build(checkpoint)
        self.checkpoint = checkpoint
        w = checkpoint.meta["world"]
        self._structure = (w["robots"], w["obstacles"], w["dynamics"])

    def _build(self, checkpoint: Checkpoint) -> Callable[[np.ndarray], np.ndarray]:
        raise NotImplementedError

    @staticmethod
    def size_agnostic(checkpoint: Checkpoint) -> bool:
        """Whether the checkpoint's networks run for any number of robots and obstacles (same dynamics)."""
        return False

    def reset(self, world: Any, seeds: np.ndarray) -> None:
        super().reset(world, seeds)
        c = world.config
        structure = (c.robots, c.obstacles, c.dynamics)
        if self.checkpoint is None or (self.checkpoint_path is None and structure != self._structure):
            path = self.checkpoint_path or default_checkpoint(self.name, *structure)
            if self.checkpoint_path is None and not path.exists():
                raise FileNotFoundError(f"{self.name}: no checkpoint at {shown_path(path)} for robots={c.robots}, "
                                        f"obstacles={c.obstacles}, dynamics={c.dynamics!r}; train one with:\n  "
                                        + train_command(self.name, *structure))
            self.load(path, world)
        elif structure != self._structure and not (self.size_agnostic(self.checkpoint) and structure[2] == self._structure[2]):
            raise CheckpointError(f"{self.name}: checkpoint {self.checkpoint.path} is for robots, obstacles, dynamics = "
                                  f"{self._structure}, the world has {structure}")
        elif structure == self._structure:  # same structure: still check the dims (observation layout may have changed)
            meta = self.checkpoint.meta
            if (meta.get("obs_dim"), meta.get("action_dim")) != (world.obs_dim, world.action_dim):
                raise CheckpointError(f"{self.name}: checkpoint {self.checkpoint.path} has obs_dim={meta.get('obs_dim')}, "
                                      f"action_dim={meta.get('action_dim')}; the world has {world.obs_dim}, {world.action_dim}")

    def act(self, world: Any) -> np.ndarray:
        if self._act_fn is None:
            raise RuntimeError(f"{self.name}: act() before reset(world, seeds) loaded a checkpoint")
        return self._act_fn(world.observations())


class MADDPGPolicy(LearnedPolicy):
    """Decentralized MADDPG actors: robot n's action from robot n's observation only. A checkpoint of the
    size-agnostic ``"set"`` networks, given explicitly, runs on worlds of any ``N`` and ``K`` (same dynamics)."""

    @staticmethod
    def size_agnostic(checkpoint: Checkpoint) -> bool:
        return (checkpoint.meta.get("algo") or {}).get("network") == "set"

    def _build(self, checkpoint: Checkpoint) -> Callable[[np.ndarray], np.ndarray]:
        from toolkit.maddpg import MADDPGConfig, build_actor
        from toolkit.turn_command import TurnCommand

        meta = checkpoint.meta
        try:
            config = MADDPGConfig.from_dict(meta["algo"])
            actors = build_actor(meta["world"]["robots"], meta["obs_dim"], meta["action_dim"], config)
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"checkpoint {checkpoint.path}: meta.json is incomplete ({error})") from None
        load_state_dict_checked(actors, prefixed(checkpoint.model, "actors"), checkpoint.path)
        actors.eval()
        to_world = TurnCommand(meta["world"]) if config.turn_command else None

        def act(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                actions = actors(torch.as_tensor(obs, dtype=torch.float32))[0].numpy().astype(np.float64)
            return actions if to_world is None else to_world(obs, actions)

        return act


class CPPOPolicy(LearnedPolicy):
    """Centralized PPO: one SB3 ``ActorCriticPolicy`` on the joint observation, mean action."""

    def _build(self, checkpoint: Checkpoint) -> Callable[[np.ndarray], np.ndarray]:
        from toolkit.cppo import build_policy

        meta = checkpoint.meta
        robots, action_dim = meta["world"]["robots"], meta["action_dim"]
        policy = build_policy(robots * meta["obs_dim"], robots * action_dim, meta["algo"])
        load_state_dict_checked(policy, prefixed(checkpoint.model, "policy"), checkpoint.path)
        policy.set_training_mode(False)

        def act(obs: np.ndarray) -> np.ndarray:
            b = obs.shape[0]
            actions, _ = policy.predict(obs.reshape(b, -1), deterministic=True)
            return np.asarray(actions, dtype=np.float64).reshape(b, robots, action_dim)

        return act


def _register_learned_methods() -> None:
    """One registered ``Policy`` per learned row of the table of methods that lives here, a subclass of its
    algorithm's policy base (``toolkit.algorithms.ALGORITHMS``): a new method of an existing algorithm is its
    YAML and its row, nothing in this file."""
    for method in METHODS.values():
        if method.learned and method.module == __name__:
            base = algorithm_of(method.algorithm).policy_base()
            register_policy(type(base.__name__.replace("Policy", "") + "_" + method.name.replace("-", "_"), (base,),
                                 {"name": method.name, "safety": method.eval_safety, "algorithm": method.algorithm,
                                  "__module__": __name__, "__doc__": f"{method.label}: {base.__doc__.splitlines()[0]}"}))


_register_learned_methods()
