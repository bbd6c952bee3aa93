"""Per-env contact and landing events, computed geometrically from the state (solver-agnostic).

* ``on_deck``: a landing-gear point (skid end, :meth:`QuadrotorParams.gear_points`) lies inside the deck
  footprint (deck frame, plus ``footprint_margin``) and within ``contact_tol`` above the deck surface.
* ``ground``: a gear point or a rotor hub is within ``ground_tol`` of the ground (z = 0) — a crash.
* ``landed``: ``on_deck`` and the UAV body origin is within ``landing_radius`` of the deck target, the
  point where the body origin sits when the UAV rests at the deck centre (deck top + gear height).
* ``nonfinite``: the UAV pose or velocity holds NaN or inf.

The platform state is re-evaluated from its trajectory at the env time, so the deck target matches
the instant of the UAV state exactly.
"""

from __future__ import annotations

import warp as wp

from .bodies import BodyStates, FreeBodies, body_pose, body_twist
from .params import HuskyParams, QuadrotorParams
from .trajectories import PlatformTrack, TrajectoryArrays, platform_now

DECK_COLUMNS = ("x", "y", "vx", "vy", "heading", "yaw_rate")
"""Columns of the per-env platform row ``deck[e]`` (world frame; m, m/s, rad, rad/s), written by
:func:`events_kernel` and read through :func:`deck_position` / :func:`deck_velocity` / :func:`deck_heading` /
:func:`deck_yaw_rate`."""

EVENT_ON_DECK = wp.constant(1)
EVENT_GROUND = wp.constant(2)
EVENT_LANDED = wp.constant(4)
EVENT_NONFINITE = wp.constant(8)


@wp.struct
class EventGeometry:
    """Device constants for :func:`compute_events` (lengths in metres)."""

    deck_half: wp.vec2  # half length/width of the deck footprint
    deck_height: float  # deck top above ground
    target_height: float  # deck target above ground (deck top + gear height)
    contact_tol: float
    ground_tol: float
    footprint_margin: float
    landing_radius: float
    g1: wp.vec3  # gear points, body frame
    g2: wp.vec3
    g3: wp.vec3
    g4: wp.vec3
    r1: wp.vec3  # rotor hubs, body frame
    r2: wp.vec3
    r3: wp.vec3
    r4: wp.vec3


def make_event_geometry(
    quad: QuadrotorParams,
    husky: HuskyParams,
    landing_radius: float = 0.2,
    contact_tol: float = 0.02,
    ground_tol: float = 0.02,
    footprint_margin: float = 0.0,
) -> EventGeometry:
    g = EventGeometry()
    g.deck_half = wp.vec2(0.5 * husky.deck_size[0], 0.5 * husky.deck_size[1])
    g.deck_height = husky.deck_height
    g.target_height = husky.deck_height + quad.gear_height
    g.contact_tol = contact_tol
    g.ground_tol = ground_tol
    g.footprint_margin = footprint_margin
    g.landing_radius = landing_radius
    g.g1, g.g2, g.g3, g.g4 = (wp.vec3(*p) for p in quad.gear_points())
    g.r1, g.r2, g.r3, g.r4 = (wp.vec3(*p) for p in quad.rotor_positions())
    return g


@wp.func
def is_finite_transform(x: wp.transform, v: wp.spatial_vector) -> bool:
    ok = True
    for i in range(7):
        ok = ok and wp.isfinite(x[i])
    for i in range(6):
        ok = ok and wp.isfinite(v[i])
    return ok


@wp.func
def gear_on_deck(geo: EventGeometry, point_w: wp.vec3, deck_pos: wp.vec3, cos_h: float, sin_h: float) -> bool:
    d = point_w - deck_pos
    x = cos_h * d[0] + sin_h * d[1]
    y = -sin_h * d[0] + cos_h * d[1]
    h = d[2] - geo.deck_height
    inside_x = wp.abs(x) <= geo.deck_half[0] + geo.footprint_margin
    inside_y = wp.abs(y) <= geo.deck_half[1] + geo.footprint_margin
    inside = inside_x and inside_y
    return inside and h <= geo.contact_tol and h >= -0.05


@wp.func
def deck_point_velocity(deck_pos: wp.vec3, deck_vel: wp.vec3, yaw_rate: float, point: wp.vec3) -> wp.vec3:
    """Velocity of the deck material point under ``point`` (rigid planar motion) [m/s]."""
    return deck_vel + wp.cross(wp.vec3(0.0, 0.0, yaw_rate), point - deck_pos)


@wp.func
def deck_position(deck: wp.array2d[float], e: int) -> wp.vec3:
    """Platform origin of env ``e`` on the ground (z = 0), world frame [m]."""
    return wp.vec3(deck[e, 0], deck[e, 1], 0.0)


@wp.func
def deck_velocity(deck: wp.array2d[float], e: int) -> wp.vec3:
    """Platform velocity of env ``e``, world frame [m/s]."""
    return wp.vec3(deck[e, 2], deck[e, 3], 0.0)


@wp.func
def deck_heading(deck: wp.array2d[float], e: int) -> float:
    """Platform heading of env ``e`` (yaw about world z) [rad]."""
    return deck[e, 4]


@wp.func
def deck_yaw_rate(deck: wp.array2d[float], e: int) -> float:
    """Platform yaw rate of env ``e`` [rad/s]."""
    return deck[e, 5]


@wp.func
def compute_events(geo: EventGeometry, x: wp.transform, v: wp.spatial_vector, deck_pos: wp.vec3, heading: float) -> int:
    """Bit set of ``EVENT_*`` flags for one UAV pose ``x`` / twist ``v`` and the platform pose."""
    if not is_finite_transform(x, v):
        return EVENT_NONFINITE
    flags = int(0)
    q = wp.transform_get_rotation(x)
    p = wp.transform_get_translation(x)
    ch = wp.cos(heading)
    sh = wp.sin(heading)
    on = False
    low = wp.float32(1.0e9)
    for i in range(4):
        gp = geo.g1
        rp = geo.r1
        if i == 1:
            gp = geo.g2
            rp = geo.r2
        elif i == 2:
            gp = geo.g3
            rp = geo.r3
        elif i == 3:
            gp = geo.g4
            rp = geo.r4
        gw = p + wp.quat_rotate(q, gp)
        rw = p + wp.quat_rotate(q, rp)
        on = on or gear_on_deck(geo, gw, deck_pos, ch, sh)
        low = wp.min(low, wp.min(gw[2], rw[2]))
    if on:
        flags = flags | EVENT_ON_DECK
        target = deck_pos + wp.vec3(0.0, 0.0, geo.target_height)
        if wp.length(target - p) < geo.landing_radius:
            flags = flags | EVENT_LANDED
    if low < geo.ground_tol:
        flags = flags | EVENT_GROUND
    return flags


@wp.kernel
def events_kernel(
    geo: EventGeometry,
    tr: TrajectoryArrays,
    track: PlatformTrack,
    drone: FreeBodies,
    state: BodyStates,
    flags: wp.array[wp.int32],
    deck: wp.array2d[float],
):
    """Per env: event flags and the platform row ``deck[e]`` (:data:`DECK_COLUMNS`)."""
    e = wp.tid()
    pos, vel, heading, yaw_rate = platform_now(tr, track, e)
    flags[e] = compute_events(geo, body_pose(state, drone, e), body_twist(state, drone, e),
                              wp.vec3(pos[0], pos[1], 0.0), heading)
    deck[e, 0] = pos[0]
    deck[e, 1] = pos[1]
    deck[e, 2] = vel[0]
    deck[e, 3] = vel[1]
    deck[e, 4] = heading
    deck[e, 5] = yaw_rate
