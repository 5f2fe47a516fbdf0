"""Offscreen OpenCV drawing of ``World.snapshot(env)`` dicts: frames, trajectory PNGs, episode MP4s.

Frames are RGB ``(size, size, 3)`` uint8 with the workspace ``[-bound, bound]^2`` centred, y up.
Robots are disks of ``robot_radius`` in distinct colours (``robot_color``) with a heading line; goals
are small dark disks of ``goal_radius`` with a heading tick (unlabeled: all goals look alike);
obstacles are grey disks. Nothing needs a display.
"""

from __future__ import annotations

import colorsys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import cv2
import numpy as np

if TYPE_CHECKING:
    from envs.world import World

_SHIFT = 4  # sub-pixel bits for cv2 drawing
_ONE = 1 << _SHIFT
_BACKGROUND = (255, 255, 255)
_OUTSIDE = (225, 225, 225)
_WALL = (40, 40, 40)
_OBSTACLE = (150, 150, 150)
_OBSTACLE_EDGE = (90, 90, 90)
_GOAL = (30, 30, 30)
_HEADING = (20, 20, 20)
_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (127, 127, 127))


def robot_color(index: int) -> tuple[int, int, int]:
    """RGB colour of robot ``index``: a 10-colour palette, then golden-ratio hues."""
    if index < len(_PALETTE):
        return _PALETTE[index]
    hue = (index * 0.618033988749895) % 1.0
    return tuple(int(round(255 * c)) for c in colorsys.hsv_to_rgb(hue, 0.8, 0.85))  # type: ignore[return-value]


class PixelMap:
    """Workspace metres -> pixel coordinates of a ``size`` x ``size`` frame (y axis up)."""

    def __init__(self, bound: float, size: int) -> None:
        self.bound = float(bound)
        self.padding = max(2, round(0.04 * size))
        self.scale = (size - 2 * self.padding) / (2.0 * self.bound)  # pixels per metre

    def pixels(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(..., 2)`` float of points ``(..., 2)`` in metres."""
        points = np.asarray(points, dtype=float)
        x = self.padding + (points[..., 0] + self.bound) * self.scale
        y = self.padding + (self.bound - points[..., 1]) * self.scale
        return np.stack([x, y], axis=-1)

    def fixed(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates as cv2 fixed-point ints (``shift=_SHIFT``), ``(..., 2)`` int32."""
        return np.round(self.pixels(points) * _ONE).astype(np.int32)

    def radius(self, metres: float) -> int:
        """A length in metres as a fixed-point pixel radius (at least one pixel)."""
        return max(_ONE, int(round(metres * self.scale * _ONE)))


def render_frame(snapshot: Mapping[str, Any], size: int = 512, trails: np.ndarray | None = None,
                 show_sensing: bool = False, sensing_radius: float = 0.2, goal_radius: float = 0.02) -> np.ndarray:
    """Draw one environment's snapshot (``World.snapshot(env)``) as an RGB frame ``(size, size, 3)`` uint8.

    ``trails`` ``(T, N, 2)`` m: past robot positions, drawn as polylines in the robots' colours.
    ``show_sensing`` draws each robot's sensing circle of ``sensing_radius`` (m) around its centre.
    """
    if not isinstance(size, (int, np.integer)) or size < 32:
        raise ValueError(f"size: must be an int >= 32 pixels, got {size!r}")
    positions = np.asarray(snapshot["positions"], dtype=float)
    if positions.ndim != 2:
        raise ValueError(f"snapshot positions: expected (N, 2) for one environment, got {positions.shape}; "
                         "pass World.snapshot(env) with an env index")
    headings = np.asarray(snapshot["headings"], dtype=float)
    goals = np.asarray(snapshot["goals"], dtype=float)
    robot_radius = float(snapshot["robot_radius"])
    frame_map = PixelMap(float(snapshot["bound"]), size)
    frame = np.full((size, size, 3), _OUTSIDE, dtype=np.uint8)
    corners = frame_map.pixels(np.array([[-frame_map.bound, frame_map.bound], [frame_map.bound, -frame_map.bound]]))
    top_left, bottom_right = (tuple(int(round(v)) for v in corner) for corner in corners)
    cv2.rectangle(frame, top_left, bottom_right, _BACKGROUND, thickness=-1)

    if trails is not None:
        trails = np.asarray(trails, dtype=float)
        if trails.ndim != 3 or trails.shape[1:] != positions.shape:
            raise ValueError(f"trails: expected shape (T, {positions.shape[0]}, 2), got {trails.shape}")
        for robot, path in enumerate(np.swapaxes(frame_map.fixed(trails), 0, 1)):
            cv2.polylines(frame, [np.ascontiguousarray(path)], False, robot_color(robot), 1, cv2.LINE_AA, _SHIFT)

    for centre, radius in zip(frame_map.fixed(snapshot["obstacle_centres"]), np.asarray(snapshot["obstacle_radii"])):
        cv2.circle(frame, tuple(centre), frame_map.radius(radius), _OBSTACLE, -1, cv2.LINE_AA, _SHIFT)
        cv2.circle(frame, tuple(centre), frame_map.radius(radius), _OBSTACLE_EDGE, 1, cv2.LINE_AA, _SHIFT)

    for goal in goals:
        tick = goal[:2] + 2.5 * goal_radius * np.array([np.cos(goal[2]), np.sin(goal[2])])
        cv2.line(frame, tuple(frame_map.fixed(goal[:2])), tuple(frame_map.fixed(tick)), _GOAL, 1, cv2.LINE_AA, _SHIFT)
        cv2.circle(frame, tuple(frame_map.fixed(goal[:2])), frame_map.radius(goal_radius), _GOAL, -1, cv2.LINE_AA, _SHIFT)

    if show_sensing:  # below every robot disk
        for robot, centre in enumerate(frame_map.fixed(positions)):
            cv2.circle(frame, tuple(centre), frame_map.radius(sensing_radius), robot_color(robot), 1, cv2.LINE_AA, _SHIFT)
    directions = np.stack([np.cos(headings), np.sin(headings)], axis=-1)
    for robot, (position, direction) in enumerate(zip(positions, directions)):
        centre = tuple(frame_map.fixed(position))
        cv2.circle(frame, centre, frame_map.radius(robot_radius), robot_color(robot), -1, cv2.LINE_AA, _SHIFT)
        rim = tuple(frame_map.fixed(position + robot_radius * direction))
        cv2.line(frame, centre, rim, _HEADING, max(1, size // 256), cv2.LINE_AA, _SHIFT)

    cv2.rectangle(frame, top_left, bottom_right, _WALL, thickness=max(1, size // 256))
    if "steps" in snapshot:
        cv2.putText(frame, f"t = {int(snapshot['steps'])}", (frame_map.padding, max(10, frame_map.padding - 4)),
                    cv2.FONT_HERSHEY_SIMPLEX, max(0.3, size / 1400), _WALL, 1, cv2.LINE_AA)
    return frame


def render_world(world: "World", env: int = 0, size: int = 512) -> np.ndarray:
    """Frame of environment ``env`` of ``world`` with the config's goal and sensing radii (what ``render()`` shows)."""
    c = world.config
    return render_frame(world.snapshot(env), size=size, sensing_radius=c.sensing_radius, goal_radius=c.goal_radius)


def save_trajectory_png(path: str | Path, snapshots: Sequence[Mapping[str, Any]], size: int = 512,
                        show_sensing: bool = False, sensing_radius: float = 0.2,
                        goal_radius: float = 0.02) -> np.ndarray:
    """Write the final state of an episode with every robot's trail to ``path`` (PNG); returns the RGB frame.

    ``snapshots``: one ``World.snapshot(env)`` per step of the episode, in order.
    """
    if not snapshots:
        raise ValueError("snapshots: need at least one snapshot")
    trails = np.stack([np.asarray(s["positions"], dtype=float) for s in snapshots])
    frame = render_frame(snapshots[-1], size=size, trails=trails, show_sensing=show_sensing,
                         sensing_radius=sensing_radius, goal_radius=goal_radius)
    if not cv2.imwrite(str(path), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write PNG {path} (does the directory exist? is the suffix .png?)")
    return frame


def write_episode_mp4(path: str | Path, frames: Sequence[np.ndarray], fps: float = 10) -> None:
    """Write RGB frames ``(H, W, 3)`` uint8, all the same shape, to an MP4 file (codec ``mp4v``)."""
    if not frames:
        raise ValueError("frames: need at least one frame")
    shape = np.shape(frames[0])
    if len(shape) != 3 or shape[2] != 3:
        raise ValueError(f"frames: expected (H, W, 3) RGB images, got shape {shape}")
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (shape[1], shape[0]))
    if not writer.isOpened():
        raise OSError(f"cannot open a video writer for {path} with codec mp4v (does the directory exist? "
                      "does this OpenCV build have an MP4 backend?)")
    try:
        for index, frame in enumerate(frames):
            frame = np.asarray(frame)
            if frame.shape != shape or frame.dtype != np.uint8:
                raise ValueError(f"frames[{index}]: expected {shape} uint8 like frames[0], got {frame.shape} {frame.dtype}")
            writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
