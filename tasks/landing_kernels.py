"""Warp kernels of the landing task, in the order one control step runs them: the action guard, the land detector,
the reward terms, the terminations and episode records, the log statistics; then the masked reset and the
observations. :class:`tasks.landing.LandingEnv` launches them.

Per-env state and parameters travel as ``@wp.struct`` bundles: :class:`TaskParams` (generated from
``LandingEnvCfg`` by :data:`TASK_PARAMS`), :class:`WorldView` (what the task reads of the world),
:class:`EpisodeState`, :class:`StepBuffers` and :class:`EpisodeLog`.

Frames and units: world frame Z-up, metres, seconds, radians. Quaternions are Newton's (x, y, z, w).
"""

from __future__ import annotations

import math

import warp as wp

from uav_warp.bodies import BodyStates, FreeBodies, body_pose, body_twist
from uav_warp.cfg_struct import Param, check_mirror, fill_struct, param_struct
from uav_warp.events import (EVENT_GROUND, EVENT_LANDED, EVENT_NONFINITE, EVENT_ON_DECK, EventGeometry,
                             deck_heading, deck_point_velocity, deck_position, deck_velocity, deck_yaw_rate)
from uav_warp.rotors import Airframe
from uav_warp.sensors import SensorState
from uav_warp.trajectories import PHASE_WINDOW
from uav_warp.world import EpisodeStart

from .observations import (OFS_AIR_VEL, OFS_AIRFRAME, OFS_ANG_VEL, OFS_DECK_VEL, OFS_DECK_YAW_RATE,
                           OFS_OBS_LATENCY, OFS_ON_DECK, OFS_ON_GROUND, OFS_POS, OFS_QUAT, OFS_SENSOR_FAULTS,
                           OFS_THRUST, OFS_TIME_SINCE_VALID, OFS_VEL, STATE_SPECS)

STATE_DIM = wp.constant(sum(spec[1] for spec in STATE_SPECS))

# choices of LandingEnvCfg's string fields; the index is the kernels' selector
YAW_TERMS = ("yaw_rate", "yaw_angle")
TILT_TERMS = ("tilt", "pitch")
REWARDS = ("paper", "soft_landing")
OBS_FRAMES = ("world", "heading")
YAW_RATE = wp.constant(0)
YAW_ANGLE = wp.constant(1)
TILT_UP = wp.constant(0)
TILT_PITCH = wp.constant(1)
REWARD_PAPER = wp.constant(0)
REWARD_SOFT = wp.constant(1)

# bits of the per-episode latch
LATCH_TOUCHED = wp.constant(1)
LATCH_LANDED = wp.constant(2)
LATCH_LEFT_DECK = wp.constant(4)  # off the deck again after the first contact
LATCH_SETTLED = wp.constant(8)  # rested on the deck for the land detector's settle time (motors cut if enabled)

# columns of the values latched with LATCH_TOUCHED / LATCH_LANDED (EpisodeState.touchdown)
TD_SPEED = wp.constant(0)  # speed relative to the deck at the first contact [m/s]
TD_TIME = wp.constant(1)  # env time when the UAV first counted as landed [s]
TD_ERROR = wp.constant(2)  # distance to the deck target then [m]
TD_TILT = wp.constant(3)  # tilt at the first contact [rad]

# the named reward terms, summed in this order into the reward
REWARD_TERMS = ("paper", "approach_speed", "centring", "touchdown", "safe_landing_bonus", "rest_bonus")
"""Terms of the per-step reward (docs/task.md §4), each logged as ``Episode_Reward/<term>``: ``paper``, the paper's
R (divided by the soft-landing speed envelope's factor); with the ``"soft_landing"`` reward also the per-step
``approach_speed`` penalty and ``centring`` bonus, and the one-time ``touchdown`` penalty (first deck contact),
``safe_landing_bonus`` (the land detector fires after a safe first contact) and ``rest_bonus`` (the detector ends a
landed episode)."""
TERMS_OF_REWARD = {"paper": REWARD_TERMS[:1], "soft_landing": REWARD_TERMS}
"""The terms each ``LandingEnvCfg.reward`` can pay (the others are 0)."""
NUM_TERMS = wp.constant(len(REWARD_TERMS))
TERM_PAPER = wp.constant(0)
TERM_APPROACH = wp.constant(1)
TERM_CENTRING = wp.constant(2)
TERM_TOUCHDOWN = wp.constant(3)
TERM_SAFE_BONUS = wp.constant(4)
TERM_REST_BONUS = wp.constant(5)

# columns of the per-episode record written when an episode ends
REC_LANDED = wp.constant(0)
REC_CRASHED = wp.constant(1)
REC_OUT_OF_RANGE = wp.constant(2)
REC_TIME_OUT = wp.constant(3)
REC_STAYED = wp.constant(4)
REC_TOUCHDOWN_SPEED = wp.constant(5)
REC_TOUCHDOWN_ERROR = wp.constant(6)
REC_TIME_TO_LAND = wp.constant(7)
REC_FINAL_DISTANCE = wp.constant(8)
REC_NONFINITE = wp.constant(9)
REC_NONFINITE_ACTION = wp.constant(10)
REC_SAFE = wp.constant(11)
REC_TOUCHDOWN_TILT = wp.constant(12)
REC_COLUMNS = ("landed", "crashed", "out_of_range", "time_out", "stayed_on_deck", "touchdown_speed",
               "touchdown_error", "time_to_land", "final_distance", "nonfinite", "nonfinite_action", "safe_landing",
               "touchdown_tilt")

# per-step log sums (atomics) and their ratios
LOG_DONE = wp.constant(0)
LOG_SUCCESS = wp.constant(1)
LOG_CRASH = wp.constant(2)
LOG_OUT_OF_RANGE = wp.constant(3)
LOG_TIME_OUT = wp.constant(4)
LOG_TOUCHED = wp.constant(5)
LOG_TOUCH_SPEED = wp.constant(6)
LOG_FINAL_DIST = wp.constant(7)
LOG_NONFINITE = wp.constant(8)
LOG_STAYED = wp.constant(9)
LOG_NONFINITE_ACTION = wp.constant(10)
LOG_SAFE = wp.constant(11)
LOG_SUMS = wp.constant(12)
LOG_KEYS = ("success_rate", "crash_rate", "out_of_range_rate", "time_out_rate", "stayed_on_deck_rate",
            "touchdown_speed", "final_distance", "nonfinite_resets", "nonfinite_actions", "safe_landing_rate")


# ---------------------------------------------------------------------------------------------------
# Parameters: generated from LandingEnvCfg


def episode_steps(episode_length_s: float, dt: float) -> int:
    """Control steps of an episode of ``episode_length_s`` [s] at period ``dt`` [s]."""
    return int(math.ceil(episode_length_s / dt - 1e-9))


TASK_PARAMS = (
    Param("dt", float, "sim.dt", doc="control period [s]"),
    Param("max_episode_length", int, ("episode_length_s", "sim.dt"), episode_steps, "episode limit [control steps]"),
    Param("out_of_range", float, "out_of_range", doc="[m]"),
    Param("yaw_term", int, "yaw_term", YAW_TERMS.index, "YAW_RATE or YAW_ANGLE"),
    Param("tilt_term", int, "tilt_term", TILT_TERMS.index, "TILT_UP or TILT_PITCH"),
    Param("thrust_max", float, "quadrotor.thrust_max", doc="nominal rotor maximum (critic scale) [N]"),
    Param("hover_action", float, "quadrotor", lambda q: q.hover_action,
          doc="rotor command of the nominal hover thrust (the action guard's fallback)"),
    Param("spawn_radius", float, "spawn_radius", doc="[m]"),
    Param("spawn_z_min", float, "spawn_height", lambda h: h[0], "[m]"),
    Param("spawn_z_max", float, "spawn_height", lambda h: h[1], "[m]"),
    Param("spawn_tilt", float, "spawn_tilt", doc="[rad]"),
    Param("spawn_lin_vel", float, "spawn_lin_vel", doc="[m/s]"),
    Param("spawn_ang_vel", float, "spawn_ang_vel", doc="[rad/s]"),
    Param("scale_pos", float, "obs_scale_pos", doc="[1/m]"),
    Param("scale_vel", float, "obs_scale_vel", doc="[s/m]"),
    Param("scale_ang_vel", float, "obs_scale_ang_vel", doc="[s/rad]"),
    Param("heading_frame", int, "obs_frame", OBS_FRAMES.index, "1: the observation frame is the spawn heading's"),
    Param("safe_speed", float, "safe_touchdown_speed", doc="the metric's safe touchdown speed [m/s]"),
    Param("safe_tilt", float, "safe_touchdown_tilt", doc="[rad]"),
    Param("reward_safe_speed", float, ("soft_landing.reward_touchdown_speed", "safe_touchdown_speed"),
          lambda reward_speed, metric_speed: reward_speed or metric_speed, "the reward's safe touchdown speed [m/s]"),
    Param("reward_mode", int, "reward", REWARDS.index, "REWARD_PAPER or REWARD_SOFT"),
    Param("touchdown_penalty", float, "soft_landing.touchdown_penalty", doc="[1/(m/s)]"),
    Param("safe_landing_bonus", float, "soft_landing.safe_landing_bonus"),
    Param("bonus_grade", float, "soft_landing.safe_landing_bonus_grade"),
    Param("bonus_error_grade", float, ("soft_landing.safe_landing_bonus_error_grade", "landing_radius"),
          lambda grade, radius: grade / radius, "error grade / landing radius [1/m]"),
    Param("land_detect", int, "land_detect.enabled", int, "1: the motors are cut once settled"),
    Param("land_end", int, "land_detect.end_episode", int, "1: settling ends the episode"),
    Param("rest_bonus", float, "soft_landing.rest_bonus"),
    Param("rest_safe_only", int, "soft_landing.rest_bonus_safe_only", int),
    Param("approach_speed_penalty", float, "soft_landing.approach_speed_penalty", doc="[1/(m/s)]"),
    Param("envelope_gain", float, "soft_landing.speed_envelope_gain", doc="[1/(m/s)]"),
    Param("envelope_slope", float, "soft_landing.speed_envelope_slope", doc="[(m/s)/m]"),
    Param("centring_bonus", float, "soft_landing.centring_bonus"),
    Param("centring_inv_r2", float, "soft_landing.centring_radius", lambda r: 1.0 / r ** 2, "[1/m^2]"),
    Param("settle_time", float, "land_detect.settle_time", doc="[s]"),
    Param("settle_speed", float, "land_detect.settle_speed", doc="[m/s]"),
    Param("log_decay", float, "log_decay", doc="per-step decay of the log's moving averages"),
)
"""The one place that maps ``LandingEnvCfg`` fields to :class:`TaskParams` (see :mod:`uav_warp.cfg_struct`)."""

ELSEWHERE = {
    "num_envs": "the launch dimension",
    "seed": "the random streams (uav_warp.rng)",
    "scenario": "its sensors / dynamics / wind parts",
    "sim": "World and the solver (sim.dt also here)",
    "quadrotor": "RotorModel, EventGeometry, the Newton model (thrust_max and the hover command also here)",
    "husky": "EventGeometry and the Newton model",
    "sensors": "SensorParams",
    "dynamics": "DynamicsParams",
    "wind": "WindParams",
    "privileged_critic": "which observation kernels run (host)",
    "critic_land_state": "which observation kernels run (host)",
    "trajectory_set": "TrajectoryArrays",
    "heldout_seed": "TrajectoryArrays",
    "heldout_count": "TrajectoryArrays",
    "landing_radius": "EventGeometry (and bonus_error_grade here)",
}
"""``LandingEnvCfg`` fields that :class:`TaskParams` does not mirror, and where they go instead."""

TaskParams = param_struct("TaskParams", TASK_PARAMS, __name__,
                          "Device constants of the task (see ``LandingEnvCfg`` for meaning and units), made from "
                          "the config by :func:`make_task_params`.")


def make_task_params(cfg) -> TaskParams:
    """The :class:`TaskParams` of a ``LandingEnvCfg``."""
    return fill_struct(TaskParams, TASK_PARAMS, cfg)


def check_task_params(cfg_cls) -> None:
    """``RuntimeError`` if ``cfg_cls`` (``LandingEnvCfg``) has a field that :data:`TASK_PARAMS` neither reads nor
    :data:`ELSEWHERE` declares, or if either names a field it lacks."""
    check_mirror("TaskParams", cfg_cls, TASK_PARAMS, ELSEWHERE)


# ---------------------------------------------------------------------------------------------------
# Per-env state bundles


@wp.struct
class WorldView:
    """What the task reads of the world, per env: the UAV's body state, the platform row (``events.DECK_COLUMNS``),
    the event flags, the env time [s], the rotor thrusts [N], the airframe and the air velocity (world) [m/s]."""

    drone: FreeBodies
    state: BodyStates
    deck: wp.array2d[float]
    flags: wp.array[wp.int32]
    env_time: wp.array[float]
    thrust: wp.array2d[float]
    airframe: Airframe
    air_vel: wp.array[wp.vec3]


@wp.struct
class EpisodeState:
    """Per-env state of the current episode: control steps since the reset, the ``LATCH_*`` bits and those set
    this step, the values latched with them (``TD_*`` columns), the land detector's rest timer [s], the observation
    frame's yaw [rad] and the episode's sum of each reward term (``REWARD_TERMS`` columns)."""

    length: wp.array[wp.int32]
    latch: wp.array[wp.int32]
    latch_rise: wp.array[wp.int32]
    touchdown: wp.array2d[float]
    rest_time: wp.array[float]
    frame_yaw: wp.array[float]
    reward_sums: wp.array2d[float]


@wp.struct
class StepBuffers:
    """This control step's per-env outputs: the action fault flag (set by :func:`action_guard_kernel`), the reward
    and its terms (N, NUM_TERMS), terminated / time-out / done, and the reset mask."""

    action_fault: wp.array[wp.int32]
    reward: wp.array[float]
    reward_terms: wp.array2d[float]
    terminated: wp.array[wp.bool]
    time_out: wp.array[wp.bool]
    done: wp.array[wp.bool]
    reset_mask: wp.array[wp.bool]


@wp.struct
class EpisodeLog:
    """Statistics of ended episodes: the per-env record (``REC_*`` columns), this step's sums over ended episodes
    (``LOG_*``) and of their reward terms, the moving averages, the non-finite totals, and the published values
    (``LOG_KEYS``; the mean of each term over the episodes ended last, for ``Episode_Reward/<term>``)."""

    record: wp.array2d[float]
    step_sums: wp.array[float]
    reward_step_sums: wp.array[float]
    ema: wp.array[float]
    nonfinite_total: wp.array[float]
    out: wp.array[float]
    reward_out: wp.array[float]


# ---------------------------------------------------------------------------------------------------
# Geometry and reward functions


@wp.func
def wrap_angle(a: float) -> float:
    return wp.atan2(wp.sin(a), wp.cos(a))


@wp.func
def yaw_of(q: wp.quat) -> float:
    """ZYX yaw of a quaternion (x, y, z, w) [rad]."""
    return wp.atan2(2.0 * (q[3] * q[2] + q[0] * q[1]), 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))


@wp.func
def pitch_of(q: wp.quat) -> float:
    """ZYX pitch of a quaternion (x, y, z, w) [rad]."""
    return wp.asin(wp.clamp(2.0 * (q[3] * q[1] - q[2] * q[0]), -1.0, 1.0))


@wp.func
def deck_target(geo: EventGeometry, deck: wp.array2d[float], e: int) -> wp.vec3:
    """Env ``e``'s deck target: where the UAV's body origin sits at rest on the deck centre (world) [m]."""
    return deck_position(deck, e) + wp.vec3(0.0, 0.0, geo.target_height)


@wp.func
def deck_relative_speed(world: WorldView, e: int, pos: wp.vec3, v: wp.spatial_vector) -> float:
    """Speed of the UAV at ``pos`` (twist ``v``) relative to the deck point below it [m/s]."""
    deck_pos = deck_position(world.deck, e)
    vd = deck_point_velocity(deck_pos, deck_velocity(world.deck, e), deck_yaw_rate(world.deck, e), pos)
    return wp.length(wp.spatial_top(v) - vd)


@wp.func
def first_touchdown_kept_safe(lt: wp.int32, td_speed: float, td_tilt: float, max_speed: float,
                              p: TaskParams) -> bool:
    """The first deck contact (speed ``td_speed`` relative to the deck [m/s], tilt ``td_tilt`` [rad]) was within
    ``max_speed`` [m/s] and the safe tilt, and the UAV has not left the deck since (latches ``lt``): the
    safe-landing condition without its landed / stayed part (``max_speed``: the metric's ``safe_speed`` or the
    reward's ``reward_safe_speed``)."""
    return (lt & LATCH_LEFT_DECK) == 0 and td_speed <= max_speed and td_tilt <= p.safe_tilt


@wp.func
def landing_reward(d: wp.vec3, omega_b: wp.vec3, q: wp.quat, deck_heading: float, yaw_term: int,
                   tilt_term: int) -> float:
    """``R = r_dist + r_dist * (1 + r_yaw + r_tilt)`` with ``r_x = 1 / (1 + x^2)`` (docs/task.md, "Reward").

    ``d``: deck target minus UAV position (world) [m]; ``omega_b``: body angular velocity [rad/s].
    yaw term: body yaw rate (YAW_RATE) or heading error to the deck (YAW_ANGLE) [rad(/s)];
    tilt term: 1 - z-component of the body up axis (TILT_UP) or the pitch angle (TILT_PITCH).
    """
    r_dist = 1.0 / (1.0 + wp.dot(d, d))
    y = omega_b[2]
    if yaw_term == YAW_ANGLE:
        y = wrap_angle(yaw_of(q) - deck_heading)
    up = wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
    tl = 1.0 - up[2]
    if tilt_term == TILT_PITCH:
        tl = pitch_of(q)
    r_yaw = 1.0 / (1.0 + y * y)
    r_tilt = 1.0 / (1.0 + tl * tl)
    return r_dist + r_dist * (1.0 + r_yaw + r_tilt)


# ---------------------------------------------------------------------------------------------------
# One control step


@wp.kernel
def action_guard_kernel(p: TaskParams, ep: EpisodeState, actions: wp.array2d[float], step: StepBuffers):
    """Flag the envs whose action row holds NaN or inf (``step.action_fault[e] = 1``) and give their rotors the
    hover command for this last step of the episode, so that the physics stays finite; :func:`termination_kernel`
    ends and counts these episodes. With ``land_detect``, an env whose land detector has fired (``LATCH_SETTLED``)
    is disarmed: its rotors get the zero-thrust command whatever the policy sends."""
    e = wp.tid()
    ok = bool(True)
    for i in range(actions.shape[1]):
        ok = ok and wp.isfinite(actions[e, i])
    step.action_fault[e] = wp.where(ok, 0, 1)
    if not ok:
        for i in range(actions.shape[1]):
            actions[e, i] = p.hover_action
    elif p.land_detect != 0 and (ep.latch[e] & LATCH_SETTLED) != 0:
        for i in range(actions.shape[1]):
            actions[e, i] = -1.0


@wp.kernel
def land_detector_kernel(p: TaskParams, geo: EventGeometry, world: WorldView, ep: EpisodeState):
    """After the physics: the episode's deck-contact latches and the land detector (``ep.latch_rise``: the latches
    set this step).

    At the first deck contact it latches ``LATCH_TOUCHED`` with the speed relative to the deck and the tilt; at the
    first ``EVENT_LANDED``, ``LATCH_LANDED`` with the env time and the distance to the target; off the deck after
    the first contact, ``LATCH_LEFT_DECK``. The detector's ``rest_time`` counts the time on the deck at a speed
    relative to the deck below ``settle_speed``; at ``settle_time`` it latches ``LATCH_SETTLED`` (the motors are cut
    from the next step on when ``land_detect``; with ``land_end`` the episode ends there)."""
    e = wp.tid()
    f = world.flags[e]
    lt0 = ep.latch[e]
    lt = lt0
    if (f & EVENT_NONFINITE) == 0:
        x = body_pose(world.state, world.drone, e)
        pos = wp.transform_get_translation(x)
        q = wp.transform_get_rotation(x)
        dist = wp.length(deck_target(geo, world.deck, e) - pos)
        on_deck = (f & EVENT_ON_DECK) != 0
        rel_speed = float(0.0)
        if on_deck:
            rel_speed = deck_relative_speed(world, e, pos, body_twist(world.state, world.drone, e))
        if (lt & LATCH_TOUCHED) != 0 and not on_deck:
            lt = lt | LATCH_LEFT_DECK
        if on_deck and (lt & LATCH_TOUCHED) == 0:
            lt = lt | LATCH_TOUCHED
            ep.touchdown[e, TD_SPEED] = rel_speed
            up = wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
            ep.touchdown[e, TD_TILT] = wp.acos(wp.clamp(up[2], -1.0, 1.0))
        if (f & EVENT_LANDED) != 0 and (lt & LATCH_LANDED) == 0:
            lt = lt | LATCH_LANDED
            ep.touchdown[e, TD_TIME] = world.env_time[e]
            ep.touchdown[e, TD_ERROR] = dist
        rt = wp.where(on_deck and rel_speed < p.settle_speed, ep.rest_time[e] + p.dt, 0.0)
        ep.rest_time[e] = rt
        if rt >= p.settle_time - 1.0e-6 and (lt & LATCH_SETTLED) == 0:
            lt = lt | LATCH_SETTLED
        ep.latch[e] = lt
    ep.latch_rise[e] = lt ^ lt0  # latches are only ever set within an episode


@wp.func
def add_term(step: StepBuffers, ep: EpisodeState, e: int, k: int, value: float):
    step.reward_terms[e, k] = value
    ep.reward_sums[e, k] = ep.reward_sums[e, k] + value


@wp.kernel
def reward_kernel(p: TaskParams, geo: EventGeometry, world: WorldView, ep: EpisodeState, step: StepBuffers):
    """The reward's named terms (``REWARD_TERMS``) into ``step.reward_terms``, their sum into ``step.reward`` and
    the episode's sums; every term is 0 in a non-finite state or after a non-finite action.

    ``paper``: the paper's R (:func:`landing_reward`); the soft-landing reward divides it by ``1 + envelope_gain *
    max(0, |v - v_deck| - (safe_speed + envelope_slope * |d|))`` and adds, every step, ``approach_speed = -
    approach_speed_penalty * |v - v_deck| / (1 + |d|^2)`` and ``centring = centring_bonus * exp(-|d|^2 /
    centring_radius^2)``, and once each ``touchdown = -touchdown_penalty * max(0, v_td - reward_safe_speed)`` at
    the first deck contact, ``safe_landing_bonus * (1 - bonus_grade * v_td / reward_safe_speed) * (1 - error_grade *
    e_td / landing_radius)`` (e_td: the distance to the target when the UAV first counted as landed) when the
    detector fires after a first contact within ``reward_safe_speed`` and the safe tilt without a break from the
    deck, and ``rest_bonus`` when ``land_end`` ends a landed episode (with ``rest_safe_only``: only when that first
    contact was safe as for the bonus)."""
    e = wp.tid()
    paper = float(0.0)
    approach = float(0.0)
    centring = float(0.0)
    touchdown = float(0.0)
    safe_bonus = float(0.0)
    rest_bonus = float(0.0)
    if (world.flags[e] & EVENT_NONFINITE) == 0 and step.action_fault[e] == 0:
        x = body_pose(world.state, world.drone, e)
        v = body_twist(world.state, world.drone, e)
        pos = wp.transform_get_translation(x)
        q = wp.transform_get_rotation(x)
        d = deck_target(geo, world.deck, e) - pos
        omega_b = wp.quat_rotate_inv(q, wp.spatial_bottom(v))
        paper = landing_reward(d, omega_b, q, deck_heading(world.deck, e), p.yaw_term, p.tilt_term)
        if p.reward_mode == REWARD_SOFT:
            rel_speed = deck_relative_speed(world, e, pos, v)
            excess = wp.max(0.0, rel_speed - (p.safe_speed + p.envelope_slope * wp.length(d)))
            paper = paper / (1.0 + p.envelope_gain * excess)
            approach = -(p.approach_speed_penalty * rel_speed / (1.0 + wp.dot(d, d)))
            centring = p.centring_bonus * wp.exp(-wp.dot(d, d) * p.centring_inv_r2)
            lt = ep.latch[e]
            rise = ep.latch_rise[e]
            v_td = ep.touchdown[e, TD_SPEED]
            if (rise & LATCH_TOUCHED) != 0:
                touchdown = -(p.touchdown_penalty * wp.max(0.0, v_td - p.reward_safe_speed))
            if (rise & LATCH_SETTLED) != 0:
                landed = (lt & LATCH_LANDED) != 0
                first_safe = landed and first_touchdown_kept_safe(lt, v_td, ep.touchdown[e, TD_TILT],
                                                                  p.reward_safe_speed, p)
                if first_safe:
                    safe_bonus = p.safe_landing_bonus * ((1.0 - p.bonus_grade * v_td / p.reward_safe_speed)
                                                         * (1.0 - p.bonus_error_grade * ep.touchdown[e, TD_ERROR]))
                if p.land_end != 0 and landed and (p.rest_safe_only == 0 or first_safe):
                    rest_bonus = p.rest_bonus
    add_term(step, ep, e, TERM_PAPER, paper)
    add_term(step, ep, e, TERM_APPROACH, approach)
    add_term(step, ep, e, TERM_CENTRING, centring)
    add_term(step, ep, e, TERM_TOUCHDOWN, touchdown)
    add_term(step, ep, e, TERM_SAFE_BONUS, safe_bonus)
    add_term(step, ep, e, TERM_REST_BONUS, rest_bonus)
    step.reward[e] = paper + approach + centring + touchdown + safe_bonus + rest_bonus


@wp.kernel
def termination_kernel(p: TaskParams, geo: EventGeometry, world: WorldView, ep: EpisodeState, step: StepBuffers,
                       log: EpisodeLog):
    """Count the step; end the episodes that are done — terminated: a non-finite state or action, a crash (ground
    contact), out of range, or (``land_end``) the land detector fired; time-out: ``max_episode_length`` reached —
    and write their records and log sums."""
    e = wp.tid()
    f = world.flags[e]
    n = ep.length[e] + 1
    ep.length[e] = n
    nonfinite = (f & EVENT_NONFINITE) != 0
    bad_action = step.action_fault[e] != 0
    dist = float(0.0)
    if not nonfinite:
        dist = wp.length(deck_target(geo, world.deck, e)
                         - wp.transform_get_translation(body_pose(world.state, world.drone, e)))
    crashed = (f & EVENT_GROUND) != 0
    oor = dist > p.out_of_range
    settled_end = p.land_end != 0 and (ep.latch_rise[e] & LATCH_SETTLED) != 0
    term = nonfinite or crashed or oor or bad_action or settled_end
    trunc = (not term) and n >= p.max_episode_length
    step.terminated[e] = term
    step.time_out[e] = trunc
    dn = term or trunc
    step.done[e] = dn
    step.reset_mask[e] = dn
    if not dn:
        return

    lt = ep.latch[e]
    landed = (lt & LATCH_LANDED) != 0
    touched = (lt & LATCH_TOUCHED) != 0
    stayed = landed and (trunc or settled_end) and (f & EVENT_ON_DECK) != 0
    v_td = ep.touchdown[e, TD_SPEED]
    safe = stayed and first_touchdown_kept_safe(lt, v_td, ep.touchdown[e, TD_TILT], p.safe_speed, p)
    nan = wp.nan
    rec = log.record
    rec[e, REC_LANDED] = wp.where(landed, 1.0, 0.0)
    rec[e, REC_CRASHED] = wp.where(crashed and not nonfinite, 1.0, 0.0)
    rec[e, REC_OUT_OF_RANGE] = wp.where(oor, 1.0, 0.0)
    rec[e, REC_TIME_OUT] = wp.where(trunc, 1.0, 0.0)
    rec[e, REC_STAYED] = wp.where(stayed, 1.0, 0.0)
    rec[e, REC_TOUCHDOWN_SPEED] = wp.where(touched, v_td, nan)
    rec[e, REC_TOUCHDOWN_ERROR] = wp.where(landed, ep.touchdown[e, TD_ERROR], nan)
    rec[e, REC_TIME_TO_LAND] = wp.where(landed, ep.touchdown[e, TD_TIME], nan)
    rec[e, REC_FINAL_DISTANCE] = wp.where(nonfinite, nan, dist)
    rec[e, REC_NONFINITE] = wp.where(nonfinite, 1.0, 0.0)
    rec[e, REC_NONFINITE_ACTION] = wp.where(bad_action, 1.0, 0.0)
    rec[e, REC_SAFE] = wp.where(safe, 1.0, 0.0)
    rec[e, REC_TOUCHDOWN_TILT] = wp.where(touched, ep.touchdown[e, TD_TILT], nan)

    sums = log.step_sums
    wp.atomic_add(sums, LOG_DONE, 1.0)
    if landed:
        wp.atomic_add(sums, LOG_SUCCESS, 1.0)
    if crashed and not nonfinite:
        wp.atomic_add(sums, LOG_CRASH, 1.0)
    if oor:
        wp.atomic_add(sums, LOG_OUT_OF_RANGE, 1.0)
    if trunc:
        wp.atomic_add(sums, LOG_TIME_OUT, 1.0)
    if stayed:
        wp.atomic_add(sums, LOG_STAYED, 1.0)
    if safe:
        wp.atomic_add(sums, LOG_SAFE, 1.0)
    if touched:
        wp.atomic_add(sums, LOG_TOUCHED, 1.0)
        wp.atomic_add(sums, LOG_TOUCH_SPEED, v_td)
    if bad_action:
        wp.atomic_add(sums, LOG_NONFINITE_ACTION, 1.0)
    if nonfinite:
        wp.atomic_add(sums, LOG_NONFINITE, 1.0)
    else:
        wp.atomic_add(sums, LOG_FINAL_DIST, dist)
    for k in range(NUM_TERMS):
        wp.atomic_add(log.reward_step_sums, k, ep.reward_sums[e, k])


@wp.kernel
def log_kernel(p: TaskParams, log: EpisodeLog, step_count: wp.array[wp.int64]):
    """Exponential moving averages (factor ``log_decay`` per step) of the ended episodes' statistics, the running
    totals of non-finite states and actions (``log.nonfinite_total[0]``, ``[1]``), and each reward term's mean over
    the episodes ended this step (held while none ends); counts the control steps taken (``step_count``)."""
    step_count[0] = step_count[0] + wp.int64(1)
    ema = log.ema
    for i in range(LOG_SUMS):
        ema[i] = p.log_decay * ema[i] + log.step_sums[i]
    n = wp.max(ema[LOG_DONE], 1.0e-6)
    log.nonfinite_total[0] = log.nonfinite_total[0] + log.step_sums[LOG_NONFINITE]
    log.nonfinite_total[1] = log.nonfinite_total[1] + log.step_sums[LOG_NONFINITE_ACTION]
    out = log.out
    out[0] = ema[LOG_SUCCESS] / n
    out[1] = ema[LOG_CRASH] / n
    out[2] = ema[LOG_OUT_OF_RANGE] / n
    out[3] = ema[LOG_TIME_OUT] / n
    out[4] = ema[LOG_STAYED] / n
    out[5] = ema[LOG_TOUCH_SPEED] / wp.max(ema[LOG_TOUCHED], 1.0e-6)
    out[6] = ema[LOG_FINAL_DIST] / wp.max(ema[LOG_DONE] - ema[LOG_NONFINITE], 1.0e-6)
    out[7] = log.nonfinite_total[0]
    out[8] = log.nonfinite_total[1]
    out[9] = ema[LOG_SAFE] / n
    ended = log.step_sums[LOG_DONE]
    if ended > 0.0:
        for k in range(NUM_TERMS):
            log.reward_out[k] = log.reward_step_sums[k] / ended


# ---------------------------------------------------------------------------------------------------
# Reset and observations


@wp.kernel
def reset_kernel(
    p: TaskParams,
    reset_mask: wp.array[wp.bool],
    rng: wp.array[wp.uint32],
    trajectory_count: int,
    start: EpisodeStart,
    ep: EpisodeState,
):
    """Draw the start of a new episode for the envs flagged in ``reset_mask`` (the reset distribution of
    ``LandingEnvCfg``): the platform's trajectory, phase and rotation, and the UAV pose and velocity (world frame)
    relative to the env origin, where the platform starts (trajectories are shifted so); clear the episode state.
    ``World.start_episodes`` then writes ``start`` into the simulation."""
    e = wp.tid()
    if not reset_mask[e]:
        return
    s = rng[e]
    start.traj_id[e] = wp.int32(wp.randi(s, 0, trajectory_count))
    start.t0[e] = wp.randf(s, 0.0, PHASE_WINDOW)
    start.theta[e] = wp.randf(s, -math.pi, math.pi)

    r = p.spawn_radius * wp.sqrt(wp.randf(s))
    a = wp.randf(s, -math.pi, math.pi)
    z = wp.randf(s, p.spawn_z_min, p.spawn_z_max)
    roll = wp.randf(s, -p.spawn_tilt, p.spawn_tilt)
    pitch = wp.randf(s, -p.spawn_tilt, p.spawn_tilt)
    yaw = wp.randf(s, -math.pi, math.pi)
    q = wp.quat_rpy(roll, pitch, yaw)
    ep.frame_yaw[e] = wp.where(p.heading_frame != 0, yaw, 0.0)
    lv = wp.vec3(wp.randf(s, -1.0, 1.0), wp.randf(s, -1.0, 1.0), wp.randf(s, -1.0, 1.0)) * p.spawn_lin_vel
    av = wp.vec3(wp.randf(s, -1.0, 1.0), wp.randf(s, -1.0, 1.0), wp.randf(s, -1.0, 1.0)) * p.spawn_ang_vel
    start.pose[e] = wp.transform(wp.vec3(r * wp.cos(a), r * wp.sin(a), z), q)
    start.lin_vel[e] = lv
    start.ang_vel[e] = av
    ep.length[e] = 0
    ep.latch[e] = 0
    ep.rest_time[e] = 0.0
    for k in range(NUM_TERMS):
        ep.reward_sums[e, k] = 0.0
    rng[e] = s


@wp.func
def world_to_obs_frame(frame_yaw: float) -> wp.quat:
    """Rotation from the world frame to the observation frame: the world frame yawed by ``frame_yaw`` [rad]
    about z (``LandingEnvCfg.obs_frame``)."""
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), -frame_yaw)


@wp.kernel
def clean_obs_kernel(p: TaskParams, geo: EventGeometry, world: WorldView, ep: EpisodeState,
                     clean: wp.array2d[float]):
    """The clean, scaled state vector (``tasks.observations.STATE_SPECS``): d * scale_pos (obs frame),
    v * scale_vel (obs frame), omega_b * scale_ang_vel (body), q (x y z w, body to obs frame, w >= 0).

    The observation frame is the world frame yawed by ``ep.frame_yaw[e]`` about z (0 for ``obs_frame="world"``,
    the spawn heading for ``"heading"``): inertial, z up, fixed for the episode."""
    e = wp.tid()
    x = body_pose(world.state, world.drone, e)
    v = body_twist(world.state, world.drone, e)
    pos = wp.transform_get_translation(x)
    to_obs = world_to_obs_frame(ep.frame_yaw[e])
    q_world = wp.transform_get_rotation(x)
    q = wp.mul(to_obs, q_world)
    if q[3] < 0.0:
        q = wp.quat(-q[0], -q[1], -q[2], -q[3])
    d = wp.quat_rotate(to_obs, deck_target(geo, world.deck, e) - pos)
    w_b = wp.quat_rotate_inv(q_world, wp.spatial_bottom(v))
    lin = wp.quat_rotate(to_obs, wp.spatial_top(v))
    for i in range(3):
        clean[e, OFS_POS + i] = d[i] * p.scale_pos
        clean[e, OFS_VEL + i] = lin[i] * p.scale_vel
        clean[e, OFS_ANG_VEL + i] = w_b[i] * p.scale_ang_vel
    for i in range(4):
        clean[e, OFS_QUAT + i] = q[i]


@wp.kernel
def critic_obs_kernel(p: TaskParams, world: WorldView, ep: EpisodeState, sensors: SensorState,
                      clean: wp.array2d[float], critic: wp.array2d[float]):
    """Privileged critic observation (``tasks.observations.critic_layout``): the clean state vector, deck velocity
    (observation frame) and yaw rate, rotor thrusts / T_max, on-deck and ground flags, time since the last valid
    policy observation [s]."""
    e = wp.tid()
    for i in range(STATE_DIM):
        critic[e, i] = clean[e, i]
    v_deck = wp.quat_rotate(world_to_obs_frame(ep.frame_yaw[e]), deck_velocity(world.deck, e))
    critic[e, OFS_DECK_VEL] = v_deck[0] * p.scale_vel
    critic[e, OFS_DECK_VEL + 1] = v_deck[1] * p.scale_vel
    critic[e, OFS_DECK_YAW_RATE] = deck_yaw_rate(world.deck, e) * p.scale_ang_vel
    for i in range(4):
        critic[e, OFS_THRUST + i] = world.thrust[e, i] / p.thrust_max
    f = world.flags[e]
    critic[e, OFS_ON_DECK] = wp.where((f & EVENT_ON_DECK) != 0, 1.0, 0.0)
    critic[e, OFS_ON_GROUND] = wp.where((f & EVENT_GROUND) != 0, 1.0, 0.0)
    critic[e, OFS_TIME_SINCE_VALID] = sensors.time_since_valid[e]


@wp.kernel
def privileged_conditions_kernel(p: TaskParams, world: WorldView, ep: EpisodeState, sensors: SensorState,
                                 critic: wp.array2d[float]):
    """The critic's privileged episode conditions (``tasks.observations.CONDITION_SPECS``): drawn airframe scales
    - 1, the air velocity (observation frame, scaled), the policy group's delay [s], the flicker probability, the
    noise ratio and the sensor rates as fractions of the control rate."""
    e = wp.tid()
    dyn_scale = world.airframe.dyn_scale
    for i in range(dyn_scale.shape[1]):
        critic[e, OFS_AIRFRAME + i] = dyn_scale[e, i] - 1.0
    w = wp.quat_rotate(world_to_obs_frame(ep.frame_yaw[e]), world.air_vel[e])
    for i in range(3):
        critic[e, OFS_AIR_VEL + i] = w[i] * p.scale_vel
    critic[e, OFS_OBS_LATENCY] = float(sensors.delay[e]) * p.dt
    critic[e, OFS_SENSOR_FAULTS] = sensors.flicker[e]
    critic[e, OFS_SENSOR_FAULTS + 1] = sensors.noise[e]
    for g in range(sensors.rate.shape[1]):
        critic[e, OFS_SENSOR_FAULTS + 2 + g] = sensors.rate[e, g] * p.dt


@wp.kernel
def land_state_kernel(p: TaskParams, ep: EpisodeState, ofs: int, critic: wp.array2d[float]):
    """The critic's land-detector state (``tasks.observations.LAND_STATE_SPECS``) from column ``ofs``: touched the
    deck, first touchdown within the reward's safe speed (``reward_safe_speed``: what the bonus will be paid for) and
    the safe tilt and not off the deck since, landed, settled (each 0 or 1), and the rest timer / ``settle_time``."""
    e = wp.tid()
    lt = ep.latch[e]
    touched = (lt & LATCH_TOUCHED) != 0
    safe_so_far = touched and first_touchdown_kept_safe(lt, ep.touchdown[e, TD_SPEED], ep.touchdown[e, TD_TILT],
                                                        p.reward_safe_speed, p)
    critic[e, ofs] = wp.where(touched, 1.0, 0.0)
    critic[e, ofs + 1] = wp.where(safe_so_far, 1.0, 0.0)
    critic[e, ofs + 2] = wp.where((lt & LATCH_LANDED) != 0, 1.0, 0.0)
    critic[e, ofs + 3] = wp.where((lt & LATCH_SETTLED) != 0, 1.0, 0.0)
    critic[e, ofs + 4] = ep.rest_time[e] / p.settle_time
