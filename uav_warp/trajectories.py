"""Scripted ground trajectories for the Husky: a fixed training library, a held-out generator, and
their evaluation on the device.

Every trajectory is a planar curve in the form (per axis a in {x, y}, world frame, metres, seconds)

    p_a(t) = c_a + v_a t + sum_k A_{k,a} sin(w_k t + phi_{k,a}),   k = 0..K-1

which covers straight lines (v only), circles and arcs (one harmonic, 90 degrees between the axes),
figure-eights (harmonics w and 2w), rounded squares (harmonics w and 3w), lane changes / sinusoids
(v plus one lateral harmonic) and smooth random curves (several harmonics plus a drift). Velocity and
acceleration are exact derivatives, so the platform's heading (tangent to the path, non-holonomic) and
yaw rate are analytic. Every trajectory is time-scaled so that its speed never exceeds
``HuskyParams.max_speed`` and never drops below ``MIN_SPEED`` (the heading stays defined).

Per environment the platform follows ``R(theta) (p(t0 + t) - p(t0))``: it starts at the env origin at a
random phase ``t0`` of a trajectory rotated by a random ``theta``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import warp as wp

K_HARMONICS = 4
"""Harmonics per trajectory (unused ones have zero amplitude)."""
MIN_SPEED = 0.15
"""Lowest speed any trajectory reaches [m/s], so that the heading is always defined."""
PHASE_WINDOW = 300.0
"""Random start phases t0 are drawn in [0, PHASE_WINDOW) seconds."""
CHECK_HORIZON = 420.0
"""Speed bounds are checked on [0, CHECK_HORIZON] s (phase window plus the longest episode)."""
_GRID_DT = 0.05
_SPEED_MARGIN = 1.0e-3
"""Relative headroom for curves of varying speed: a grid of 0.05 s under-reads the true maximum speed by
at most ~(w dt)^2 / 8 < 2e-4 for the frequencies used (w <= 0.7 rad/s)."""

FAMILIES = ("line", "circle", "arc", "figure_eight", "rounded_square", "lane_change", "spline")


@dataclass
class TrajectorySet:
    """A batch of M trajectories as numpy arrays (host side); ``to_device`` gives the Warp arrays.

    Attributes:
        name: ``"train"`` or ``"heldout:<seed>"``.
        family: family name of each trajectory, length M.
        drift: (M, 2) constant velocity v [m/s].
        amp: (M, K, 2) harmonic amplitudes A [m].
        omega: (M, K) angular frequencies w [rad/s].
        phase: (M, K, 2) phases phi [rad].
    """

    name: str
    family: list[str]
    drift: np.ndarray
    amp: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    def __len__(self) -> int:
        return len(self.family)

    def evaluate(self, idx: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Host-side position, velocity and acceleration (each (..., 2)) of trajectories ``idx`` at ``t``."""
        idx = np.asarray(idx)
        t = np.asarray(t, dtype=np.float64)[..., None]
        arg = self.omega[idx][..., None] * t[..., None] + self.phase[idx]  # (..., K, 2)
        amp = self.amp[idx]
        w = self.omega[idx][..., None]
        pos = self.drift[idx] * t + (amp * np.sin(arg)).sum(-2)
        vel = self.drift[idx] + (amp * w * np.cos(arg)).sum(-2)
        acc = -(amp * w * w * np.sin(arg)).sum(-2)
        return pos, vel, acc

    def speed_range(self, horizon: float = CHECK_HORIZON) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) speed of each trajectory over a dense grid on [0, horizon] [m/s]."""
        return _speed_range(self.drift, self.amp, self.omega, self.phase, horizon)

    def to_device(self, device) -> TrajectoryArrays:
        m = len(self)
        arrays = TrajectoryArrays()
        arrays.count = m
        arrays.drift = wp.array(self.drift.astype(np.float32), dtype=wp.vec2, device=device)
        arrays.amp = wp.array(self.amp.reshape(m * K_HARMONICS, 2).astype(np.float32), dtype=wp.vec2, device=device)
        arrays.omega = wp.array(self.omega.reshape(-1).astype(np.float32), dtype=float, device=device)
        arrays.phase = wp.array(self.phase.reshape(m * K_HARMONICS, 2).astype(np.float32), dtype=wp.vec2, device=device)
        return arrays


@wp.struct
class TrajectoryArrays:
    """Device copy of a :class:`TrajectorySet`: drift (M,), harmonics flattened to (M*K,); passed to kernels."""

    count: int
    drift: wp.array[wp.vec2]
    amp: wp.array[wp.vec2]
    omega: wp.array[float]
    phase: wp.array[wp.vec2]


@wp.struct
class PlatformTrack:
    """Per-env (N,) motion of the platform: its trajectory, start phase [s] and rotation [rad], drawn at each reset,
    and the env time since the reset [s]. ``World`` holds the arrays under the same names."""

    traj_id: wp.array[wp.int32]
    t0: wp.array[float]
    theta: wp.array[float]
    env_time: wp.array[float]


# ---------------------------------------------------------------------------------------------------
# Building trajectories


def _speed_range(drift, amp, omega, phase, horizon: float = CHECK_HORIZON):
    t = np.arange(0.0, horizon, _GRID_DT, dtype=np.float32)
    vmin, vmax = [], []
    for i in range(len(drift)):
        arg = omega[i][:, None, None] * t[None, :, None] + phase[i][:, None, :]  # (K, T, 2)
        vel = drift[i] + (amp[i][:, None, :] * omega[i][:, None, None] * np.cos(arg)).sum(0)
        speed = np.sqrt((vel * vel).sum(-1))
        vmin.append(speed.min())
        vmax.append(speed.max())
    return np.array(vmin), np.array(vmax)


class _Builder:
    def __init__(self, name: str):
        self.name = name
        self.rows: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.min_speeds: list[float] = []

    def add(self, family: str, drift=(0.0, 0.0), harmonics=(), speed: float = 0.5) -> None:
        """Add one trajectory with harmonics [(A_x, A_y, w, phi_x, phi_y), ...], time-scaled so that its
        largest speed on the check horizon equals ``speed``."""
        amp = np.zeros((K_HARMONICS, 2))
        omega = np.zeros(K_HARMONICS)
        phase = np.zeros((K_HARMONICS, 2))
        for k, (ax, ay, w, px, py) in enumerate(harmonics):
            amp[k] = (ax, ay)
            omega[k] = w
            phase[k] = (px, py)
        drift = np.asarray(drift, dtype=np.float64)
        # Time scaling p(t) -> p(s t) multiplies every velocity by s; it also changes which stretch of an
        # aperiodic curve the check horizon covers, so rescale until the bound holds on the horizon.
        s = 1.0
        for _ in range(20):
            vmin, vmax = _speed_range(drift[None] * s, amp[None], omega[None] * s, phase[None])
            if vmax[0] - vmin[0] > 1e-6 * vmax[0]:  # varying speed: headroom for the grid's under-read
                vmax = vmax * (1.0 + _SPEED_MARGIN)
            if abs(vmax[0] - speed) <= 1e-9 * speed or (s != 1.0 and vmax[0] <= speed):
                break
            s *= speed / float(vmax[0])
        else:
            raise RuntimeError(f"could not time-scale a {family} trajectory to {speed} m/s")
        self.rows.append((family, drift * s, amp, omega * s, phase))
        self.min_speeds.append(float(vmin[0]))

    def pop(self) -> None:
        self.rows.pop()
        self.min_speeds.pop()

    def last_min_speed(self) -> float:
        return self.min_speeds[-1]

    def build(self) -> TrajectorySet:
        fam, drift, amp, omega, phase = zip(*self.rows)
        return TrajectorySet(self.name, list(fam), np.stack(drift), np.stack(amp), np.stack(omega), np.stack(phase))


def _circle(radius: float, ccw: bool = True):
    s = 1.0 if ccw else -1.0
    return [(radius, s * radius, 1.0 / radius, np.pi / 2, 0.0)]


def _figure_eight(a: float, b: float):
    return [(a, 0.0, 0.2, 0.0, 0.0), (0.0, b, 0.4, 0.0, 0.0)]


def _rounded_square(r: float, k: float):
    # x = r (cos th + k cos 3th), y = r (sin th - k sin 3th): speed^2 ~ 1 + 9k^2 - 6k cos 4th > 0 for k < 1/3
    return [(r, r, 0.2, np.pi / 2, 0.0), (r * k, -r * k, 0.6, np.pi / 2, 0.0)]


def _random_spline(rng: np.random.Generator, max_speed: float) -> tuple[np.ndarray, list, float]:
    heading = rng.uniform(-np.pi, np.pi)
    v = rng.uniform(0.2, 0.5)
    drift = v * np.array([np.cos(heading), np.sin(heading)])
    n = rng.integers(2, K_HARMONICS + 1)
    harmonics = []
    for _ in range(n):
        w = rng.uniform(0.05, 0.5)
        a = rng.uniform(0.3, 2.0) / (1.0 + 2.0 * w)
        harmonics.append((a * rng.uniform(0.3, 1.0), a * rng.uniform(0.3, 1.0), w,
                          rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi)))
    return drift, harmonics, rng.uniform(0.4, max_speed)


@functools.lru_cache(maxsize=4)
def training_library(max_speed: float = 0.98) -> TrajectorySet:
    """The 30 fixed training trajectories (deterministic: the same on every machine; cached, don't mutate)."""
    b = _Builder("train")
    for speed in (0.3, 0.55, 0.8, 0.98):  # 4 straight lines
        b.add("line", drift=(1.0, 0.0), speed=speed)
    for radius, ccw, speed in ((1.5, True, 0.5), (2.5, False, 0.7), (4.0, True, 0.9), (6.0, False, 0.98),
                               (3.0, True, 0.35)):  # 5 circles
        b.add("circle", harmonics=_circle(radius, ccw), speed=speed)
    for radius, ccw, speed in ((12.0, True, 0.8), (20.0, False, 0.98), (9.0, False, 0.6)):  # 3 wide arcs
        b.add("arc", harmonics=_circle(radius, ccw), speed=speed)
    for a, bb, speed in ((4.0, 2.0, 0.6), (6.0, 3.0, 0.9), (3.0, 2.5, 0.45), (8.0, 3.0, 0.98)):  # 4 figure-eights
        b.add("figure_eight", harmonics=_figure_eight(a, bb), speed=speed)
    for r, k, speed in ((3.0, 0.15, 0.6), (5.0, 0.2, 0.9), (2.5, 0.12, 0.5), (6.0, 0.18, 0.98)):  # 4 rounded squares
        b.add("rounded_square", harmonics=_rounded_square(r, k), speed=speed)
    for amp, w, speed in ((1.0, 0.3, 0.6), (2.0, 0.2, 0.9), (0.5, 0.6, 0.5), (3.0, 0.1, 0.98),
                          (1.5, 0.4, 0.75)):  # 5 lane changes / sinusoids
        b.add("lane_change", drift=(1.0, 0.0), harmonics=[(0.0, amp, w, 0.0, 0.0)], speed=speed)
    rng = np.random.default_rng(20260101)
    while sum(f == "spline" for f, *_ in b.rows) < 5:  # 5 smooth random curves
        drift, harmonics, speed = _random_spline(rng, max_speed)
        b.add("spline", drift=drift, harmonics=harmonics, speed=speed)
        if b.last_min_speed() < MIN_SPEED:
            b.pop()
    lib = b.build()
    _check(lib, max_speed)
    return lib


def heldout_library(count: int, seed: int, max_speed: float = 0.98) -> TrajectorySet:
    """``count`` random trajectories for evaluation only, reproducible from ``seed``.

    Families and parameters are drawn from continuous ranges (and different seeds than the training
    library), and any draw within 1e-6 of a training trajectory's parameters is redrawn.
    """
    if count < 1:
        raise ValueError(f"heldout_library count must be >= 1 (got {count})")
    rng = np.random.default_rng([seed, 7_001])
    train = training_library(max_speed)
    b = _Builder(f"heldout:{seed}")
    while len(b.rows) < count:
        family = rng.choice(["line", "circle", "figure_eight", "rounded_square", "lane_change", "spline"])
        speed = rng.uniform(0.3, max_speed)
        if family == "line":
            h = rng.uniform(-np.pi, np.pi)
            b.add("line", drift=(np.cos(h), np.sin(h)), speed=speed)
        elif family == "circle":
            b.add("circle", harmonics=_circle(rng.uniform(1.5, 20.0), bool(rng.integers(2))), speed=speed)
        elif family == "figure_eight":
            b.add("figure_eight", harmonics=_figure_eight(rng.uniform(3.0, 8.0), rng.uniform(1.5, 4.0)), speed=speed)
        elif family == "rounded_square":
            b.add("rounded_square", harmonics=_rounded_square(rng.uniform(2.0, 6.0), rng.uniform(0.1, 0.22)),
                  speed=speed)
        elif family == "lane_change":
            b.add("lane_change", drift=(1.0, 0.0),
                  harmonics=[(0.0, rng.uniform(0.3, 3.0), rng.uniform(0.1, 0.6), rng.uniform(-np.pi, np.pi), 0.0)],
                  speed=speed)
        else:
            drift, harmonics, speed = _random_spline(rng, max_speed)
            b.add("spline", drift=drift, harmonics=harmonics, speed=speed)
        if b.last_min_speed() < MIN_SPEED or _matches_any(b.rows[-1], train):
            b.pop()
    lib = b.build()
    _check(lib, max_speed)
    return lib


def trajectory_params(lib: TrajectorySet, i: int) -> np.ndarray:
    """All parameters of trajectory i as one flat vector."""
    return np.concatenate([lib.drift[i], lib.amp[i].ravel(), lib.omega[i], lib.phase[i].ravel()])


def _matches_any(row, other: TrajectorySet) -> bool:
    _, drift, amp, omega, phase = row
    p = np.concatenate([drift, amp.ravel(), omega, phase.ravel()])
    return any(np.abs(p - trajectory_params(other, j)).max() < 1e-6 for j in range(len(other)))


def _check(lib: TrajectorySet, max_speed: float) -> None:
    vmin, vmax = lib.speed_range()
    if (vmax > max_speed * (1.0 + 1e-6)).any() or (vmin < MIN_SPEED).any():
        raise RuntimeError(f"trajectory set {lib.name} violates its speed bounds: {vmin.min()} {vmax.max()}")


def make_trajectory_set(kind: str, count: int = 256, seed: int = 0, max_speed: float = 0.98) -> TrajectorySet:
    """``kind`` is ``"train"`` (the 30-trajectory library) or ``"heldout"`` (``count`` drawn from ``seed``)."""
    if kind == "train":
        return training_library(max_speed)
    if kind == "heldout":
        return heldout_library(count, seed, max_speed)
    raise ValueError(f"trajectory_set must be 'train' or 'heldout' (got {kind!r})")


# ---------------------------------------------------------------------------------------------------
# Device evaluation


@wp.func
def eval_trajectory(tr: TrajectoryArrays, idx: int, t: float):
    """Position, velocity and acceleration (world xy, relative to the curve's own origin) at time t [s]."""
    v = tr.drift[idx]
    pos = v * t
    vel = v
    acc = wp.vec2(0.0, 0.0)
    for k in range(K_HARMONICS):
        j = idx * K_HARMONICS + k
        w = tr.omega[j]
        a = tr.amp[j]
        ph = tr.phase[j]
        sx = wp.sin(w * t + ph[0])
        sy = wp.sin(w * t + ph[1])
        cx = wp.cos(w * t + ph[0])
        cy = wp.cos(w * t + ph[1])
        pos = pos + wp.vec2(a[0] * sx, a[1] * sy)
        vel = vel + wp.vec2(a[0] * w * cx, a[1] * w * cy)
        acc = acc - wp.vec2(a[0] * w * w * sx, a[1] * w * w * sy)
    return pos, vel, acc


@wp.func
def platform_state(tr: TrajectoryArrays, idx: int, t0: float, theta: float, t: float):
    """Planar platform state of one env at episode time t [s].

    Returns (position xy [m], velocity xy [m/s], heading yaw [rad], yaw rate [rad/s]), world frame,
    for the curve rotated by ``theta`` and shifted so that the platform is at the origin at t = 0.
    """
    p0, v0, a0 = eval_trajectory(tr, idx, t0)
    p, v, a = eval_trajectory(tr, idx, t0 + t)
    c = wp.cos(theta)
    s = wp.sin(theta)
    d = p - p0
    pos = wp.vec2(c * d[0] - s * d[1], s * d[0] + c * d[1])
    vel = wp.vec2(c * v[0] - s * v[1], s * v[0] + c * v[1])
    heading = wp.atan2(v[1], v[0]) + theta
    yaw_rate = (v[0] * a[1] - v[1] * a[0]) / wp.max(wp.dot(v, v), 1.0e-6)
    return pos, vel, heading, yaw_rate


@wp.func
def platform_now(tr: TrajectoryArrays, track: PlatformTrack, e: int):
    """:func:`platform_state` of env ``e`` at its env time."""
    pos, vel, heading, yaw_rate = platform_state(tr, track.traj_id[e], track.t0[e], track.theta[e],
                                                 track.env_time[e])
    return pos, vel, heading, yaw_rate


@wp.kernel
def sample_platform_kernel(
    tr: TrajectoryArrays,
    traj_id: wp.array[wp.int32],
    t0: wp.array[float],
    theta: wp.array[float],
    t: wp.array[float],
    out: wp.array2d[float],
):
    """Debug/test helper: out[i] = (x, y, vx, vy, heading, yaw_rate) at time t[i]."""
    i = wp.tid()
    pos, vel, heading, yaw_rate = platform_state(tr, traj_id[i], t0[i], theta[i], t[i])
    out[i, 0] = pos[0]
    out[i, 1] = pos[1]
    out[i, 2] = vel[0]
    out[i, 3] = vel[1]
    out[i, 4] = heading
    out[i, 5] = yaw_rate
