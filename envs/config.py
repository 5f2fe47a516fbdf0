"""World configuration: one dataclass per concern, the paper's values as defaults.

Values the paper (Khan et al., IROS 2019) gives are marked *paper*; every other value is
our choice, documented here and written into every run's config (``WorldConfig.to_dict``).
Units are SI (m, s, kg, N, rad).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from envs.velocity_obstacle import VelocityObstacleConfig

SAFETY_MODES: tuple[str, ...] = ("none", "sigmoid", "min", "vo")
"""World safety modes (``envs/safety.py``): ``none`` (commands integrated as given), ``sigmoid`` (the paper's
smooth projection, for training) and ``min`` (its exact min projection), each followed by the braking
fallback, and ``vo``: the min projection alone, without the fallback (the paper's layer as published)."""


def _require(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise ValueError(f"{name}: {message}")


def _is_int(value: Any) -> bool:
    """An integer, not a bool (``True`` is not a count)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    """A real number, not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _nested(name: str, kind: type, value: Any) -> Any:
    """A nested config of type ``kind``: kept if it is one, built from a mapping, else ValueError naming ``name``."""
    if isinstance(value, kind):
        return value
    if isinstance(value, Mapping):
        valid = [f.name for f in dataclasses.fields(kind)]
        unknown = sorted(set(value) - set(valid))
        _require(not unknown, name, f"unknown key(s) {unknown}; valid: {valid}")
        return kind(**value)
    raise ValueError(f"{name}: expected a {kind.__name__} or a mapping of its fields, got {type(value).__name__}")


@dataclass(frozen=True)
class RewardConfig:
    """The paper's experimental reward ``r = l_D r_D + l_r r_r + l_C r_C`` plus optional sparse terms.

    - ``r_D = -max_j min_i |p_i - g_j|`` (m): the worst-covered goal's distance to its nearest robot.
    - ``r_r = -max_j D_c(robot nearest to goal j, goal j)``: the same goal-wise worst heading error,
      ``D_c = 1 - cos(theta_i - theta_j)`` (cosine distance, in [0, 2]).
    - ``r_C = -(number of robots whose velocity the safety layer changed this step)``.
    The coefficients are not given in the paper; ours weigh position first, heading second and make a
    projection cost about as much as 5 cm of distance.
    Sparse terms (paper Eq. maxreward): ``+success_bonus`` on the step all goals become covered,
    ``-collision_penalty`` on every step with a collision. Off by default (the paper's experiments use
    the dense reward).
    """

    distance_weight: float = 1.0
    heading_weight: float = 0.2
    projection_weight: float = 0.05
    sparse: bool = False
    success_bonus: float = 10.0
    collision_penalty: float = 10.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == "float" or isinstance(value, float):
                _require(math.isfinite(value) and value >= 0.0, f.name, f"must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines a batched world of unlabeled disk robots.

    Geometry (*paper*): workspace ``[-bound, bound]^2`` with ``bound = 1``, robot radius 0.05, obstacle
    radius 0.12, goal radius 0.02, sensing radius 0.2, 300-step episodes.

    Our choices:
    - ``dt = 0.1`` s (the paper's Delta), ``mass = 1`` kg (kappa), ``max_force = 5`` N: the literal
      dynamics ``v = (F + z) / kappa * dt`` then give at most 0.5 m/s, i.e. a 2.8 m diagonal in
      about 57 steps, well inside the 300-step budget. ``max_speed`` clips the speed norm.
    - rotation: ``inertia = 0.1`` kg m^2, ``max_torque = 0.5`` N m, ``max_angular_speed = pi`` rad/s.
    - ``force_noise_std = 0.05`` N (sigma of the paper's z, on every force/torque component).
    - ``collision_margin = 0.01`` m (the paper's delta): two entities collide when the gap between
      their surfaces is below delta; the same margin applies to robot-robot, robot-obstacle and
      robot-wall pairs.
    - ``coverage_threshold = 0.05`` (epsilon, in m + cosine distance): a robot covers a goal when
      ``|p - g| + (1 - cos(theta - theta_g)) <= epsilon``.
    - ``spawn_clearance = 0.02`` m: extra gap kept between sampled starts, goals and obstacles.
    - Sensing: an entity is sensed when its *surface* is within ``sensing_radius`` of the robot centre.
    """

    robots: int = 3
    obstacles: int = 3
    dynamics: str = "holonomic"
    safety: str = "min"
    bound: float = 1.0
    robot_radius: float = 0.05
    obstacle_radius: float = 0.12
    goal_radius: float = 0.02
    sensing_radius: float = 0.2
    episode_length: int = 300
    dt: float = 0.1
    mass: float = 1.0
    inertia: float = 0.1
    max_force: float = 5.0
    max_torque: float = 0.5
    max_speed: float = 0.5
    max_angular_speed: float = math.pi
    force_noise_std: float = 0.05
    collision_margin: float = 0.01
    coverage_threshold: float = 0.05
    spawn_clearance: float = 0.02
    reward: RewardConfig = field(default_factory=RewardConfig)
    velocity_obstacle: VelocityObstacleConfig = field(default_factory=VelocityObstacleConfig)

    def __post_init__(self) -> None:
        from envs.dynamics import DYNAMICS  # local import: dynamics modules import this one

        for name, kind in (("reward", RewardConfig), ("velocity_obstacle", VelocityObstacleConfig)):
            object.__setattr__(self, name, _nested(name, kind, getattr(self, name)))
        _require(_is_int(self.robots) and self.robots >= 1, "robots", f"must be an int >= 1, got {self.robots!r}")
        _require(_is_int(self.obstacles) and self.obstacles >= 0, "obstacles", f"must be an int >= 0, got {self.obstacles!r}")
        _require(isinstance(self.dynamics, str) and self.dynamics in DYNAMICS, "dynamics",
                 f"unknown {self.dynamics!r}; valid: {sorted(DYNAMICS)}")
        _require(self.safety in SAFETY_MODES, "safety", f"unknown {self.safety!r}; valid: {list(SAFETY_MODES)}")
        _require(_is_int(self.episode_length) and self.episode_length >= 1, "episode_length",
                 f"must be an int >= 1, got {self.episode_length!r}")
        positive = ("bound", "robot_radius", "sensing_radius", "dt", "mass", "inertia", "max_force", "max_torque",
                    "max_speed", "max_angular_speed", "coverage_threshold")
        for name in positive:
            value = getattr(self, name)
            _require(_is_real(value) and math.isfinite(value) and value > 0, name, f"must be finite and > 0, got {value!r}")
        for name in ("obstacle_radius", "goal_radius", "force_noise_std", "collision_margin", "spawn_clearance"):
            value = getattr(self, name)
            _require(_is_real(value) and math.isfinite(value) and value >= 0, name, f"must be finite and >= 0, got {value!r}")
        _require(self.robot_radius + self.collision_margin < self.bound, "robot_radius", "robot does not fit in the workspace")
        # One step must not carry two robots through the sensing range: the safety layer only sees
        # entities within it (see envs/velocity_obstacle/ and envs/safety.py).
        _require(2 * self.max_speed * self.dt < self.sensing_radius - self.robot_radius - self.collision_margin,
                 "max_speed", "two robots closing at max_speed could cross the sensing range in one step")
        DYNAMICS[self.dynamics].check_config(self)

    @property
    def contact_distance(self) -> float:
        """Centre distance below which two robots collide, 2R + delta (m)."""
        return 2.0 * self.robot_radius + self.collision_margin

    def replace(self, **changes: Any) -> "WorldConfig":
        """A copy with ``changes`` applied (validated); nested configs accept dicts."""
        for name in ("reward", "velocity_obstacle"):
            if isinstance(changes.get(name), Mapping):
                changes[name] = dataclasses.replace(getattr(self, name), **changes[name])
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(f"unknown world parameter(s) {sorted(unknown)}; valid: {sorted(f.name for f in dataclasses.fields(self))}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict (for run folders and result files)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "WorldConfig":
        return cls().replace(**dict(data))
