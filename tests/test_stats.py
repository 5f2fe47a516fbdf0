"""evaluate.stats: Wilson intervals and the seeded bootstrap interval of a mean."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.stats import bootstrap_mean_interval, wilson_interval


def test_wilson_matches_published_values() -> None:
    # Wilson (1927) / Newcombe (1998) 95 % intervals.
    half = wilson_interval(5, 10)
    assert (half.low, half.high) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    none = wilson_interval(0, 10)
    assert none.low == 0.0 and none.high == pytest.approx(0.2775, abs=1e-4)
    every = wilson_interval(10, 10)
    assert every.low == pytest.approx(0.7225, abs=1e-4) and every.high == 1.0
    assert wilson_interval(0, 500).high == pytest.approx(0.00762, abs=1e-5)
    assert wilson_interval(450, 500).estimate == 0.9


def test_wilson_covers_the_true_rate_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(3)
    for rate in (0.02, 0.5, 0.9):
        draws = rng.binomial(200, rate, 4000)
        covered = np.mean([wilson_interval(int(k), 200).low <= rate <= wilson_interval(int(k), 200).high
                           for k in draws])
        assert 0.93 <= covered <= 0.975, (rate, covered)


def test_wilson_rejects_bad_counts() -> None:
    with pytest.raises(ValueError, match="trials"):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(11, 10)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 10, confidence=1.5)


def test_bootstrap_is_seeded_and_agrees_with_the_normal_interval() -> None:
    values = np.random.default_rng(0).normal(3.0, 0.5, 400)
    first, second = bootstrap_mean_interval(values), bootstrap_mean_interval(values)
    assert first == second and first.count == 400
    assert first.low < values.mean() < first.high
    half = 1.96 * values.std(ddof=1) / np.sqrt(values.size)
    assert first.low == pytest.approx(values.mean() - half, abs=0.01)
    assert first.high == pytest.approx(values.mean() + half, abs=0.01)
    assert bootstrap_mean_interval(values, seed=1) != first  # another seed, another (close) interval


def test_bootstrap_edge_cases() -> None:
    assert bootstrap_mean_interval([]) is None
    single = bootstrap_mean_interval([2.5])
    assert (single.low, single.estimate, single.high, single.count) == (2.5, 2.5, 2.5, 1)
    constant = bootstrap_mean_interval([1.0] * 20)
    assert constant.low == constant.high == 1.0
    with pytest.raises(ValueError, match="NaN"):
        bootstrap_mean_interval([1.0, float("nan")])
