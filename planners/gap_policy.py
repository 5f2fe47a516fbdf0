"""The GAP baseline as a policy (method "gap"): plan once per episode, then track the timed paths.

``reset`` runs :func:`planners.gap.plan_gap` on each episode's snapshot (starts = current positions,
goals, obstacles; the world's ``WorldConfig``), records the wall time in ``planning_time_s`` and
any failure reason in ``failures()``; ``act`` follows the timed paths with
:class:`planners.tracking.TrajectoryTracker` and the shared tracking law. Evaluated with world
``safety="none"``: the plan's separation has to cover the execution error.

Execution error budget (why the plan is executed without collisions):

- no corner cutting: the tracker's plan clock stops at every breakpoint, so between two steps all
  robots move linearly in plan time, exactly like the plan, and the world's straight-line steps
  reproduce the planned relative motions and obstacle clearances;
- deadbeat position feedback leaves only one step of actuator noise (sigma 0.005 m/s per
  component -> 0.5 mm per step and robot); paths are planned at ``speed_fraction`` (90 %) of the
  world's max speed so that the correction always fits under the speed limit;
- so the plan keeps ``2R + delta + extra_clearance`` between robots and ``R + delta +
  obstacle_clearance`` from obstacles and walls, 5 mm each by default (10 sigma of the pairwise
  one-step error). Both stay below the 0.02 m scenarios leave around starts and goals.

Unicycles rotate, then move (the tracker pauses a world's plan clock while any moving robot turns
toward its next segment); the plan itself is unchanged, so it stays collision-free in plan time,
and unicycle episodes take longer than holonomic ones.

Failures (no collision-free assignment, e.g. an enclosed goal; precedence cycle; OMPL failure; no
feasible start offset) leave that episode's robots holding their start positions (turning to
nothing). Planning time is bounded by ``plan_gap`` (lattice: milliseconds; OMPL: at most
``ompl_time_limit`` per robot); nothing here can hang.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from envs.policy import Policy, register_policy
from planners.gap import GapConfig, plan_gap
from planners.tracking import TrackerConfig, TrajectoryTracker

if TYPE_CHECKING:
    from envs.world import World


@register_policy
class GapPolicy(Policy):
    """GAP planning per episode + trajectory tracking; safe on its own (``safety = "none"``).

    Args:
        speed_fraction: path speed as a fraction of the world's ``max_speed``.
        extra_clearance, obstacle_clearance: see the module docstring (m).
        tracker: trajectory-tracker settings.
        **gap: other ``GapConfig`` fields (``backend``, ``assignment``, ``ompl_planner``, ...); the
            world constants and ``max_speed`` come from the world at ``reset``.
    """

    name = "gap"
    safety = "none"

    def __init__(self, speed_fraction: float = 0.9, extra_clearance: float = 0.005, obstacle_clearance: float = 0.005,
                 tracker: TrackerConfig = TrackerConfig(), **gap: Any) -> None:
        super().__init__()
        if not 0.0 < speed_fraction <= 1.0:
            raise ValueError(f"speed_fraction: must be in (0, 1], got {speed_fraction!r}")
        unknown = set(gap) - {f.name for f in dataclasses.fields(GapConfig)} | ({"world", "max_speed"} & set(gap))
        if unknown:
            raise TypeError(f"unknown or world-derived GAP setting(s) {sorted(unknown)}")
        self.speed_fraction = speed_fraction
        self.gap_settings = dict(gap, extra_clearance=extra_clearance, obstacle_clearance=obstacle_clearance)
        GapConfig(**self.gap_settings)  # validate now
        self.tracker_config = tracker
        self.plans: list = []
        self._failures: list[str | None] = []
        self._tracker: TrajectoryTracker | None = None

    def config_for(self, world: "World") -> GapConfig:
        """The ``GapConfig`` used for ``world``."""
        return GapConfig(world=world.config, max_speed=self.speed_fraction * world.config.max_speed, **self.gap_settings)

    def reset(self, world: "World", seeds: np.ndarray) -> None:
        super().reset(world, seeds)
        seeds = np.asarray(seeds).reshape(-1)
        if seeds.size != world.num_envs:
            raise ValueError(f"seeds: expected {world.num_envs}, got {seeds.size}")
        config = self.config_for(world)
        self.plans, self._failures = [], []
        final_headings = world.headings.copy()
        for env, seed in enumerate(seeds):
            snapshot = world.snapshot(env)
            plan = plan_gap(snapshot["positions"], snapshot["goals"], snapshot["obstacle_centres"],
                            snapshot["obstacle_radii"], config, np.random.default_rng(int(seed)))
            self.plans.append(plan)
            self.planning_time_s[env] = plan.planning_time_s
            self._failures.append(plan.failure)
            if plan.success:
                final_headings[env] = snapshot["goals"][plan.assignment, 2]
        self._tracker = TrajectoryTracker(world, [plan.trajectories if plan.success else None for plan in self.plans],
                                          final_headings, self.tracker_config)

    def failures(self) -> list[str | None]:
        return list(self._failures)

    def act(self, world: "World") -> np.ndarray:
        if self._tracker is None:
            raise RuntimeError("GapPolicy.act called before reset()")
        return self._tracker.act(world)
