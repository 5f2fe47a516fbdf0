"""Figure commands write real images."""

from __future__ import annotations

import cv2

from evaluate.figures import velocity_obstacle


def test_velocity_obstacle_figures(tmp_path) -> None:
    for path in velocity_obstacle.main(["--out", str(tmp_path)]):
        image = cv2.imread(str(path))
        assert image is not None and image.shape[0] > 300 and image.std() > 10
