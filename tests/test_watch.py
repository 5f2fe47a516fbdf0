"""evaluate.watch (one episode to MP4 or PNG frames) and the recorded brakes and contacts it draws."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from envs.config import WorldConfig
from envs.render import PixelMap
from evaluate import watch
from evaluate.compare import main as compare_main
from evaluate.compare import read_scenarios
from evaluate.figures.trajectories import record_episodes
from tests.test_compare import install_head_on

HEAD_ON = {"starts": [[-0.5, 0.0], [0.5, 0.0]], "goals": [[0.5, 0.0, 0.0], [-0.5, 0.0, 3.14159]]}
CONFIG = WorldConfig(robots=2, obstacles=0)


@pytest.fixture
def head_on(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The compare tests' head-on planner and one head-on scenario."""
    return install_head_on(tmp_path, monkeypatch, HEAD_ON)


def _episode(path: Path, safety: str):
    scenarios = read_scenarios(path, CONFIG.obstacle_radius)
    _, (episode,) = record_episodes("goalindex:GoalIndex", CONFIG, 1, 10_000, progress=False, safety=safety,
                                    scenarios=scenarios)
    return episode


def test_brakes_and_contacts_are_recorded_and_drawn(head_on: Path) -> None:
    safe, unsafe = _episode(head_on, "min"), _episode(head_on, "none")
    assert safe.braked.any() and not safe.contact.any()  # the fallback stopped them; they never touched
    assert unsafe.contact.any() and not unsafe.braked.any()  # no safety layer: they ran into each other
    assert len(safe.brake_points()) == safe.braked.sum() and len(unsafe.contact_points()) == unsafe.contact.sum()
    size, pixels = 256, PixelMap(CONFIG.bound, 256)
    step, robot = (int(i) for i in np.argwhere(safe.braked)[0])
    image = watch.frame(safe, step + 1, CONFIG, size)
    corner = pixels.pixels(safe.positions()[step + 1, robot] + 1.35 * CONFIG.robot_radius * np.array([1.0, 0.0]))
    x, y = (int(round(v)) for v in corner)  # the right edge of the square around the braked robot
    assert (image[y - 1:y + 2, x - 1:x + 2] < 60).all(axis=-1).any()
    step, robot = (int(i) for i in np.argwhere(unsafe.contact)[0])
    image = watch.frame(unsafe, step + 1, CONFIG, size)
    red = (image[..., 0] > 180) & (image[..., 1] < 80) & (image[..., 2] < 80)
    assert red.sum() > 20  # the red contact ring
    assert not ((lambda f: (f[..., 0] > 180) & (f[..., 1] < 80) & (f[..., 2] < 80))(watch.frame(safe, 1, CONFIG, size))).any()


def test_goals_stay_visible_under_a_parked_robot(head_on: Path) -> None:
    episode = _episode(head_on, "min")
    image = watch.frame(episode, len(episode.snapshots) - 1, CONFIG, 256)
    pixels = PixelMap(CONFIG.bound, 256)
    for goal in HEAD_ON["goals"]:
        x, y = (int(round(v)) for v in pixels.pixels(np.array(goal[:2])))
        ring = image[y - 4:y + 5, x - 4:x + 5]
        assert (ring > 240).all(axis=-1).any() and (ring < 60).all(axis=-1).any()  # white ring, dark centre


def test_watch_writes_the_compare_episode(tmp_path: Path) -> None:
    report = tmp_path / "r.json"
    compare_main(["--methods", "rvo", "--episodes", "4", "--workers", "1", "--json", str(report), "--no-progress"])
    expected = json.loads(report.read_text())["methods"]["rvo"]["per_episode"]
    paths = watch.main(["--method", "rvo", "--episode", "3", "--png", str(tmp_path / "frames"), "--size", "128",
                        "--no-progress"])
    steps = round(expected["time_to_goal_s"][3] / 0.1)  # rvo succeeds: the episode ends when the goals are covered
    assert expected["success"][3] and len(paths) == steps + 1
    assert cv2.imread(str(paths[0])).shape == (128, 128, 3)
    video = tmp_path / "e3.mp4"
    watch.main(["--method", "rvo", "--episode", "3", "--mp4", str(video), "--size", "128", "--no-progress"])
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == steps + 1
    capture.release()


def test_watch_errors(head_on: Path, capsys: pytest.CaptureFixture) -> None:
    for argv, message in ((["--method", "teleport", "--png", "f"], "unknown method"),
                          (["--method", "rvo"], "one of the arguments --mp4 --png is required"),
                          (["--method", "rvo", "--mp4", "missing/out.mp4"], "does not exist"),
                          (["--method", "rvo", "--scenario", str(head_on), "--episode", "1", "--png", "f"],
                           "holds 1 scenarios"),
                          (["--method", "rvo", "--checkpoint", "nowhere", "--png", "f"], "not a learned method")):
        with pytest.raises(SystemExit):
            watch.main(argv)
        assert message in capsys.readouterr().err
