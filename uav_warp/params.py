"""Physical parameters of the quadrotor airframe and the Husky platform.

All quantities are SI (kg, m, s, N, rad). Frames: the world frame is Z-up; the quadrotor body frame is
FLU (x forward, y left, z up), with its origin at the centre of mass. The Husky body frame is also FLU,
with its origin on the ground plane below the centre of its footprint.

Defaults live in code, each with a source in its docstring, so an installed package needs no data files.
Both dataclasses also load from TOML files (``QuadrotorParams.from_file("my_airframe.toml")``): the
repository's ``assets/x500.toml`` and ``assets/husky.toml`` hold the defaults as editable examples.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2], along world -z (Newton's default)."""


def _load_toml(cls, path: str | Path, section: str):
    path = Path(path)
    with path.open("rb") as f:
        data = tomllib.load(f)
    data = data.get(section, data)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{path}: unknown {cls.__name__} keys {unknown}; valid keys: {sorted(names)}")
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return cls(**kwargs)


def _require(cond: bool, name: str, valid: str, value) -> None:
    if not cond:
        raise ValueError(f"{name} must be {valid} (got {value!r})")


@dataclass(frozen=True)
class QuadrotorParams:
    """X-configuration quadrotor (X500-class by default).

    Rotor numbering (seen from above, body FLU frame): 1 front-right (+x, -y), 2 front-left (+x, +y),
    3 rear-left (-x, +y), 4 rear-right (-x, -y). Rotors 1 and 3 spin counter-clockwise seen from above
    (spin +1, rotor angular velocity along body +z), rotors 2 and 4 clockwise (spin -1). The reaction
    torque of rotor i on the airframe is ``-spin_i * (k_m / k_f) * T_i`` about body +z: a CCW rotor yaws
    the airframe clockwise.
    """

    mass: float = 2.0
    """Total mass [kg]. Source: PX4 gz ``x500`` model base_link mass 2.0 kg (Holybro X500 V2 with battery)."""
    inertia: tuple[float, float, float] = (0.02167, 0.02167, 0.04)
    """Principal moments (Ixx, Iyy, Izz) about the COM in the body frame [kg m^2]. Source: PX4 gz ``x500``."""
    arm_length: float = 0.25
    """Distance from the COM to each rotor axis [m]. Source: X500 wheelbase 500 mm."""
    rotor_height: float = 0.03
    """Height of the rotor discs above the COM [m] (body +z)."""
    spin: tuple[int, int, int, int] = (1, -1, 1, -1)
    """Spin direction of rotors 1..4 about body +z (+1 = counter-clockwise seen from above)."""
    thrust_max: float = 14.7
    """Maximum thrust per rotor [N]. 4 * 14.7 N / (2.0 kg * 9.81) = 3.0 thrust-to-weight, the middle of the
    2.5-3.5 band of X500-class airframes (X500 V2 2216-920KV motors with 10x4.5 props on 4S are rated ~1.5 kg each)."""
    tau_up: float = 0.0125
    """Motor time constant for rising thrust [s]. Source: PX4 gz ``x500`` ``timeConstantUp``."""
    tau_down: float = 0.025
    """Motor time constant for falling thrust [s]. Source: PX4 gz ``x500`` ``timeConstantDown``."""
    moment_ratio: float = 0.016
    """Rotor drag-torque to thrust ratio k_m / k_f [m]. Source: PX4 gz ``x500`` ``momentConstant``."""
    drag_linear: tuple[float, float, float] = (0.25, 0.25, 0.35)
    """Linear aerodynamic drag per body axis [N s/m]: F_body = -diag(c) v_body. Order of magnitude of the
    rotor-drag coefficients identified for ~2 kg quadrotors (Faessler et al., RA-L 2018)."""
    drag_angular: float = 0.005
    """Angular drag [N m s/rad]: tau_body = -c * omega_body (small rotor-damping term)."""
    body_half_extents: tuple[float, float, float] = (0.10, 0.10, 0.04)
    """Collision box of the central frame, half extents (x, y, z) [m], centred at the COM."""
    gear_height: float = 0.12
    """Distance from the COM down to the bottom of the landing gear [m]."""
    skid_half_length: float = 0.12
    """Half length of each landing-gear skid along body x [m]."""
    skid_offset_y: float = 0.10
    """Lateral offset of the two skids from the body x axis [m]."""
    skid_radius: float = 0.01
    """Radius of the skid capsules [m]."""

    def __post_init__(self) -> None:
        _require(self.mass > 0, "QuadrotorParams.mass", "> 0 kg", self.mass)
        _require(len(self.inertia) == 3 and all(i > 0 for i in self.inertia), "QuadrotorParams.inertia",
                 "three positive principal moments [kg m^2]", self.inertia)
        ixx, iyy, izz = self.inertia
        _require(ixx + iyy >= izz and iyy + izz >= ixx and izz + ixx >= iyy, "QuadrotorParams.inertia",
                 "a physically valid tensor (triangle inequality)", self.inertia)
        _require(self.arm_length > 0, "QuadrotorParams.arm_length", "> 0 m", self.arm_length)
        _require(len(self.spin) == 4 and sorted(self.spin) == [-1, -1, 1, 1], "QuadrotorParams.spin",
                 "two +1 and two -1 entries", self.spin)
        _require(self.thrust_max > 0, "QuadrotorParams.thrust_max", "> 0 N", self.thrust_max)
        _require(self.tau_up > 0 and self.tau_down > 0, "QuadrotorParams.tau_up/tau_down", "> 0 s",
                 (self.tau_up, self.tau_down))
        _require(self.moment_ratio >= 0, "QuadrotorParams.moment_ratio", ">= 0 m", self.moment_ratio)
        _require(all(c >= 0 for c in self.drag_linear) and self.drag_angular >= 0, "QuadrotorParams.drag_*",
                 ">= 0", (self.drag_linear, self.drag_angular))
        _require(self.gear_height > self.skid_radius > 0, "QuadrotorParams.gear_height",
                 "> skid_radius > 0 m", (self.gear_height, self.skid_radius))

    @property
    def weight(self) -> float:
        """Weight m g [N]."""
        return self.mass * GRAVITY

    @property
    def hover_thrust(self) -> float:
        """Per-rotor thrust that balances gravity, m g / 4 [N]."""
        return self.weight / 4.0

    @property
    def hover_action(self) -> float:
        """The rotor command in [-1, 1] whose thrust (a + 1) / 2 * thrust_max is the hover thrust."""
        return 2.0 * self.hover_thrust / self.thrust_max - 1.0

    @property
    def thrust_to_weight(self) -> float:
        return 4.0 * self.thrust_max / self.weight

    def rotor_positions(self) -> list[tuple[float, float, float]]:
        """Rotor hub positions in the body frame [m], rotors 1..4 (see class docstring)."""
        a = self.arm_length / math.sqrt(2.0)
        h = self.rotor_height
        return [(a, -a, h), (a, a, h), (-a, a, h), (-a, -a, h)]

    def gear_points(self) -> list[tuple[float, float, float]]:
        """The four lowest points of the landing gear (skid ends) in the body frame [m]."""
        x, y, z = self.skid_half_length, self.skid_offset_y, -self.gear_height
        return [(x, -y, z), (x, y, z), (-x, y, z), (-x, -y, z)]

    @classmethod
    def from_file(cls, path: str | Path) -> QuadrotorParams:
        """Load from a TOML file (a ``[quadrotor]`` table or top-level keys)."""
        return _load_toml(cls, path, "quadrotor")

    def replace(self, **changes) -> QuadrotorParams:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class HuskyParams:
    """Clearpath Husky A200 as a kinematic platform with a flat landing deck on top.

    Source for dimensions and speed: Clearpath Husky A200 datasheet (990 x 670 x 390 mm overall,
    max speed 1.0 m/s); the reference task: base 0.99 x 0.57 x 0.25 m, top plate 0.73 x 0.57 m at z ~= 0.377 m,
    trajectories at most 0.98 m/s (2.2 mph).
    """

    mass: float = 50.0
    """Mass [kg] (datasheet 50 kg). Kinematic, but Newton needs a positive mass."""
    base_size: tuple[float, float, float] = (0.99, 0.57, 0.25)
    """Chassis box full size (length x, width y, height z) [m]."""
    base_bottom: float = 0.10
    """Height of the chassis bottom above the ground [m] (ground clearance)."""
    deck_size: tuple[float, float] = (0.73, 0.57)
    """Landing deck (top plate) full size (length x, width y) [m]."""
    deck_height: float = 0.377
    """Height of the deck's top surface above the ground [m]."""
    wheel_radius: float = 0.165
    """Wheel radius [m] (visual only; the platform is kinematic)."""
    max_speed: float = 0.98
    """Largest speed any scripted trajectory may reach [m/s] (2.2 mph)."""

    def __post_init__(self) -> None:
        _require(self.mass > 0, "HuskyParams.mass", "> 0 kg (Newton kinematic bodies need mass)", self.mass)
        _require(all(s > 0 for s in self.base_size), "HuskyParams.base_size", "positive", self.base_size)
        _require(self.deck_height > self.base_bottom + self.base_size[2], "HuskyParams.deck_height",
                 "above the chassis top", self.deck_height)
        _require(0 < self.max_speed <= 2.0, "HuskyParams.max_speed", "in (0, 2] m/s", self.max_speed)

    @property
    def deck_thickness(self) -> float:
        """Thickness of the deck plate sitting on the chassis [m]."""
        return self.deck_height - (self.base_bottom + self.base_size[2])

    @classmethod
    def from_file(cls, path: str | Path) -> HuskyParams:
        """Load from a TOML file (a ``[husky]`` table or top-level keys)."""
        return _load_toml(cls, path, "husky")

    def replace(self, **changes) -> HuskyParams:
        return dataclasses.replace(self, **changes)


def default_quadrotor() -> QuadrotorParams:
    """The X500 airframe (the dataclass defaults; ``assets/x500.toml`` holds the same values)."""
    return QuadrotorParams()


def default_husky() -> HuskyParams:
    """The Husky platform (the dataclass defaults; ``assets/husky.toml`` holds the same values)."""
    return HuskyParams()


__all__ = ["GRAVITY", "QuadrotorParams", "HuskyParams", "default_quadrotor", "default_husky"]
