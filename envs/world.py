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
from envs.safety import SafetyLayer
from envs.scenario import Scenario, sample_scenarios

OWN_FEATURES = 7  # x, y, cos(theta), sin(theta), vx, vy, omega
GOAL_FEATURES = 4  # dx, dy, cos(theta_g - theta), sin(theta_g - theta)
ROBOT_FEATURES = 5  # dx, dy, dvx, dvy, sensed
OBSTACLE_FEATURES = 4  # dx, dy, radius, sensed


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


class World:
    """Batched multi-robot world; see the module docstring.

    ``reset`` samples scenarios from ``seed`` (or takes explicit ones); ``step`` advances every
    environment by one ``dt``. Observation layout per robot (``obs_dim``): own pose and velocities
    (7), every goal relative to the robot (4 per goal), the other robots in sensing range nearest first
    (5 per slot, ``N - 1`` slots), the obstacles in sensing range nearest first (4 per slot, ``K``
    slots); unsensed slots are zero with their ``sensed`` flag 0.
    """

    def __init__(self, config: WorldConfig | None = None, num_envs: int = 1, seed: int | None = None) -> None:
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: must be an int >= 1, got {num_envs!r}")
        self.config = config or WorldConfig()
        self.num_envs = int(num_envs)
        self.dynamics = make_dynamics(self.config)
        self.safety = SafetyLayer(self.config)
        n, k = self.config.robots, self.config.obstacles
        self.obs_dim = OWN_FEATURES + GOAL_FEATURES * n + ROBOT_FEATURES * (n - 1) + OBSTACLE_FEATURES * k
        self.state_dim = 7 * n + 4 * n + 3 * k
        self.action_dim = self.dynamics.action_dim
        self._others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.intp).reshape(n, n - 1)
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
        self._noise_table = np.zeros((b, self.config.episode_length, n, self.action_dim))
        self._env_index = np.arange(b)
        self._contacts: Contacts | None = None
        self._task_cache: tuple[np.ndarray, ...] | None = None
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
        self.positions[ids] = scenarios.starts
        self.headings[ids] = scenarios.start_headings
        self.velocities[ids] = 0.0
        self.angular_velocities[ids] = 0.0
        self.goals[ids] = scenarios.goals
        self.obstacle_centres[ids] = scenarios.obstacle_centres
        self.obstacle_radii[ids] = scenarios.obstacle_radii
        self.steps[ids] = 0
        self.noise_keys[ids] = np.asarray(noise_keys, dtype=np.uint64).reshape(ids.size)
        # One episode's actuator noise drawn at once: row t is standard_normal(key, t), see envs/noise.py.
        # Chunks of environments bound the temporary memory of the hashing.
        steps = np.arange(self.config.episode_length)
        for chunk in np.array_split(ids, max(1, ids.size // 64)):
            table = standard_normal(np.repeat(self.noise_keys[chunk], steps.size), np.tile(steps, chunk.size),
                                    self._noise_table.shape[2:])
            self._noise_table[chunk] = table.reshape((chunk.size,) + self._noise_table.shape[1:])
        if self._contacts is not None:
            for array in self._contacts:
                array[ids] = False
        self._needs_reset = False
        self._task_cache = None
        return self.observations()

    # --- step ----------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every environment by ``dt`` with actions ``(B, N, action_dim)`` in [-1, 1].

        Out-of-range actions are clipped to [-1, 1]; wrong shapes, non-numeric dtypes, NaN and inf raise.
        """
        if self._needs_reset:
            raise RuntimeError("World.step called before reset()")
        c = self.config
        actions = self._validated(actions)
        noise = self._noise_table[self._env_index, np.minimum(self.steps, c.episode_length - 1)]
        beyond = self.steps >= c.episode_length
        if beyond.any():  # stepping past the episode length: draw directly (same stream)
            noise[beyond] = standard_normal(self.noise_keys[beyond], self.steps[beyond], noise.shape[1:])
        command = self.dynamics.command(self.headings, self.angular_velocities, actions, noise)
        safe = self.safety.apply(self.positions, self.velocities, command.velocity, command.direction,
                                 self.obstacle_centres, self.obstacle_radii)
        displacement = safe.velocity * c.dt
        contacts = safe.contacts
        previous = self._contacts
        if previous is None:
            new_contacts = contacts.count()
        else:
            new_contacts = Contacts(*(now & ~before for now, before in zip(contacts, previous))).count()
        self._contacts = contacts
        limit = c.bound - c.robot_radius
        self.positions = np.clip(self.positions + displacement, -limit, limit)  # walls are solid (safety=none)
        self.velocities = safe.velocity
        self.headings = command.heading
        self.angular_velocities = command.angular_velocity
        self.steps += 1

        self._task_cache = None
        success = self.success()
        rewards = self.rewards(safe.projected, new_contacts, success)
        truncated = (self.steps >= c.episode_length) & ~success
        return StepResult(self.observations(), rewards, success.copy(), truncated, new_contacts,
                          contacts.count(), safe.projected, safe.braked, success)

    def _validated(self, actions: Any) -> np.ndarray:
        expected = (self.num_envs, self.config.robots, self.action_dim)
        array = np.asarray(actions)
        if array.dtype.kind not in "fiu":
            raise TypeError(f"actions: expected a real numeric array, got dtype {array.dtype}")
        if array.shape != expected:
            raise ValueError(f"actions: expected shape {expected} (envs, robots, {self.config.dynamics} action_dim), got {array.shape}")
        array = array.astype(np.float64, copy=False)
        if not np.isfinite(array).all():
            raise ValueError("actions: contain NaN or inf")
        return np.clip(array, -1.0, 1.0)

    # --- task quantities -------------------------------------------------------------------------
    def _task_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Robot-to-goal offsets ``(B, N, N, 2)``, distances ``(B, N, N)``, and cos/sin of the goal
        heading relative to the robot's ``(B, N, N)``; computed once per state."""
        if self._task_cache is None:
            offsets = self.goals[:, None, :, :2] - self.positions[:, :, None, :]
            distances = np.sqrt(np.einsum("bijk,bijk->bij", offsets, offsets))
            cos_r, sin_r = np.cos(self.headings)[:, :, None], np.sin(self.headings)[:, :, None]
            cos_g, sin_g = np.cos(self.goals[:, None, :, 2]), np.sin(self.goals[:, None, :, 2])
            self._task_cache = (offsets, distances, cos_g * cos_r + sin_g * sin_r, sin_g * cos_r - cos_g * sin_r)
        return self._task_cache

    def goal_distances(self) -> np.ndarray:
        """Euclidean distance of robot i to goal j, ``(B, N, N)`` (m)."""
        return self._task_terms()[1]

    def heading_distances(self) -> np.ndarray:
        """Cosine distance ``1 - cos(theta_i - theta_j)`` of robot i to goal j, ``(B, N, N)``."""
        return 1.0 - self._task_terms()[2]

    def coverage(self) -> np.ndarray:
        """The paper's phi: robot i covers goal j, ``(B, N, N)`` bool."""
        return self.goal_distances() + self.heading_distances() <= self.config.coverage_threshold

    def success(self) -> np.ndarray:
        """``phi^T phi = I``: every goal covered by exactly one robot, no robot covering two, ``(B,)``."""
        phi = self.coverage()
        return (phi.sum(axis=1) == 1).all(axis=1) & (phi.sum(axis=2) <= 1).all(axis=1)

    def rewards(self, projected: np.ndarray, new_contacts: np.ndarray, success: np.ndarray) -> np.ndarray:
        """Global reward per environment ``(B,)`` (see ``RewardConfig``)."""
        w = self.config.reward
        distance = self.goal_distances()  # (B, robots, goals)
        nearest = distance.argmin(axis=1)  # (B, goals)
        r_distance = -distance.min(axis=1).max(axis=1)
        heading = np.take_along_axis(self.heading_distances(), nearest[:, None, :], axis=1)[:, 0]
        r_heading = -heading.max(axis=1)
        r_projection = -projected.sum(axis=1)
        reward = w.distance_weight * r_distance + w.heading_weight * r_heading + w.projection_weight * r_projection
        if w.sparse:
            reward = reward + w.success_bonus * success - w.collision_penalty * (new_contacts > 0)
        return reward

    # --- observations --------------------------------------------------------------------------
    def observations(self) -> np.ndarray:
        """Per-robot observations ``(B, N, obs_dim)`` float32 (layout in the class docstring)."""
        c = self.config
        b, n = self.num_envs, c.robots
        out = np.empty((b, n, self.obs_dim), dtype=np.float32)
        out[..., 0:2] = self.positions
        out[..., 2] = np.cos(self.headings)
        out[..., 3] = np.sin(self.headings)
        out[..., 4:6] = self.velocities
        out[..., 6] = self.angular_velocities
        offsets, _, cos_rel, sin_rel = self._task_terms()
        goals = np.empty((b, n, n, GOAL_FEATURES))
        goals[..., 0:2] = offsets
        goals[..., 2] = cos_rel
        goals[..., 3] = sin_rel
        out[..., OWN_FEATURES:OWN_FEATURES + GOAL_FEATURES * n] = goals.reshape(b, n, -1)
        start = OWN_FEATURES + GOAL_FEATURES * n
        if n > 1:
            other_pos = self.positions[:, self._others]  # (B, N, N-1, 2)
            rel = other_pos - self.positions[:, :, None, :]
            dist = np.sqrt(np.einsum("bnmk,bnmk->bnm", rel, rel)) - c.robot_radius
            rel_vel = self.velocities[:, self._others] - self.velocities[:, :, None, :]
            width = ROBOT_FEATURES * (n - 1)
            out[..., start:start + width] = self._slots(dist, (rel, rel_vel))
            start += width
        if c.obstacles:
            rel = self.obstacle_centres[:, None, :, :] - self.positions[:, :, None, :]
            radii = np.broadcast_to(self.obstacle_radii[:, None, :, None], rel.shape[:-1] + (1,))
            dist = np.sqrt(np.einsum("bnmk,bnmk->bnm", rel, rel)) - radii[..., 0]
            out[..., start:] = self._slots(dist, (rel, radii))
        return out

    def _slots(self, surface_distance: np.ndarray, features: tuple[np.ndarray, ...]) -> np.ndarray:
        """Sensed entities nearest first, each ``(*features, sensed)``, as ``(B, N, M * F)``.

        ``surface_distance`` ``(B, N, M)``; ``features`` arrays ``(B, N, M, f)`` that add up to ``F - 1``.
        Unsensed slots are all zeros.
        """
        b, n, m = surface_distance.shape
        sensed = surface_distance <= self.config.sensing_radius
        order = np.argsort(np.where(sensed, surface_distance, np.inf), axis=-1, kind="stable")
        flat = (order + np.arange(b * n, dtype=np.intp).reshape(b, n, 1) * m).reshape(-1)
        slots = np.empty((b * n * m, sum(f.shape[-1] for f in features) + 1))
        column = 0
        for feature in features:
            width = feature.shape[-1]
            slots[:, column:column + width] = feature.reshape(b * n * m, width)[flat]
            column += width
        slots[:, column] = sensed.reshape(-1)[flat]
        slots[:, :column] *= slots[:, column:column + 1]
        return slots.reshape(b, n, -1)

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


def episode_keys(seed: int, count: int) -> np.ndarray:
    """Noise keys for ``count`` evaluation episodes of ``seed`` (used by evaluation and the facades)."""
    return derive_keys(seed, count, stream=1)
