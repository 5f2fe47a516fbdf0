"""Warm starts of the MLP networks across team sizes and obstacle counts (a curriculum: N = 1 -> 3, 3 -> 4).

Only the first layer of an MLP reads a layout whose width depends on ``N`` and ``K`` (``envs/observation.py``:
``7 + 4 N + 5 (N - 1) + 4 K`` per robot; the shared actor appends an ``N``-wide one-hot index, the team critic
reads every robot's observation and then every robot's action). Every deeper layer keeps its shape, so a
parent's MLPs carry over once their first-layer columns are mapped onto the child's layout:

- a feature the child shares with the parent (its own state; goals ``m < N_p``; teammate slots ``s < N_p - 1``;
  obstacle slots ``j < K_p``; in the critic, robots ``n < N_p`` and their actions) keeps its weights;
- a feature the parent never saw (a later goal, teammate slot or obstacle slot, a later robot's block in the
  critic) starts at weight 0: the child ignores it at first and computes the parent's function of the rest;
- the shared actor's one-hot columns are per-robot biases; a new robot's column is the mean of the parent's
  (with ``N_p = 1``, its one constant column, so every robot starts as the single parent robot).

Features of the parent the child lacks (a smaller child) are dropped. Networks the map does not cover (the
per-robot MLPs, ``critic: per_robot``) and the size-agnostic ``"set"`` actor (which needs no map) are refused
with a message that says so; the size-agnostic ``critic: set`` beside the MLP actor carries over unchanged.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import torch

from envs.observation import GOAL_FEATURES, OBSTACLE_FEATURES, OWN_FEATURES, ROBOT_FEATURES, observation_size

ZERO = -1  # source of a child column the parent never saw: weight 0
MEAN_INDEX = -2  # source of a new robot's one-hot column: the mean of the parent's one-hot columns

ACTOR_FIRST_LAYERS = ("actors.nets.0.0.weight", "target_actors.nets.0.0.weight")
CRITIC_FIRST_LAYERS = ("critics.net.0.weight", "target_critics.net.0.weight")


def observation_sources(parent: tuple[int, int], child: tuple[int, int]) -> np.ndarray:
    """``(obs_dim_child,)`` int: the parent column of each child observation column (``ZERO`` where none).

    ``parent`` and ``child`` are ``(N, K)``."""
    (n_p, k_p), (n_c, k_c) = parent, child
    sources = [np.arange(OWN_FEATURES)]
    parent_robots, parent_obstacles = OWN_FEATURES + GOAL_FEATURES * n_p, observation_size(n_p, 0)
    blocks = ((OWN_FEATURES, GOAL_FEATURES, n_c, n_p), (parent_robots, ROBOT_FEATURES, n_c - 1, n_p - 1),
              (parent_obstacles, OBSTACLE_FEATURES, k_c, k_p))
    for parent_start, width, child_count, parent_count in blocks:
        for slot in range(child_count):
            start = parent_start + width * slot
            sources.append(np.arange(start, start + width) if slot < parent_count else np.full(width, ZERO))
    return np.concatenate(sources)


def actor_sources(parent: tuple[int, int], child: tuple[int, int]) -> np.ndarray:
    """Sources of the shared actor's input columns: the observation, then the one-hot index."""
    n_p, n_c = parent[0], child[0]
    index = [observation_size(*parent) + n if n < n_p else MEAN_INDEX for n in range(n_c)]
    return np.concatenate([observation_sources(parent, child), np.array(index, dtype=np.int64)])


def critic_sources(parent: tuple[int, int], child: tuple[int, int], action_dim: int) -> np.ndarray:
    """Sources of the team critic's input columns: robot ``n``'s observation for every ``n``, then its action."""
    n_p, n_c = parent[0], child[0]
    obs_p, obs_map = observation_size(*parent), observation_sources(parent, child)
    blocks = [np.where(obs_map == ZERO, ZERO, obs_map + n * obs_p) if n < n_p else np.full(obs_map.shape, ZERO)
              for n in range(n_c)]
    actions = np.arange(action_dim)
    blocks += [n_p * obs_p + n * action_dim + actions if n < n_p else np.full(action_dim, ZERO) for n in range(n_c)]
    return np.concatenate(blocks)


def widen_columns(weight: torch.Tensor, sources: np.ndarray, mean_columns: np.ndarray | None = None) -> torch.Tensor:
    """A first-layer weight ``(H, in_parent)`` mapped to ``(H, len(sources))`` (module doc for the rules)."""
    out = torch.zeros(weight.shape[0], len(sources), dtype=weight.dtype)
    copied = np.flatnonzero(sources >= 0)
    out[:, copied] = weight[:, sources[copied]]
    means = np.flatnonzero(sources == MEAN_INDEX)
    if means.size:
        if mean_columns is None:
            raise ValueError("a new one-hot column needs the parent's one-hot columns")
        out[:, means] = weight[:, mean_columns].mean(dim=1, keepdim=True)
    return out


def widen_mlp_state(model: Mapping[str, torch.Tensor], parent_meta: Mapping[str, Any], child: tuple[int, int],
                    child_algo: Mapping[str, Any], action_dim: int) -> dict[str, torch.Tensor]:
    """The parent's MADDPG state dict with the first layers of the shared actor and the team MLP critic (and
    their targets) mapped from the parent's ``(N, K)`` to ``child``; every other tensor is unchanged.

    ``ValueError`` naming the mismatch when the parent's networks cannot be mapped: other networks than the
    shared MLP actor and the team MLP critic, another width, frame or action size."""
    algo, world = parent_meta.get("algo") or {}, parent_meta.get("world") or {}
    parent = (int(world.get("robots", 0)), int(world.get("obstacles", 0)))
    for key, needed in (("network", ("mlp",)), ("share_parameters", (True,)), ("critic", ("team", "set"))):
        for name, settings in (("parent", algo), ("this run", child_algo)):
            if settings.get(key) not in needed:
                raise ValueError(f"widening MLPs from {parent} to {child} robots/obstacles needs {key}: "
                                 f"{' or '.join(map(repr, needed))}; the {name} has {settings.get(key)!r}")
    for key in ("hidden", "frame", "critic"):
        if algo.get(key) != child_algo.get(key):
            raise ValueError(f"the parent's {key} is {algo.get(key)!r}, this run's {child_algo.get(key)!r}")
    if parent_meta.get("action_dim") != action_dim:
        raise ValueError(f"the parent acts with {parent_meta.get('action_dim')} action components, this run with "
                         f"{action_dim} (another dynamics model)")
    obs_p, n_p = observation_size(*parent), parent[0]
    one_hot = obs_p + np.arange(n_p)
    actor = (actor_sources(parent, child), one_hot, obs_p + n_p)  # sources, one-hot columns, parent input width
    critic = (critic_sources(parent, child, action_dim), None, n_p * (obs_p + action_dim))
    maps = dict.fromkeys(ACTOR_FIRST_LAYERS, actor)
    if algo.get("critic") == "team":  # the "set" critic's weights do not depend on N or K
        maps.update(dict.fromkeys(CRITIC_FIRST_LAYERS, critic))
    state = dict(model)
    for name, (sources, mean_columns, expected) in maps.items():
        if name not in state:
            raise ValueError(f"the parent checkpoint has no {name}")
        if state[name].shape[1] != expected:
            raise ValueError(f"the parent's {name} reads {state[name].shape[1]} inputs, not the {expected} of "
                             f"N = {parent[0]}, K = {parent[1]}")
        state[name] = widen_columns(state[name], sources, mean_columns)
    return state
