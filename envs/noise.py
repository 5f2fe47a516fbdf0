"""Counter-based Gaussian noise: the draw for (environment key, step, index) is a pure function.

Each environment carries a 64-bit key fixed at its reset. Its actuator noise at step ``t`` depends on
that key and ``t`` only, never on which other environments share the batch, so an episode replays
bit for bit whether it runs alone, in a batch of 4,096 or in another worker process.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

def splitmix64(x: np.ndarray) -> np.ndarray:
    """The SplitMix64 finaliser applied elementwise to a uint64 array (wrapping arithmetic)."""
    flat = np.ascontiguousarray(x, dtype=np.uint64).reshape(-1)
    out = np.empty_like(flat)
    _mix_all(flat, out)
    return out.reshape(np.shape(x))


def derive_keys(seed: int, count: int, stream: int = 0) -> np.ndarray:
    """``count`` independent uint64 keys from an integer seed and a stream number, ``(count,)``."""
    base = splitmix64(np.array([seed & 0xFFFFFFFFFFFFFFFF], dtype=np.uint64) ^ splitmix64(np.array([stream], dtype=np.uint64)))
    return splitmix64(base + np.arange(count, dtype=np.uint64))


def standard_normal(keys: np.ndarray, step: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Standard-normal draws ``(B, *shape)`` for environments ``keys`` ``(B,)`` at steps ``step`` ``(B,)``.

    Draw ``m`` of environment ``b`` at step ``t`` hashes ``(key_b, t, m // 2)`` to two uniforms and
    takes the Box-Muller cosine (even ``m``) or sine (odd ``m``) branch.
    """
    size = int(np.prod(shape))
    out = np.empty((keys.shape[0], size))
    _standard_normal(np.ascontiguousarray(keys, dtype=np.uint64), np.ascontiguousarray(step, dtype=np.int64), out)
    return out.reshape((keys.shape[0],) + tuple(shape))


@njit(cache=True)
def _mix(x: np.uint64) -> np.uint64:
    z = x + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def _mix_all(values: np.ndarray, out: np.ndarray) -> None:
    for i in range(values.shape[0]):
        out[i] = _mix(values[i])


@njit(cache=True, fastmath=True)
def _standard_normal(keys: np.ndarray, step: np.ndarray, out: np.ndarray) -> None:
    size = out.shape[1]
    pairs = (size + 1) // 2
    scale = 1.0 / 9007199254740992.0
    for b in range(keys.shape[0]):
        base = np.uint64(step[b]) * np.uint64(pairs)
        for p in range(pairs):
            h1 = _mix(keys[b] ^ _mix(np.uint64(2) * (base + np.uint64(p))))
            h2 = _mix(keys[b] ^ _mix(np.uint64(2) * (base + np.uint64(p)) + np.uint64(1)))
            u1 = (np.float64(h1 >> np.uint64(11)) + 0.5) * scale
            u2 = np.float64(h2 >> np.uint64(11)) * scale
            radius = math.sqrt(-2.0 * math.log(u1))
            out[b, 2 * p] = radius * math.cos(2.0 * math.pi * u2)
            if 2 * p + 1 < size:
                out[b, 2 * p + 1] = radius * math.sin(2.0 * math.pi * u2)
