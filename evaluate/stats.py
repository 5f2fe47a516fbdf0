"""Uncertainty of the evaluation numbers: Wilson intervals for rates, seeded bootstrap intervals for means.

Both are two-sided intervals at ``confidence`` (default 0.95). The bootstrap is seeded (``seed``, default
``BOOTSTRAP_SEED``), so the same per-episode values always give the same interval, whatever else ran before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Sequence

import numpy as np

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class Interval:
    """A two-sided confidence interval ``[low, high]`` around ``estimate`` from ``count`` observations."""

    estimate: float
    low: float
    high: float
    count: int
    confidence: float = CONFIDENCE

    def to_dict(self) -> dict[str, float | int]:
        return {"estimate": self.estimate, "low": self.low, "high": self.high, "count": self.count,
                "confidence": self.confidence}


def _check_confidence(confidence: float) -> float:
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence: must lie in (0, 1), got {confidence!r}")
    return float(confidence)


def wilson_interval(successes: int, trials: int, confidence: float = CONFIDENCE) -> Interval:
    """Wilson score interval of a success rate ``successes / trials`` (``trials >= 1``).

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or ``trials`` successes
    (0 of 500 gives [0, 0.0076] at 95 %).
    """
    if not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ValueError(f"trials: must be an int >= 1, got {trials!r}")
    if not isinstance(successes, (int, np.integer)) or not 0 <= successes <= trials:
        raise ValueError(f"successes: must be an int in [0, trials={trials}], got {successes!r}")
    z = NormalDist().inv_cdf(0.5 + _check_confidence(confidence) / 2)
    n, p = int(trials), int(successes) / int(trials)
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n))
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends (no rounding residue)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return Interval(p, low, high, n, confidence)


def bootstrap_mean_interval(values: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE,
                            resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> Interval | None:
    """Percentile bootstrap interval of the mean of ``values`` ``(n,)``; ``None`` when there are none.

    ``resamples`` resamples of size ``n`` with replacement, drawn from ``numpy.random.default_rng(seed)``.
    One value gives the degenerate interval ``[x, x]``: a single episode says nothing about the spread.
    """
    data = np.asarray(values, dtype=np.float64).reshape(-1)
    if not np.isfinite(data).all():
        raise ValueError("values: contain NaN or inf (pass the finite values the mean is taken over)")
    if not isinstance(resamples, (int, np.integer)) or resamples < 1:
        raise ValueError(f"resamples: must be an int >= 1, got {resamples!r}")
    alpha = 1.0 - _check_confidence(confidence)
    if data.size == 0:
        return None
    mean = float(data.mean())
    if data.size == 1:
        return Interval(mean, mean, mean, 1, confidence)
    rng = np.random.default_rng(seed)
    means = data[rng.integers(0, data.size, (int(resamples), data.size))].mean(axis=1)
    low, high = np.quantile(means, [alpha / 2, 1.0 - alpha / 2])
    return Interval(mean, float(min(low, mean)), float(max(high, mean)), int(data.size), confidence)
