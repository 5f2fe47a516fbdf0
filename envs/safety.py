"""The safety layer of the world: velocity-obstacle projection, then a braking fallback.

Modes (``WorldConfig.safety``): ``none`` integrates the commands; ``sigmoid`` and ``min`` project them
(point 2) and then apply the braking fallback (point 3); ``vo`` is the min projection alone, the
paper's layer without our fallback, which is *not* covered by the guarantee below (its projection
assumes neighbours keep their velocity; the world's contact counter shows what that costs).

Guarantee. For every dynamics model, with ``safety`` set to ``"min"`` or ``"sigmoid"``, no two
entities (robot/robot, robot/obstacle, robot/wall) ever come closer than the collision margin
``delta`` at any instant, whatever the policy outputs, up to the contact tolerance ``tau``
(``envs.collision.CONTACT_TOLERANCE``, 1 um, which absorbs the rounding of the position update). The
argument:

1. Motion between steps is a straight segment per robot (``x(t+1) = x(t) + v dt``, see
   ``envs/dynamics/base.py``), so every pairwise distance over a step has an exact closed form
   (``envs/collision.py``).
2. The projection (``envs/velocity_obstacle/``) moves each commanded velocity out of the
   velocity obstacles of the entities it senses, their combined radii inflated by ``tau``. It assumes
   neighbours keep their current velocity, which simultaneous decisions break, and the sigmoid
   projection is smooth, not exact; so it only makes the next step unlikely to need the fallback.
3. Fallback: the joint motion of all robots is checked exactly over the step. A pair *conflicts* when
   its distance during the step drops below the contact distance and below its distance at the start
   of the step (``envs.collision.env_conflicts``): motions that do not reduce a gap never conflict, so a
   pair already touching may always move apart. Every *moving* robot in a conflicting pair is stopped,
   and the check repeats. A stopped robot stays where it is, so a pair of two stopped robots, or a
   stopped robot and a static obstacle or wall, reduces no gap and cannot conflict, whatever the start
   state. Each round therefore stops at least one more robot, and after at most ``N`` rounds no
   conflict remains: in the worst case all robots hold still. By induction (base: the scenario
   validation), every gap stays at or above the margin as computed; what the floating-point update of
   the positions loses (about 1e-16 m a step) stays far inside ``tau``, below which alone a collision
   is counted, and never freezes a pair, since moving apart stays allowed.
4. Non-holonomic robots brake by setting their forward speed to zero; turning in place sweeps no area.
5. Models of bounded acceleration (the double integrator) can only reach a box of velocities around
   their current one (``Command.bounds``). A projected velocity is clipped into that box before the
   check of 3, so the checked velocity is one the robot can realise; the check then covers whatever
   the clip did. Stopping must be realisable too: such a model accepts only configs whose box always
   contains 0 (``Dynamics.check_config``: the double integrator needs ``max_force / mass * dt >=
   max_speed``), so "stopped" in 3 is one step of braking, and the argument holds unchanged.

Noise is added to the force before the projection, so the projected velocity is exactly the one
integrated: nothing random happens after the check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from envs.collision import CONTACT_TOLERANCE, Contacts, empty_contacts, env_conflicts, env_contacts, swept_contacts
from envs.config import WorldConfig
from envs.dynamics.base import clip_to_bounds
from envs.velocity_obstacle import project_world


@dataclass(frozen=True)
class SafetyResult:
    """Velocities the world integrates, and what the safety layer did to get them."""

    velocity: np.ndarray  # (B, N, 2) m/s
    projected: np.ndarray  # (B, N) bool: the commanded velocity lay inside a velocity obstacle
    braked: np.ndarray  # (B, N) bool: stopped by the fallback
    contacts: Contacts  # swept contacts of the returned velocities (all False under "min" and "sigmoid")


class SafetyLayer:
    """Applies the configured projection (``none`` / ``sigmoid`` / ``min`` / ``vo``) and, except for ``none``
    and ``vo``, the braking fallback."""

    def __init__(self, config: WorldConfig) -> None:
        self.config = config

    def apply(self, positions: np.ndarray, current_velocities: np.ndarray, commanded: np.ndarray,
              direction: np.ndarray | None, obstacle_centres: np.ndarray,
              obstacle_radii: np.ndarray, bounds: tuple[np.ndarray, np.ndarray] | None = None,
              previous: Contacts | None = None) -> SafetyResult:
        """Safe velocities ``(B, N, 2)`` from commanded ones.

        ``positions``/``current_velocities`` ``(B, N, 2)`` describe the state at the start of the step
        (neighbours' current velocities are the velocity-obstacle apexes); ``direction`` ``(B, N, 2)``
        restricts non-holonomic robots to one line; ``bounds`` (lower, upper) ``(B, N, 2)`` m/s is the
        box of velocities a model of bounded acceleration can reach (point 5 of the module docstring);
        ``previous`` are the last step's contacts (``envs.collision.swept_contacts``).
        """
        c = self.config
        b, n, _ = positions.shape
        if c.safety == "none":
            no = np.zeros((b, n), dtype=bool)
            return SafetyResult(commanded, no, no, self.contacts(positions, commanded, obstacle_centres, obstacle_radii,
                                                                 previous))
        # VOs built per robot inside the kernel and projected; the sigmoid output of non-holonomic
        # robots is moved back onto their feasible line (v . d) d there as well, and replaced by the
        # segment's min projection where that is unsafe.
        projection = "min" if c.safety == "vo" else c.safety
        result = project_world(positions, current_velocities, commanded, direction, obstacle_centres, obstacle_radii,
                               c.robot_radius, c.collision_margin, c.bound, c.sensing_radius, c.velocity_obstacle,
                               c.max_speed, projection, inflation=CONTACT_TOLERANCE)
        velocity = result.velocity
        if bounds is not None:  # only projected velocities can leave the box: the command itself is reachable
            velocity = np.where(result.projected[..., None], clip_to_bounds(velocity, bounds, c.max_speed), velocity)
        if c.safety == "vo":  # the paper's layer alone: no fallback, contacts as they come
            return SafetyResult(velocity, result.projected, np.zeros((b, n), dtype=bool),
                                self.contacts(positions, velocity, obstacle_centres, obstacle_radii, previous))
        velocity, braked, contacts = self.brake_conflicts(positions, velocity, obstacle_centres, obstacle_radii,
                                                          previous)
        return SafetyResult(velocity, result.projected, braked, contacts)

    def contacts(self, positions: np.ndarray, velocity: np.ndarray, obstacle_centres: np.ndarray,
                 obstacle_radii: np.ndarray, previous: Contacts | None = None) -> Contacts:
        """Swept contacts of the step that moves every robot at ``velocity`` for ``dt`` (``previous``: the
        last step's contacts)."""
        c = self.config
        return swept_contacts(positions, velocity * c.dt, obstacle_centres, obstacle_radii, c.robot_radius,
                              c.collision_margin, c.bound, CONTACT_TOLERANCE, previous)

    def brake_conflicts(self, positions: np.ndarray, velocity: np.ndarray, obstacle_centres: np.ndarray,
                        obstacle_radii: np.ndarray, previous: Contacts | None = None
                        ) -> tuple[np.ndarray, np.ndarray, Contacts]:
        """Stop moving robots whose swept motion conflicts until none does (at most ``N`` rounds).

        Returns the velocities, which robots were braked ``(B, N)``, and the swept contacts of the
        returned velocities (checked, not assumed: all False, since no gap is reduced below the margin).
        """
        c = self.config
        b, n, _ = positions.shape
        velocity = np.array(velocity, dtype=np.float64, order="C")
        displacements = velocity * c.dt
        braked = np.zeros((b, n), dtype=np.bool_)
        contacts = empty_contacts(b, n, obstacle_centres.shape[1])
        before = empty_contacts(b, n, obstacle_centres.shape[1]) if previous is None else previous
        _brake_conflicts(np.ascontiguousarray(positions, dtype=np.float64), velocity, displacements,
                         np.ascontiguousarray(obstacle_centres, dtype=np.float64),
                         np.ascontiguousarray(obstacle_radii, dtype=np.float64), c.robot_radius,
                         c.collision_margin, c.bound, CONTACT_TOLERANCE, *before, braked, *contacts)
        return velocity, braked, contacts


@njit(cache=True)
def _brake_conflicts(positions: np.ndarray, velocity: np.ndarray, displacements: np.ndarray,
                     obstacle_centres: np.ndarray, obstacle_radii: np.ndarray, robot_radius: float, margin: float,
                     bound: float, tolerance: float, before_robot: np.ndarray, before_obstacle: np.ndarray,
                     before_wall: np.ndarray, braked: np.ndarray, robot_robot: np.ndarray,
                     robot_obstacle: np.ndarray, robot_wall: np.ndarray) -> None:
    """Per environment: check the joint step for conflicts, stop every moving robot in one, repeat (at most
    N + 1 checks); then fill the contact arrays with the swept contacts of the final motion."""
    n, k = positions.shape[1], obstacle_centres.shape[1]
    for b in range(positions.shape[0]):
        for _ in range(n + 1):
            env_conflicts(b, positions, displacements, obstacle_centres, obstacle_radii, robot_radius, margin, bound,
                          robot_robot, robot_obstacle, robot_wall)
            stopped = False
            for i in range(n):
                if displacements[b, i, 0] == 0.0 and displacements[b, i, 1] == 0.0:
                    continue
                involved = robot_wall[b, i]
                for j in range(n):
                    involved = involved or robot_robot[b, i, j]
                for o in range(k):
                    involved = involved or robot_obstacle[b, i, o]
                if involved:
                    displacements[b, i, 0] = displacements[b, i, 1] = 0.0
                    velocity[b, i, 0] = velocity[b, i, 1] = 0.0
                    braked[b, i] = True
                    stopped = True
            if not stopped:
                break
        env_contacts(b, positions, displacements, obstacle_centres, obstacle_radii, robot_radius, margin, bound,
                     tolerance, before_robot, before_obstacle, before_wall, robot_robot, robot_obstacle, robot_wall)
