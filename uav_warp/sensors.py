"""Sensor corruption of the ``policy`` observation group (the ``critic`` group stays clean).

Applied on the device to the clean, scaled 13-vector every control step, with per-env random streams
(reproducible from the env seed). In order:

1. sensor rates (optional): each sensor — for the landing task relative position, linear velocity, gyro
   and attitude; the task says which element of its observation vector each sensor produces
   (``group_of``) — samples at its own rate, drawn per episode uniformly in ``rate_range`` Hz, and holds
   its last sample in between (sample-and-hold; a phase accumulator handles non-integer periods, and every
   sensor samples on the first step of an episode);
2. noise: proportional noise with noise-to-signal ratio ``s`` on each new sample:
   ``o + s * |o| * n``, ``n ~ N(0, 1)``; ``s = noise_s``, optionally ramped linearly from 0 over the first
   ``noise_ramp_steps`` control steps of the env's life (a curriculum over training);
3. flicker: with probability ``flicker_p`` the whole 13-vector is zeroed for this step — independently
   per env, or for all envs at once (``flicker_sync``).

It also keeps ``time_since_valid`` [s]: the time since the env last received an unflickered
observation (a privileged critic input). The kernels work on any vector length and sensor count: the
observation vector is ``clean.shape[1]`` long, and the sensors are the columns of ``rate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

@dataclass
class SensorCfg:
    """Corruption applied to the ``policy`` group."""

    flicker_p: float = 0.0
    """Probability per step that the whole observation is zeroed, in [0, 1)."""
    flicker_sync: bool = False
    """Zero all envs on the same steps (one draw per step) instead of independently per env."""
    noise_s: float = 0.0
    """Noise-to-signal ratio of the proportional Gaussian noise, >= 0."""
    noise_ramp_steps: int = 0
    """Ramp the noise ratio linearly from 0 to ``noise_s`` over this many control steps (0: no ramp)."""
    sensor_rates: bool = False
    """Per-episode random sensor rates with sample-and-hold (False: every group samples every step)."""
    rate_range: tuple[float, float] = (10.0, 60.0)
    """Range of the per-group sampling rates [Hz]; must not exceed the control rate."""

    def validate(self, control_rate: float | None = None) -> None:
        if not (0.0 <= self.flicker_p < 1.0):
            raise ValueError(f"SensorCfg.flicker_p must be in [0, 1) (got {self.flicker_p})")
        if not (self.noise_s >= 0.0):
            raise ValueError(f"SensorCfg.noise_s must be >= 0 (got {self.noise_s})")
        if self.noise_ramp_steps < 0:
            raise ValueError(f"SensorCfg.noise_ramp_steps must be >= 0 (got {self.noise_ramp_steps})")
        lo, hi = self.rate_range
        if not (0.0 < lo <= hi):
            raise ValueError(f"SensorCfg.rate_range must satisfy 0 < min <= max Hz (got {self.rate_range})")
        if control_rate is not None and hi > control_rate + 1e-9:
            raise ValueError(f"SensorCfg.rate_range max must be <= the control rate {control_rate} Hz (got {hi})")


@wp.struct
class SensorParams:
    flicker_p: float
    flicker_sync: int
    noise_s: float
    noise_ramp_steps: int
    sensor_rates: int
    rate_min: float
    rate_max: float
    dt: float
    sync_seed: int


def make_sensor_params(cfg: SensorCfg, dt: float, seed: int) -> SensorParams:
    cfg.validate(1.0 / dt)
    p = SensorParams()
    p.flicker_p = cfg.flicker_p
    p.flicker_sync = int(cfg.flicker_sync)
    p.noise_s = cfg.noise_s
    p.noise_ramp_steps = cfg.noise_ramp_steps
    p.sensor_rates = int(cfg.sensor_rates)
    p.rate_min, p.rate_max = cfg.rate_range
    p.dt = dt
    p.sync_seed = int(seed) * 7919 + 17
    return p


@wp.kernel
def sensor_reset_kernel(p: SensorParams, reset_mask: wp.array[wp.bool], rng: wp.array[wp.uint32],
                        rate: wp.array2d[float], phase: wp.array2d[float], time_since_valid: wp.array[float]):
    """Draw the per-sensor rates [Hz] of the envs that start an episode; sample every sensor next step."""
    e = wp.tid()
    if not reset_mask[e]:
        return
    s = rng[e]
    for g in range(rate.shape[1]):
        r = 1.0 / p.dt
        if p.sensor_rates != 0:
            r = wp.randf(s, p.rate_min, p.rate_max)
        rate[e, g] = r
        phase[e, g] = 1.0
    time_since_valid[e] = 0.0
    rng[e] = s


@wp.kernel
def corrupt_kernel(
    p: SensorParams,
    clean: wp.array2d[float],
    group_of: wp.array[wp.int32],
    step_count: wp.array[wp.int64],
    rng: wp.array[wp.uint32],
    rate: wp.array2d[float],
    phase: wp.array2d[float],
    held: wp.array2d[float],
    policy: wp.array2d[float],
    time_since_valid: wp.array[float],
):
    """policy[e] = corrupted clean[e]; advances the env's random stream, sample phases and flicker clock.

    ``group_of[i]``: the sensor (column of ``rate`` / ``phase``) that produces element ``i``."""
    e = wp.tid()
    s = rng[e]
    step = step_count[0]
    dim = clean.shape[1]
    ratio = p.noise_s
    if p.noise_ramp_steps > 0:
        ratio = p.noise_s * wp.min(1.0, float(step) / float(p.noise_ramp_steps))
    for i in range(dim):
        if p.sensor_rates == 0 or phase[e, group_of[i]] >= 1.0:  # this sensor samples now
            o = clean[e, i]
            if ratio > 0.0:
                o = o + ratio * wp.abs(o) * wp.randn(s)
            held[e, i] = o
    for g in range(phase.shape[1]):
        ph = phase[e, g]
        if p.sensor_rates == 0 or ph >= 1.0:
            ph = ph - wp.floor(ph)
        phase[e, g] = ph + rate[e, g] * p.dt
    flick = False
    if p.flicker_p > 0.0:
        if p.flicker_sync != 0:
            g_state = wp.rand_init(p.sync_seed, wp.int32(step % wp.int64(2147483647)))
            flick = wp.randf(g_state) < p.flicker_p
        else:
            flick = wp.randf(s) < p.flicker_p
    for i in range(dim):
        policy[e, i] = wp.where(flick, 0.0, held[e, i])
    if flick:
        time_since_valid[e] = time_since_valid[e] + p.dt
    else:
        time_since_valid[e] = 0.0
    rng[e] = s
