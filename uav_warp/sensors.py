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
   per env, or for all envs at once (``flicker_sync``);
4. latency (optional): the policy receives the vector measured ``k`` control steps earlier, ``k`` drawn per
   episode from ``latency_ms`` and rounded to whole control steps; in the first ``k`` steps of an episode it
   receives the oldest measurement of the episode (the first one).

``flicker_p`` and ``noise_s`` are the same for every env, or — with ``flicker_p_range`` / ``noise_s_range`` —
drawn per env and episode, uniformly in the range (the training distribution of the robust policy).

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
    flicker_p_range: tuple[float, float] | None = None
    """If set, each env draws its flicker probability per episode uniformly in this range (``flicker_p`` unused)."""
    noise_s_range: tuple[float, float] | None = None
    """If set, each env draws its noise ratio per episode uniformly in this range (``noise_s`` unused)."""
    latency_ms: tuple[float, float] = (0.0, 0.0)
    """Range of the per-episode observation delay [ms], rounded to whole control steps ((0, 0): none)."""

    def max_latency_steps(self, dt: float) -> int:
        """The longest delay in control steps of period ``dt`` [s] (the depth of the delay buffer - 1)."""
        return int(round(self.latency_ms[1] * 1e-3 / dt))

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
        if self.flicker_p_range is not None and not (0.0 <= self.flicker_p_range[0] <= self.flicker_p_range[1] < 1.0):
            raise ValueError(f"SensorCfg.flicker_p_range must satisfy 0 <= min <= max < 1 (got {self.flicker_p_range})")
        if self.noise_s_range is not None and not (0.0 <= self.noise_s_range[0] <= self.noise_s_range[1] <= 10.0):
            raise ValueError(f"SensorCfg.noise_s_range must satisfy 0 <= min <= max <= 10 (got {self.noise_s_range})")
        if not (0.0 <= self.latency_ms[0] <= self.latency_ms[1] <= 1000.0):
            raise ValueError(f"SensorCfg.latency_ms must satisfy 0 <= min <= max <= 1000 ms (got {self.latency_ms})")


@wp.struct
class SensorParams:
    flicker_sync: int
    noise_ramp_steps: int
    sensor_rates: int
    rate_min: float
    rate_max: float
    dt: float
    sync_seed: int
    flicker_random: int
    flicker_lo: float
    flicker_hi: float
    noise_random: int
    noise_lo: float
    noise_hi: float
    latency: int
    latency_lo: float  # [control steps]
    latency_hi: float


def make_sensor_params(cfg: SensorCfg, dt: float, seed: int) -> SensorParams:
    cfg.validate(1.0 / dt)
    p = SensorParams()
    p.flicker_sync = int(cfg.flicker_sync)
    p.noise_ramp_steps = cfg.noise_ramp_steps
    p.sensor_rates = int(cfg.sensor_rates)
    p.rate_min, p.rate_max = cfg.rate_range
    p.dt = dt
    p.sync_seed = int(seed) * 7919 + 17
    p.flicker_random = int(cfg.flicker_p_range is not None)
    p.flicker_lo, p.flicker_hi = cfg.flicker_p_range or (cfg.flicker_p, cfg.flicker_p)
    p.noise_random = int(cfg.noise_s_range is not None)
    p.noise_lo, p.noise_hi = cfg.noise_s_range or (cfg.noise_s, cfg.noise_s)
    p.latency = int(cfg.max_latency_steps(dt) > 0)
    p.latency_lo, p.latency_hi = (ms * 1e-3 / dt for ms in cfg.latency_ms)
    return p


@wp.struct
class SensorState:
    """Per-env state of the corruption, (N, ...) arrays: the random stream, each sensor's rate [Hz] and sample phase
    (>= 1: samples this step), the held samples (N, D), the time since the last unflickered observation [s], the
    episode's flicker probability and noise ratio, and the observation delay [control steps] with its ring buffer
    (N, K + 1, D), write head and fill count (the ring is empty when no latency is configured)."""

    rng: wp.array[wp.uint32]
    rate: wp.array2d[float]
    phase: wp.array2d[float]
    held: wp.array2d[float]
    time_since_valid: wp.array[float]
    flicker: wp.array[float]
    noise: wp.array[float]
    delay: wp.array[wp.int32]
    delay_count: wp.array[wp.int32]
    delay_head: wp.array[wp.int32]
    delay_ring: wp.array3d[float]


@wp.kernel
def sensor_reset_kernel(p: SensorParams, reset_mask: wp.array[wp.bool], st: SensorState):
    """Draw the per-sensor rates [Hz] of the envs that start an episode (sample every sensor next step) and, where
    randomised, their flicker probability, noise ratio and delay [control steps]; empty their delay buffers."""
    e = wp.tid()
    if not reset_mask[e]:
        return
    s = st.rng[e]
    for g in range(st.rate.shape[1]):
        r = 1.0 / p.dt
        if p.sensor_rates != 0:
            r = wp.randf(s, p.rate_min, p.rate_max)
        st.rate[e, g] = r
        st.phase[e, g] = 1.0
    st.time_since_valid[e] = 0.0
    if p.flicker_random != 0:
        st.flicker[e] = wp.randf(s, p.flicker_lo, p.flicker_hi)
    if p.noise_random != 0:
        st.noise[e] = wp.randf(s, p.noise_lo, p.noise_hi)
    if p.latency != 0:
        st.delay[e] = wp.int32(wp.round(wp.randf(s, p.latency_lo, p.latency_hi)))
        st.delay_count[e] = 0
    st.rng[e] = s


@wp.kernel
def corrupt_kernel(
    p: SensorParams,
    group_of: wp.array[wp.int32],
    step_count: wp.array[wp.int64],
    clean: wp.array2d[float],
    st: SensorState,
    policy: wp.array2d[float],
):
    """policy[e] = corrupted clean[e] (before any delay); advances the env's random stream, sample phases and
    flicker clock.

    ``group_of[i]``: the sensor (column of ``st.rate`` / ``st.phase``) that produces element ``i``; ``st.flicker`` /
    ``st.noise`` (N,): the env's flicker probability and noise ratio."""
    e = wp.tid()
    s = st.rng[e]
    step = step_count[0]
    dim = clean.shape[1]
    ratio = st.noise[e]
    if p.noise_ramp_steps > 0:
        ratio = st.noise[e] * wp.min(1.0, float(step) / float(p.noise_ramp_steps))
    for i in range(dim):
        if p.sensor_rates == 0 or st.phase[e, group_of[i]] >= 1.0:  # this sensor samples now
            o = clean[e, i]
            if ratio > 0.0:
                o = o + ratio * wp.abs(o) * wp.randn(s)
            st.held[e, i] = o
    for g in range(st.phase.shape[1]):
        ph = st.phase[e, g]
        if p.sensor_rates == 0 or ph >= 1.0:
            ph = ph - wp.floor(ph)
        st.phase[e, g] = ph + st.rate[e, g] * p.dt
    flick = False
    fp = st.flicker[e]
    if fp > 0.0:
        if p.flicker_sync != 0:
            g_state = wp.rand_init(p.sync_seed, wp.int32(step % wp.int64(2147483647)))
            flick = wp.randf(g_state) < fp
        else:
            flick = wp.randf(s) < fp
    for i in range(dim):
        policy[e, i] = wp.where(flick, 0.0, st.held[e, i])
    if flick:
        st.time_since_valid[e] = st.time_since_valid[e] + p.dt
    else:
        st.time_since_valid[e] = 0.0
    st.rng[e] = s


@wp.kernel
def delay_kernel(st: SensorState, measured: wp.array2d[float], policy: wp.array2d[float]):
    """Push this step's measured vector into the env's delay ring (N, K + 1, D) and output the one measured
    ``st.delay[e]`` steps ago (the oldest of the episode while fewer are held)."""
    e = wp.tid()
    depth = st.delay_ring.shape[1]
    h = st.delay_head[e]
    for i in range(measured.shape[1]):
        st.delay_ring[e, h, i] = measured[e, i]
    c = st.delay_count[e]
    back = wp.min(st.delay[e], c)
    src = (h - back + depth) % depth
    for i in range(measured.shape[1]):
        policy[e, i] = st.delay_ring[e, src, i]
    st.delay_head[e] = (h + 1) % depth
    st.delay_count[e] = wp.min(c + 1, depth - 1)
