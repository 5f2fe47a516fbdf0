"""``python -m evaluate.watch --method marl-rvo --episode 3 --mp4 out.mp4``: render one evaluation episode offscreen.

Episode ``i`` is episode ``i`` of ``python -m evaluate.compare`` with the same options (scenario seed
``seed + i`` and the same actuator noise, or the ``i``-th scenario of ``--scenario FILE``), run by the same
evaluation loop, so it has the same outcome. Any method ``evaluate.compare`` accepts can be watched: registered
names, entry-point names and ``module:Class`` user classes; ``--checkpoint`` / ``--run`` give a learned method
your own checkpoint, ``--safety`` overrides the world safety mode.

Frames are drawn with OpenCV (``envs/render.py``; no display needed): robots with their trails, a hollow ring
at each start, goals drawn again on top of the robots, a black square around a robot the braking fallback
stopped in the step just taken and a red ring around a robot in contact, the time in seconds, and a 0.5 m
scale bar. ``--mp4 FILE`` writes a video (``--fps``, default the real time, 1 / dt), ``--png DIR`` one PNG
per step (``frame_0000.png`` is the start state).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import cv2
import numpy as np

from envs.config import SAFETY_MODES, WorldConfig
from envs.dynamics import DYNAMICS
from envs.render import PixelMap, render_frame, robot_color, write_episode_mp4
from evaluate.compare import read_scenarios
from evaluate.figures.trajectories import Episode, record_episodes
from toolkit.checkpoint import CheckpointError, read_meta, resolve_checkpoint
from toolkit.evaluation import EVAL_SEED
from toolkit.user_methods import MethodError, accepts_checkpoint, resolve_method

_SHIFT = 4
_BRAKED = (0, 0, 0)
_CONTACT = (220, 20, 20)
_TEXT = (30, 30, 30)


def frame(episode: Episode, step: int, config: WorldConfig, size: int = 512, label: str = "") -> np.ndarray:
    """RGB frame ``(size, size, 3)`` uint8 of ``episode`` after ``step`` steps (module docstring: what is drawn)."""
    snapshot = {k: v for k, v in episode.snapshots[step].items() if k != "steps"}
    positions = episode.positions()
    image = render_frame(snapshot, size=size, trails=positions[:step + 1], goal_radius=config.goal_radius)
    pixels = PixelMap(config.bound, size)
    thin = max(1, size // 400)
    for robot, start in enumerate(positions[0]):
        cv2.circle(image, tuple(pixels.fixed(start)), pixels.radius(config.robot_radius), robot_color(robot), thin,
                   cv2.LINE_AA, _SHIFT)
    for goal in np.asarray(snapshot["goals"], dtype=float):  # on top: a parked robot does not hide its goal
        centre = tuple(pixels.fixed(goal[:2]))
        cv2.circle(image, centre, pixels.radius(1.6 * config.goal_radius), (255, 255, 255), -1, cv2.LINE_AA, _SHIFT)
        cv2.circle(image, centre, pixels.radius(1.6 * config.goal_radius), _TEXT, thin, cv2.LINE_AA, _SHIFT)
        cv2.circle(image, centre, pixels.radius(0.5 * config.goal_radius), _TEXT, -1, cv2.LINE_AA, _SHIFT)
    if step > 0:
        halo = config.robot_radius * 1.35
        for robot in np.flatnonzero(episode.braked[step - 1]):
            corner = np.array([halo, halo])
            top_left = tuple(pixels.fixed(positions[step, robot] + corner * [-1, 1]))
            bottom_right = tuple(pixels.fixed(positions[step, robot] + corner * [1, -1]))
            cv2.rectangle(image, top_left, bottom_right, _BRAKED, 2 * thin, cv2.LINE_AA, _SHIFT)
        for robot in np.flatnonzero(episode.contact[step - 1]):
            cv2.circle(image, tuple(pixels.fixed(positions[step, robot])), pixels.radius(halo), _CONTACT, 2 * thin,
                       cv2.LINE_AA, _SHIFT)
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, max(0.3, size / 1300)
    text_y = max(10, pixels.padding - 4)
    cv2.putText(image, f"t = {step * episode.dt:.1f} s  {label}".rstrip(), (pixels.padding, text_y), font, scale,
                _TEXT, 1, cv2.LINE_AA)
    bar = pixels.pixels(np.array([[config.bound - 0.55, -config.bound + 0.05], [config.bound - 0.05,
                                                                                  -config.bound + 0.05]]))
    (x0, y0), (x1, _) = (tuple(int(round(v)) for v in p) for p in bar)
    cv2.line(image, (x0, y0), (x1, y0), _TEXT, 2 * thin)
    for x in (x0, x1):
        cv2.line(image, (x, y0 - 3 * thin), (x, y0 + 3 * thin), _TEXT, thin)
    cv2.putText(image, "0.5 m", (x0, y0 - 5 * thin), font, scale, _TEXT, 1, cv2.LINE_AA)
    return image


def frames(episode: Episode, config: WorldConfig, size: int = 512, label: str = "") -> list[np.ndarray]:
    """Every frame of ``episode``: the start state, then the state after each step."""
    return [frame(episode, step, config, size, label) for step in range(len(episode.snapshots))]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m evaluate.watch",
                                     description="Render one evaluation episode of any method to a video or to "
                                                 "PNG frames, offscreen.")
    parser.add_argument("--method", required=True, help="Method to watch: a registered name, an entry-point name or "
                        "a user Policy class as module:Class. Default: none, it must be given.")
    parser.add_argument("--episode", type=int, default=0, help="Episode index, as in evaluate.compare (scenario seed "
                        "seed + episode). Default: 0.")
    output = parser.add_mutually_exclusive_group(required=True)
    output.add_argument("--mp4", type=Path, help="Write the episode as an MP4 video to this file; give "
                        "this or --png. Default: none.")
    output.add_argument("--png", type=Path, help="Write one PNG per step into this folder; give this or "
                        "--mp4. Default: none.")
    parser.add_argument("--robots", type=int, default=None, help="Robots per episode. Default: 3, or the "
                        "checkpoint's or scenario file's number.")
    parser.add_argument("--obstacles", type=int, default=None, help="Obstacles per episode. Default: 3, or the "
                        "checkpoint's or scenario file's number.")
    parser.add_argument("--dynamics", default=None, choices=sorted(DYNAMICS), help="Robot dynamics model. "
                        "Default: holonomic, or the checkpoint's.")
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=f"Evaluation seed. Default: {EVAL_SEED}.")
    parser.add_argument("--safety", default=None, choices=list(SAFETY_MODES), help="World safety mode instead of "
                        "the method's own. Default: the method's own.")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--checkpoint", type=Path, help="Checkpoint folder for a learned method. Default: the "
                        "shipped checkpoint.")
    source.add_argument("--run", type=Path, help="Training run folder whose best, else latest, checkpoint is used. "
                        "Default: the shipped checkpoint.")
    parser.add_argument("--scenario", type=Path, help="JSON or YAML file of hand-written scenarios; --episode picks "
                        "one. Default: sampled scenarios.")
    parser.add_argument("--size", type=int, default=512, help="Frame size in pixels. Default: 512.")
    parser.add_argument("--fps", type=float, default=None, help="Video frame rate. Default: real time (1 / dt).")
    parser.add_argument("--no-progress", action="store_true", help="Hide the progress bar. Default: shown.")
    return parser


def main(argv: Sequence[str] | None = None) -> list[Path]:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.episode < 0:
        parser.error("--episode must be >= 0")
    if args.size < 32:
        parser.error("--size must be >= 32 pixels")
    if args.fps is not None and not args.fps > 0:
        parser.error("--fps must be > 0")
    target = args.mp4 if args.mp4 is not None else args.png
    if args.mp4 is not None and not (args.mp4.parent if str(args.mp4.parent) else Path(".")).is_dir():
        parser.error(f"--mp4 {args.mp4}: the folder {args.mp4.parent} does not exist")
    try:
        method = resolve_method(args.method)
    except MethodError as error:
        parser.error(str(error))
    world: dict[str, Any] = {}
    checkpoint = args.checkpoint if args.checkpoint is not None else args.run
    if checkpoint is not None:
        if not accepts_checkpoint(method):
            parser.error(f"--checkpoint/--run: {args.method} is not a learned method")
        try:
            checkpoint = resolve_checkpoint(checkpoint)
            world = {k: v for k, v in (read_meta(checkpoint).get("world") or {}).items()
                     if k in ("robots", "obstacles", "dynamics")}
        except (FileNotFoundError, CheckpointError) as error:
            parser.error(f"--checkpoint/--run: {error}")
    scenarios = None
    if args.scenario is not None:
        try:
            every = read_scenarios(args.scenario, WorldConfig().obstacle_radius)
        except ValueError as error:
            parser.error(str(error))
        if args.episode >= len(every):
            parser.error(f"--episode {args.episode}: {args.scenario} holds {len(every)} scenarios")
        scenarios = every[[args.episode]]
        world.update(robots=scenarios.starts.shape[1], obstacles=scenarios.obstacle_centres.shape[1])
    world.update({k: getattr(args, k) for k in ("robots", "obstacles", "dynamics") if getattr(args, k) is not None})
    try:
        config = WorldConfig(**world)
        if scenarios is not None:
            scenarios.validate(config)
    except ValueError as error:
        parser.error(str(error))
    reason = method.not_applicable(config)
    if reason is not None:
        parser.error(f"{args.method} does not apply: {reason}")
    try:
        _, (episode,) = record_episodes(args.method, config, 1, args.seed, checkpoint, not args.no_progress,
                                        first_episode=args.episode, safety=args.safety, scenarios=scenarios)
    except (FileNotFoundError, CheckpointError) as error:  # the message names the training command
        parser.error(str(error))
    images = frames(episode, config, args.size, label=f"{args.method}, episode {args.episode}")
    if args.mp4 is not None:
        write_episode_mp4(args.mp4, images, fps=args.fps or 1.0 / config.dt)
        paths = [args.mp4]
    else:
        args.png.mkdir(parents=True, exist_ok=True)
        paths = []
        for index, image in enumerate(images):
            path = args.png / f"frame_{index:04d}.png"
            if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
                raise OSError(f"could not write {path}")
            paths.append(path)
    print(f"{target}: episode {args.episode} (seed {episode.seed}) of {args.method}: {episode.outcome}, "
          f"{len(images)} frames")
    return paths


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
