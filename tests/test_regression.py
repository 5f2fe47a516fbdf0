"""Regression of the classical baselines and the shipped checkpoints on fixed evaluation episodes.

Collisions must stay 0 (the world's swept check); the pinned step totals catch any change of
behaviour (assignment, ORCA, planning, tracking, scenario sampling or noise). If a change is meant to
alter behaviour, re-pin the numbers with the command in ``results/README.md`` and say why in the commit.
The shipped learned checkpoints (``checkpoints/``) are pinned the same way on ``LEARNED_EPISODES``
episodes: collisions (MARL+RVO and C-PPO must have 0: the min projection at inference; MARL's count is
its recorded value), successes and total steps. Re-pin with ``PYTHONPATH=. python tests/test_regression.py`` after
shipping a new checkpoint, and say why in the commit.

Any x86-64 CPU: the pins must hold on CPU models other than the one that recorded them, where the
floating-point results of policy inference (and of numpy's SIMD kernels) differ in the last bits. We chose
exact collisions plus a tolerance on successes and steps, not bitwise-stable inference: float64 actors would
change every shipped result and still not be bitwise equal across CPUs (BLAS kernels sum in a different
order per instruction set). Measured spread (``/proc/cpuinfo`` Intel Xeon, 2 cores): every action perturbed by
1 or 8 float32 ulps in random directions (what another CPU's kernels do), 500 evaluation episodes each of
MARL+RVO K = 2, 3, 4, MARL K = 3 and C-PPO K = 3, two perturbation seeds each: 0 to 3 of 500 episodes change,
each by 1 to 20 steps (one of them exactly the 28.0 s vs 26.0 s of episode 398, N = 3, K = 4, seen on another
CPU model), no success or collision changed; on the 100 pinned episodes of the 15 checkpoints shipped then,
5 perturbation seeds, nothing changed. Hence: collisions exact (under the min projection the safety layer's
guarantee does not depend on the actions; MARL's collisions come from its policy, and the perturbed runs did
not move them either), successes within ``SUCCESS_TOLERANCE`` = 1 episode and total steps within
``STEPS_TOLERANCE`` = 50 steps (2.5 times the largest single-episode change measured) of the pins; a real
change of behaviour moves many episodes and far more steps. ``test_pins_hold_when_inference_differs_in_the_last_bits``
keeps this measured: one checkpoint of each learner and safety mode, 1 and 8 ulps, against the same pins.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import WorldConfig
from envs.policy import Policy
from toolkit.evaluation import evaluate
from toolkit.policy import make_policy

EPISODES = 40
SUCCESS_TOLERANCE = 1  # episodes (see the module docstring: the measured cross-CPU spread)
STEPS_TOLERANCE = 50  # environment steps summed over the episodes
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
    ("cppo", 3, 2, "holonomic"): (0, 92, 5575),
    ("cppo", 3, 3, "holonomic"): (0, 95, 4529),
    ("cppo", 3, 3, "unicycle"): (0, 0, 30000),
    ("cppo", 3, 4, "holonomic"): (0, 90, 6489),
    ("marl", 3, 3, "holonomic"): (61, 48, 3883),
    ("marl", 4, 3, "holonomic"): (124, 27, 3376),
    ("marl", 5, 3, "holonomic"): (212, 15, 3824),
    ("marl-assigned", 3, 2, "holonomic"): (178, 0, 30000),
    ("marl-assigned", 3, 3, "holonomic"): (213, 2, 28001),
    ("marl-assigned", 3, 4, "holonomic"): (256, 0, 30000),
    ("marl-assigned", 4, 3, "holonomic"): (340, 0, 30000),
    ("marl-assigned", 5, 3, "holonomic"): (449, 0, 30000),
    ("marl-rvo", 3, 2, "holonomic"): (0, 100, 3026),
    ("marl-rvo", 3, 2, "unicycle"): (0, 97, 7911),
    ("marl-rvo", 3, 3, "holonomic"): (0, 100, 2990),
    ("marl-rvo", 3, 3, "unicycle"): (0, 97, 8405),
    ("marl-rvo", 3, 4, "holonomic"): (0, 100, 3118),
    ("marl-rvo", 3, 4, "unicycle"): (0, 97, 8897),
    ("marl-rvo", 4, 3, "holonomic"): (0, 100, 3208),
    ("marl-rvo", 5, 3, "holonomic"): (0, 98, 4098),
    ("marl-rvo-assigned", 3, 2, "holonomic"): (0, 62, 13688),
    ("marl-rvo-assigned", 3, 3, "holonomic"): (0, 93, 5343),
    ("marl-rvo-assigned", 3, 3, "unicycle"): (0, 0, 30000),
    ("marl-rvo-assigned", 3, 4, "holonomic"): (0, 78, 9776),
    ("marl-rvo-assigned", 4, 3, "holonomic"): (0, 2, 29487),
    ("marl-rvo-assigned", 5, 3, "holonomic"): (0, 0, 30000),
}
SAFE_AT_INFERENCE = ("marl-rvo", "marl-rvo-assigned", "cppo")


def assert_pinned(outcome: tuple[int, int, int], pinned: tuple[int, int, int]) -> None:
    """``(collisions, successes, total steps)`` against the pin: collisions exact, the others within tolerance."""
    (collisions, successes, steps), (pinned_collisions, pinned_successes, pinned_steps) = outcome, pinned
    assert collisions == pinned_collisions, f"collisions {collisions}, pinned {pinned_collisions}"
    assert abs(successes - pinned_successes) <= SUCCESS_TOLERANCE, f"successes {successes}, pinned {pinned_successes}"
    assert abs(steps - pinned_steps) <= STEPS_TOLERANCE, f"total steps {steps}, pinned {pinned_steps}"


def learned_outcome(method: str, robots: int, obstacles: int, dynamics: str) -> tuple[int, int, int]:
    config = WorldConfig(robots=robots, obstacles=obstacles, dynamics=dynamics)
    result = evaluate(make_policy(method), config, episodes=LEARNED_EPISODES)
    return int(result.collisions.sum()), int(result.success.sum()), int(result.steps.sum())


@pytest.mark.parametrize("method,robots,obstacles,dynamics", sorted(LEARNED_PINNED))
@pytest.mark.slow
def test_shipped_checkpoint_collisions_and_outcomes_are_pinned(method: str, robots: int, obstacles: int,
                                                               dynamics: str) -> None:
    outcome = learned_outcome(method, robots, obstacles, dynamics)
    if method in SAFE_AT_INFERENCE:
        assert outcome[0] == 0, f"{method} collided: the safety layer failed"
    assert_pinned(outcome, LEARNED_PINNED[(method, robots, obstacles, dynamics)])


class PerturbedPolicy(Policy):
    """A shipped policy whose actions are moved by ``ulps`` float32 ulps in random directions: what another
    CPU model's kernels do to policy inference (the cross-CPU spread the tolerances are sized to)."""

    def __init__(self, inner: Policy, ulps: int, seed: int) -> None:
        super().__init__()
        self.inner, self.ulps, self.rng = inner, ulps, np.random.default_rng(seed)
        self.safety = inner.safety  # type: ignore[misc]

    def reset(self, world, seeds: np.ndarray) -> None:
        self.inner.reset(world, seeds)
        self.planning_time_s = self.inner.planning_time_s

    def act(self, world) -> np.ndarray:
        actions = np.asarray(self.inner.act(world), dtype=np.float32)
        direction = np.where(self.rng.random(actions.shape) < 0.5, -np.inf, np.inf).astype(np.float32)
        for _ in range(self.ulps):
            actions = np.nextafter(actions, direction)
        return np.clip(actions, -1.0, 1.0).astype(np.float64)


# one checkpoint of each learner and safety mode: MARL+RVO and C-PPO (min projection), MARL (no safety layer)
PERTURBED = [("marl-rvo", 3, 3, "holonomic"), ("cppo", 3, 3, "holonomic"), ("marl", 3, 3, "holonomic")]


@pytest.mark.slow
@pytest.mark.parametrize("ulps", [1, 8])
@pytest.mark.parametrize("method,robots,obstacles,dynamics", PERTURBED)
def test_pins_hold_when_inference_differs_in_the_last_bits(method: str, robots: int, obstacles: int,
                                                          dynamics: str, ulps: int) -> None:
    """The tolerances cover another CPU's float rounding: perturbed actions keep every pin, collisions exact
    (MARL's too: its collisions come from its policy, not from rounding)."""
    config = WorldConfig(robots=robots, obstacles=obstacles, dynamics=dynamics)
    result = evaluate(PerturbedPolicy(make_policy(method), ulps, seed=ulps), config, episodes=LEARNED_EPISODES)
    outcome = int(result.collisions.sum()), int(result.success.sum()), int(result.steps.sum())
    assert_pinned(outcome, LEARNED_PINNED[(method, robots, obstacles, dynamics)])


@pytest.mark.parametrize("method,robots,obstacles", sorted(PINNED))
def test_baseline_is_collision_free_and_unchanged(method: str, robots: int, obstacles: int) -> None:
    result = evaluate(make_policy(method), WorldConfig(robots=robots, obstacles=obstacles), episodes=EPISODES)
    assert int(result.collisions.sum()) == 0
    assert_pinned((0, int(result.success.sum()), int(result.steps.sum())), (0, *PINNED[(method, robots, obstacles)]))


if __name__ == "__main__":  # print the learned pins for the checkpoints shipped now
    from pathlib import Path

    from toolkit.methods import ConfigKey

    for folder in sorted(Path(__file__).resolve().parents[1].glob("checkpoints/*/N*_K*_*")):
        config = ConfigKey.parse(folder.name)
        key = (folder.parent.name, config.robots, config.obstacles, config.dynamics)
        print(f"    {key!r}: {learned_outcome(*key)!r},")
