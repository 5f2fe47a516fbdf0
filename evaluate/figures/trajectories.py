"""``python -m evaluate.figures.trajectories --out DIR``: robot trajectories of a few seeded evaluation episodes.

The episodes are run by the evaluation loop itself (``toolkit.evaluation.evaluate``, with the safety mode
the method is evaluated with, ``policy.safety``, or ``--safety``), through a ``RecordingPolicy`` that stores
the world's state before every action and, after every step, which robots the safety layer's braking
fallback stopped and which came into contact; so episode ``i`` is exactly episode ``i`` of
``python -m evaluate.compare`` with the same ``--seed`` (scenario seed ``seed + i``), with the same outcome.
Learned methods load their default shipped checkpoint (``checkpoints/<method>/N<robots>_K<obstacles>_<dynamics>/``)
or ``--checkpoint``; any method ``evaluate.compare`` accepts works (``module:Class`` included).

Writes ``trajectory_<method>_ep<i>.png`` per episode and ``trajectories_<method>.png``, the episodes side by
side. Each panel has axes in metres; every robot's path in its colour with a dot every second (labelled with
the time in seconds), a hollow circle at its start, its final disk (translucent), the goals drawn on top
(so a robot parked on a goal does not hide it), black triangles where the braking fallback stopped a robot
and red crosses where a robot was in contact; the title gives the episode's outcome.
"""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from envs.collision import swept_contacts
from envs.config import SAFETY_MODES, WorldConfig
from envs.dynamics import DYNAMICS
from envs.policy import Policy
from envs.render import robot_color
from evaluate.figures.common import plt, save_figure
from toolkit.checkpoint import CheckpointError
from toolkit.evaluation import EVAL_SEED, EvaluationResult, evaluate
from toolkit.user_methods import MethodError, accepts_checkpoint, build_policy, resolve_method

if TYPE_CHECKING:
    from envs.scenario import Scenario
    from envs.world import StepResult, World


def document_argv(results_dir: Path) -> list[str]:
    """``evaluate.results --figures``: 3 evaluation episodes (N = 3, K = 3, holonomic) of MARL+RVO, or, while it
    has no shipped checkpoint there, of the first learned method of the table of methods that has one (RVO if none)."""
    from toolkit.methods import CHECKPOINT_ROOT, ConfigKey, learned_methods

    key = ConfigKey(3, 3, "holonomic").name
    shipped = [m for m in ("marl-rvo", *learned_methods()) if (CHECKPOINT_ROOT / m / key / "meta.json").is_file()]
    return ["--method", shipped[0] if shipped else "rvo", "--no-progress"]


class RecordingPolicy(Policy):
    """Wraps ``policy`` and records ``World.snapshot()`` (all environments) before each of its actions, and,
    through ``observe`` (the evaluation's observer), the safety layer's brakes and the contacts of each step.

    Records one batch of episodes: evaluate with ``num_envs = episodes`` and ``observer = recorder.observe``.
    """

    name = "recording"

    def __init__(self, policy: Policy, progress: bool = False) -> None:
        # no Policy.__init__: planning_time_s is the wrapped policy's (read-only property below)
        self.policy = policy
        self.safety = policy.safety  # type: ignore[misc]  # evaluated like the wrapped method
        self.snapshots: list[dict[str, Any]] = []
        self.braked: list[np.ndarray] = []  # per step (B, N) bool
        self.contact: list[np.ndarray] = []  # per step (B, N) bool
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

            self._bar = tqdm(total=world.config.episode_length, desc=str(getattr(self.policy, "name", "policy")),
                             unit="step")

    def act(self, world: "World") -> np.ndarray:
        self.snapshots.append(world.snapshot())
        if self._bar is not None:
            self._bar.update()
        return self.policy.act(world)

    def observe(self, world: "World", result: "StepResult") -> None:
        """After a step: which robots were braked, and which were in contact during the step (swept check)."""
        c = world.config
        before = self.snapshots[-1]["positions"]
        contacts = swept_contacts(before, world.positions - before, world.obstacle_centres, world.obstacle_radii,
                                  c.robot_radius, c.collision_margin, c.bound)
        self.braked.append(np.asarray(result.braked, dtype=bool).copy())
        self.contact.append(contacts.per_robot())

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

    def marks(self, env: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``(braked, contact)`` of environment ``env``, each ``(steps, N)`` bool: row ``t`` is step ``t + 1``."""
        if len(self.braked) < steps:
            raise ValueError(f"steps: {steps} steps but {len(self.braked)} observed (evaluate with observer=observe)")
        n = self.world.config.robots if self.world is not None else 0
        stack = (lambda rows: np.stack([r[env] for r in rows[:steps]]) if steps else np.zeros((0, n), dtype=bool))
        return stack(self.braked), stack(self.contact)


@dataclass
class Episode:
    """One recorded episode: ``steps + 1`` snapshots and, per step, the brakes and contacts ``(steps, N)``."""

    index: int
    seed: int
    snapshots: list[dict[str, Any]]
    braked: np.ndarray
    contact: np.ndarray
    outcome: str
    dt: float

    def positions(self) -> np.ndarray:
        """Robot positions ``(steps + 1, N, 2)`` m."""
        return np.stack([np.asarray(s["positions"], dtype=float) for s in self.snapshots])

    def brake_points(self) -> np.ndarray:
        """Positions ``(P, 2)`` m where a robot was stopped by the braking fallback (its position at the step)."""
        return self.positions()[:-1][self.braked]

    def contact_points(self) -> np.ndarray:
        """Positions ``(P, 2)`` m at the end of steps during which a robot was in contact."""
        return self.positions()[1:][self.contact]


def outcome(result: EvaluationResult, index: int) -> str:
    """One-line outcome of episode ``index``, e.g. ``"success in 3.2 s"``."""
    if result.success[index]:
        return f"success in {result.time_to_goal[index]:.1f} s"
    collisions = int(result.collisions[index])
    if collisions:
        return f"{collisions} collision{'s' if collisions != 1 else ''}" + (", goals covered" if result.covered[index] else "")
    return "timed out"


def record_episodes(method: str, config: WorldConfig, episodes: int, seed: int, checkpoint: Path | None = None,
                    progress: bool = True, first_episode: int = 0, safety: str | None = None,
                    scenarios: "Scenario | None" = None) -> tuple[EvaluationResult, list[Episode]]:
    """Evaluate ``method`` on episodes ``first_episode .. first_episode + episodes - 1`` of ``seed`` (or on
    ``scenarios``) and return the result with each recorded ``Episode``."""
    policy = build_policy(method, **({} if checkpoint is None else {"checkpoint": checkpoint}))
    recorder = RecordingPolicy(policy, progress=progress)
    try:
        result = evaluate(recorder, config, episodes=episodes, seed=seed, num_envs=episodes, safety=safety,
                          first_episode=first_episode, scenarios=scenarios, observer=recorder.observe)
    finally:
        recorder.close()
    recorded = []
    for i in range(episodes):
        steps = int(result.steps[i])
        braked, contact = recorder.marks(i, steps)
        recorded.append(Episode(first_episode + i, int(result.seeds[i]), recorder.episode(i, steps), braked, contact,
                                outcome(result, i), config.dt))
    return result, recorded


def record(method: str, config: WorldConfig, episodes: int, seed: int, checkpoint: Path | None = None,
           progress: bool = True) -> tuple[EvaluationResult, list[list[dict[str, Any]]]]:
    """Evaluate ``method`` on episodes ``0 .. episodes - 1`` of ``seed``; returns the result and each
    episode's snapshots (``steps + 1`` per episode, from the start state to the last)."""
    result, recorded = record_episodes(method, config, episodes, seed, checkpoint, progress)
    return result, [e.snapshots for e in recorded]


def _rgb(index: int) -> tuple[float, float, float]:
    return tuple(c / 255 for c in robot_color(index))  # type: ignore[return-value]


def draw_episode(ax: Any, episode: Episode, config: WorldConfig) -> None:
    """One episode on matplotlib axes ``ax`` (module docstring: what is drawn), axes in metres."""
    from matplotlib.patches import Circle, Rectangle

    bound = config.bound
    first, last = episode.snapshots[0], episode.snapshots[-1]
    positions = episode.positions()
    ax.add_patch(Rectangle((-bound, -bound), 2 * bound, 2 * bound, fill=False, lw=1.5, ec="0.15", zorder=1))
    for centre, radius in zip(np.asarray(first["obstacle_centres"]), np.asarray(first["obstacle_radii"])):
        ax.add_patch(Circle(centre, radius, fc="0.7", ec="0.35", zorder=2))
    per_second = max(1, int(round(1.0 / episode.dt)))
    for robot in range(positions.shape[1]):
        color = _rgb(robot)
        path = positions[:, robot]
        ax.plot(path[:, 0], path[:, 1], color=color, lw=1.2, zorder=3)
        ax.add_patch(Circle(path[0], config.robot_radius, fill=False, ec=color, lw=1.0, ls="--", zorder=3))
        ax.add_patch(Circle(path[-1], config.robot_radius, fc=color, ec=color, alpha=0.45, zorder=4))
        seconds = np.arange(per_second, len(path), per_second)
        ax.plot(path[seconds, 0], path[seconds, 1], "o", ms=2.5, color=color, zorder=5)
        for step in seconds:
            ax.annotate(f"{step * episode.dt:.0f} s", path[step], xytext=(2, 2), textcoords="offset points",
                        fontsize=5, color=color, zorder=5)
    goals = np.asarray(last["goals"], dtype=float)
    tick = 2.5 * config.goal_radius
    for x, y, heading in goals:  # above the robots: a parked robot does not hide its goal
        ax.plot([x, x + tick * np.cos(heading)], [y, y + tick * np.sin(heading)], color="k", lw=0.8, zorder=6)
    ax.plot(goals[:, 0], goals[:, 1], "o", ms=3.5, mfc="w", mec="k", mew=1.0, zorder=6, label="goal")
    brakes, contacts = episode.brake_points(), episode.contact_points()
    if brakes.size:
        ax.plot(brakes[:, 0], brakes[:, 1], "v", ms=3, color="k", zorder=7, label="braked")
    if contacts.size:
        ax.plot(contacts[:, 0], contacts[:, 1], "x", ms=5, mew=1.5, color="tab:red", zorder=8, label="contact")
    ax.plot([], [], "o", mfc="none", mec="0.3", ls="", label="start")
    ax.set_xlim(-bound * 1.02, bound * 1.02)
    ax.set_ylim(-bound * 1.02, bound * 1.02)
    ax.set_aspect("equal")
    ax.set_xticks(np.arange(-bound, bound + 1e-9, 0.5))
    ax.set_yticks(np.arange(-bound, bound + 1e-9, 0.5))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.tick_params(labelsize=7)
    ax.set_title(f"episode {episode.index} (seed {episode.seed}): {episode.outcome}", fontsize=8)
    ax.legend(loc="upper right", fontsize=5, framealpha=0.8, handlelength=1)


def save_episodes(path: Path, episodes: Sequence[Episode], config: WorldConfig, method: str, size: float) -> Path:
    """The episodes side by side (one panel each) as a PNG of ``size`` inches per panel."""
    figure, axes = plt.subplots(1, len(episodes), figsize=(size * len(episodes), size + 0.3), squeeze=False)
    for ax, episode in zip(axes[0], episodes):
        draw_episode(ax, episode, config)
    figure.suptitle(f"{method}: {config.robots} robots, {config.obstacles} obstacles, {config.dynamics}; "
                    f"dots every 1 s", fontsize=9)
    return save_figure(figure, path)


def _file_name(method: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", method)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m evaluate.figures.trajectories`` (every option's help names its default)."""
    parser = argparse.ArgumentParser(prog="python -m evaluate.figures.trajectories",
                                     description="Draw robot trajectories of seeded evaluation episodes.")
    parser.add_argument("--method", default="marl-rvo", help="Method to draw (any name evaluate.compare accepts, "
                        "module:Class included). Default: marl-rvo.")
    parser.add_argument("--checkpoint", type=Path, help="Checkpoint or run folder of a learned method. "
                        "Default: the shipped checkpoint.")
    parser.add_argument("--robots", type=int, default=3, help="Robots per episode. Default: 3.")
    parser.add_argument("--obstacles", type=int, default=3, help="Obstacles per episode. Default: 3.")
    parser.add_argument("--dynamics", default="holonomic", choices=sorted(DYNAMICS), help="Robot dynamics model. "
                        "Default: holonomic.")
    parser.add_argument("--safety", default=None, choices=list(SAFETY_MODES), help="World safety mode instead of "
                        "the method's own. Default: the method's own.")
    parser.add_argument("--episodes", type=int, default=3, help="Episodes to draw. Default: 3.")
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=f"Evaluation seed, as in evaluate.compare. "
                        f"Default: {EVAL_SEED}.")
    parser.add_argument("--size", type=int, default=512, help="Panel size in pixels (at 150 dpi). Default: 512.")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help="Output folder. Default: docs/figures.")
    parser.add_argument("--no-progress", action="store_true", help="Hide the progress bar. Default: shown.")
    return parser


def main(argv: Sequence[str] | None = None) -> list[Path]:
    parser = build_parser()
    args = parser.parse_args(argv)
    for name in ("robots", "episodes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    if args.obstacles < 0:
        parser.error("--obstacles must be >= 0")
    if args.size < 32:
        parser.error("--size must be >= 32 pixels")
    try:
        method = resolve_method(args.method)
        config = WorldConfig(robots=args.robots, obstacles=args.obstacles, dynamics=args.dynamics)
    except (MethodError, ValueError) as error:
        parser.error(str(error))
    reason = method.not_applicable(config)
    if reason is not None:
        parser.error(f"{args.method} does not apply: {reason}")
    if args.checkpoint is not None and not accepts_checkpoint(method):
        parser.error(f"--checkpoint: {args.method} is not a learned method")
    try:
        result, episodes = record_episodes(args.method, config, args.episodes, args.seed, args.checkpoint,
                                           progress=not args.no_progress, safety=args.safety)
    except (FileNotFoundError, CheckpointError) as missing:  # the message names the training command
        parser.error(str(missing))
    args.out.mkdir(parents=True, exist_ok=True)
    inches = args.size / 150
    name = _file_name(args.method)
    paths = [save_episodes(args.out / f"trajectory_{name}_ep{e.index}.png", [e], config, args.method, inches)
             for e in episodes]
    paths.append(save_episodes(args.out / f"trajectories_{name}.png", episodes, config, args.method, inches))
    for path, caption in zip(paths, [*(e.outcome for e in episodes), "montage"]):
        print(f"{path}: {caption}")
    return paths


if __name__ == "__main__":
    main()
