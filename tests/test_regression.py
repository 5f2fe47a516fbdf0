"""Regression of the classical baselines on fixed evaluation episodes.

Collisions must stay 0 (the world's swept check); the pinned step totals catch any change of
behaviour (assignment, ORCA, planning, tracking, scenario sampling or noise). If a change is meant to
alter behaviour, re-pin the numbers with the command in ``results/README.md`` and say why in the commit.
The shipped learned checkpoints (``checkpoints/``) are pinned the same way on ``LEARNED_EPISODES``
episodes: collisions (MARL+RVO and C-PPO must have 0: the min projection at inference; MARL's count is
its recorded value), successes and total steps. Re-pin with ``PYTHONPATH=. python tests/test_regression.py`` after
shipping a new checkpoint, and say why in the commit.
"""

from __future__ import annotations

import pytest

from envs.config import WorldConfig
from toolkit.evaluation import evaluate
from toolkit.policy import make_policy

EPISODES = 40
# (method, robots, obstacles) -> (successes, total steps until each episode ended), evaluation seed 10000
PINNED = {
    ("rvo", 3, 3): (40, 1036),
    ("rvo", 5, 4): (40, 1184),
    ("gap", 3, 3): (40, 1180),
    ("gap", 5, 4): (40, 1245),
}


LEARNED_EPISODES = 100
# (method, robots, obstacles, dynamics) -> (collisions, successes, total steps), evaluation seed 10000
LEARNED_PINNED = {
    ("cppo", 3, 2, "holonomic"): (0, 0, 30000),
    ("cppo", 3, 3, "holonomic"): (0, 3, 29408),
    ("cppo", 3, 3, "unicycle"): (0, 0, 30000),
    ("cppo", 3, 4, "holonomic"): (0, 0, 30000),
    ("marl-assigned", 3, 2, "holonomic"): (178, 0, 30000),
    ("marl-assigned", 3, 3, "holonomic"): (213, 2, 28001),
    ("marl-assigned", 3, 4, "holonomic"): (256, 0, 30000),
    ("marl-assigned", 4, 3, "holonomic"): (340, 0, 30000),
    ("marl-assigned", 5, 3, "holonomic"): (449, 0, 30000),
    ("marl-rvo-assigned", 3, 2, "holonomic"): (0, 62, 13688),
    ("marl-rvo-assigned", 3, 3, "holonomic"): (0, 93, 5343),
    ("marl-rvo-assigned", 3, 3, "unicycle"): (0, 0, 30000),
    ("marl-rvo-assigned", 3, 4, "holonomic"): (0, 78, 9776),
    ("marl-rvo-assigned", 4, 3, "holonomic"): (0, 2, 29487),
    ("marl-rvo-assigned", 5, 3, "holonomic"): (0, 0, 30000),
}
SAFE_AT_INFERENCE = ("marl-rvo", "marl-rvo-assigned", "cppo")


def learned_outcome(method: str, robots: int, obstacles: int, dynamics: str) -> tuple[int, int, int]:
    config = WorldConfig(robots=robots, obstacles=obstacles, dynamics=dynamics)
    result = evaluate(make_policy(method), config, episodes=LEARNED_EPISODES)
    return int(result.collisions.sum()), int(result.success.sum()), int(result.steps.sum())


@pytest.mark.parametrize("method,robots,obstacles,dynamics", sorted(LEARNED_PINNED))
def test_shipped_checkpoint_collisions_and_outcomes_are_pinned(method: str, robots: int, obstacles: int,
                                                               dynamics: str) -> None:
    outcome = learned_outcome(method, robots, obstacles, dynamics)
    if method in SAFE_AT_INFERENCE:
        assert outcome[0] == 0, f"{method} collided: the safety layer failed"
    assert outcome == LEARNED_PINNED[(method, robots, obstacles, dynamics)]


@pytest.mark.parametrize("method,robots,obstacles", sorted(PINNED))
def test_baseline_is_collision_free_and_unchanged(method: str, robots: int, obstacles: int) -> None:
    result = evaluate(make_policy(method), WorldConfig(robots=robots, obstacles=obstacles), episodes=EPISODES)
    assert int(result.collisions.sum()) == 0
    assert (int(result.success.sum()), int(result.steps.sum())) == PINNED[(method, robots, obstacles)]


if __name__ == "__main__":  # print the learned pins for the checkpoints shipped now
    from pathlib import Path

    from toolkit.methods import ConfigKey

    for folder in sorted(Path(__file__).resolve().parents[1].glob("checkpoints/*/N*_K*_*")):
        config = ConfigKey.parse(folder.name)
        key = (folder.parent.name, config.robots, config.obstacles, config.dynamics)
        print(f"    {key!r}: {learned_outcome(*key)!r},")
