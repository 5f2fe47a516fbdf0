"""``python -m evaluate.figures.velocity_obstacle --out DIR``: the velocity-obstacle figures, drawn from
the real geometry code (``envs/velocity_obstacle/``), not from a re-derivation.

- ``velocity_obstacle.png``: a robot with a moving neighbour and a static obstacle; the unsafe set in
  velocity space (every grid velocity classified by ``inside``), a commanded velocity and its min and
  sigmoid projections (the paper's Fig. 2).
- ``projection_min_vs_sigmoid.png``: a commanded velocity swept across one cone; the lateral component
  after the min projection (discontinuous at the axis) and after the sigmoid projection for several
  sharpness values c (smooth), as in the paper's Fig. 3.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from envs.config import WorldConfig  # noqa: E402
from envs.velocity_obstacle import (VelocityObstacles, inside, min_projection,  # noqa: E402
                                        sigmoid_projection)


def example_obstacles(rows: int, config: WorldConfig) -> VelocityObstacles:
    """``rows`` copies of one scene: a neighbour robot ahead-right moving left, a static obstacle below."""
    neighbour_radius = 2 * config.robot_radius + config.collision_margin
    obstacle_radius = config.robot_radius + config.obstacle_radius + config.collision_margin
    apex = np.array([[-0.15, 0.05], [0.0, 0.0]])
    rel_pos = np.array([[0.22, 0.08], [0.05, -0.25]])
    radius = np.array([neighbour_radius, obstacle_radius])
    return VelocityObstacles(apex=np.broadcast_to(apex, (rows, 2, 2)), rel_pos=np.broadcast_to(rel_pos, (rows, 2, 2)),
                             radius=np.broadcast_to(radius, (rows, 2)), valid=np.ones((rows, 2), dtype=bool),
                             wall_normal=np.zeros((rows, 0, 2)), wall_gap=np.zeros((rows, 0)),
                             wall_valid=np.zeros((rows, 0), dtype=bool),
                             time_horizon=config.velocity_obstacle.time_horizon)


def plot_velocity_obstacle(path: Path, config: WorldConfig) -> None:
    limit = config.max_speed
    axis = np.linspace(-limit, limit, 301)
    grid = np.stack(np.meshgrid(axis, axis, indexing="xy"), axis=-1).reshape(-1, 2)
    unsafe = inside(example_obstacles(grid.shape[0], config), grid).any(axis=1).reshape(axis.size, axis.size)
    outside_disc = np.hypot(*np.meshgrid(axis, axis, indexing="xy")) > limit
    image = np.where(outside_disc, np.nan, unsafe.astype(float))
    commanded = np.array([[0.3, 0.05]])
    vo = example_obstacles(1, config)
    minimum = min_projection(vo, commanded, limit).velocity[0]
    smooth = sigmoid_projection(vo, commanded, limit, config.velocity_obstacle.sigmoid_sharpness).velocity[0]
    figure, ax = plt.subplots(figsize=(5.5, 5))
    ax.imshow(image, origin="lower", extent=(-limit, limit, -limit, limit), cmap="Reds", vmin=0, vmax=1.6, alpha=0.8)
    ax.add_patch(plt.Circle((0, 0), limit, fill=False, color="k", lw=1))
    for vector, colour, label in ((commanded[0], "k", "commanded"), (minimum, "tab:blue", "min projection"),
                                  (smooth, "tab:green", "sigmoid projection")):
        ax.annotate("", xy=vector, xytext=(0, 0), arrowprops={"arrowstyle": "->", "color": colour, "lw": 2})
        ax.plot(*vector, "o", color=colour, label=label)
    ax.set(xlabel="v_x (m/s)", ylabel="v_y (m/s)", title="Union of truncated velocity obstacles (red)")
    ax.legend(loc="lower left", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=150)
    plt.close(figure)


def plot_min_vs_sigmoid(path: Path, config: WorldConfig, sharpness: tuple[float, ...] = (2.0, 6.0, 20.0)) -> None:
    radius = 2 * config.robot_radius + config.collision_margin
    rows = 801
    lateral = np.linspace(-0.4, 0.4, rows)
    commanded = np.stack([np.full(rows, 0.3), lateral], axis=-1)  # axis along +x
    vo = VelocityObstacles(apex=np.zeros((rows, 1, 2)), rel_pos=np.tile([[0.15, 0.0]], (rows, 1, 1)),
                           radius=np.full((rows, 1), radius), valid=np.ones((rows, 1), dtype=bool),
                           wall_normal=np.zeros((rows, 0, 2)), wall_gap=np.zeros((rows, 0)),
                           wall_valid=np.zeros((rows, 0), dtype=bool), time_horizon=config.velocity_obstacle.time_horizon)
    figure, ax = plt.subplots(figsize=(6, 4))
    ax.plot(lateral, lateral, ":", color="grey", label="no projection")
    ax.plot(lateral, min_projection(vo, commanded, 1.0).velocity[:, 1], color="k", lw=2, label="min projection")
    for c in sharpness:
        ax.plot(lateral, sigmoid_projection(vo, commanded, 1.0, c).velocity[:, 1], label=f"sigmoid, c = {c:g}")
    ax.set(xlabel="commanded lateral velocity (m/s)", ylabel="safe lateral velocity (m/s)",
           title="Crossing one velocity obstacle at axial speed 0.3 m/s")
    ax.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=150)
    plt.close(figure)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m evaluate.figures.velocity_obstacle`` (its option's help names its default)."""
    parser = argparse.ArgumentParser(
        prog="python -m evaluate.figures.velocity_obstacle",
        description="Draw the velocity-obstacle figures (the unsafe set, and the min and sigmoid projections) from "
                    "the geometry code the world uses.")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help=(
        "Output folder of the figures. Default: docs/figures."))
    return parser


def main(argv: list[str] | None = None) -> list[Path]:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    config = WorldConfig()
    paths = [args.out / "velocity_obstacle.png", args.out / "projection_min_vs_sigmoid.png"]
    plot_velocity_obstacle(paths[0], config)
    plot_min_vs_sigmoid(paths[1], config)
    for path in paths:
        print(path)
    return paths


if __name__ == "__main__":
    main()
