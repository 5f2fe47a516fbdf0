"""The batched world: ``B`` environments of ``N`` unlabeled disk robots, ``N`` goals and ``K`` obstacles.

One code path for 1 environment and for 4,096: every quantity is an array with a leading batch axis
and the step has no Python loop over environments or robots. The world does not reset itself; the
facades (``envs/parallel.py``, ``envs/centralized.py``, ``envs/vec_env.py``) decide when to.

Step pipeline: validate and clip actions -> dynamics (commanded velocity, heading) -> safety layer
(projection + braking fallback, ``envs/safety.py``) -> integrate -> swept collision check ->
coverage, reward, termination -> observations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.collision import Contacts
from envs.config import WorldConfig
from envs.dynamics import make_dynamics
from envs.noise import derive_keys, splitmix64, standard_normal
from envs.observation import TaskTerms, observation_size, observe
from envs.safety import SafetyLayer
from envs.scenario import Scenario, sample_scenarios

@dataclass(frozen=True)
class StepResult:
    """Outcome of one batched step; every array has the batch axis first."""

    observations: np.ndarray  # (B, N, obs_dim)
    rewards: np.ndarray  # (B,) global team reward
    terminated: np.ndarray  # (B,) bool: all goals covered (success)
    truncated: np.ndarray  # (B,) bool: episode_length reached without success
    collisions: np.ndarray  # (B,) int: pairs that came into contact during this step (new contacts)
    contacts: np.ndarray  # (B,) int: pairs in contact at any instant of this step
    projected: np.ndarray  # (B, N) bool: the safety projection changed this robot's velocity
    braked: np.ndarray  # (B, N) bool: the braking fallback stopped this robot
    success: np.ndarray  # (B,) bool: phi^T phi = I after the step

    @property
    def projections(self) -> np.ndarray:
        """(B,) int: robots whose velocity the safety projection changed this step."""
        return self.projected.sum(axis=1)

    @property
    def brakes(self) -> np.ndarray:
        """(B,) int: robots the braking fallback stopped this step (always 0 under safety "none" and "vo")."""
        return self.braked.sum(axis=1)


class World:
    """Batched multi-robot world; see the module docstring.

    ``reset`` samples scenarios from ``seed`` (or takes explicit ones); ``step`` advances every
    environment by one ``dt``. Observation layout per robot (``obs_dim``): own pose and velocities
    (7), every goal relative to the robot (4 per goal), the other robots in sensing range nearest first
    (5 per slot, ``N - 1`` slots), the obstacles in sensing range nearest first (4 per slot, ``K``
    slots); unsensed slots are zero with their ``sensed`` flag 0.
    """

    def __init__(self, config: WorldConfig | None = None, num_envs: int = 1, seed: int | None = None) -> None:
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs: must be an int >= 1, got {num_envs!r}")
        if config is not None and not isinstance(config, WorldConfig):
            raise TypeError(f"config: expected a WorldConfig, got {type(config).__name__}")
        self.config = config or WorldConfig()
        self.num_envs = int(num_envs)
        self.dynamics = make_dynamics(self.config)
        self.safety = SafetyLayer(self.config)
        n, k = self.config.robots, self.config.obstacles
        self.obs_dim = observation_size(n, k)
        self.state_dim = 7 * n + 4 * n + 3 * k
        self.action_dim = self.dynamics.action_dim
        b = self.num_envs
        self.positions = np.zeros((b, n, 2))
        self.headings = np.zeros((b, n))
        self.velocities = np.zeros((b, n, 2))
        self.angular_velocities = np.zeros((b, n))
        self.goals = np.zeros((b, n, 3))
        self.obstacle_centres = np.zeros((b, k, 2))
        self.obstacle_radii = np.zeros((b, k))
        self.steps = np.zeros(b, dtype=np.int64)
        self.noise_keys = np.zeros(b, dtype=np.uint64)
        self._contacts: Contacts | None = None
        self._observations = np.zeros((b, n, self.obs_dim), dtype=np.float32)
        self._terms: TaskTerms | None = None
        self._rng = np.random.default_rng(seed)
        self._needs_reset = True

    # --- reset ---------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, env_ids: np.ndarray | None = None,
              scenarios: Scenario | None = None, noise_keys: np.ndarray | None = None) -> np.ndarray:
        """Start new episodes in ``env_ids`` (default all) and return all observations ``(B, N, obs_dim)``.

        ``seed`` re-seeds the world's generator (scenario sampling and, unless ``noise_keys`` are given,
        the per-environment noise keys). ``scenarios`` (``len(env_ids)`` of them) replaces sampling;
        it is validated first.
        """
        if seed is not None:
            if not isinstance(seed, (int, np.integer)):
                raise TypeError(f"seed: expected an int, got {type(seed).__name__}")
            self._rng = np.random.default_rng(int(seed))
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=np.intp).reshape(-1)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise ValueError(f"env_ids: indices must lie in [0, {self.num_envs}), got {ids.tolist()}")
        if scenarios is None:
            scenarios = sample_scenarios(self.config, self._rng, ids.size)
        else:
            if len(scenarios) != ids.size:
                raise ValueError(f"scenarios: got {len(scenarios)} for {ids.size} environments")
            scenarios.validate(self.config)
        if noise_keys is None:
            noise_keys = splitmix64(self._rng.integers(0, 2**63, ids.size, dtype=np.uint64))
        else:
            noise_keys = np.asarray(noise_keys)
            if noise_keys.dtype.kind not in "iu" or noise_keys.size != ids.size:
                raise ValueError(f"noise_keys: expected {ids.size} integer keys (one per environment reset), "
                                 f"got shape {noise_keys.shape} of dtype {noise_keys.dtype}")
        self.positions[ids] = scenarios.starts
        self.headings[ids] = scenarios.start_headings
        self.velocities[ids] = 0.0
        self.angular_velocities[ids] = 0.0
        self.goals[ids] = scenarios.goals
        self.obstacle_centres[ids] = scenarios.obstacle_centres
        self.obstacle_radii[ids] = scenarios.obstacle_radii
        self.steps[ids] = 0
        self.noise_keys[ids] = np.asarray(noise_keys, dtype=np.uint64).reshape(ids.size)
        if self._contacts is not None:
            for array in self._contacts:
                array[ids] = False
        self._needs_reset = False
        self.refresh()
        return self._observations

    # --- step ----------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every environment by ``dt`` with actions ``(B, N, action_dim)`` in [-1, 1].

        Out-of-range actions are clipped to [-1, 1]; wrong shapes, non-numeric dtypes, NaN and inf raise.
        """
        if self._needs_reset:
            raise RuntimeError("World.step called before reset()")
        c = self.config
        actions = self._validated(actions)
        noise = standard_normal(self.noise_keys, self.steps, (c.robots, self.action_dim))
        command = self.dynamics.command(self.headings, self.angular_velocities, actions, noise, self.velocities)
        safe = self.safety.apply(self.positions, self.velocities, command.velocity, command.direction,
                                 self.obstacle_centres, self.obstacle_radii, command.bounds, self._contacts)
        displacement = safe.velocity * c.dt
        contacts = safe.contacts
        new_contacts = contacts.count(previous=self._contacts)
        self._contacts = contacts
        limit = c.bound - c.robot_radius
        self.positions = np.clip(self.positions + displacement, -limit, limit)  # walls are solid (safety=none)
        self.velocities = safe.velocity
        self.headings = command.heading
        self.angular_velocities = command.angular_velocity
        self.steps += 1

        self.refresh()
        success = self._terms.success
        rewards = self.rewards(safe.projected, new_contacts, success)
        truncated = (self.steps >= c.episode_length) & ~success
        return StepResult(self._observations, rewards, success.copy(), truncated, new_contacts,
                          contacts.count(), safe.projected, safe.braked, success)

    def _validated(self, actions: Any) -> np.ndarray:
        expected = (self.num_envs, self.config.robots, self.action_dim)
        array = as_array(actions, "actions", expected)
        if array.dtype.kind not in "fiu":
            raise TypeError(f"actions: expected a real numeric array, got dtype {array.dtype}")
        if array.shape != expected:
            raise ValueError(f"actions: expected shape {expected} (envs, robots, {self.config.dynamics} action_dim), got {array.shape}")
        array = array.astype(np.float64, copy=False)
        if not np.isfinite(array).all():
            raise ValueError("actions: contain NaN or inf")
        return np.clip(array, -1.0, 1.0)

    # --- task quantities -------------------------------------------------------------------------
    def refresh(self) -> None:
        """Recompute observations and task terms from the state arrays (after reset/step, or after a
        caller edited the state arrays directly)."""
        c = self.config
        self._observations, self._terms = observe(self.positions, self.headings, self.velocities,
                                                  self.angular_velocities, self.goals, self.obstacle_centres,
                                                  self.obstacle_radii, c.robot_radius, c.sensing_radius,
                                                  c.coverage_threshold)

    def goal_distances(self) -> np.ndarray:
        """Euclidean distance of robot i to goal j, ``(B, N, N)`` (m)."""
        return self._terms.distances

    def heading_distances(self) -> np.ndarray:
        """Cosine distance ``1 - cos(theta_i - theta_j)`` of robot i to goal j, ``(B, N, N)``."""
        return 1.0 - self._terms.heading_cosines

    def coverage(self) -> np.ndarray:
        """The paper's phi: robot i covers goal j, ``(B, N, N)`` bool."""
        return self._terms.coverage

    def success(self) -> np.ndarray:
        """``phi^T phi = I``: every goal covered by exactly one robot, no robot covering two, ``(B,)``."""
        return self._terms.success

    def rewards(self, projected: np.ndarray, new_contacts: np.ndarray, success: np.ndarray) -> np.ndarray:
        """Global reward per environment ``(B,)`` (see ``RewardConfig``)."""
        w = self.config.reward
        reward = (w.distance_weight * self._terms.distance_term + w.heading_weight * self._terms.heading_term
                  - w.projection_weight * projected.sum(axis=1))
        if w.sparse:
            reward = reward + w.success_bonus * success - w.collision_penalty * (new_contacts > 0)
        return reward

    def observations(self) -> np.ndarray:
        """Per-robot observations ``(B, N, obs_dim)`` float32 of the current state (layout in
        ``envs/observation.py``); the array is replaced, not modified, by the next step."""
        return self._observations

    def global_state(self) -> np.ndarray:
        """Full state for centralised critics ``(B, state_dim)`` float32: robots' x, y, cos, sin, vx, vy,
        omega (7 N), goals' x, y, cos, sin (4 N), obstacles' x, y, radius (3 K)."""
        robots = np.concatenate([self.positions, np.cos(self.headings)[..., None], np.sin(self.headings)[..., None],
                                 self.velocities, self.angular_velocities[..., None]], axis=-1)
        goals = np.concatenate([self.goals[..., :2], np.cos(self.goals[..., 2:]), np.sin(self.goals[..., 2:])], axis=-1)
        obstacles = np.concatenate([self.obstacle_centres, self.obstacle_radii[..., None]], axis=-1)
        b = self.num_envs
        return np.concatenate([robots.reshape(b, -1), goals.reshape(b, -1), obstacles.reshape(b, -1)], axis=1).astype(np.float32)

    def snapshot(self, env: int | None = None) -> dict[str, Any]:
        """Plain numpy copies of the state (all environments, or one without the batch axis)."""
        index = slice(None) if env is None else int(env)
        return {
            "positions": self.positions[index].copy(),
            "headings": self.headings[index].copy(),
            "velocities": self.velocities[index].copy(),
            "angular_velocities": self.angular_velocities[index].copy(),
            "goals": self.goals[index].copy(),
            "obstacle_centres": self.obstacle_centres[index].copy(),
            "obstacle_radii": self.obstacle_radii[index].copy(),
            "robot_radius": self.config.robot_radius,
            "bound": self.config.bound,
            "steps": self.steps[index].copy(),
        }

    def scenario(self) -> Scenario:
        """The current episodes' scenarios (start poses are the current poses)."""
        return Scenario(self.positions.copy(), self.headings.copy(), self.goals.copy(),
                        self.obstacle_centres.copy(), self.obstacle_radii.copy())


def as_array(value: Any, name: str, expected: tuple[int, ...]) -> np.ndarray:
    """``np.asarray(value)``, with ragged nested sequences reported as a ValueError naming ``name`` and the
    ``expected`` shape (numpy's own message names neither)."""
    try:
        return np.asarray(value)
    except ValueError:
        raise ValueError(f"{name}: ragged nested sequences (rows of different lengths); expected a rectangular "
                         f"array of shape {expected}") from None


def episode_keys(seed: int, count: int) -> np.ndarray:
    """Noise keys for ``count`` evaluation episodes of ``seed`` (used by evaluation and the facades)."""
    return derive_keys(seed, count, stream=1)
