"""Timing functions for the classical planners, called by ``evaluate/bench.py`` (and usable alone).

- :func:`orca_us_per_robot_step`: our batched ORCA (``planners/orca.py``), microseconds per robot-step.
- :func:`rvo2_us_per_agent_step`: the C++ RVO2 library through ``pyrvo`` (``pip install --no-deps pyrvo``),
  microseconds per agent-step of ``do_step``.
- :func:`gap_planning_ms`: GAP planning time per episode (``planners/gap.py``), milliseconds.

ORCA and RVO2 run the same closed loop on the same scenes so that their figures compare: the
world's sampled scenarios (``envs.scenario.sample_scenarios``, ``[-1, 1]^2``, no obstacles), every
robot's preferred velocity heads for its goal at up to ``max_speed`` (slowing down on arrival), the
new velocity is integrated for ``dt``, and each scene restarts from its starts every
``EPISODE_STEPS`` steps (robots that have arrived would make later steps artificially cheap).
Both use the same ORCA parameters (``OrcaConfig.from_world``) without walls (RVO2 has no disks or
walls; our obstacle and wall constraints are timed separately by ``with_obstacles=True``).
For RVO2 only ``do_step`` is timed (preferred velocities are set from Python outside the timed
region, and the timer's own overhead is subtracted), which favours the peer.
"""

from __future__ import annotations

import time

import numpy as np

from envs.config import WorldConfig
from envs.scenario import sample_scenarios
from planners.orca import OrcaConfig, orca_velocities

EPISODE_STEPS = 40
"""Steps after which a benchmark scene restarts from its starts (about the time robots need to arrive)."""


def _scenes(n: int, batch: int, obstacles: int = 0, seed: int = 0) -> tuple[WorldConfig, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    world = WorldConfig(robots=n, obstacles=obstacles)
    scenario = sample_scenarios(world, np.random.default_rng(seed), batch)
    return world, scenario.starts, scenario.goals[..., :2], scenario.obstacle_centres, scenario.obstacle_radii


def _preferred(positions: np.ndarray, goals: np.ndarray, max_speed: float, dt: float) -> np.ndarray:
    offset = goals - positions
    distance = np.sqrt(np.einsum("...i,...i->...", offset, offset))
    return offset * np.minimum(1.0 / dt, max_speed / np.maximum(distance, 1e-12))[..., None]


def orca_us_per_robot_step(n: int, batch: int, seconds: float, with_obstacles: bool = False) -> float:
    """Microseconds per robot-step of ``orca_velocities`` at ``n`` robots and ``batch`` environments.

    ``with_obstacles``: 3 disk obstacles per scene and the walls (not comparable with RVO2).
    """
    world, starts, goals, centres, radii = _scenes(n, batch, 3 if with_obstacles else 0)
    config = OrcaConfig.from_world(world, **({} if with_obstacles else {"bound": None}))
    dt = world.dt
    positions, velocities = starts.copy(), np.zeros_like(starts)
    orca_velocities(positions, velocities, _preferred(positions, goals, config.max_speed, dt), centres, radii, config,
                    dt)  # warm-up (numba kernels compile on first use)
    elapsed, steps = 0.0, 0
    while steps < 20 or elapsed < seconds:
        if steps % EPISODE_STEPS == 0:
            positions, velocities = starts.copy(), np.zeros_like(starts)
        preferred = _preferred(positions, goals, config.max_speed, dt)
        begin = time.perf_counter()
        velocities = orca_velocities(positions, velocities, preferred, centres, radii, config, dt)
        elapsed += time.perf_counter() - begin
        positions = positions + velocities * dt
        steps += 1
    return 1e6 * elapsed / (steps * batch * n)


def _timer_overhead() -> float:
    """Seconds that one ``perf_counter`` pair adds to a timed interval."""
    samples = []
    for _ in range(2000):
        begin = time.perf_counter()
        samples.append(time.perf_counter() - begin)
    return float(np.median(samples))


def rvo2_us_per_agent_step(n: int, seconds: float) -> float:
    """Microseconds per agent-step of RVO2's ``do_step`` (pyrvo) on the scenes of :func:`orca_us_per_robot_step`.

    Raises ImportError when pyrvo is not installed.
    """
    import pyrvo

    scenes = 64
    world, starts, goals, _, _ = _scenes(n, scenes)
    config = OrcaConfig.from_world(world, bound=None)
    dt = world.dt
    overhead = _timer_overhead()
    elapsed, steps, scene = 0.0, 0, 0
    while steps < 200 or elapsed < seconds:
        simulator = pyrvo.RVOSimulator(dt, config.neighbor_dist, config.max_neighbors, config.time_horizon,
                                       config.time_horizon_obst, config.radius, config.max_speed)
        for start in starts[scene]:
            simulator.add_agent((float(start[0]), float(start[1])))
        for _ in range(EPISODE_STEPS):
            positions = np.array([simulator.get_agent_position(i).to_tuple() for i in range(n)])
            preferred = _preferred(positions, goals[scene], config.max_speed, dt)
            for i in range(n):
                simulator.set_agent_pref_velocity(i, (float(preferred[i, 0]), float(preferred[i, 1])))
            begin = time.perf_counter()
            simulator.do_step()
            elapsed += time.perf_counter() - begin - overhead
            steps += 1
        scene = (scene + 1) % scenes
    return 1e6 * max(elapsed, 0.0) / (steps * n)


def gap_planning_ms(n: int, backend: str, repeats: int) -> float:
    """Median GAP planning time (ms) over ``repeats`` sampled scenes of ``n`` robots and 3 obstacles."""
    from planners.gap import GapConfig, plan_gap

    world, starts, goals, centres, radii = _scenes(n, repeats, 3, seed=1)
    config = GapConfig(world=world, backend=backend)
    times = []
    for scene in range(repeats):
        plan = plan_gap(starts[scene], goals[scene], centres[scene], radii[scene], config, np.random.default_rng(scene))
        times.append(plan.planning_time_s)
    return 1e3 * float(np.median(times))


if __name__ == "__main__":  # python -m evaluate.bench_planners
    for robots in (3, 5, 10):
        print(f"N={robots}: ORCA B=1 {orca_us_per_robot_step(robots, 1, 1.0):.2f} us, "
              f"B=1024 {orca_us_per_robot_step(robots, 1024, 1.0):.3f} us, "
              f"B=1024 with obstacles+walls {orca_us_per_robot_step(robots, 1024, 1.0, True):.3f} us; "
              f"RVO2 {rvo2_us_per_agent_step(robots, 1.0):.3f} us per agent-step")
    for backend in ("lattice", "ompl"):
        print(f"GAP {backend} N=3: {gap_planning_ms(3, backend, 10):.1f} ms")
