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
    """

    def __init__(self, quad: QuadrotorParams, layout: ObsLayout, num_envs: int, device: str | torch.device = "cpu",
                 mode: str = "naive", dt: float = 0.01, noise_ratio: float | None = None,
                 gains: LeeGains | None = None, ekf_params: EkfParams | None = None,
                 planner_params: PlannerParams | None = None, obs_group: str = "policy"):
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

        # own attitude: measurement, or (gated, dropped frame) the rigid body driven by the applied moment
        R_prev = quat_to_rotmat(self.q)
        q_pred, w_pred = self._predict_attitude()
        use = self.ekf.usable(empty)
        use_q, use_w = use, use
        if self.mode == "gated":  # a held sample is no measurement
            use_q, use_w = self.held.fresh((q, w), use)
        self.q = torch.where(use_q[:, None], q, q_pred)
        self.omega = torch.where(use_w[:, None], w, w_pred)
        R = quat_to_rotmat(self.q)

        # deck filter
        self.ekf.step(d, v, empty, self._applied_accel(R_prev))
        valid = self.ekf.initialized
        r, vp, vu = self.ekf.r, self.ekf.v_platform, self.ekf.v_uav

        # plan and control (relative coordinates: the UAV sits at -r from the target)
        p_d, v_d, a_d = self.planner.plan(r, vp, vu, valid)
        pos = torch.where(valid[:, None], -r, p_d)
        vel = torch.where(valid[:, None], vu, v_d)
        T = self.lee(pos, vel, R, self.omega, p_d, v_d, a_d, yaw_of_rotmat(R))
        T = torch.where((self.planner.phase == LANDED)[:, None], torch.zeros_like(T), T)

        self._advance_motors(T)
        return self.lee.thrust_to_action(T)

    # -- internal models ------------------------------------------------------------------------------

    def _predict_attitude(self):
        """One Euler step of ``J w' = M - w x J w - c w`` and ``q' = q (1, w dt / 2)``."""
        w = self.omega
        M = self.wrench_applied[:, 1:]
        J = self.lee.J
        w_dot = (M - torch.cross(w, J * w, dim=1) - self.quad.drag_angular * w) / J
        w_new = w + self.dt * w_dot
        w_mid = 0.5 * (w + w_new)
        dq = torch.cat([0.5 * self.dt * w_mid, torch.ones_like(w[:, :1])], 1)
        return quat_normalize(quat_mul(self.q, dq)), w_new

    def _applied_accel(self, R: torch.Tensor) -> torch.Tensor:
        """World acceleration [m/s^2] the applied thrust gave over the last step (attitude ``R``,
        velocity estimate with the airframe's linear drag)."""
        f = self.wrench_applied[:, 0:1]
        v = self.ekf.v_uav
        v_b = torch.einsum("nji,nj->ni", R, v)
        drag = torch.einsum("nij,nj->ni", R, self.lee.drag * v_b)
        a = (R[:, :, 2] * f - drag) / self.quad.mass - GRAVITY * self.lee.e3
        return torch.where(self.ekf.initialized[:, None], a, torch.zeros_like(a))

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
