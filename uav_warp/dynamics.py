"""Dynamics randomisation: a per-env airframe drawn at every reset, on the device (off by default).

Each env that starts an episode draws, uniformly and independently from its own random stream
(:data:`uav_warp.rng.STREAM_DYNAMICS`), scales of the nominal :class:`~uav_warp.params.QuadrotorParams`:

* ``mass_scale`` s_m: mass ``m * s_m``, written into the Newton model (``body_mass`` / ``body_inv_mass``) of
  the env's world;
* ``inertia_scale`` s_I: principal inertia ``diag(I) * s_I`` (``body_inertia`` / ``body_inv_inertia``);
* ``thrust_scale`` s_1..s_4, one per rotor (motor and propeller spread): ``T_max,i = T_max * s_i``;
* ``motor_tau_scale`` s_tau: both motor time constants ``tau_up * s_tau``, ``tau_down * s_tau``;
* ``drag_scale`` s_d: linear drag ``c * s_d`` (all three body axes);
* ``com_offset`` (o_x, o_y, o_z): the centre of mass moves by ``U(-o, o)`` per body axis [m] (``body_com``); the
  rotor torques are taken about it.

The rotors of a reset env start at its own hover thrust ``m s_m g / 4`` (clipped to its weakest rotor's
maximum). A draw whose four rotors could not lift the drawn mass is a configuration error
(:meth:`DynamicsCfg.validate` checks the worst case).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .bodies import BodyInertials, FreeBodies
from .params import GRAVITY, QuadrotorParams
from .rotors import Airframe, make_rotor_model

DYN_COLUMNS = ("mass_scale", "inertia_scale", "thrust_scale_1", "thrust_scale_2", "thrust_scale_3", "thrust_scale_4",
               "motor_tau_scale", "drag_scale")
"""Columns of the per-env scale array ``World.dyn_scale`` (N, 8); all 1 for the nominal airframe."""


def _check_range(name: str, rng: tuple[float, float], lo: float, hi: float) -> None:
    a, b = rng
    if not (lo <= a <= b <= hi):
        raise ValueError(f"DynamicsCfg.{name} must satisfy {lo} <= min <= max <= {hi} (got {rng})")


@dataclass
class DynamicsCfg:
    """Ranges of the per-env airframe draw (uniform; scales are dimensionless, offsets in m). Off by default."""

    enabled: bool = False
    """Draw a new airframe for every env at every reset (False: every env flies the nominal airframe)."""
    mass_scale: tuple[float, float] = (0.8, 1.2)
    """Mass scale range (payload and battery spread)."""
    inertia_scale: tuple[float, float] = (0.8, 1.2)
    """Principal-inertia scale range (one draw for all three axes)."""
    thrust_scale: tuple[float, float] = (0.9, 1.1)
    """Per-rotor maximum-thrust scale range (independent draws for the four rotors)."""
    motor_tau_scale: tuple[float, float] = (0.75, 1.5)
    """Motor time-constant scale range (one draw scales the rise and the fall constants)."""
    drag_scale: tuple[float, float] = (0.5, 1.5)
    """Linear-drag scale range."""
    com_offset: tuple[float, float, float] = (0.01, 0.01, 0.005)
    """Largest centre-of-mass offset per body axis (x, y, z) [m]; drawn uniformly in [-o, o]."""

    def validate(self, quad: QuadrotorParams | None = None) -> None:
        """``ValueError`` naming the first range out of bounds; with ``quad``, also when the heaviest draw with
        the weakest rotors could not hover (thrust-to-weight <= 1.1)."""
        _check_range("mass_scale", self.mass_scale, 0.1, 5.0)
        _check_range("inertia_scale", self.inertia_scale, 0.1, 5.0)
        _check_range("thrust_scale", self.thrust_scale, 0.1, 5.0)
        _check_range("motor_tau_scale", self.motor_tau_scale, 0.1, 10.0)
        _check_range("drag_scale", self.drag_scale, 0.0, 10.0)
        if not all(0.0 <= o <= 0.1 for o in self.com_offset):
            raise ValueError(f"DynamicsCfg.com_offset must be in [0, 0.1] m per axis (got {self.com_offset})")
        if quad is not None and self.enabled:
            twr = 4.0 * quad.thrust_max * self.thrust_scale[0] / (quad.weight * self.mass_scale[1])
            if twr <= 1.1:
                raise ValueError(f"DynamicsCfg: the heaviest airframe (mass_scale {self.mass_scale[1]}) with the "
                                 f"weakest rotors (thrust_scale {self.thrust_scale[0]}) has thrust-to-weight "
                                 f"{twr:.2f}; it must be > 1.1")

    @classmethod
    def fixed(cls, mass_scale: float = 1.0) -> DynamicsCfg:
        """Every env flies one airframe: ``mass_scale`` times the nominal mass and inertia, nothing else changed
        (the mass-error sweeps)."""
        return cls(enabled=True, mass_scale=(mass_scale, mass_scale), inertia_scale=(mass_scale, mass_scale),
                   thrust_scale=(1.0, 1.0), motor_tau_scale=(1.0, 1.0), drag_scale=(1.0, 1.0),
                   com_offset=(0.0, 0.0, 0.0))


@wp.struct
class DynamicsParams:
    """Device constants of the draw: the ranges and the nominal airframe."""

    mass_lo: float
    mass_hi: float
    inertia_lo: float
    inertia_hi: float
    thrust_lo: float
    thrust_hi: float
    tau_lo: float
    tau_hi: float
    drag_lo: float
    drag_hi: float
    com: wp.vec3
    mass: float  # nominal [kg]
    inertia: wp.vec3  # nominal principal moments [kg m^2]
    thrust_max: float  # nominal [N]
    tau_up: float  # nominal [s]
    tau_down: float
    drag: wp.vec3  # nominal [N s/m]
    substep_dt: float  # [s]
    gravity: float  # [m/s^2]
    lag_up: float  # nominal per-substep motor factors and hover thrust, as the host computes them
    lag_down: float
    hover_thrust: float  # [N]


def make_dynamics_params(cfg: DynamicsCfg, quad: QuadrotorParams, substep_dt: float) -> DynamicsParams:
    p = DynamicsParams()
    p.mass_lo, p.mass_hi = cfg.mass_scale
    p.inertia_lo, p.inertia_hi = cfg.inertia_scale
    p.thrust_lo, p.thrust_hi = cfg.thrust_scale
    p.tau_lo, p.tau_hi = cfg.motor_tau_scale
    p.drag_lo, p.drag_hi = cfg.drag_scale
    p.com = wp.vec3(*cfg.com_offset)
    p.mass = quad.mass
    p.inertia = wp.vec3(*quad.inertia)
    p.thrust_max = quad.thrust_max
    p.tau_up, p.tau_down = quad.tau_up, quad.tau_down
    p.drag = wp.vec3(*quad.drag_linear)
    p.substep_dt = substep_dt
    p.gravity = GRAVITY
    nominal = nominal_rows(quad, substep_dt, 1)
    p.lag_up, p.lag_down = (float(x) for x in nominal["motor_lag"][0])
    p.hover_thrust = float(nominal["hover_thrust"][0])
    return p


def nominal_rows(quad: QuadrotorParams, substep_dt: float, num_envs: int) -> dict[str, np.ndarray]:
    """Host values of the per-env airframe arrays for the nominal airframe (what every env flies when the
    randomisation is off): ``thrust_max`` (N, 4) [N], ``motor_lag`` (N, 2) (1 - exp(-h / tau_up), ... / tau_down)
    per substep h, ``drag`` (N, 3) [N s/m], ``com`` (N, 3) [m], ``hover_thrust`` (N,) [N], ``dyn_scale`` (N, 8)."""
    n = num_envs
    rotor = make_rotor_model(quad, substep_dt)
    lag = (rotor.lag_up, rotor.lag_down)
    return {
        "thrust_max": np.full((n, 4), quad.thrust_max, np.float32),
        "motor_lag": np.tile(np.asarray(lag, np.float32), (n, 1)),
        "drag": np.tile(np.asarray(quad.drag_linear, np.float32), (n, 1)),
        "com": np.zeros((n, 3), np.float32),
        "hover_thrust": np.full(n, quad.hover_thrust, np.float32),
        "dyn_scale": np.ones((n, len(DYN_COLUMNS)), np.float32),
    }


@wp.kernel
def draw_dynamics_kernel(
    p: DynamicsParams,
    mask: wp.array[wp.bool],
    rng: wp.array[wp.uint32],
    drone: FreeBodies,
    airframe: Airframe,
    model: BodyInertials,
):
    """Draw a new airframe for the envs flagged in ``mask`` and write it into the per-env ``airframe`` arrays and
    the Newton ``model``'s body arrays of their drones (see the module docstring)."""
    e = wp.tid()
    if not mask[e]:
        return
    s = rng[e]
    sm = wp.randf(s, p.mass_lo, p.mass_hi)
    si = wp.randf(s, p.inertia_lo, p.inertia_hi)
    weakest = float(1.0e9)
    for i in range(4):
        st = wp.randf(s, p.thrust_lo, p.thrust_hi)
        airframe.dyn_scale[e, 2 + i] = st
        airframe.thrust_max[e, i] = p.thrust_max * st
        weakest = wp.min(weakest, p.thrust_max * st)
    stau = wp.randf(s, p.tau_lo, p.tau_hi)
    sd = wp.randf(s, p.drag_lo, p.drag_hi)
    c = wp.vec3(wp.randf(s, -p.com[0], p.com[0]), wp.randf(s, -p.com[1], p.com[1]), wp.randf(s, -p.com[2], p.com[2]))
    rng[e] = s

    airframe.dyn_scale[e, 0] = sm
    airframe.dyn_scale[e, 1] = si
    airframe.dyn_scale[e, 6] = stau
    airframe.dyn_scale[e, 7] = sd
    # a scale of exactly 1 keeps the host's nominal constants bit for bit (mass_1.0 flies as the nominal airframe)
    airframe.motor_lag[e, 0] = wp.where(stau == 1.0, p.lag_up, 1.0 - wp.exp(-p.substep_dt / (p.tau_up * stau)))
    airframe.motor_lag[e, 1] = wp.where(stau == 1.0, p.lag_down, 1.0 - wp.exp(-p.substep_dt / (p.tau_down * stau)))
    airframe.drag[e] = p.drag * sd
    airframe.com[e] = c
    m = p.mass * sm
    airframe.hover_thrust[e] = wp.min(wp.where(sm == 1.0, p.hover_thrust, 0.25 * m * p.gravity), weakest)

    b = drone.body[e]
    model.mass[b] = m
    model.inv_mass[b] = 1.0 / m
    inertia = p.inertia * si
    model.inertia[b] = wp.mat33(inertia[0], 0.0, 0.0, 0.0, inertia[1], 0.0, 0.0, 0.0, inertia[2])
    model.inv_inertia[b] = wp.mat33(1.0 / inertia[0], 0.0, 0.0, 0.0, 1.0 / inertia[1], 0.0, 0.0, 0.0,
                                    1.0 / inertia[2])
    model.com[b] = c


__all__ = ["DYN_COLUMNS", "DynamicsCfg", "DynamicsParams", "draw_dynamics_kernel", "make_dynamics_params",
           "nominal_rows"]
