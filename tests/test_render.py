"""Offscreen rendering: frames, trajectory PNGs, MP4s and the facades' render()."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from envs import BatchedVecEnv, CentralizedNavEnv, World, WorldConfig, parallel_env
from envs.render import PixelMap, render_frame, robot_color, save_trajectory_png, write_episode_mp4


def episode_snapshots(steps: int = 12, seed: int = 0) -> list[dict]:
    world = World(WorldConfig(robots=4, obstacles=3), num_envs=1)
    world.reset(seed=seed)
    rng = np.random.default_rng(seed)
    snapshots = [world.snapshot(0)]
    for _ in range(steps):
        world.step(rng.uniform(-1.0, 1.0, (1, 4, world.action_dim)))
        snapshots.append(world.snapshot(0))
    return snapshots


def test_frame_shows_every_robot_in_its_colour() -> None:
    snapshot = episode_snapshots(steps=3)[-1]
    frame = render_frame(snapshot, size=400, show_sensing=True)
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # not blank
    pixel_map = PixelMap(snapshot["bound"], 400)
    for robot, (position, heading) in enumerate(zip(snapshot["positions"], snapshot["headings"])):
        # half a radius behind the centre: inside the disk, away from the heading line
        behind = position - 0.5 * snapshot["robot_radius"] * np.array([np.cos(heading), np.sin(heading)])
        x, y = np.round(pixel_map.pixels(behind)).astype(int)
        assert tuple(frame[y, x]) == robot_color(robot)
    assert len({robot_color(i) for i in range(25)}) == 25


def test_frame_rejects_bad_inputs() -> None:
    world = World(WorldConfig(), num_envs=2)
    world.reset(seed=0)
    with pytest.raises(ValueError, match="env index"):
        render_frame(world.snapshot())
    with pytest.raises(ValueError, match=r"trails: expected shape \(T, 3, 2\)"):
        render_frame(world.snapshot(0), trails=np.zeros((5, 2, 2)))
    with pytest.raises(ValueError, match="size"):
        render_frame(world.snapshot(0), size=8)


def test_trajectory_png_and_episode_mp4_are_written(tmp_path: Path) -> None:
    snapshots = episode_snapshots()
    png = tmp_path / "trajectory.png"
    frame = save_trajectory_png(png, snapshots, size=256)
    image = cv2.imread(str(png))
    assert image is not None and image.shape == (256, 256, 3)
    np.testing.assert_array_equal(image[..., ::-1], frame)  # PNG is lossless, stored BGR
    frames = [render_frame(s, size=256) for s in snapshots]
    mp4 = tmp_path / "episode.mp4"
    write_episode_mp4(mp4, frames, fps=10)
    assert mp4.stat().st_size > 0
    capture = cv2.VideoCapture(str(mp4))
    ok, first = capture.read()
    capture.release()
    assert ok and first.shape == (256, 256, 3)


def test_writers_fail_clearly(tmp_path: Path) -> None:
    frame = render_frame(episode_snapshots(steps=0)[0], size=64)
    with pytest.raises(OSError, match="video writer"):
        write_episode_mp4(tmp_path / "missing" / "episode.mp4", [frame])
    with pytest.raises(ValueError, match="at least one"):
        write_episode_mp4(tmp_path / "episode.mp4", [])
    with pytest.raises(ValueError, match=r"frames\[1\]"):
        write_episode_mp4(tmp_path / "episode.mp4", [frame, frame[:32]])
    with pytest.raises(OSError, match="PNG"):
        save_trajectory_png(tmp_path / "missing" / "trajectory.png", episode_snapshots(steps=0))


def test_facades_render_rgb_arrays() -> None:
    centralized = CentralizedNavEnv(render_mode="rgb_array")
    centralized.reset(seed=0)
    parallel = parallel_env(render_mode="rgb_array")
    parallel.reset(seed=0)
    np.testing.assert_array_equal(centralized.render(), parallel.render())
    assert centralized.render().shape == (512, 512, 3)
    vec_env = BatchedVecEnv(num_envs=2, render_mode="rgb_array")
    vec_env.reset()
    assert vec_env.render().shape == (1024, 512, 3)  # SB3 tiles one frame per environment


def test_render_mode_is_checked() -> None:
    for factory in (CentralizedNavEnv, parallel_env, BatchedVecEnv):
        with pytest.raises(ValueError, match="render_mode.*rgb_array"):
            factory(render_mode="human")
    env = CentralizedNavEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
