"""Per-env random streams: independent, well-mixed 32-bit Warp seeds for each (env seed, stream, env index).

Every random process of a simulation draws from its own stream (``STREAM_*``), so that switching one process on
(e.g. wind) leaves the draws of every other one (resets, sensor corruption) unchanged.
"""

from __future__ import annotations

import numpy as np
import warp as wp

SEED_MAX = 2**31 - 1
"""Every seed (env, trials, training, validation) is an int in [0, SEED_MAX]: numpy, torch and the per-env streams
all take it."""


def check_seed(seed, name: str = "seed") -> int:
    """``seed`` if it is an int in [0, :data:`SEED_MAX`], else ``ValueError`` naming ``name`` and the range."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= SEED_MAX:
        raise ValueError(f"{name} must be an int in [0, {SEED_MAX}] (got {seed!r})")
    return int(seed)


STREAM_RESET = 1
STREAM_SENSOR = 2
STREAM_DYNAMICS = 3
STREAM_WIND = 4


def hash_seeds(seed: int, stream: int, idx: np.ndarray) -> np.ndarray:
    """Well-mixed 32-bit seeds for envs ``idx`` (uint64) of random stream ``stream`` (splitmix64 finaliser)."""
    with np.errstate(over="ignore"):
        x = idx * np.uint64(0x9E3779B97F4A7C15) + np.uint64((seed * 0x632BE59BD9B4E019 + stream) % 2**64)
        x ^= x >> np.uint64(30)
        x *= np.uint64(0xBF58476D1CE4E5B9)
        x ^= x >> np.uint64(27)
        x *= np.uint64(0x94D049BB133111EB)
        x ^= x >> np.uint64(31)
    return (x & np.uint64(0xFFFFFFFF)).astype(np.uint32)


def env_streams(seed: int, stream: int, num_envs: int, device) -> wp.array:
    """(num_envs,) uint32 device array: the states of stream ``stream`` of every env for the env seed ``seed``."""
    return wp.array(hash_seeds(seed, stream, np.arange(num_envs, dtype=np.uint64)), dtype=wp.uint32, device=device)


__all__ = ["STREAM_DYNAMICS", "STREAM_RESET", "STREAM_SENSOR", "STREAM_WIND", "env_streams", "hash_seeds"]
