"""Sensor corruption of the ``policy`` observation group (the ``critic`` group stays clean).

Applied on the device to the clean, scaled 13-vector each control step, with a per-env random stream
(reproducible from the env seed):

* flicker: with probability ``flicker_p`` an env's whole 13-vector is zeroed for this step;
* noise: proportional noise with noise-to-signal ratio ``noise_s``: ``o + s * |o| * n``, ``n ~ N(0, 1)``.

The kernel also keeps ``time_since_valid`` [s], the time since the env last received an unflickered
observation (a privileged critic input).
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

OBS_DIM = 13


@dataclass
class SensorCfg:
    """Corruption applied to the ``policy`` group."""

    flicker_p: float = 0.0
    """Probability per step and env that the whole observation is zeroed, in [0, 1)."""
    noise_s: float = 0.0
    """Noise-to-signal ratio of the proportional Gaussian noise, >= 0."""

    def validate(self) -> None:
        if not (0.0 <= self.flicker_p < 1.0):
            raise ValueError(f"SensorCfg.flicker_p must be in [0, 1) (got {self.flicker_p})")
        if not (self.noise_s >= 0.0):
            raise ValueError(f"SensorCfg.noise_s must be >= 0 (got {self.noise_s})")


@wp.kernel
def corrupt_kernel(
    clean: wp.array2d[float],
    flicker_p: float,
    noise_s: float,
    dt: float,
    rng: wp.array[wp.uint32],
    policy: wp.array2d[float],
    time_since_valid: wp.array[float],
):
    """policy[e] = corrupted clean[e]; advance the env's random stream and its time since a valid frame."""
    e = wp.tid()
    state = rng[e]
    flick = False
    if flicker_p > 0.0:
        flick = wp.randf(state) < flicker_p
    for i in range(OBS_DIM):
        o = clean[e, i]
        if noise_s > 0.0:
            o = o + noise_s * wp.abs(o) * wp.randn(state)
        if flick:
            o = 0.0
        policy[e, i] = o
    if flick:
        time_since_valid[e] = time_since_valid[e] + dt
    else:
        time_since_valid[e] = 0.0
    rng[e] = state
