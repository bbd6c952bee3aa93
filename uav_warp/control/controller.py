"""``LeeEkfController``: the classical landing baseline on the corrupted ``policy`` observation.

Per control step, batched over envs on the env's device (no Python loop over envs, no host sync):

1. read the observation's named terms (``target_rel_pos``, ``lin_vel``, ``ang_vel``, ``quat`` of the
   :class:`~uav_warp.obs_layout.ObsLayout` it is given) in physical units; an all-zero vector is a dropped
   (flickered) frame;
2. own attitude and rates: the measured ones (``q`` normalised); in ``gated`` mode a dropped frame, or a held
   sample of the attitude or gyro sensor (bit-identical to the last frame's: the sensors sample and hold when
   they run slower than the control loop), is bridged by integrating the rigid-body equations with the moment
   the rotors were commanded to give (``naive`` mode takes the zeros at face value: identity attitude, zero
   rates);
3. the deck filter (:mod:`.ekf`): predict with the acceleration the rotors were commanded to give,
   update with ``d`` and ``v`` (``naive``: every frame; ``gated``: fresh samples of non-empty frames inside
   the gate);
4. the planner (:mod:`.planner`): approach -> hover above the deck -> descend -> motors off;
5. the Lee controller (:mod:`.lee`): thrust and moments -> X allocation -> rotor thrusts -> actions.

With ``disturbance_tau`` set, a disturbance observer adds what the model lacks: the filter's velocity correction
of each step, ``v_post - v_pred``, is integrated with gain ``1 / disturbance_tau`` into an estimate ``a_dist``
[m/s^2, world frame] of the acceleration no commanded thrust explains (wind drag, a mass or thrust error). The
filter predicts with ``a_cmd + a_dist`` and the position loop asks for ``m (a_d + g e3 - a_dist)``, so a steady
disturbance is cancelled with time constant ``disturbance_tau`` (integral action on the velocity error). It is off
by default (the baseline of the results tables). Its rotational half does the same for the body rates: the
measured rates minus those the rigid-body model predicted, integrated with the same gain, estimate an angular
acceleration ``alpha_dist`` [rad/s^2, body frame] (a centre-of-mass offset, unequal rotors); the model predicts
with it and the attitude loop subtracts ``J alpha_dist`` from its moment.

With ``delay`` set (a function giving each env's observation delay ``L`` in control steps), the controller knows
that its observation was measured ``L`` steps ago: attitude and deck filter run at the measurement's time (each
predict uses the wrench and acceleration the rotors gave ``L`` steps ago, kept in a ring of the last
``max_delay`` steps), and their estimates are carried forward ``L`` steps with the rotors' last ``L`` wrenches
before the planner and the Lee controller use them (the usual forward prediction of a flight stack with a known
sensor delay). ``delay`` returning zeros is the undelayed controller.

The controller keeps an internal copy of the first-order motor model (the same time constants as
the simulator's rotors) so that its predictions use the thrust the rotors really produce.
"""

from __future__ import annotations

import math
from dataclasses import replace

import torch

from uav_warp.obs_layout import ObsLayout
from uav_warp.params import GRAVITY, QuadrotorParams

from .ekf import EkfParams, RelativeDeckEkf
from .held import HeldSamples
from .lee import LeeController, LeeGains, quat_mul, quat_normalize, quat_to_rotmat, yaw_of_rotmat
from .planner import LANDED, WAIT, LandingPlanner, PlannerParams

ALPHA_LIMIT = 20.0
"""Bound of each component of the estimated disturbance angular acceleration [rad/s^2] (a 1 cm centre-of-mass
offset of the nominal airframe at hover gives ~9 rad/s^2 about roll and pitch)."""

REQUIRED_TERMS = ("target_rel_pos", "lin_vel", "ang_vel", "quat")
"""Observation terms the controller reads: deck target minus UAV position [m] and UAV velocity [m/s] in an
inertial z-up frame, body angular velocity [rad/s], attitude quaternion (x, y, z, w) in that frame."""


class LeeEkfController:
    """Batched Lee-EKF landing controller.

    Args:
        quad: the airframe (mass, inertia, rotor geometry and motor time constants of the model).
        layout: the layout of the observation vector it is given (see :data:`REQUIRED_TERMS`).
        num_envs: batch size N.
        device: torch device of the observations and actions.
        mode: ``"naive"`` (every frame is a measurement) or ``"gated"`` (empty frames and gate
            failures are skipped).
        dt: control period [s]; the env's.
        noise_ratio: proportional noise ratio assumed by the filter; None: ``ekf_params.noise_ratio``.
        gains, ekf_params, planner_params: override the defaults of the three parts.
        obs_group: the observation group it reads from a TensorDict: ``"policy"`` (the corrupted observation the
            policy gets) or ``"critic"`` (its first ``layout.dim`` columns: the same terms, clean and undelayed; a
            privileged controller that sees the true state).
        disturbance_tau: time constant [s] of the disturbance observer (see the module docstring), in [0.05, 10];
            None: no observer.
        disturbance_limit: largest norm of the estimated disturbance acceleration [m/s^2], in (0, 9.81].
        delay: ``() -> (N,)`` integer tensor: each env's observation delay [control steps] this step, in
            [0, max_delay]; None: the observation is taken as current.
        max_delay: the longest delay ``delay`` returns [control steps] (the depth of the wrench ring).
    """

    def __init__(self, quad: QuadrotorParams, layout: ObsLayout, num_envs: int, device: str | torch.device = "cpu",
                 mode: str = "naive", dt: float = 0.01, noise_ratio: float | None = None,
                 gains: LeeGains | None = None, ekf_params: EkfParams | None = None,
                 planner_params: PlannerParams | None = None, obs_group: str = "policy",
                 disturbance_tau: float | None = None, disturbance_limit: float = 0.5 * GRAVITY,
                 delay=None, max_delay: int = 0):
        if delay is not None and not (isinstance(max_delay, int) and max_delay >= 1):
            raise ValueError(f"max_delay must be an integer >= 1 with a delay source (got {max_delay!r})")
        if disturbance_tau is not None and not (isinstance(disturbance_tau, (int, float))
                                                and 0.05 <= disturbance_tau <= 10.0):
            raise ValueError(f"disturbance_tau must be in [0.05, 10] s or None (got {disturbance_tau!r})")
        if not (isinstance(disturbance_limit, (int, float)) and 0.0 < disturbance_limit <= GRAVITY):
            raise ValueError(f"disturbance_limit must be in (0, {GRAVITY}] m/s^2 (got {disturbance_limit!r})")
        if obs_group not in ("policy", "critic"):
            raise ValueError(f"obs_group must be 'policy' or 'critic' (got {obs_group!r})")
        if not isinstance(quad, QuadrotorParams):
            raise TypeError(f"quad must be a QuadrotorParams (got {type(quad).__name__})")
        if not (0.0 < dt <= 0.05):
            raise ValueError(f"dt must be in (0, 0.05] s (got {dt})")
        layout.require(*REQUIRED_TERMS)
        self.quad = quad
        self.layout = layout
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.mode = mode
        self.obs_group = obs_group
        self.dt = float(dt)
        ekf_params = ekf_params or EkfParams()
        if noise_ratio is None:
            noise_ratio = ekf_params.noise_ratio
        ekf_params = replace(ekf_params, noise_ratio=float(noise_ratio))

        self.lee = LeeController(quad, gains, self.device)
        self.ekf = RelativeDeckEkf(num_envs, dt, ekf_params, mode, self.device)
        self.planner = LandingPlanner(num_envs, dt, planner_params, self.device)

        dev, f32 = self.device, torch.float32
        self.lag_up = 1.0 - math.exp(-dt / quad.tau_up)
        self.lag_down = 1.0 - math.exp(-dt / quad.tau_down)
        n = num_envs
        self.q = torch.zeros(n, 4, dtype=f32, device=dev)
        self.omega = torch.zeros(n, 3, dtype=f32, device=dev)
        self.motor = torch.zeros(n, 4, dtype=f32, device=dev)
        """Estimated actual rotor thrusts at the start of the coming step [N]."""
        self.wrench_applied = torch.zeros(n, 4, dtype=f32, device=dev)
        """Mean wrench [f, M] the rotors gave over the last step (the model's input)."""
        self.held = HeldSamples(n, 7, dev)
        """``[q, w]`` of the last non-empty frame, to recognise held samples (gated)."""
        self.disturbance_gain = 0.0 if disturbance_tau is None else 1.0 / float(disturbance_tau)
        self.disturbance_limit = float(disturbance_limit)
        self.a_dist = torch.zeros(n, 3, dtype=f32, device=dev)
        """Estimated disturbance acceleration [m/s^2, world frame] (zero without the observer)."""
        self.alpha_dist = torch.zeros(n, 3, dtype=f32, device=dev)
        """Estimated disturbance angular acceleration [rad/s^2, body frame] (zero without the observer)."""
        self.delay = delay
        self.max_delay = int(max_delay) if delay is not None else 0
        k = self.max_delay + 1
        self._wrench_ring = torch.zeros(n, k, 4, dtype=f32, device=dev)
        """Mean wrench of the last steps (index j: the step that ended j steps ago), with a delay source."""
        self._accel_ring = torch.zeros(n, k, 3, dtype=f32, device=dev)
        """World acceleration [m/s^2] the rotors gave over the same steps (without ``a_dist``)."""
        self.q_now = self.q
        self.omega_now = self.omega
        """Attitude and rates carried forward to the current step (= ``q``, ``omega`` without a delay)."""
        self._v_now = torch.zeros(n, 3, dtype=f32, device=dev)
        self._q_identity = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=f32, device=dev)
        self._hover_wrench = torch.tensor([4.0 * quad.hover_thrust, 0.0, 0.0, 0.0], dtype=f32, device=dev)
        self.reset()

    # -- interface ------------------------------------------------------------------------------------

    def reset(self, dones: torch.Tensor | None = None) -> None:
        """Re-initialise filter, planner and internal models of the envs where ``dones`` is True (all if None)."""
        if dones is None:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        else:
            mask = dones.to(self.device).bool().reshape(self.num_envs)
        self.ekf.reset(mask)
        self.planner.reset(mask)
        m = mask[:, None]
        hover = self.quad.hover_thrust
        self.q = torch.where(m, self._q_identity, self.q)
        self.omega = torch.where(m, torch.zeros_like(self.omega), self.omega)
        self.motor = torch.where(m, torch.full_like(self.motor, hover), self.motor)  # the env resets to hover
        self._motor_start = self.motor
        self.wrench_applied = torch.where(m, self._hover_wrench, self.wrench_applied)
        self.held.reset(mask)
        self.a_dist = torch.where(m, torch.zeros_like(self.a_dist), self.a_dist)
        self.alpha_dist = torch.where(m, torch.zeros_like(self.alpha_dist), self.alpha_dist)
        if self.delay is not None:
            self._wrench_ring = torch.where(m[:, :, None], self._hover_wrench, self._wrench_ring)
            self._accel_ring = torch.where(m[:, :, None], torch.zeros_like(self._accel_ring), self._accel_ring)
            self.q_now = torch.where(m, self.q, self.q_now)
            self.omega_now = torch.where(m, self.omega, self.omega_now)
            self._v_now = torch.where(m, torch.zeros_like(self._v_now), self._v_now)

    def __call__(self, obs) -> torch.Tensor:
        """``act`` on a TensorDict (its :attr:`obs_group`, as the evaluator passes it) or on the tensor."""
        if not isinstance(obs, torch.Tensor):
            obs = obs[self.obs_group][:, : self.layout.dim]
        return self.act(obs)

    @torch.no_grad()
    def act(self, policy_obs: torch.Tensor) -> torch.Tensor:
        """Actions (N, 4) in [-1, 1] for the policy observation (N, layout.dim) of this step."""
        o = policy_obs.to(self.device, torch.float32)
        L = self.layout
        d = L.unscale(o, "target_rel_pos")
        v = L.unscale(o, "lin_vel")
        w = L.unscale(o, "ang_vel")
        q = quat_normalize(L.unscale(o, "quat"))
        empty = (o == 0).all(1)
        if self.delay is not None:
            return self._act_delayed(d, v, w, q, empty)

        accel = self._applied_accel(quat_to_rotmat(self.q))  # over the last step, from last step's attitude
        valid = self._measure(d, v, w, q, empty, self.wrench_applied, accel)
        return self._control(self.ekf.r, self.ekf.v_platform, self.ekf.v_uav, valid, quat_to_rotmat(self.q),
                             self.omega)

    def _measure(self, d, v, w, q, empty, wrench: torch.Tensor, accel: torch.Tensor) -> torch.Tensor:
        """Attitude and deck filter at the measurement's time, one step on from the last: predicted with the mean
        ``wrench`` (N, 4) and world acceleration ``accel`` (N, 3) [m/s^2] the rotors gave over that step, then
        updated with the observation (the disturbance observer fed on the way); returns the filter's valid mask."""
        # own attitude: measurement, or (gated, dropped frame) the rigid body driven by the applied moment
        q_pred, w_pred = self._step_attitude(self.q, self.omega, wrench)
        use = self.ekf.usable(empty)
        use_q, use_w = use, use
        if self.mode == "gated":  # a held sample is no measurement
            use_q, use_w = self.held.fresh((q, w), use)
        if self.disturbance_gain > 0.0:
            self._observe_rotation(w - w_pred, use_w)
        self.q = torch.where(use_q[:, None], q, q_pred)
        self.omega = torch.where(use_w[:, None], w, w_pred)

        # deck filter (and the disturbance observer on its velocity correction)
        was_valid = self.ekf.initialized
        self.ekf.predict(accel + self.a_dist)
        v_pred = self.ekf.v_uav
        self.ekf.update(d, v, empty)
        valid = self.ekf.initialized
        if self.disturbance_gain > 0.0:
            self._observe_disturbance(self.ekf.v_uav - v_pred, was_valid & valid)
        return valid

    def _control(self, r, vp, vu, valid, R, omega) -> torch.Tensor:
        """Plan and control from the current estimates (relative coordinates: the UAV sits at -r from the target);
        advances the motor model and returns the actions."""
        p_d, v_d, a_d = self.planner.plan(r, vp, vu, valid)
        pos = torch.where(valid[:, None], -r, p_d)
        vel = torch.where(valid[:, None], vu, v_d)
        F = self.lee.force(pos, vel, R, p_d, v_d, a_d - self.a_dist)
        f, M, _ = self.lee.attitude(F, R, omega, yaw_of_rotmat(R))
        T = self.lee.allocate(f, M - self.lee.J * self.alpha_dist)
        T = torch.where((self.planner.phase == LANDED)[:, None], torch.zeros_like(T), T)

        self._advance_motors(T)
        return self.lee.thrust_to_action(T)

    def _act_delayed(self, d, v, w, q, empty) -> torch.Tensor:
        """``act`` for an observation measured ``delay()`` steps ago (see the module docstring)."""
        n = self.num_envs
        rows = torch.arange(n, device=self.device)
        lag = self.delay().to(self.device, torch.long).reshape(n).clamp(0, self.max_delay)
        # the step that just ended: its wrench, and the world acceleration it gave (current attitude and velocity)
        self._wrench_ring = torch.cat([self.wrench_applied[:, None], self._wrench_ring[:, :-1]], 1)
        accel = self._applied_accel(quat_to_rotmat(self.q_now), self._v_now)
        self._accel_ring = torch.cat([accel[:, None], self._accel_ring[:, :-1]], 1)

        # attitude and filter at the measurement's time, driven by the rotors of that time
        valid = self._measure(d, v, w, q, empty, self._wrench_ring[rows, lag], self._accel_ring[rows, lag])

        # carried forward over the delay with the rotors' wrenches since then
        r, vp, vu = self.ekf.r, self.ekf.v_platform, self.ekf.v_uav
        qn, wn = self.q, self.omega
        dt = self.dt
        for k in range(1, self.max_delay + 1):
            on = (lag >= k)[:, None]
            j = (lag - k).clamp_min(0)
            a = self._accel_ring[rows, j] + self.a_dist
            r = torch.where(on, r + dt * (vp - vu) - 0.5 * dt * dt * a, r)
            vu = torch.where(on, vu + dt * a, vu)
            q2, w2 = self._step_attitude(qn, wn, self._wrench_ring[rows, j])
            qn, wn = torch.where(on, q2, qn), torch.where(on, w2, wn)
        self.q_now, self.omega_now, self._v_now = qn, wn, torch.where(valid[:, None], vu, self._v_now)
        return self._control(r, vp, vu, valid, quat_to_rotmat(qn), wn)

    # -- internal models ------------------------------------------------------------------------------

    def _step_attitude(self, q: torch.Tensor, w: torch.Tensor, wrench: torch.Tensor):
        """One Euler step of ``J w' = M - w x J w - c w (+ J alpha_dist)`` and ``q' = q (1, w dt / 2)`` from
        attitude ``q`` (x, y, z, w) and body rates ``w`` [rad/s] under the wrench's moment ``M`` [N m]."""
        M = wrench[:, 1:]
        J = self.lee.J
        w_dot = (M - torch.cross(w, J * w, dim=1) - self.quad.drag_angular * w) / J + self.alpha_dist
        w_new = w + self.dt * w_dot
        w_mid = 0.5 * (w + w_new)
        dq = torch.cat([0.5 * self.dt * w_mid, torch.ones_like(w[:, :1])], 1)
        return quat_normalize(quat_mul(q, dq)), w_new

    def _applied_accel(self, R: torch.Tensor, v: torch.Tensor | None = None) -> torch.Tensor:
        """World acceleration [m/s^2] the applied thrust gave over the last step (attitude ``R``, velocity ``v``
        (default: the filter's estimate) with the airframe's linear drag)."""
        f = self.wrench_applied[:, 0:1]
        v = self.ekf.v_uav if v is None else v
        v_b = torch.einsum("nji,nj->ni", R, v)
        drag = torch.einsum("nij,nj->ni", R, self.lee.drag * v_b)
        a = (R[:, :, 2] * f - drag) / self.quad.mass - GRAVITY * self.lee.e3
        return torch.where(self.ekf.initialized[:, None], a, torch.zeros_like(a))

    def _observe_disturbance(self, dv: torch.Tensor, live: torch.Tensor) -> None:
        """Integrate the filter's velocity correction ``dv`` (N, 3) [m/s] of this step into ``a_dist`` where
        ``live`` (the filter ran before and after the step) and the UAV is not on the deck (motors off: the deck
        carries it); the norm is bounded by ``disturbance_limit``."""
        live = live & (self.planner.phase != LANDED)
        a = self.a_dist + self.disturbance_gain * dv
        a = a * (self.disturbance_limit / a.norm(dim=1, keepdim=True).clamp_min(1e-9)).clamp(max=1.0)
        self.a_dist = torch.where(live[:, None], a, self.a_dist)

    def _observe_rotation(self, dw: torch.Tensor, live: torch.Tensor) -> None:
        """Integrate the rate prediction error ``dw`` (N, 3) [rad/s] of a fresh gyro sample into ``alpha_dist``
        where ``live`` and the UAV flies (not on the deck, where contact torques act)."""
        live = live & self.ekf.initialized & (self.planner.phase != LANDED)
        a = self.alpha_dist + self.disturbance_gain * dw
        self.alpha_dist = torch.where(live[:, None], a.clamp(-ALPHA_LIMIT, ALPHA_LIMIT), self.alpha_dist)

    def applied(self, actions: torch.Tensor) -> None:
        """The actions (N, 4) in [-1, 1] the rotors were really given this step, where another pilot flew instead
        of this controller (teacher-student training): the internal motor model, and with it the next prediction,
        is re-advanced from the step's start with their thrusts ``(a + 1) / 2 T_max`` [N]."""
        self.motor = self._motor_start
        thrust = (actions.to(self.device, torch.float32).clamp(-1.0, 1.0) + 1.0) * (0.5 * self.quad.thrust_max)
        self._advance_motors(thrust)

    def _advance_motors(self, T_cmd: torch.Tensor) -> None:
        """Step the internal motor model towards the command; keep the mean wrench of the step."""
        self._motor_start = self.motor
        lag = torch.where(T_cmd > self.motor, self.lag_up, self.lag_down)
        new = self.motor + (T_cmd - self.motor) * lag
        self.wrench_applied = self.lee.wrench(0.5 * (self.motor + new))
        self.motor = new

    # -- introspection (tests, tools) -------------------------------------------------------------------

    @property
    def phase(self) -> torch.Tensor:
        """(N,) planner phase (see :data:`uav_warp.control.planner.PHASES`)."""
        return self.planner.phase

    @property
    def waiting(self) -> torch.Tensor:
        return self.planner.phase == WAIT


__all__ = ["LeeEkfController"]
