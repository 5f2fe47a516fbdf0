"""``python -m evaluate.figures.trajectories --out DIR``: robot trajectories of a few seeded evaluation
episodes, drawn offscreen with OpenCV (``envs/render.py``).

The episodes are run by the evaluation loop itself (``toolkit.evaluation.evaluate``, with the safety mode
the method is evaluated with, ``policy.safety``), through a ``RecordingPolicy`` that stores the world's
state before every action; so episode ``i`` is exactly episode ``i`` of ``python -m evaluate.compare``
with the same ``--seed`` (scenario seed ``seed + i``), with the same outcome. Learned methods load their
default shipped checkpoint (``checkpoints/<method>/N<robots>_K<obstacles>_<dynamics>/``) or ``--checkpoint``.

Writes ``trajectory_<method>_ep<i>.png`` per episode (final state, every robot's trail in its colour, goals
with heading ticks, obstacles) and ``trajectories_<method>.png``, the episodes side by side, each with a
caption giving its outcome.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import cv2
import numpy as np

from envs.config import WorldConfig
from envs.dynamics import DYNAMICS
from envs.render import save_trajectory_png
from toolkit.checkpoint import CheckpointError
from toolkit.evaluation import EVAL_SEED, EvaluationResult, evaluate
from toolkit.learned import LearnedPolicy
from toolkit.policy import Policy, available_policies, make_policy, policy_class

if TYPE_CHECKING:
    from envs.world import World

_CAPTION = 30  # pixels of caption strip under each montage frame


class RecordingPolicy(Policy):
    """Wraps ``policy`` and records ``World.snapshot()`` (all environments) before each of its actions.

    Records one batch of episodes: evaluate with ``num_envs = episodes``.
    """

    name = "recording"

    def __init__(self, policy: Policy, progress: bool = False) -> None:
        # no Policy.__init__: planning_time_s is the wrapped policy's (read-only property below)
        self.policy = policy
        self.safety = policy.safety  # type: ignore[misc]  # evaluated like the wrapped method
        self.snapshots: list[dict[str, Any]] = []
        self.world: "World | None" = None
        self.progress = progress
        self._bar: Any = None

    @property
    def planning_time_s(self) -> np.ndarray:  # type: ignore[override]
        return self.policy.planning_time_s

    def reset(self, world: "World", seeds: np.ndarray) -> None:
        if self.world is not None:
            raise RuntimeError("RecordingPolicy records one batch: evaluate with num_envs equal to the episodes")
        self.policy.reset(world, seeds)
        self.world = world
        if self.progress:
            from tqdm import tqdm

            self._bar = tqdm(total=world.config.episode_length, desc=self.policy.name, unit="step")

    def act(self, world: "World") -> np.ndarray:
        self.snapshots.append(world.snapshot())
        if self._bar is not None:
            self._bar.update()
        return self.policy.act(world)

    def failures(self) -> list[str | None]:
        return self.policy.failures()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def episode(self, env: int, steps: int) -> list[dict[str, Any]]:
        """Snapshots of environment ``env`` after 0, 1, ..., ``steps`` steps (``steps`` from the evaluation)."""
        if self.world is None:
            raise RuntimeError("RecordingPolicy.episode before an evaluation")
        states = [*self.snapshots, self.world.snapshot()]  # the world holds the state after the last step
        if not 0 <= steps < len(states):
            raise ValueError(f"steps: {steps} outside the {len(states) - 1} recorded steps")
        return [{k: v[env] if isinstance(v, np.ndarray) else v for k, v in s.items()} for s in states[:steps + 1]]


def outcome(result: EvaluationResult, index: int) -> str:
    """One-line outcome of episode ``index``, e.g. ``"success in 3.2 s"``."""
    if result.success[index]:
        return f"success in {result.time_to_goal[index]:.1f} s"
    collisions = int(result.collisions[index])
    if collisions:
        return f"{collisions} collision{'s' if collisions != 1 else ''}" + (", goals covered" if result.covered[index] else "")
    return "timed out"


def record(method: str, config: WorldConfig, episodes: int, seed: int, checkpoint: Path | None = None,
           progress: bool = True) -> tuple[EvaluationResult, list[list[dict[str, Any]]]]:
    """Evaluate ``method`` on episodes ``0 .. episodes - 1`` of ``seed``; returns the result and each
    episode's snapshots (``steps + 1`` per episode, from the start state to the last)."""
    policy = make_policy(method) if checkpoint is None else make_policy(method, checkpoint=checkpoint)
    recorder = RecordingPolicy(policy, progress=progress)
    try:
        result = evaluate(recorder, config, episodes=episodes, seed=seed, num_envs=episodes)
    finally:
        recorder.close()
    return result, [recorder.episode(i, int(result.steps[i])) for i in range(episodes)]


def montage(frames: Sequence[np.ndarray], captions: Sequence[str]) -> np.ndarray:
    """Frames ``(S, S, 3)`` side by side, each above a white caption strip: RGB ``(S + 30, E * S, 3)`` uint8."""
    tiles = []
    for frame, caption in zip(frames, captions):
        strip = np.full((_CAPTION, frame.shape[1], 3), 255, dtype=np.uint8)
        width = cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)[0][0]
        scale = min(0.45, (frame.shape[1] - 12) / max(width, 1))  # shrink long captions to fit the frame
        cv2.putText(strip, caption, (6, _CAPTION - 10), cv2.FONT_HERSHEY_SIMPLEX, scale, (20, 20, 20), 1, cv2.LINE_AA)
        tiles.append(np.vstack([frame, strip]))
    return np.hstack(tiles)


def main(argv: Sequence[str] | None = None) -> list[Path]:
    parser = argparse.ArgumentParser(prog="python -m evaluate.figures.trajectories", description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="marl-rvo", help="a registered method (default marl-rvo)")
    parser.add_argument("--checkpoint", type=Path, help="learned methods: checkpoint or run folder (default: the shipped one)")
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--obstacles", type=int, default=3)
    parser.add_argument("--dynamics", default="holonomic", choices=sorted(DYNAMICS))
    parser.add_argument("--episodes", type=int, default=3, help="episodes to draw (default 3)")
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=f"evaluation seed (default {EVAL_SEED}, as compare)")
    parser.add_argument("--size", type=int, default=512, help="frame size in pixels (default 512)")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help="output folder (default docs/figures)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.method not in available_policies():
        parser.error(f"unknown method {args.method!r}; valid: {available_policies()}")
    for name in ("robots", "episodes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    if args.obstacles < 0:
        parser.error("--obstacles must be >= 0")
    if args.size < 32:
        parser.error("--size must be >= 32 pixels")
    try:
        config = WorldConfig(robots=args.robots, obstacles=args.obstacles, dynamics=args.dynamics)
    except ValueError as error:
        parser.error(str(error))
    method = policy_class(args.method)
    reason = method.not_applicable(config)
    if reason is not None:
        parser.error(f"{args.method} does not apply: {reason}")
    if args.checkpoint is not None and not issubclass(method, LearnedPolicy):
        parser.error(f"--checkpoint: {args.method} is not a learned method")
    try:
        result, episodes = record(args.method, config, args.episodes, args.seed, args.checkpoint,
                                  progress=not args.no_progress)
    except (FileNotFoundError, CheckpointError) as missing:  # the message names the training command
        parser.error(str(missing))
    args.out.mkdir(parents=True, exist_ok=True)
    paths, frames, captions = [], [], []
    for index, snapshots in enumerate(episodes):
        path = args.out / f"trajectory_{args.method}_ep{index}.png"
        frames.append(save_trajectory_png(path, snapshots, size=args.size, goal_radius=config.goal_radius))
        captions.append(f"episode {index} (seed {int(result.seeds[index])}): {outcome(result, index)}")
        paths.append(path)
    path = args.out / f"trajectories_{args.method}.png"
    if not cv2.imwrite(str(path), cv2.cvtColor(montage(frames, captions), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write PNG {path}")
    paths.append(path)
    for path, caption in zip(paths, [*captions, "montage"]):
        print(f"{path}: {caption}")
    return paths


if __name__ == "__main__":
    main()
