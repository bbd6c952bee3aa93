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
  profile at its own height, instead of being sent back up to ``hover_height``; with ``join_speed`` > 0
  it starts a profile of its own instead, from its height at rest, timed to reach the deck at
  ``join_speed``. With ``join_speed_gain`` > 0 there is no profile and no clock: every descent (joined or
  started from the hover point) asks for the UAV's own height, falling at a speed set by that height alone,
  ``min(join_speed + join_speed_gain * h, join_max_speed)`` (``h`` the height above the target, >= 0), so the
  label of a state does not depend on how the UAV got there. Its touchdown also needs the UAV stopped on the deck
  (relative vertical speed under ``join_speed / 2``): the profile ends pressed onto the deck, this law falls
  at ``join_speed`` until the gear meets it, and cutting the motors while still falling (a few cm up) would
  drop the UAV.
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
    falling fast (0.5-0.7 m/s above 0.1 m). Its use in the robust recipe: docs/recipes/robust.md."""
    join_speed: float = 0.0
    """With ``join_descent``: 0 joins the full profile at the clock where its height is the UAV's own; > 0 starts a
    quintic of its own from the UAV's height (at rest) to ``touchdown_depth`` below the target, timed so that it
    passes the target height (the deck) at this descent speed [m/s]. Joined mid-way, the full profile reaches the
    deck at 0.37 m/s, from whatever height it was joined (falling at up to 0.7 m/s on the way). The descent labels
    of the robust recipe: docs/recipes/robust.md."""

    join_speed_gain: float = 0.0
    """With ``join_descent`` and ``join_speed`` > 0: > 0 replaces the descent profile by a descent speed set by the
    height ``h`` [m] above the target alone, ``min(join_speed + join_speed_gain * h, join_max_speed)`` [m/s], at the
    UAV's own height (no height error) [1/s]. A UAV that falls faster is told to slow down, never to climb back to a
    profile's height; the speed still pauses (0) while the UAV is off-centre above ``commit_height``."""
    join_max_speed: float = 0.75
    """With ``join_speed_gain``: the descent speed's cap [m/s] (the full profile's peak is ~0.75 m/s)."""
    join_radius: float = 0.0
    """With ``join_descent``: the horizontal error [m] within which a UAV under the hover point joins the descent
    and (with ``join_speed_gain``) within which its descent speed runs above ``commit_height``; 0: ``settle_radius``
    for the join and ``hold_radius`` for the pause. A wider radius labels a UAV that hovers slightly off-centre (a
    steady offset under wind and latency) with a descent that centres on the way down, not with a hold; in
    [0, ``abort_radius``)."""

    def __post_init__(self):
        for name, lo, hi, unit in (("join_speed", 0.0, 5.0, "m/s"), ("join_speed_gain", 0.0, 10.0, "1/s"),
                                   ("join_max_speed", 0.05, 5.0, "m/s")):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and lo <= v <= hi):
                raise ValueError(f"{name} must be in [{lo:g}, {hi:g}] {unit} (got {v!r})")
        if self.join_speed_gain > 0.0 and not (self.join_descent and self.join_speed > 0.0):
            raise ValueError("join_speed_gain > 0 needs join_descent=True and join_speed > 0 (the speed at the deck)")
        r = self.join_radius
        if isinstance(r, bool) or not (isinstance(r, (int, float)) and 0.0 <= r < self.abort_radius):
            raise ValueError(f"join_radius must be in [0, {self.abort_radius:g}) m, below abort_radius (got {r!r})")
        if r > 0.0 and not self.join_descent:
            raise ValueError("join_radius > 0 needs join_descent=True")

    @property
    def speed_by_height(self) -> bool:
        """Whether descents follow the height-set speed of ``join_speed_gain`` instead of a profile."""
        return self.join_speed_gain > 0.0


def quintic(s: torch.Tensor):
    """Smooth step ``10 s^3 - 15 s^4 + 6 s^5`` on [0, 1] and its first two derivatives in s."""
    s = s.clamp(0.0, 1.0)
    s2 = s * s
    y = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
    dy = 30.0 * s2 * (1.0 - s) ** 2
    ddy = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return y, dy, ddy


def quintic_inverse(y: torch.Tensor) -> torch.Tensor:
    """``s`` in [0, 1] where :func:`quintic` equals ``y`` (clamped to [0, 1]): 24 bisection steps of the monotone
    quintic, on the device."""
    y = y.clamp(0.0, 1.0)
    lo, hi = torch.zeros_like(y), torch.ones_like(y)
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        below = quintic(mid)[0] < y
        lo, hi = torch.where(below, mid, lo), torch.where(below, hi, mid)
    return 0.5 * (lo + hi)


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
        # the descent profile of each env: start height above the target [m] and duration [s]
        self.z_start = torch.full((num_envs,), self.p.hover_height, device=self.device)
        self.t_descent = torch.full((num_envs,), self.p.descent_time, device=self.device)

    def reset(self, mask: torch.Tensor | None = None) -> None:
        if mask is None:
            mask = torch.ones(self.n, dtype=torch.bool, device=self.device)
        mask = mask.to(self.device, torch.bool)
        self.phase = torch.where(mask, torch.full_like(self.phase, WAIT), self.phase)
        self.tau = torch.where(mask, torch.zeros_like(self.tau), self.tau)
        self.settled = torch.where(mask, torch.zeros_like(self.settled), self.settled)
        self.touch = torch.where(mask, torch.zeros_like(self.touch), self.touch)
        self.aborts = torch.where(mask, torch.zeros_like(self.aborts), self.aborts)
        self.z_start = torch.where(mask, torch.full_like(self.z_start, self.p.hover_height), self.z_start)
        self.t_descent = torch.where(mask, torch.full_like(self.t_descent, self.p.descent_time), self.t_descent)

    def profile(self, tau: torch.Tensor, z_start: torch.Tensor | float | None = None,
                t_descent: torch.Tensor | float | None = None):
        """Height above the target [m], its rate [m/s] and acceleration [m/s^2] along the descent at clock ``tau``
        [s]: a quintic from ``z_start`` (default ``hover_height``) to ``touchdown_depth`` below the target over
        ``t_descent`` seconds (default ``descent_time``)."""
        p = self.p
        z0 = p.hover_height if z_start is None else z_start
        T = p.descent_time if t_descent is None else t_descent
        span = z0 + p.touchdown_depth
        y, dy, ddy = quintic(tau / T)
        return z0 - span * y, -span * dy / T, -span * ddy / (T * T)

    def clock_at_height(self, z: torch.Tensor) -> torch.Tensor:
        """Descent clock ``tau`` [s] at which the full profile's height is ``z`` [m] above the target (clamped to
        the profile's range)."""
        p = self.p
        return quintic_inverse((p.hover_height - z) / (p.hover_height + p.touchdown_depth)) * p.descent_time

    def joined_duration(self, z0: torch.Tensor) -> torch.Tensor:
        """Duration [s] of a profile joined at ``z0`` [m] above the target (>= 0) that passes the target height at
        ``join_speed``: ``span * quintic'(s_deck) / join_speed``, ``s_deck`` where the quintic's height is 0."""
        p = self.p
        span = z0 + p.touchdown_depth
        _, dy, _ = quintic(quintic_inverse(z0 / span))
        return (span * dy / p.join_speed).clamp(min=self.dt)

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
        z_start = torch.where(start, torch.full_like(self.z_start, p.hover_height), self.z_start)
        t_descent = torch.where(start, torch.full_like(self.t_descent, p.descent_time), self.t_descent)
        if p.join_descent:  # already under the hover point and on the axis: descend from here
            join_radius = p.join_radius if p.join_radius > 0.0 else p.settle_radius
            join = (phase == APPROACH) & (e_xy < join_radius) & (pos[:, 2] < p.hover_height - p.settle_height_tol)
            phase = torch.where(join, torch.full_like(phase, DESCEND), phase)
            if p.speed_by_height:  # no profile or clock to set: the descent speed follows the height (below)
                pass
            elif p.join_speed > 0.0:  # a slow profile of its own from here
                z0 = pos[:, 2].clamp(min=0.0)
                z_start = torch.where(join, z0, z_start)
                t_descent = torch.where(join, self.joined_duration(z0), t_descent)
                tau = torch.where(join, torch.zeros_like(tau), tau)
            else:  # the full profile, at the clock of its own height
                tau = torch.where(join, self.clock_at_height(pos[:, 2]), tau)
            start = start | join  # the clock does not also advance on the joining step

        # DESCEND: pause the clock while off-centre, abort when far off-centre above the commit height
        z_d = pos[:, 2] if p.speed_by_height else self.profile(tau, z_start, t_descent)[0]
        descending = phase == DESCEND
        abort = descending & (e_xy > p.abort_radius) & (z_d > p.commit_height)
        phase = torch.where(abort, torch.full_like(phase, APPROACH), phase)
        self.aborts = self.aborts + abort.int()
        descending = phase == DESCEND
        hold_radius = p.join_radius if (p.join_radius > 0.0 and p.speed_by_height) else p.hold_radius
        run = descending & ((e_xy < hold_radius) | (z_d <= p.commit_height))
        tau = torch.where(run & ~start, torch.minimum(tau + dt, t_descent), tau)

        # touchdown
        if p.speed_by_height:  # no profile: its own height, falling at the speed its height sets (paused as the clock)
            speed = (p.join_speed + p.join_speed_gain * pos[:, 2].clamp(min=0.0)).clamp(max=p.join_max_speed)
            z_d, vz_d, az_d = pos[:, 2], torch.where(run, -speed, torch.zeros_like(speed)), torch.zeros_like(speed)
        else:
            z_d, vz_d, az_d = self.profile(tau, z_start, t_descent)
        near = descending & (z_d < p.touchdown_window) & (pos[:, 2] < p.touchdown_tol) & (e_xy < p.touchdown_radius)
        if p.speed_by_height:  # on the deck, not still falling onto it: cut the motors only once stopped
            near = near & ((v_uav[:, 2] - v_platform[:, 2]).abs() < 0.5 * p.join_speed)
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
        self.z_start, self.t_descent = z_start, t_descent
        return p_d, v_d, a_d


__all__ = ["APPROACH", "DESCEND", "LANDED", "WAIT", "PHASES", "LandingPlanner", "PlannerParams", "quintic",
           "quintic_inverse"]
