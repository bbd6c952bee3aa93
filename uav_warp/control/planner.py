"""Landing planner for the Lee-EKF baseline: a small per-env state machine on the device.

Coordinates: everything is relative to the *estimated* deck target, world-frame axes. ``p = -r`` is
the UAV's position relative to the target (so touchdown is ``p = 0``); the planner returns the desired
relative position ``p_d``, the desired world velocity ``v_d`` (estimated platform velocity plus the
relative profile velocity), the desired acceleration ``a_d`` and the desired yaw.

Phases (``phase`` (N,) int):

* ``APPROACH`` (0): go to the hover point ``(0, 0, hover_height)`` above the deck and match the
  platform's velocity (the Lee controller's error saturation bounds the approach speed). Move on once
  the horizontal error, the relative speed and the height error have stayed small for ``settle_time``.
* ``DESCEND`` (1): follow a smooth (quintic, zero velocity and acceleration at both ends) height
  profile from ``hover_height`` down to ``touchdown_depth`` below the target over ``descent_time``.
  The profile's clock only runs while the horizontal error is below ``hold_radius`` (the descent
  pauses otherwise); if the error exceeds ``abort_radius`` above ``commit_height``, climb back
  (``APPROACH``). Below ``commit_height`` the UAV is committed.
  With ``join_descent`` a UAV that is already under the hover point (lower by more than
  ``settle_height_tol``) and within ``settle_radius`` of the deck axis skips the hover and joins the
  profile at its own height, instead of being sent back up to ``hover_height``.
* ``LANDED`` (2): touchdown seen (height within ``touchdown_tol`` of the target for ``touchdown_steps``
  frames once the profile is near its end): motors off, the deck carries the UAV.
* ``WAIT`` (3): no filter estimate yet (gated mode, first frames dropped): hold attitude level and
  brake to zero velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

APPROACH, DESCEND, LANDED, WAIT = 0, 1, 2, 3
PHASES = ("approach", "descend", "landed", "wait")


@dataclass(frozen=True)
class PlannerParams:
    """Geometry and timing of the landing (m, s)."""

    hover_height: float = 1.2
    """Height of the hover point above the deck target [m]."""
    settle_radius: float = 0.15
    """Horizontal error below which the hover is considered reached [m]."""
    settle_speed: float = 0.3
    """Relative speed (UAV minus platform) below which the hover is considered reached [m/s]."""
    settle_height_tol: float = 0.25
    """Height error tolerance at the hover point [m]."""
    settle_time: float = 0.3
    """Time the hover conditions must hold before the descent starts [s]."""
    descent_time: float = 3.5
    """Duration of the descent profile [s] (mean descent speed ~0.4 m/s, peak ~0.75 m/s)."""
    touchdown_depth: float = 0.12
    """The profile ends this far below the target [m], so the UAV presses onto the deck instead of
    hovering over it."""
    hold_radius: float = 0.15
    """The descent clock pauses while the horizontal error exceeds this [m]."""
    abort_radius: float = 0.35
    """Climb back to the hover point when the horizontal error exceeds this [m] ..."""
    commit_height: float = 0.15
    """... unless the profile is already below this height above the target [m]."""
    touchdown_tol: float = 0.04
    """Height above the target counted as touchdown [m]."""
    touchdown_radius: float = 0.2
    """Horizontal error within which a touchdown is accepted [m] (the task's landing radius)."""
    touchdown_steps: int = 5
    """Consecutive frames of touchdown before the motors are cut."""
    touchdown_window: float = 0.25
    """Touchdown is only looked for once the profile is below this height [m]."""
    join_descent: bool = False
    """In ``APPROACH``, a UAV within ``settle_radius`` of the deck axis and more than ``settle_height_tol``
    below the hover point enters ``DESCEND`` with the clock where the profile's height equals its own. Off for
    the baseline, which flies its own hover-and-settle. On for labelling another controller's flight (DAgger):
    a policy that descends without hovering first never meets the settle condition, and the default planner
    would label every state under the hover point with a climb back to it. Joined mid-way the profile is still
    falling fast (0.5-0.7 m/s above 0.1 m): docs/results.md §10 has what that taught a policy."""


def quintic(s: torch.Tensor):
    """Smooth step ``10 s^3 - 15 s^4 + 6 s^5`` on [0, 1] and its first two derivatives in s."""
    s = s.clamp(0.0, 1.0)
    s2 = s * s
    y = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
    dy = 30.0 * s2 * (1.0 - s) ** 2
    ddy = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return y, dy, ddy


class LandingPlanner:
    """Batched state machine (see the module docstring); ``phase`` (N,), ``tau`` (N,) descent clock [s]."""

    def __init__(self, num_envs: int, dt: float, params: PlannerParams | None = None,
                 device: str | torch.device = "cpu"):
        self.n = num_envs
        self.dt = float(dt)
        self.p = params or PlannerParams()
        self.device = torch.device(device)
        self.phase = torch.full((num_envs,), WAIT, dtype=torch.int64, device=self.device)
        self.tau = torch.zeros(num_envs, device=self.device)
        self.settled = torch.zeros(num_envs, device=self.device)
        self.touch = torch.zeros(num_envs, dtype=torch.int32, device=self.device)
        self.aborts = torch.zeros(num_envs, dtype=torch.int32, device=self.device)

    def reset(self, mask: torch.Tensor | None = None) -> None:
        if mask is None:
            mask = torch.ones(self.n, dtype=torch.bool, device=self.device)
        mask = mask.to(self.device, torch.bool)
        self.phase = torch.where(mask, torch.full_like(self.phase, WAIT), self.phase)
        self.tau = torch.where(mask, torch.zeros_like(self.tau), self.tau)
        self.settled = torch.where(mask, torch.zeros_like(self.settled), self.settled)
        self.touch = torch.where(mask, torch.zeros_like(self.touch), self.touch)
        self.aborts = torch.where(mask, torch.zeros_like(self.aborts), self.aborts)

    def profile(self, tau: torch.Tensor):
        """Height above the target, its rate and acceleration along the descent at clock ``tau``."""
        p = self.p
        T = p.descent_time
        span = p.hover_height + p.touchdown_depth
        y, dy, ddy = quintic(tau / T)
        return p.hover_height - span * y, -span * dy / T, -span * ddy / (T * T)

    def clock_at_height(self, z: torch.Tensor) -> torch.Tensor:
        """Descent clock ``tau`` [s] at which the profile's height is ``z`` [m] above the target (clamped to
        the profile's range); 24 bisection steps of the monotone quintic, on the device."""
        p = self.p
        y = ((p.hover_height - z) / (p.hover_height + p.touchdown_depth)).clamp(0.0, 1.0)
        lo, hi = torch.zeros_like(y), torch.ones_like(y)
        for _ in range(24):
            mid = 0.5 * (lo + hi)
            below = quintic(mid)[0] < y
            lo, hi = torch.where(below, mid, lo), torch.where(below, hi, mid)
        return 0.5 * (lo + hi) * p.descent_time

    def plan(self, r: torch.Tensor, v_platform: torch.Tensor, v_uav: torch.Tensor, valid: torch.Tensor):
        """One planning step.

        ``r`` (N, 3) estimated target minus UAV position, ``v_platform`` / ``v_uav`` (N, 3) estimated
        velocities, ``valid`` (N,) whether the filter holds an estimate. Returns ``(p_d, v_d, a_d)``
        (N, 3) each, ``p_d`` relative to the estimated target.
        """
        p, dt = self.p, self.dt
        pos = -r
        e_xy = pos[:, :2].norm(dim=1)
        rel_speed = (v_uav - v_platform).norm(dim=1)
        phase = torch.where(valid & (self.phase == WAIT), torch.full_like(self.phase, APPROACH), self.phase)

        # APPROACH -> DESCEND after settle_time at the hover point
        at_hover = (e_xy < p.settle_radius) & (rel_speed < p.settle_speed) & \
                   ((pos[:, 2] - p.hover_height).abs() < p.settle_height_tol)
        settled = torch.where((phase == APPROACH) & at_hover, self.settled + dt, torch.zeros_like(self.settled))
        start = (phase == APPROACH) & (settled >= p.settle_time)
        phase = torch.where(start, torch.full_like(phase, DESCEND), phase)
        tau = torch.where(start, torch.zeros_like(self.tau), self.tau)
        if p.join_descent:  # already under the hover point and on the axis: descend from here
            join = (phase == APPROACH) & (e_xy < p.settle_radius) & (pos[:, 2] < p.hover_height - p.settle_height_tol)
            phase = torch.where(join, torch.full_like(phase, DESCEND), phase)
            tau = torch.where(join, self.clock_at_height(pos[:, 2]), tau)
            start = start | join  # the clock does not also advance on the joining step

        # DESCEND: pause the clock while off-centre, abort when far off-centre above the commit height
        z_d, _, _ = self.profile(tau)
        descending = phase == DESCEND
        abort = descending & (e_xy > p.abort_radius) & (z_d > p.commit_height)
        phase = torch.where(abort, torch.full_like(phase, APPROACH), phase)
        self.aborts = self.aborts + abort.int()
        descending = phase == DESCEND
        run = descending & ((e_xy < p.hold_radius) | (z_d <= p.commit_height))
        tau = torch.where(run & ~start, (tau + dt).clamp(max=p.descent_time), tau)

        # touchdown
        z_d, vz_d, az_d = self.profile(tau)
        near = descending & (z_d < p.touchdown_window) & (pos[:, 2] < p.touchdown_tol) & (e_xy < p.touchdown_radius)
        touch = torch.where(near, self.touch + 1, torch.zeros_like(self.touch))
        phase = torch.where(descending & (touch >= p.touchdown_steps), torch.full_like(phase, LANDED), phase)

        zeros = torch.zeros_like(e_xy)
        hover = torch.stack([zeros, zeros, torch.full_like(zeros, p.hover_height)], 1)
        desc = torch.stack([zeros, zeros, z_d], 1)
        is_desc = (phase == DESCEND)[:, None]
        p_d = torch.where(is_desc, desc, hover)
        v_rel = torch.where(is_desc, torch.stack([zeros, zeros, vz_d], 1), torch.zeros_like(p_d))
        a_d = torch.where(is_desc, torch.stack([zeros, zeros, az_d], 1), torch.zeros_like(p_d))
        v_d = v_platform + v_rel
        # WAIT: no estimate, stop where we are (p_d = p: no position feedback), zero velocity
        wait = (phase == WAIT)[:, None]
        p_d = torch.where(wait, pos, p_d)
        v_d = torch.where(wait, torch.zeros_like(v_d), v_d)

        self.phase, self.tau, self.settled, self.touch = phase, tau, settled, touch
        return p_d, v_d, a_d


__all__ = ["APPROACH", "DESCEND", "LANDED", "WAIT", "PHASES", "LandingPlanner", "PlannerParams", "quintic"]
