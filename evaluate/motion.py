"""``python -m evaluate.motion``: where a team's time to goal goes, method by method on the same episodes.

``evaluate.compare`` says *that* a team is slow; this says *where*. Episode ``i`` is ``evaluate.compare``'s
episode ``i`` of the same ``--seed`` (scenario seed ``seed + i``, the same actuator noise), run by each method
with a recorder on every world step (``toolkit.evaluation.evaluate``'s observer). Per episode, over every robot's
steps until the episode ended (``motion_statistics``):

- ``approach_time_s``: the first time every goal has a robot within ``APPROACH`` (0.3 m) of it: the travel;
  ``time_to_goal_s - approach_time_s`` is the final approach, the heading and the wait for the others;
- ``path_per_robot_m``: distance driven, mean over the robots; ``speed_mps``: mean speed;
- ``turn_rate_away_radps``: mean ``|omega|`` on the robot-steps farther than ``AWAY`` (0.1 m) from every goal
  (a unicycle that weaves on its way turns a lot there);
- ``reverse_share_away``: the share of those robot-steps driven backwards (speed along the heading below
  ``-REVERSE`` m/s);
- ``net_turns_away``: per robot, the net rotation of its heading over its away-steps, ``|sum omega dt|``, in
  revolutions, mean over the robots: a robot that turns toward its goal and drives there winds up less than
  half a revolution; one that spins one way instead of steering winds up several;
- ``forward_flip_share_away``: the share of consecutive away-step pairs, both faster than ``REVERSE`` along
  the heading, whose forward speed changes sign (a robot that pulses forward and back as its heading sweeps
  past the goal). These four matter for a unicycle; a holonomic robot drives any way whatever its heading,
  so for it they describe only how the heading is turned toward the goals' headings.

The report averages each over the episodes that *every* method solved (paired, as the time-to-goal ratios of
docs/TUNING.md are), so two methods are compared on the same scenes.

    python -m evaluate.motion --methods marl-rvo,rvo --robots 3 --obstacles 3 --dynamics unicycle --episodes 100
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from envs.config import SAFETY_MODES, WorldConfig
from envs.dynamics import DYNAMICS
from envs.world import StepResult, World
from evaluate.compare import apply_world_overrides, with_world_overrides, describe as describe_config
from toolkit.checkpoint import machine_info
from toolkit.evaluation import EVAL_SEED, EvaluationResult, evaluate, merge_results
from toolkit.user_methods import MethodError, accepts_checkpoint, build_policy, resolve_method

APPROACH = 0.3  # m: a goal counts as approached when a robot is this close to it
AWAY = 0.1  # m: a robot farther than this from every goal is on its way
REVERSE = 0.02  # m/s: a speed along the heading below minus this is driving backwards
CHUNK = 250  # episodes recorded at once (the evaluation batch)
STATISTICS = ("time_to_goal_s", "approach_time_s", "path_per_robot_m", "speed_mps", "turn_rate_away_radps",
              "reverse_share_away", "net_turns_away", "forward_flip_share_away")
SHARES = ("reverse_share_away", "forward_flip_share_away")  # printed as percentages


@dataclass
class MotionTrace:
    """Robot states after each world step of ``E`` episodes run together."""

    speed: np.ndarray  # (T, E, N) m/s, |velocity|
    forward_speed: np.ndarray  # (T, E, N) m/s, velocity along the heading (negative: backing up)
    angular_velocity: np.ndarray  # (T, E, N) rad/s, signed (positive: counter-clockwise)
    goal_distances: np.ndarray  # (T, E, N, M) m, robot-goal centre distances


class MotionRecorder:
    """An ``evaluate`` observer that records a ``MotionTrace`` (one batch of episodes: use one per call)."""

    def __init__(self) -> None:
        self._steps: list[tuple[np.ndarray, ...]] = []

    def __call__(self, world: World, result: StepResult) -> None:
        along = np.stack([np.cos(world.headings), np.sin(world.headings)], axis=-1)
        self._steps.append((np.linalg.norm(world.velocities, axis=-1), (world.velocities * along).sum(axis=-1),
                            world.angular_velocities.copy(), world.goal_distances().copy()))

    def trace(self) -> MotionTrace:
        if not self._steps:
            raise ValueError("MotionRecorder: no step recorded (pass it as evaluate(..., observer=recorder))")
        return MotionTrace(*(np.stack(part) for part in zip(*self._steps)))


def _mean_over(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``(E,)``: the mean of ``values (T, E, N)`` over the robot-steps where ``mask``, NaN where there is none."""
    count = mask.sum(axis=(0, 2))
    total = np.where(mask, values, 0.0).sum(axis=(0, 2))
    return np.divide(total, count, out=np.full(count.shape, np.nan), where=count > 0)


def motion_statistics(trace: MotionTrace, steps: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """Per-episode statistics ``(E,)`` of the module docstring (all but the time to goal and the path, which the
    ``EvaluationResult`` holds), over the first ``steps[e]`` recorded steps of episode ``e`` (its end)."""
    horizon = trace.speed.shape[0]
    steps = np.asarray(steps)
    if steps.shape != trace.speed.shape[1:2]:
        raise ValueError(f"steps: expected shape {trace.speed.shape[1:2]} (one per episode), got {steps.shape}")
    alive = (np.arange(1, horizon + 1)[:, None] <= steps[None, :])  # (T, E)
    robot_alive = np.broadcast_to(alive[..., None], trace.speed.shape)  # (T, E, N)
    away = robot_alive & (trace.goal_distances.min(axis=3) > AWAY)
    worst_goal = trace.goal_distances.min(axis=2).max(axis=2)  # (T, E): the worst-served goal's nearest robot
    approached = alive & (worst_goal <= APPROACH)
    return {"approach_time_s": np.where(approached.any(axis=0), (approached.argmax(axis=0) + 1) * dt, np.nan),
            "speed_mps": _mean_over(trace.speed, robot_alive),
            "turn_rate_away_radps": _mean_over(np.abs(trace.angular_velocity), away),
            "reverse_share_away": _mean_over((trace.forward_speed < -REVERSE).astype(float), away),
            "net_turns_away": _net_turns(trace.angular_velocity, away, dt),
            "forward_flip_share_away": _flip_share(trace.forward_speed, away)}


def _net_turns(angular_velocity: np.ndarray, away: np.ndarray, dt: float) -> np.ndarray:
    """``(E,)``: per robot, ``|sum omega dt|`` over its away-steps in revolutions, mean over the robots that have
    away-steps (NaN for an episode with none)."""
    net = np.abs(np.where(away, angular_velocity, 0.0).sum(axis=0)) * dt / (2 * np.pi)  # (E, N)
    return _mean_over(net[None], away.any(axis=0)[None])


def _flip_share(forward_speed: np.ndarray, away: np.ndarray) -> np.ndarray:
    """``(E,)``: over the consecutive robot-step pairs away from the goals and both faster than ``REVERSE`` along
    the heading, the share whose forward speed changes sign (NaN for an episode with no such pair)."""
    moving = away & (np.abs(forward_speed) > REVERSE)  # (T, E, N)
    flips = (np.sign(forward_speed[1:]) != np.sign(forward_speed[:-1])).astype(float)  # (T - 1, E, N)
    return _mean_over(flips, moving[1:] & moving[:-1])


def method_motion(method: str, config: WorldConfig, episodes: int, seed: int = EVAL_SEED,
                  checkpoint: str | None = None, safety: str | None = None
                  ) -> tuple[EvaluationResult, dict[str, np.ndarray]]:
    """Run ``method`` on episodes ``0 .. episodes - 1`` of the evaluation ``seed`` (under the world safety mode
    ``safety``, default the method's own); its ``EvaluationResult`` and the per-episode statistics
    ``(episodes,)`` of every name in ``STATISTICS``. Raises ``FileNotFoundError`` for a learned method without a
    checkpoint for ``config``."""
    policy = build_policy(method, **({} if checkpoint is None else {"checkpoint": checkpoint}))
    results: list[EvaluationResult] = []
    parts: list[dict[str, np.ndarray]] = []
    for first in range(0, episodes, CHUNK):
        recorder = MotionRecorder()
        count = min(CHUNK, episodes - first)
        result = evaluate(policy, config, episodes=count, seed=seed, first_episode=first, num_envs=count,
                          safety=safety, observer=recorder)
        results.append(result)
        parts.append(motion_statistics(recorder.trace(), result.steps, config.dt))
    result = merge_results(results)
    stats = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    stats["time_to_goal_s"] = result.time_to_goal
    stats["path_per_robot_m"] = result.path_length / config.robots
    return result, stats


def _nanmean(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else None


def motion_report(methods: list[str], config: WorldConfig, episodes: int, seed: int = EVAL_SEED,
                  checkpoint: dict[str, str] | None = None, progress: bool = True,
                  safety: str | None = None) -> dict[str, Any]:
    """The JSON-shaped report: per method its success rate and the paired means of ``STATISTICS`` (over the
    episodes every evaluated method solved); methods that do not apply or have no checkpoint are skipped with
    the reason. ``checkpoint`` ``{"method", "path"}`` gives one learned method its checkpoint and ``safety`` runs
    every method under that world safety mode, as in ``evaluate.compare.compare``."""
    from tqdm import tqdm

    runs: dict[str, tuple[EvaluationResult, dict[str, np.ndarray]]] = {}
    skipped: dict[str, str] = {}
    for method in tqdm(methods, desc="motion", unit="method", disable=not progress):
        reason = resolve_method(method).not_applicable(config)
        if reason is None:
            try:
                path = checkpoint["path"] if checkpoint and checkpoint["method"] == method else None
                runs[method] = method_motion(method, config, episodes, seed, path, safety)
            except FileNotFoundError as missing:
                reason = str(missing)
        if reason is not None:
            skipped[method] = reason
    paired = np.ones(episodes, dtype=bool)
    for result, _ in runs.values():
        paired &= result.success
    report: dict[str, Any] = {"config": {"world": config.to_dict(), "episodes": episodes, "seed": seed,
                                         "methods": methods, "checkpoint": checkpoint, "safety": safety,
                                         "approach_m": APPROACH, "away_m": AWAY, "reverse_mps": REVERSE},
                              "paired_episodes": int(paired.sum()), "methods": {}, "skipped": skipped,
                              "machine": machine_info()}  # the CPU behind the numbers
    for method, (result, stats) in runs.items():
        report["methods"][method] = {"success_rate": result.success_rate,
                                     "paired": {name: _nanmean(stats[name][paired]) for name in STATISTICS}}
    return report


def describe(report: dict[str, Any]) -> str:
    """The report as text: the configuration (``evaluate.compare``'s line), a table of paired means, a note."""
    header = ["method", "success", "time to goal s", "approach s", "path/robot m", "speed m/s",
              "turn rate away rad/s", "backing up away", "net turns away rev", "forward flips"]
    rows = [header]
    for method, entry in report["methods"].items():
        paired = entry["paired"]

        def cell(name: str) -> str:
            value = paired.get(name)  # reports written before a statistic existed lack it
            if value is None:
                return "-"
            return f"{100 * value:.0f}%" if name in SHARES else f"{value:.2f}"

        rows.append([method, f"{100 * entry['success_rate']:.1f}%"] + [cell(name) for name in STATISTICS])
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    lines = [describe_config(report)] + ["  ".join(cell.ljust(width) for cell, width in zip(row, widths))
                                          for row in rows]
    lines.append(f"Means over the {report['paired_episodes']} of {report['config']['episodes']} episodes every "
                 f"method solved. Approach: every goal has a robot within {APPROACH} m; away: a robot farther "
                 f"than {AWAY} m from every goal; backing up: speed along the heading below -{REVERSE} m/s; net turns: a "
                 f"robot's net heading rotation away from the goals; forward flips: consecutive away-steps whose "
                 f"forward speed changes sign.")
    lines += [f"skipped {method}: {reason}" for method, reason in report["skipped"].items()]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m evaluate.motion", description=(
        "Where a team's time to goal goes: travel, path, speed, turning and backing up, per method on the same "
        "seeded episodes (means over the episodes every method solved)."))
    parser.add_argument("--methods", default="marl-rvo,rvo", help=(
        "Comma-separated methods (names of python -m evaluate.compare). Default: marl-rvo,rvo."))
    parser.add_argument("--robots", type=int, default=3, help="Robots per episode. Default: 3.")
    parser.add_argument("--obstacles", type=int, default=3, help="Obstacles per episode. Default: 3.")
    parser.add_argument("--dynamics", default="holonomic", choices=sorted(DYNAMICS), help=(
        "Robot dynamics model. Default: holonomic."))
    parser.add_argument("--episodes", type=int, default=100, help="Episodes per method. Default: 100.")
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=(
        f"Evaluation seed; episode i uses scenario seed seed + i. Default: {EVAL_SEED} (the held-out episodes)."))
    parser.add_argument("--checkpoint", type=Path, default=None, help=(
        "Checkpoint folder for the one learned method in --methods instead of the shipped one. Default: shipped."))
    parser.add_argument("--safety", default=None, choices=list(SAFETY_MODES), help=(
        "World safety mode for every method instead of each method's own (none: no safety layer). "
        "Default: each method's own."))
    parser.add_argument("--world", action="append", default=[], metavar="KEY=VALUE", help=(
        "Change a setting of the evaluation world (repeatable), as python -m evaluate.compare --world, e.g. "
        "force_noise_std=0. Default: the world's defaults."))
    parser.add_argument("--json", type=Path, default=None, help="Write the report as JSON here. Default: no file.")
    parser.add_argument("--no-progress", action="store_true", help="Hide the progress bar. Default: shown.")
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = build_parser()
    args = parser.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods:
        parser.error("--methods: give at least one method")
    if args.episodes < 1:
        parser.error(f"--episodes: must be >= 1, got {args.episodes}")
    try:
        learned = [m for m in methods if accepts_checkpoint(resolve_method(m))]
    except MethodError as error:
        parser.error(f"--methods: {error}")
    if args.checkpoint is not None and len(learned) != 1:
        parser.error(f"--checkpoint: needs exactly one learned method in --methods, got {learned or 'none'}")
    try:
        config = apply_world_overrides(
            WorldConfig(robots=args.robots, obstacles=args.obstacles, dynamics=args.dynamics), args.world)
    except ValueError as error:
        parser.error(str(error))
    try:
        checkpoint = None if args.checkpoint is None else {"method": learned[0], "path": str(args.checkpoint)}
        report = with_world_overrides(motion_report(methods, config, args.episodes, args.seed, checkpoint,
                                                    progress=not args.no_progress, safety=args.safety), args.world)
    except ValueError as error:  # e.g. a scene too crowded to place, a checkpoint for another world
        parser.error(str(error))
    if args.json:  # before printing: a closed stdout (| head) must not lose the report
        args.json.write_text(json.dumps(report, indent=2))
    print(describe(report))
    return report


if __name__ == "__main__":
    sys.exit(0 if main()["methods"] else 1)
