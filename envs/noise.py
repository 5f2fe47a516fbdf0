"""Counter-based Gaussian noise: the draw for (environment key, step, index) is a pure function.

Each environment carries a 64-bit key fixed at its reset. Its actuator noise at step ``t`` depends on
that key and ``t`` only, never on which other environments share the batch, so an episode replays
bit for bit whether it runs alone, in a batch of 4,096 or in another worker process.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """The SplitMix64 finaliser on a uint64 array (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        z = x + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _MIX1
        z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def derive_keys(seed: int, count: int, stream: int = 0) -> np.ndarray:
    """``count`` independent uint64 keys from an integer seed and a stream number, ``(count,)``."""
    base = splitmix64(np.array([seed & 0xFFFFFFFFFFFFFFFF], dtype=np.uint64) ^ splitmix64(np.array([stream], dtype=np.uint64)))
    return splitmix64(base + np.arange(count, dtype=np.uint64))


def standard_normal(keys: np.ndarray, step: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Standard-normal draws ``(B, *shape)`` for environments ``keys`` ``(B,)`` at steps ``step`` ``(B,)``.

    One 64-bit hash per draw, mapped to a uniform in (0, 1) and through the normal quantile function.
    """
    size = int(np.prod(shape))
    counters = step.astype(np.uint64)[:, None] * np.uint64(size) + np.arange(size, dtype=np.uint64)[None]
    bits = splitmix64(keys.astype(np.uint64)[:, None] ^ splitmix64(counters))
    uniform = ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * (1.0 / 9007199254740992.0)
    return ndtri(uniform).reshape((keys.shape[0],) + tuple(shape))
