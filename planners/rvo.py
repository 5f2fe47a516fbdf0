"""The paper's RVO baseline: greedy nearest-goal assignment, then ORCA toward the goals (method "rvo").

Per episode each robot is assigned a goal (``planners/assignment.py``, a per-episode generator
seeded from the episode seed). Per step:

1. preferred velocity toward the assigned goal at ``max_speed``, slowing down on arrival
   (``(g - p) / dt`` once within one step of the goal, i.e. deadbeat arrival), plus a tiny seeded
   perturbation (``perturbation`` m/s, a fresh direction each step) that breaks symmetric
   deadlocks, as RVO2's own examples do;
2. ORCA (``planners/orca.py``) with the world's obstacles and walls, then ``repair_passes`` (2)
   passes of reciprocity repair (``planners.orca.repair_reciprocity``: a robot that ORCA's
   infeasible-LP fallback leaves short on a pair hands the missing share to the other robot);
3. :func:`emergency_brake`: a robot whose straight-line step would still eat more than half of
   the ORCA buffer toward a robot, obstacle or wall is stopped (a stopped robot approaches nothing);
4. the inverse law of the world's robot model (``world.dynamics.inverse``, see ``planners/tracking.py``);
   the heading turns to the goal heading.

The method is evaluated with world ``safety="none"``: the planner alone keeps the robots apart. The
ORCA radius is ``R + delta / 2 + buffer`` (``OrcaConfig.from_world``); the default buffer of 4 mm
per robot is about eight standard deviations of one step's noise displacement (0.5 mm), and the
cut-off constraints push a robot that noise moved into the buffer back out on the next step. Plain
ORCA (no repair, no brake) collided in a few percent of crowded episodes, always after an
infeasible program (RVO2 behaves the same); with both, 0 collisions were seen (holonomic and
unicycle, 3 to 10 robots).

Models of bounded acceleration (the double integrator): the ORCA velocity is first clipped into the
box the robot can reach this step (``Dynamics.reachable``), so the emergency brake checks the velocity
the robot will realise (stopping is always reachable, see ``envs/dynamics/double_integrator.py``).

Line-constrained models (unicycles; NH-ORCA-like, without enlarging the radius): the robot turns toward the holonomic
ORCA velocity; ORCA is then solved again on the segment ``{s h'}`` of the *predicted* new heading
(the world turns first, then moves along the new heading), so the velocity the robot can realise
lies in its own ORCA half-planes whenever that segment meets them and ORCA's reciprocal guarantee
holds for it; when it does not, repair and brake cover the gap.

Duplicate goals. The paper's rule (``assignment="greedy_nearest"``) lets two robots pick the same
goal; both then drive to it, ORCA keeps them ``2 radius`` apart, one covers it and the other
hovers next to it for the rest of the episode, so that episode cannot succeed (another goal stays
uncovered). ``duplicates="resolve"`` (default) keeps the paper's picks where they are unique and
gives a shared goal to the claimant nearest to it, the others taking their nearest free goal
(``planners.assignment.greedy_resolved``); ``duplicates="keep"`` is the paper-literal baseline.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from envs.noise import derive_keys, standard_normal
from envs.policy import Policy, register_policy
from planners.assignment import get_assignment
from planners.orca import OrcaConfig, orca_lines, repair_reciprocity, solve, solve_on_segment
from planners.tracking import ARRIVE_DISTANCE

if TYPE_CHECKING:
    from envs.world import World

DUPLICATE_RULES = ("resolve", "keep")


def _closest_approach(start: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """Minimum of ``|start + s displacement|`` over ``s in [0, 1]``; inputs ``(..., 2)``, output ``(...)``."""
    dd = np.einsum("...i,...i->...", displacement, displacement)
    s = np.clip(-np.einsum("...i,...i->...", start, displacement) / np.maximum(dd, 1e-300), 0.0, 1.0)
    closest = start + s[..., None] * displacement
    return np.sqrt(np.einsum("...i,...i->...", closest, closest))


def emergency_brake(positions: np.ndarray, velocities: np.ndarray, obstacle_centres: np.ndarray,
                    obstacle_radii: np.ndarray, robot_radius: float, margin: float, bound: float, dt: float,
                    clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """Stop robots whose straight-line step would bring a pair closer than the contact distance plus a clearance.

    A conflict is a robot pair (obstacle, wall) whose minimum distance during the step drops below
    ``2R + margin + 2 clearance`` (``R + r + margin + clearance``, ``R + margin + clearance``) *and*
    below its distance at the start of the step (separating motions are never blocked, so robots
    that noise pushed inside the clearance can still move apart). Every moving robot in a conflict
    is stopped and the check repeats; a stopped robot never approaches anything, so at most ``N``
    rounds are needed. Returns velocities ``(B, N, 2)`` and which robots were stopped ``(B, N)``.
    """
    velocities = velocities.copy()
    stopped = np.zeros(positions.shape[:2], dtype=bool)
    robots = positions.shape[1]
    pair_offset = positions[:, None, :, :] - positions[:, :, None, :]  # [b, i, j] = p_j - p_i
    obstacle_offset = positions[:, :, None, :] - obstacle_centres[:, None, :, :]
    diagonal = np.eye(robots, dtype=bool)
    pair_now = np.where(diagonal, np.inf, np.sqrt(np.einsum("bijk,bijk->bij", pair_offset, pair_offset)))
    obstacle_now = np.sqrt(np.einsum("bnkd,bnkd->bnk", obstacle_offset, obstacle_offset))
    wall_now = bound - np.abs(positions).max(axis=-1)
    for _ in range(robots + 1):
        step = velocities * dt
        pair = np.where(diagonal, np.inf, _closest_approach(pair_offset, step[:, None, :, :] - step[:, :, None, :]))
        obstacle = _closest_approach(obstacle_offset, np.broadcast_to(step[:, :, None, :], obstacle_offset.shape))
        wall = np.minimum(wall_now, bound - np.abs(positions + step).max(axis=-1))  # linear along the step
        tight = 1e-12
        conflict = ((pair < 2 * robot_radius + margin + 2 * clearance) & (pair < pair_now - tight)).any(axis=2)
        conflict |= ((obstacle < robot_radius + margin + clearance + obstacle_radii[:, None, :])
                     & (obstacle < obstacle_now - tight)).any(axis=2)
        conflict |= (wall < robot_radius + margin + clearance) & (wall < wall_now - tight)
        moving = (velocities != 0.0).any(axis=-1)
        offenders = conflict & moving
        if not offenders.any():
            break
        velocities[offenders] = 0.0
        stopped |= offenders
    return velocities, stopped


@register_policy
class RVOPolicy(Policy):
    """Greedy assignment + ORCA + tracking; safe on its own (``safety = "none"``).

    Args:
        assignment: rule name in ``planners.assignment.ASSIGNMENTS`` (default the paper's greedy nearest).
        duplicates: "resolve" or "keep" (only for ``greedy_nearest``; see the module docstring).
        buffer: ORCA radius buffer per robot (m), on top of ``R + delta / 2``.
        perturbation: magnitude (m/s) of the deadlock-breaking perturbation of the preferred velocity.
        repair_passes: reciprocity repair passes (``planners.orca.repair_reciprocity``): a robot
            that ORCA's fallback leaves short on a pair hands the missing share to its partner.
        brake: apply :func:`emergency_brake` to the final velocities, with half the ORCA buffer as
            clearance (it only acts once noise or an infeasible LP has used up half the buffer).
        orca: full ORCA settings (overrides ``buffer`` and ``repair_passes``); default ``OrcaConfig.from_world``.
    """

    name = "rvo"
    safety = "none"

    def __init__(self, assignment: str = "greedy_nearest", duplicates: str = "resolve", buffer: float = 0.004,
                 perturbation: float = 1e-3, repair_passes: int = 2, brake: bool = True,
                 orca: OrcaConfig | None = None) -> None:
        super().__init__()
        get_assignment(assignment)  # validates the name
        if duplicates not in DUPLICATE_RULES:
            raise ValueError(f"duplicates: must be one of {DUPLICATE_RULES}, got {duplicates!r}")
        if not (np.isfinite(buffer) and buffer >= 0 and np.isfinite(perturbation) and perturbation >= 0):
            raise ValueError("buffer and perturbation must be finite and >= 0")
        self.assignment_name = "greedy_resolved" if (assignment, duplicates) == ("greedy_nearest", "resolve") else assignment
        self.buffer, self.perturbation, self.repair_passes, self.orca_override = buffer, perturbation, repair_passes, orca
        self.brake = brake
        self.orca: OrcaConfig | None = None
        self.assignment = np.zeros((0, 0), dtype=np.int64)
        self._keys = np.zeros(0, dtype=np.uint64)

    def reset(self, world: "World", seeds: np.ndarray) -> None:
        super().reset(world, seeds)
        seeds = np.asarray(seeds).reshape(-1)
        if seeds.size != world.num_envs:
            raise ValueError(f"seeds: expected {world.num_envs}, got {seeds.size}")
        self.orca = self.orca_override or OrcaConfig.from_world(world.config, self.buffer,
                                                                repair_passes=self.repair_passes)
        rule = get_assignment(self.assignment_name)
        self.assignment = np.zeros((world.num_envs, world.config.robots), dtype=np.int64)
        for env, seed in enumerate(seeds):
            begin = time.perf_counter()
            starts, goals = world.positions[env], world.goals[env]
            cost = np.linalg.norm(starts[:, None, :] - goals[None, :, :2], axis=-1)
            self.assignment[env] = rule(starts, goals, cost, np.random.default_rng(int(seed)))
            self.planning_time_s[env] = time.perf_counter() - begin
        self._keys = np.array([derive_keys(int(seed), 1, stream=7)[0] for seed in seeds], dtype=np.uint64)

    def assigned_goals(self, world: "World") -> np.ndarray:
        """Assigned goal poses ``(B, N, 3)``."""
        return np.take_along_axis(world.goals, self.assignment[..., None], axis=1)

    def preferred_velocities(self, world: "World") -> np.ndarray:
        """Preferred velocities ``(B, N, 2)``: toward the assigned goal, deadbeat arrival, plus the perturbation."""
        c = world.config
        offset = self.assigned_goals(world)[..., :2] - world.positions
        distance = np.sqrt(np.einsum("bni,bni->bn", offset, offset))
        preferred = offset * np.minimum(1.0 / c.dt, self.orca.max_speed / np.maximum(distance, 1e-12))[..., None]
        if self.perturbation > 0:  # an isotropic Gaussian normalised: a uniformly random direction
            direction = standard_normal(self._keys, world.steps, (c.robots, 2))
            length = np.sqrt(np.einsum("bni,bni->bn", direction, direction))
            preferred = preferred + self.perturbation * direction / np.maximum(length, 1e-12)[..., None]
        return preferred

    def _brake(self, world: "World", velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = world.config
        if not self.brake:
            return velocity, np.zeros(velocity.shape[:2], dtype=bool)
        return emergency_brake(world.positions, velocity, world.obstacle_centres, world.obstacle_radii, c.robot_radius,
                               c.collision_margin, c.bound, c.dt, 0.5 * (self.orca.radius - c.robot_radius
                                                                         - 0.5 * c.collision_margin))

    def act(self, world: "World") -> np.ndarray:
        c = world.config
        goals = self.assigned_goals(world)
        lines = orca_lines(world.positions, world.velocities, world.obstacle_centres, world.obstacle_radii,
                           self.orca, c.dt)
        shape = world.positions.shape
        preferred = self.preferred_velocities(world)
        velocity, infeasible = solve(lines, preferred.reshape(-1, 2), self.orca.max_speed)
        velocity, _ = repair_reciprocity(lines, preferred.reshape(-1, 2), self.orca.max_speed, velocity, infeasible,
                                         self.orca.repair_passes)
        velocity = velocity.reshape(shape)
        dynamics = world.dynamics
        # Steer along the ORCA velocity (along the preferred one while ORCA holds the robot nearly
        # still); align to the goal heading once within ARRIVE_DISTANCE of the goal. Models that move
        # in any direction only turn to the goal heading.
        distance = np.sqrt(np.einsum("bni,bni->bn", goals[..., :2] - world.positions, goals[..., :2] - world.positions))
        slow = np.einsum("bni,bni->bn", velocity, velocity) < (0.1 * self.orca.max_speed) ** 2
        steer = np.where(slow[..., None], preferred, velocity)
        turn = dynamics.turn(world.headings, world.angular_velocities, steer, goals[..., 2],
                             arrived=distance < ARRIVE_DISTANCE)
        if turn.direction is None:
            final, _ = self._brake(world, dynamics.reachable(velocity, world.velocities))
            return dynamics.inverse(world.headings, world.angular_velocities, world.velocities, final, goals[..., 2],
                                    turn=turn)
        # Line-constrained models: ORCA again on the segment of the predicted new heading.
        direction = turn.direction.reshape(-1, 2)
        on_segment, infeasible = solve_on_segment(lines, velocity.reshape(-1, 2), direction, self.orca.max_speed)
        on_segment, _ = repair_reciprocity(lines, velocity.reshape(-1, 2), self.orca.max_speed, on_segment, infeasible,
                                           self.orca.repair_passes, direction)
        on_segment, _ = self._brake(world, on_segment.reshape(shape))
        speed = np.einsum("bni,bni->bn", on_segment, turn.direction)
        return dynamics.inverse(world.headings, world.angular_velocities, world.velocities, velocity, goals[..., 2],
                                turn=turn, forward_speed=speed)
