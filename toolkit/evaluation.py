"""The small batched evaluation loop: run ``E`` seeded episodes of a ``Policy`` in a ``World``.

Episode ``i`` of an evaluation with base seed ``s`` is fully determined by ``(s, i)``: its scenario is
sampled from ``numpy.random.default_rng(s + i)`` and its actuator noise key is ``episode_keys(s, E)[i]``
(independent of ``E`` and of the batch it runs in). Training draws its scenarios from one generator
seeded with the run seed, so the held-out stream ``EVAL_SEED + i`` (``EVAL_SEED = 10_000``) never
coincides with training episodes.

Outcome of an episode (``EvaluationResult``): *success* when every goal is covered (``phi^T phi = I``)
within ``episode_length`` steps with no collision before that; *time to goal* ``= steps * dt`` at the first
success (NaN otherwise); *collisions* the number of new contacts (pairs) before the episode ended;
*assignment* the goal each robot covers when every goal is first covered (the team's final labeling), and
*assignment cost ratio* its sum of start-to-goal straight-line distances over the minimum-sum assignment's
(1 = an optimal assignment; both NaN / -1 where the goals were never all covered).
The world is built with ``safety = policy.safety`` unless ``safety`` is given. Explicit ``scenarios``
(hand-written ones, ``envs/scenario.py``) replace the sampled ones: episode ``i`` then runs ``scenarios[i]``
(noise and policy seeds still from ``(s, i)``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from envs.config import WorldConfig
from envs.scenario import Scenario, sample_scenarios
from envs.world import StepResult, World, episode_keys
from planners.assignment import euclidean_cost, min_sum
from toolkit.policy import Policy

EVAL_SEED = 10_000


@dataclass
class EvaluationResult:
    """Per-episode outcomes ``(E,)`` and their summary."""

    seeds: np.ndarray  # int, scenario seed of each episode
    success: np.ndarray  # bool
    time_to_goal: np.ndarray  # float s, NaN where not successful
    collisions: np.ndarray  # int, new contacts before the episode ended
    steps: np.ndarray  # int, steps until the episode ended (success or time limit)
    returns: np.ndarray  # float, undiscounted team return
    covered: np.ndarray  # bool, all goals covered at some step (ignoring collisions)
    projections: np.ndarray  # int, robot-steps whose velocity the safety projection changed
    brakes: np.ndarray  # int, robot-steps the braking fallback stopped
    path_length: np.ndarray  # float m, distance travelled by all robots together
    planning_time_s: np.ndarray  # float s, one-off planning time of the method
    assignment: np.ndarray  # (E, N) int, goal covered by each robot when all were first covered; -1 if never
    assignment_cost_ratio: np.ndarray  # float, that labeling's start-goal distance sum / the minimum sum; NaN if never
    failures: list[str | None]  # planning failure reason per episode (None = none)
    step_time_s: float = 0.0  # s spent in policy.act over all steps of all episodes
    wall_time_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def episodes(self) -> int:
        return int(self.success.size)

    @property
    def success_rate(self) -> float:
        return float(self.success.mean()) if self.success.size else float("nan")

    @property
    def mean_time_to_goal(self) -> float:
        """Mean time to goal (s) over successful episodes (NaN if none)."""
        return float(np.nanmean(self.time_to_goal)) if self.success.any() else float("nan")

    @property
    def collision_episodes(self) -> int:
        return int((self.collisions > 0).sum())

    def summary(self) -> dict[str, float]:
        return {"episodes": self.episodes, "success_rate": self.success_rate,
                "mean_time_to_goal": self.mean_time_to_goal, "collisions": int(self.collisions.sum()),
                "collision_episodes": self.collision_episodes, "coverage_rate": float(self.covered.mean()),
                "mean_return": float(self.returns.mean()), "wall_time_s": self.wall_time_s}


def evaluation_scenarios(config: WorldConfig, seeds: np.ndarray) -> Scenario:
    """One scenario per seed, each from its own generator (so episode ``i`` does not depend on ``E``)."""
    return Scenario.concatenate([sample_scenarios(config, np.random.default_rng(int(s)), 1) for s in seeds])


def evaluate(policy: Policy, config: WorldConfig, episodes: int = 500, seed: int = EVAL_SEED,
             num_envs: int | None = None, safety: str | None = None, first_episode: int = 0,
             scenarios: Scenario | None = None,
             observer: Callable[[World, StepResult], None] | None = None) -> EvaluationResult:
    """Run episodes ``first_episode .. first_episode + episodes - 1`` of the evaluation ``seed``
    (episode ``i`` uses scenario seed ``seed + i``, or ``scenarios[i - first_episode]`` when given: one
    scenario per episode), at most ``num_envs`` (default 250) at once. ``observer(world, step_result)``, if
    given, is called after every world step (e.g. to record what the safety layer did); it must not change
    the world."""
    if episodes < 1:
        raise ValueError(f"episodes: must be >= 1, got {episodes}")
    if first_episode < 0:
        raise ValueError(f"first_episode: must be >= 0, got {first_episode}")
    if scenarios is not None and len(scenarios) != episodes:
        raise ValueError(f"scenarios: got {len(scenarios)} for {episodes} episodes (one per episode)")
    config = config.replace(safety=safety or policy.safety)
    batch = min(episodes, num_envs or 250)
    all_seeds = seed + first_episode + np.arange(episodes, dtype=np.int64)
    keys = episode_keys(seed, first_episode + episodes)[first_episode:]
    parts: list[dict[str, Any]] = []
    start = time.perf_counter()
    world: World | None = None
    for first in range(0, episodes, batch):
        ids = np.arange(first, min(first + batch, episodes))
        if world is None or world.num_envs != ids.size:
            world = World(config, num_envs=ids.size)
        batch_scenarios = evaluation_scenarios(config, all_seeds[ids]) if scenarios is None else scenarios[ids]
        parts.append(_run_batch(policy, world, all_seeds[ids], keys[ids], batch_scenarios, observer))
    merged: dict[str, Any] = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]
                              if name not in ("failures", "step_time_s")}
    return EvaluationResult(seeds=all_seeds, failures=[f for p in parts for f in p["failures"]],
                            step_time_s=sum(p["step_time_s"] for p in parts), wall_time_s=time.perf_counter() - start,
                            info={"safety": config.safety, "seed": seed}, **merged)


def merge_results(results: list[EvaluationResult]) -> EvaluationResult:
    """Concatenate shards of one evaluation (in episode order), e.g. from several worker processes."""
    arrays = ("seeds", "success", "time_to_goal", "collisions", "steps", "returns", "covered", "projections",
              "brakes", "path_length", "planning_time_s", "assignment", "assignment_cost_ratio")
    return EvaluationResult(**{name: np.concatenate([getattr(r, name) for r in results]) for name in arrays},
                            failures=[f for r in results for f in r.failures],
                            step_time_s=sum(r.step_time_s for r in results),
                            wall_time_s=max(r.wall_time_s for r in results), info=dict(results[0].info))


def assignment_cost_ratios(scenarios: Scenario, assignment: np.ndarray) -> np.ndarray:
    """``(B,)``: each episode's robot-to-goal labeling ``assignment (B, N)`` scored by its sum of straight-line
    start-to-goal distances over the minimum-sum assignment's; NaN where ``assignment`` is -1, and 1 in a
    scene whose robots all start on goals (both sums 0; NaN if only the minimum is 0)."""
    ratios = np.full(len(scenarios), np.nan)
    robots = np.arange(assignment.shape[1])
    for i in np.flatnonzero((assignment >= 0).all(axis=1)):
        cost = euclidean_cost(scenarios.starts[i], scenarios.goals[i])
        labeled, best = cost[robots, assignment[i]].sum(), cost[robots, min_sum(cost)].sum()
        if best > 0.0:
            ratios[i] = labeled / best
        elif labeled == 0.0:
            ratios[i] = 1.0
    return ratios


def _run_batch(policy: Policy, world: World, seeds: np.ndarray, keys: np.ndarray,
               scenarios: Scenario, observer: Callable[[World, StepResult], None] | None = None) -> dict[str, Any]:
    c = world.config
    b = world.num_envs
    world.reset(scenarios=scenarios, noise_keys=keys)
    policy.reset(world, seeds)
    active = np.ones(b, dtype=bool)
    success = np.zeros(b, dtype=bool)
    covered = np.zeros(b, dtype=bool)
    collisions = np.zeros(b, dtype=np.int64)
    steps = np.zeros(b, dtype=np.int64)
    returns = np.zeros(b)
    time_to_goal = np.full(b, np.nan)
    projections = np.zeros(b, dtype=np.int64)
    brakes = np.zeros(b, dtype=np.int64)
    path_length = np.zeros(b)
    assignment = np.full((b, c.robots), -1, dtype=np.int64)
    step_time_s = 0.0
    for t in range(1, c.episode_length + 1):
        before = world.positions.copy()
        tic = time.perf_counter()
        actions = policy.act(world)
        step_time_s += time.perf_counter() - tic
        result = world.step(actions)
        if observer is not None:
            observer(world, result)
        projections[active] += result.projected[active].sum(axis=1)
        brakes[active] += result.braked[active].sum(axis=1)
        path_length[active] += np.linalg.norm(world.positions - before, axis=-1).sum(axis=1)[active]
        collisions[active] += result.collisions[active]
        returns[active] += result.rewards[active]
        steps[active] = t
        reached = active & result.success
        covered |= reached
        assignment[reached] = world.coverage()[reached].argmax(axis=-1)  # phi is a permutation at success
        won = reached & (collisions == 0)
        success |= won
        time_to_goal[won] = t * c.dt
        active &= ~result.success
        if not active.any():
            break
    return {"success": success, "time_to_goal": time_to_goal, "collisions": collisions, "steps": steps,
            "returns": returns, "covered": covered, "projections": projections, "brakes": brakes,
            "path_length": path_length, "assignment": assignment,
            "assignment_cost_ratio": assignment_cost_ratios(scenarios, assignment),
            "planning_time_s": np.asarray(policy.planning_time_s, dtype=float).reshape(b),
            "failures": list(policy.failures()), "step_time_s": step_time_s}
