"""Rotor model: action -> thrust command -> first-order motor lag -> body wrench in Newton's ``body_f``.

Per rotor i (body FLU frame, see :class:`uav_warp.params.QuadrotorParams` for numbering and spin):

* command: ``T_cmd = (clip(a, -1, 1) + 1) / 2 * T_max``  [N]
* motor lag, exact zero-order-hold discretisation over a substep ``dt``:
  ``T <- T_cmd + (T - T_cmd) * exp(-dt / tau)``, ``tau = tau_up`` if ``T_cmd > T`` else ``tau_down``;
  the result stays in [0, T_max] because T_cmd does.
* force ``T_i`` along body +z at the rotor hub ``r_i``; reaction torque ``-spin_i * (k_m/k_f) * T_i`` about
  body +z.
* linear drag ``F_b = -diag(c) (v_b - w_b)`` on the air-relative velocity (``w``: wind, :mod:`uav_warp.wind`) and
  angular drag ``tau_b = -c_w omega_b`` (body frame).

``T_max``, the motor lags, ``c`` and the centre of mass are per-env arrays, bundled as :class:`Airframe`
(:mod:`uav_warp.dynamics` draws them when dynamics randomisation is on); torques are about the env's centre of mass.

The kernel writes one world-frame wrench per drone into ``state.body_f`` as Newton's
``spatial_vector(force, torque)`` (linear first; torque about the COM, the body origin unless offset).
"""

from __future__ import annotations

import math

import warp as wp

from .bodies import BodyStates, FreeBodies
from .params import QuadrotorParams


@wp.struct
class RotorModel:
    """Device-side constants of the rotor model (built by :func:`make_rotor_model`)."""

    thrust_max: float  # [N]
    lag_up: float  # 1 - exp(-dt/tau_up) for one substep
    lag_down: float  # 1 - exp(-dt/tau_down) for one substep
    moment_ratio: float  # k_m / k_f [m]
    drag_linear: wp.vec3  # [N s/m], body axes
    drag_angular: float  # [N m s/rad]
    r1: wp.vec3  # rotor hub positions, body frame [m]
    r2: wp.vec3
    r3: wp.vec3
    r4: wp.vec3
    spin: wp.vec4  # +1 CCW seen from above, -1 CW


@wp.struct
class Airframe:
    """The airframe each env flies, (N, ...) arrays: the nominal one, or drawn at every reset by
    :mod:`uav_warp.dynamics` (``World`` holds them under the same names)."""

    thrust_max: wp.array2d[float]  # (N, 4) per-rotor maximum thrust [N]
    motor_lag: wp.array2d[float]  # (N, 2) per-substep rise / fall factors 1 - exp(-dt / tau)
    drag: wp.array[wp.vec3]  # linear drag per body axis [N s/m]
    com: wp.array[wp.vec3]  # centre of mass, body frame [m]
    hover_thrust: wp.array[float]  # per-rotor hover thrust of the env's mass [N]
    dyn_scale: wp.array2d[float]  # (N, 8) the drawn scales (uav_warp.dynamics.DYN_COLUMNS)


def make_rotor_model(p: QuadrotorParams, substep_dt: float) -> RotorModel:
    """Fill a :class:`RotorModel` for a physics substep of ``substep_dt`` seconds."""
    if not substep_dt > 0:
        raise ValueError(f"substep_dt must be > 0 s (got {substep_dt})")
    m = RotorModel()
    m.thrust_max = p.thrust_max
    m.lag_up = 1.0 - math.exp(-substep_dt / p.tau_up)
    m.lag_down = 1.0 - math.exp(-substep_dt / p.tau_down)
    m.moment_ratio = p.moment_ratio
    m.drag_linear = wp.vec3(*p.drag_linear)
    m.drag_angular = p.drag_angular
    r = p.rotor_positions()
    m.r1, m.r2, m.r3, m.r4 = (wp.vec3(*ri) for ri in r)
    m.spin = wp.vec4(*[float(s) for s in p.spin])
    return m


@wp.func
def action_to_thrust(a: float, thrust_max: float) -> float:
    """Linear map of an action in [-1, 1] (clipped) to a thrust command in [0, T_max] [N]."""
    return (wp.clamp(a, -1.0, 1.0) + 1.0) * 0.5 * thrust_max


@wp.func
def motor_lag(thrust: float, cmd: float, lag_up: float, lag_down: float) -> float:
    """One exact first-order step towards ``cmd`` with the rise or fall time constant."""
    lag = lag_down
    if cmd > thrust:
        lag = lag_up
    return thrust + (cmd - thrust) * lag


@wp.func
def step_motors(actions: wp.array2d[float], thrust: wp.array2d[float], e: int, thrust_max: wp.vec4, lag_up: float,
                lag_down: float) -> wp.vec4:
    """Advance env e's four motors one substep towards their commands (rotor i: maximum ``thrust_max[i]`` [N]);
    store and return the thrusts [N]."""
    t = wp.vec4()
    for i in range(4):
        ti = motor_lag(thrust[e, i], action_to_thrust(actions[e, i], thrust_max[i]), lag_up, lag_down)
        thrust[e, i] = ti
        t[i] = ti
    return t


@wp.func
def rotor_wrench_body(m: RotorModel, t: wp.vec4, com: wp.vec3):
    """Total thrust force and torque about the centre of mass ``com`` (body frame, relative to the body origin)
    of the four rotors, in the body frame (force [N], torque [N m])."""
    ez = wp.vec3(0.0, 0.0, 1.0)
    force = ez * (t[0] + t[1] + t[2] + t[3])
    torque = wp.cross(m.r1 - com, ez * t[0]) + wp.cross(m.r2 - com, ez * t[1]) + wp.cross(m.r3 - com, ez * t[2])
    torque = torque + wp.cross(m.r4 - com, ez * t[3])
    yaw = -m.moment_ratio * (m.spin[0] * t[0] + m.spin[1] * t[1] + m.spin[2] * t[2] + m.spin[3] * t[3])
    return force, torque + ez * yaw


@wp.kernel
def rotor_kernel(
    model: RotorModel,
    airframe: Airframe,
    actions: wp.array2d[float],
    air_vel: wp.array[wp.vec3],
    drone: FreeBodies,
    state: BodyStates,
    thrust: wp.array2d[float],
):
    """One substep of the rotor model for every env: update ``thrust`` (N, 4) [N] in place and write the
    drone's world-frame wrench into ``state.body_f``.

    Per env: the ``airframe`` (maximum thrusts, motor lags, linear drag per body axis, centre of mass) and the air
    velocity ``air_vel`` (N,) (world frame) [m/s] — the nominal airframe in still air unless dynamics randomisation
    or wind is on."""
    e = wp.tid()
    b = drone.body[e]
    tm = wp.vec4(airframe.thrust_max[e, 0], airframe.thrust_max[e, 1], airframe.thrust_max[e, 2],
                 airframe.thrust_max[e, 3])
    f_b, tau_b = rotor_wrench_body(model, step_motors(actions, thrust, e, tm, airframe.motor_lag[e, 0],
                                                      airframe.motor_lag[e, 1]), airframe.com[e])

    q = wp.transform_get_rotation(state.body_q[b])
    v_w = wp.spatial_top(state.body_qd[b]) - air_vel[e]
    w_w = wp.spatial_bottom(state.body_qd[b])
    v_b = wp.quat_rotate_inv(q, v_w)
    w_b = wp.quat_rotate_inv(q, w_w)
    f_b = f_b - wp.cw_mul(airframe.drag[e], v_b)
    tau_b = tau_b - model.drag_angular * w_b
    state.body_f[b] = wp.spatial_vector(wp.quat_rotate(q, f_b), wp.quat_rotate(q, tau_b))
