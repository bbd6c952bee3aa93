"""Wind: a per-env mean wind plus an Ornstein-Uhlenbeck gust process, on the device (off by default).

Per env, drawn at every reset from the env's wind stream (:data:`uav_warp.rng.STREAM_WIND`):

* mean wind ``w_mean`` (world frame, horizontal): speed ``U(speed)`` [m/s], direction ``U(-pi, pi)``;
* gust ``g`` (world frame, 3 axes): a first-order Gauss-Markov (Ornstein-Uhlenbeck) process with correlation time
  ``tau`` [s] and stationary standard deviation ``sigma_h = gust_std`` on x and y and
  ``sigma_v = gust_vertical_ratio * gust_std`` on z — the first-order (Dryden-like) model of low-altitude
  turbulence with a single time constant ``tau = L / V``. It starts from its stationary distribution
  ``g ~ N(0, sigma^2)`` and advances every physics substep ``h`` by the exact discretisation
  ``g <- a g + sigma sqrt(1 - a^2) n``, ``a = exp(-h / tau)``, ``n ~ N(0, 1)``: mean 0, variance ``sigma^2`` and
  autocorrelation ``exp(-|lag| / tau)`` at every step.

The air velocity is ``w = w_mean + g``; the rotor model's linear drag acts on the air-relative velocity
``v - w`` (body frame). The Husky is not affected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import warp as wp


@dataclass
class WindCfg:
    """Wind model parameters (speeds in m/s, times in s). Off (still air) by default."""

    speed: tuple[float, float] = (0.0, 0.0)
    """Range of the mean horizontal wind speed, drawn per episode [m/s]."""
    gust_std: float = 0.0
    """Stationary standard deviation of each horizontal gust component [m/s]."""
    gust_vertical_ratio: float = 0.5
    """Vertical gust standard deviation as a fraction of ``gust_std``."""
    gust_tau: float = 2.0
    """Correlation time of the gusts [s]."""

    @property
    def enabled(self) -> bool:
        return self.speed[1] > 0.0 or self.gust_std > 0.0

    def validate(self) -> None:
        lo, hi = self.speed
        if not (0.0 <= lo <= hi <= 30.0):
            raise ValueError(f"WindCfg.speed must satisfy 0 <= min <= max <= 30 m/s (got {self.speed})")
        if not (0.0 <= self.gust_std <= 10.0):
            raise ValueError(f"WindCfg.gust_std must be in [0, 10] m/s (got {self.gust_std})")
        if not (0.0 <= self.gust_vertical_ratio <= 1.0):
            raise ValueError(f"WindCfg.gust_vertical_ratio must be in [0, 1] (got {self.gust_vertical_ratio})")
        if not (0.01 <= self.gust_tau <= 100.0):
            raise ValueError(f"WindCfg.gust_tau must be in [0.01, 100] s (got {self.gust_tau})")

    @classmethod
    def steady(cls, speed: float, turbulence: float = 0.2) -> WindCfg:
        """A mean wind of ``speed`` m/s with gusts of ``turbulence * speed`` standard deviation (the scenarios'
        ``wind_<speed>``; 0.2 is a moderate low-altitude turbulence intensity)."""
        return cls(speed=(speed, speed), gust_std=turbulence * speed)


@wp.struct
class WindParams:
    speed_lo: float
    speed_hi: float
    sigma: wp.vec3  # stationary gust std per world axis [m/s]
    decay: float  # a = exp(-h / tau)
    drive: float  # sqrt(1 - a^2)


def make_wind_params(cfg: WindCfg, substep_dt: float) -> WindParams:
    cfg.validate()
    p = WindParams()
    p.speed_lo, p.speed_hi = cfg.speed
    s = cfg.gust_std
    p.sigma = wp.vec3(s, s, s * cfg.gust_vertical_ratio)
    a = math.exp(-substep_dt / cfg.gust_tau)
    p.decay = a
    p.drive = math.sqrt(1.0 - a * a)
    return p


@wp.kernel
def wind_reset_kernel(p: WindParams, mask: wp.array[wp.bool], rng: wp.array[wp.uint32], mean: wp.array[wp.vec3],
                      gust: wp.array[wp.vec3], air: wp.array[wp.vec3]):
    """Draw the mean wind and a stationary gust for the envs flagged in ``mask``."""
    e = wp.tid()
    if not mask[e]:
        return
    s = rng[e]
    v = wp.randf(s, p.speed_lo, p.speed_hi)
    a = wp.randf(s, -math.pi, math.pi)
    m = wp.vec3(v * wp.cos(a), v * wp.sin(a), 0.0)
    g = wp.cw_mul(p.sigma, wp.vec3(wp.randn(s), wp.randn(s), wp.randn(s)))
    rng[e] = s
    mean[e] = m
    gust[e] = g
    air[e] = m + g


@wp.kernel
def wind_step_kernel(p: WindParams, rng: wp.array[wp.uint32], mean: wp.array[wp.vec3], gust: wp.array[wp.vec3],
                     air: wp.array[wp.vec3]):
    """Advance every env's gust by one substep (exact OU step) and update the air velocity ``air = mean + gust``."""
    e = wp.tid()
    s = rng[e]
    n = wp.vec3(wp.randn(s), wp.randn(s), wp.randn(s))
    rng[e] = s
    g = gust[e] * p.decay + wp.cw_mul(p.sigma, n) * p.drive
    gust[e] = g
    air[e] = mean[e] + g


__all__ = ["WindCfg", "WindParams", "make_wind_params", "wind_reset_kernel", "wind_step_kernel"]
