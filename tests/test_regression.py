"""Regression of the classical baselines on fixed evaluation episodes.

Collisions must stay 0 (the world's swept check); the pinned step totals catch any change of
behaviour (assignment, ORCA, planning, tracking, scenario sampling or noise). If a change is meant to
alter behaviour, re-pin the numbers with the command in ``results/README.md`` and say why in the commit.
Learned checkpoints join this file when they are shipped (``checkpoints/``).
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


@pytest.mark.parametrize("method,robots,obstacles", sorted(PINNED))
def test_baseline_is_collision_free_and_unchanged(method: str, robots: int, obstacles: int) -> None:
    result = evaluate(make_policy(method), WorldConfig(robots=robots, obstacles=obstacles), episodes=EPISODES)
    assert int(result.collisions.sum()) == 0
    assert (int(result.success.sum()), int(result.steps.sum())) == PINNED[(method, robots, obstacles)]
