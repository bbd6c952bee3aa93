"""Warp kernels of the landing task: reward and terminations, masked resets, observations, log statistics.

Frames and units: world frame Z-up, metres, seconds, radians. Quaternions are Newton's (x, y, z, w).
"""

from __future__ import annotations

import math

import warp as wp

from uav_warp.events import (EVENT_GROUND, EVENT_LANDED, EVENT_NONFINITE, EVENT_ON_DECK, EventGeometry,
                             deck_heading, deck_point_velocity, deck_position, deck_velocity, deck_yaw_rate)
from uav_warp.trajectories import PHASE_WINDOW

from .observations import (OFS_AIR_VEL, OFS_AIRFRAME, OFS_ANG_VEL, OFS_DECK_VEL, OFS_DECK_YAW_RATE,
                           OFS_OBS_LATENCY, OFS_ON_DECK, OFS_ON_GROUND, OFS_POS, OFS_QUAT, OFS_SENSOR_FAULTS,
                           OFS_THRUST, OFS_TIME_SINCE_VALID, OFS_VEL, STATE_SPECS)

STATE_DIM = wp.constant(sum(spec[1] for spec in STATE_SPECS))

# yaw / tilt term selectors (LandingEnvCfg.yaw_term / tilt_term)
YAW_RATE = wp.constant(0)
YAW_ANGLE = wp.constant(1)
TILT_UP = wp.constant(0)
TILT_PITCH = wp.constant(1)

# bits of the per-episode latch
LATCH_TOUCHED = wp.constant(1)
LATCH_LANDED = wp.constant(2)
LATCH_LEFT_DECK = wp.constant(4)  # off the deck again after the first contact
LATCH_SETTLED = wp.constant(8)  # rested on the deck for the land detector's settle time (motors cut if enabled)

# reward selectors (LandingEnvCfg.reward)
REWARD_PAPER = wp.constant(0)
REWARD_SOFT = wp.constant(1)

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


@wp.struct
class TaskParams:
    """Device constants of the task (see ``LandingEnvCfg`` for meaning and units)."""

    dt: float
    max_episode_length: int
    out_of_range: float
    yaw_term: int
    tilt_term: int
    thrust_max: float
    hover_thrust: float
    spawn_radius: float
    spawn_z_min: float
    spawn_z_max: float
    spawn_tilt: float
    spawn_lin_vel: float
    spawn_ang_vel: float
    scale_pos: float
    scale_vel: float
    scale_ang_vel: float
    heading_frame: int
    safe_speed: float
    safe_tilt: float
    reward_safe_speed: float
    reward_mode: int
    touchdown_penalty: float
    safe_landing_bonus: float
    bonus_grade: float
    bonus_error_grade: float  # SoftLandingRewardCfg.safe_landing_bonus_error_grade / landing_radius [1/m]
    land_detect: int
    land_end: int
    rest_bonus: float
    rest_safe_only: int
    approach_speed_penalty: float
    envelope_gain: float
    envelope_slope: float
    centring_bonus: float
    centring_inv_r2: float  # 1 / SoftLandingRewardCfg.centring_radius^2 [1/m^2]
    settle_time: float
    settle_speed: float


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


@wp.kernel
def action_guard_kernel(hover_action: float, cut_off: int, latch: wp.array[wp.int32], actions: wp.array2d[float],
                        action_fault: wp.array[wp.int32]):
    """Flag the envs whose action row holds NaN or inf (``action_fault[e] = 1``) and give their rotors the hover
    command for this last step of the episode, so that the physics stays finite; :func:`step_kernel` ends and
    counts these episodes. With ``cut_off``, an env whose land detector has fired (``LATCH_SETTLED``) is disarmed:
    its rotors get the zero-thrust command whatever the policy sends."""
    e = wp.tid()
    ok = bool(True)
    for i in range(actions.shape[1]):
        ok = ok and wp.isfinite(actions[e, i])
    action_fault[e] = wp.where(ok, 0, 1)
    if not ok:
        for i in range(actions.shape[1]):
            actions[e, i] = hover_action
    elif cut_off != 0 and (latch[e] & LATCH_SETTLED) != 0:
        for i in range(actions.shape[1]):
            actions[e, i] = -1.0


@wp.kernel
def step_kernel(
    p: TaskParams,
    geo: EventGeometry,
    flags: wp.array[wp.int32],
    action_fault: wp.array[wp.int32],
    deck: wp.array2d[float],
    env_time: wp.array[float],
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    drone_body: wp.array[wp.int32],
    episode_length: wp.array[wp.int32],
    latch: wp.array[wp.int32],
    latch_vals: wp.array2d[float],
    rest_time: wp.array[float],
    reward: wp.array[float],
    terminated: wp.array[wp.bool],
    time_out: wp.array[wp.bool],
    done: wp.array[wp.bool],
    reset_mask: wp.array[wp.bool],
    record: wp.array2d[float],
    log_step: wp.array[float],
):
    """After the physics: reward, terminations, episode latches, the land detector, and the record of ended
    episodes.

    Land detector: ``rest_time`` counts the time on the deck at a speed relative to the deck below
    ``settle_speed``; at ``settle_time`` it latches ``LATCH_SETTLED`` (the motors are cut from the next step on
    when ``land_detect``; with ``land_end`` the episode ends there, terminated, and counts as stayed).

    The soft-landing reward divides R by ``1 + envelope_gain * max(0, |v - v_deck| - (safe_speed + envelope_slope
    * |d|))`` and adds, every step, ``-approach_speed_penalty * |v - v_deck| / (1 + |d|^2)`` and ``+centring_bonus *
    exp(-|d|^2 / centring_radius^2)``, and once
    each ``-touchdown_penalty * max(0, v_td - reward_safe_speed)`` at the first deck contact, ``+safe_landing_bonus
    * (1 - bonus_grade * v_td / reward_safe_speed) * (1 - error_grade * e_td / landing_radius)`` (e_td: the
    distance to the target when the UAV first counted as landed) when the detector fires after a first contact
    within ``reward_safe_speed`` and the safe tilt without a break from the deck, and ``+rest_bonus`` when
    ``land_end`` ends a landed episode (with ``rest_safe_only``: only when that first contact was safe as for the
    bonus)."""
    e = wp.tid()
    f = flags[e]
    ep = episode_length[e] + 1
    episode_length[e] = ep
    deck_pos = deck_position(deck, e)
    target = deck_pos + wp.vec3(0.0, 0.0, geo.target_height)
    b = drone_body[e]
    x = body_q[b]
    v = body_qd[b]

    nonfinite = (f & EVENT_NONFINITE) != 0
    bad_action = action_fault[e] != 0
    dist = float(0.0)
    rew = float(0.0)
    settled_end = False
    if not nonfinite:
        pos = wp.transform_get_translation(x)
        q = wp.transform_get_rotation(x)
        d = target - pos
        dist = wp.length(d)
        omega_b = wp.quat_rotate_inv(q, wp.spatial_bottom(v))
        rew = landing_reward(d, omega_b, q, deck_heading(deck, e), p.yaw_term, p.tilt_term)
        lt = latch[e]
        on_deck = (f & EVENT_ON_DECK) != 0
        soft = p.reward_mode == REWARD_SOFT
        rel_speed = float(0.0)  # speed relative to the deck point below: used on the deck and by the soft reward
        if on_deck or soft:
            vd = deck_point_velocity(deck_pos, deck_velocity(deck, e), deck_yaw_rate(deck, e), pos)
            rel_speed = wp.length(wp.spatial_top(v) - vd)
        if soft:
            excess = wp.max(0.0, rel_speed - (p.safe_speed + p.envelope_slope * dist))
            rew = rew / (1.0 + p.envelope_gain * excess)
            rew = rew - p.approach_speed_penalty * rel_speed / (1.0 + wp.dot(d, d))
            rew = rew + p.centring_bonus * wp.exp(-wp.dot(d, d) * p.centring_inv_r2)
        rel_speed = wp.where(on_deck, rel_speed, 0.0)
        if (lt & LATCH_TOUCHED) != 0 and not on_deck:
            lt = lt | LATCH_LEFT_DECK
        if on_deck and (lt & LATCH_TOUCHED) == 0:
            lt = lt | LATCH_TOUCHED
            latch_vals[e, 0] = rel_speed
            up = wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
            latch_vals[e, 3] = wp.acos(wp.clamp(up[2], -1.0, 1.0))
            if soft:
                rew = rew - p.touchdown_penalty * wp.max(0.0, rel_speed - p.reward_safe_speed)
        if (f & EVENT_LANDED) != 0 and (lt & LATCH_LANDED) == 0:
            lt = lt | LATCH_LANDED
            latch_vals[e, 1] = env_time[e]
            latch_vals[e, 2] = dist
        rt = wp.where(on_deck and rel_speed < p.settle_speed, rest_time[e] + p.dt, 0.0)
        rest_time[e] = rt
        if rt >= p.settle_time - 1.0e-6 and (lt & LATCH_SETTLED) == 0:
            lt = lt | LATCH_SETTLED
            first_safe = ((lt & LATCH_LANDED) != 0
                          and first_touchdown_kept_safe(lt, latch_vals[e, 0], latch_vals[e, 3], p.reward_safe_speed,
                                                        p))
            if soft and first_safe:
                rew = rew + p.safe_landing_bonus * ((1.0 - p.bonus_grade * latch_vals[e, 0] / p.reward_safe_speed)
                                                    * (1.0 - p.bonus_error_grade * latch_vals[e, 2]))
            if p.land_end != 0:
                settled_end = True
                if soft and (lt & LATCH_LANDED) != 0 and (p.rest_safe_only == 0 or first_safe):
                    rew = rew + p.rest_bonus
        latch[e] = lt
    reward[e] = wp.where(bad_action, 0.0, rew)

    crashed = (f & EVENT_GROUND) != 0
    oor = dist > p.out_of_range
    term = nonfinite or crashed or oor or bad_action or settled_end
    trunc = (not term) and ep >= p.max_episode_length
    terminated[e] = term
    time_out[e] = trunc
    dn = term or trunc
    done[e] = dn
    reset_mask[e] = dn

    if dn:
        lt = latch[e]
        landed = (lt & LATCH_LANDED) != 0
        touched = (lt & LATCH_TOUCHED) != 0
        stayed = landed and (trunc or settled_end) and (f & EVENT_ON_DECK) != 0
        safe = stayed and first_touchdown_kept_safe(lt, latch_vals[e, 0], latch_vals[e, 3], p.safe_speed, p)
        nan = wp.nan
        record[e, REC_LANDED] = wp.where(landed, 1.0, 0.0)
        record[e, REC_CRASHED] = wp.where(crashed and not nonfinite, 1.0, 0.0)
        record[e, REC_OUT_OF_RANGE] = wp.where(oor, 1.0, 0.0)
        record[e, REC_TIME_OUT] = wp.where(trunc, 1.0, 0.0)
        record[e, REC_STAYED] = wp.where(stayed, 1.0, 0.0)
        record[e, REC_TOUCHDOWN_SPEED] = wp.where(touched, latch_vals[e, 0], nan)
        record[e, REC_TOUCHDOWN_ERROR] = wp.where(landed, latch_vals[e, 2], nan)
        record[e, REC_TIME_TO_LAND] = wp.where(landed, latch_vals[e, 1], nan)
        record[e, REC_FINAL_DISTANCE] = wp.where(nonfinite, nan, dist)
        record[e, REC_NONFINITE] = wp.where(nonfinite, 1.0, 0.0)
        record[e, REC_NONFINITE_ACTION] = wp.where(bad_action, 1.0, 0.0)
        record[e, REC_SAFE] = wp.where(safe, 1.0, 0.0)
        record[e, REC_TOUCHDOWN_TILT] = wp.where(touched, latch_vals[e, 3], nan)
        wp.atomic_add(log_step, LOG_DONE, 1.0)
        if landed:
            wp.atomic_add(log_step, LOG_SUCCESS, 1.0)
        if crashed and not nonfinite:
            wp.atomic_add(log_step, LOG_CRASH, 1.0)
        if oor:
            wp.atomic_add(log_step, LOG_OUT_OF_RANGE, 1.0)
        if trunc:
            wp.atomic_add(log_step, LOG_TIME_OUT, 1.0)
        if stayed:
            wp.atomic_add(log_step, LOG_STAYED, 1.0)
        if safe:
            wp.atomic_add(log_step, LOG_SAFE, 1.0)
        if touched:
            wp.atomic_add(log_step, LOG_TOUCHED, 1.0)
            wp.atomic_add(log_step, LOG_TOUCH_SPEED, latch_vals[e, 0])
        if bad_action:
            wp.atomic_add(log_step, LOG_NONFINITE_ACTION, 1.0)
        if nonfinite:
            wp.atomic_add(log_step, LOG_NONFINITE, 1.0)
        else:
            wp.atomic_add(log_step, LOG_FINAL_DIST, dist)


@wp.kernel
def reset_kernel(
    p: TaskParams,
    reset_mask: wp.array[wp.bool],
    rng: wp.array[wp.uint32],
    trajectory_count: int,
    spawn_pose: wp.array[wp.transform],
    spawn_lin_vel: wp.array[wp.vec3],
    spawn_ang_vel: wp.array[wp.vec3],
    spawn_traj: wp.array[wp.int32],
    spawn_t0: wp.array[float],
    spawn_theta: wp.array[float],
    episode_length: wp.array[wp.int32],
    latch: wp.array[wp.int32],
    rest_time: wp.array[float],
    frame_yaw: wp.array[float],
):
    """Draw the start of a new episode for the envs flagged in ``reset_mask`` (the reset distribution of
    ``LandingEnvCfg``): the platform's trajectory, phase and rotation, and the UAV pose and velocity (world frame)
    relative to the env origin, where the platform starts (trajectories are shifted so). ``World.reset_envs``
    then writes them into the simulation."""
    e = wp.tid()
    if not reset_mask[e]:
        return
    s = rng[e]
    spawn_traj[e] = wp.int32(wp.randi(s, 0, trajectory_count))
    spawn_t0[e] = wp.randf(s, 0.0, PHASE_WINDOW)
    spawn_theta[e] = wp.randf(s, -math.pi, math.pi)

    r = p.spawn_radius * wp.sqrt(wp.randf(s))
    a = wp.randf(s, -math.pi, math.pi)
    z = wp.randf(s, p.spawn_z_min, p.spawn_z_max)
    roll = wp.randf(s, -p.spawn_tilt, p.spawn_tilt)
    pitch = wp.randf(s, -p.spawn_tilt, p.spawn_tilt)
    yaw = wp.randf(s, -math.pi, math.pi)
    q = wp.quat_rpy(roll, pitch, yaw)
    frame_yaw[e] = wp.where(p.heading_frame != 0, yaw, 0.0)
    lv = wp.vec3(wp.randf(s, -1.0, 1.0), wp.randf(s, -1.0, 1.0), wp.randf(s, -1.0, 1.0)) * p.spawn_lin_vel
    av = wp.vec3(wp.randf(s, -1.0, 1.0), wp.randf(s, -1.0, 1.0), wp.randf(s, -1.0, 1.0)) * p.spawn_ang_vel
    spawn_pose[e] = wp.transform(wp.vec3(r * wp.cos(a), r * wp.sin(a), z), q)
    spawn_lin_vel[e] = lv
    spawn_ang_vel[e] = av
    episode_length[e] = 0
    latch[e] = 0
    rest_time[e] = 0.0
    rng[e] = s


@wp.func
def world_to_obs_frame(frame_yaw: float) -> wp.quat:
    """Rotation from the world frame to the observation frame: the world frame yawed by ``frame_yaw`` [rad]
    about z (``LandingEnvCfg.obs_frame``)."""
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), -frame_yaw)


@wp.kernel
def clean_obs_kernel(
    p: TaskParams,
    geo: EventGeometry,
    deck: wp.array2d[float],
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    drone_body: wp.array[wp.int32],
    frame_yaw: wp.array[float],
    clean: wp.array2d[float],
):
    """The clean, scaled state vector (``tasks.observations.STATE_SPECS``): d * scale_pos (obs frame),
    v * scale_vel (obs frame), omega_b * scale_ang_vel (body), q (x y z w, body to obs frame, w >= 0).

    The observation frame is the world frame yawed by ``frame_yaw[e]`` about z (0 for ``obs_frame="world"``,
    the spawn heading for ``"heading"``): inertial, z up, fixed for the episode."""
    e = wp.tid()
    b = drone_body[e]
    x = body_q[b]
    v = body_qd[b]
    pos = wp.transform_get_translation(x)
    to_obs = world_to_obs_frame(frame_yaw[e])
    q_world = wp.transform_get_rotation(x)
    q = wp.mul(to_obs, q_world)
    if q[3] < 0.0:
        q = wp.quat(-q[0], -q[1], -q[2], -q[3])
    d = wp.quat_rotate(to_obs, deck_position(deck, e) + wp.vec3(0.0, 0.0, geo.target_height) - pos)
    w_b = wp.quat_rotate_inv(q_world, wp.spatial_bottom(v))
    lin = wp.quat_rotate(to_obs, wp.spatial_top(v))
    for i in range(3):
        clean[e, OFS_POS + i] = d[i] * p.scale_pos
        clean[e, OFS_VEL + i] = lin[i] * p.scale_vel
        clean[e, OFS_ANG_VEL + i] = w_b[i] * p.scale_ang_vel
    for i in range(4):
        clean[e, OFS_QUAT + i] = q[i]


@wp.kernel
def critic_obs_kernel(
    p: TaskParams,
    clean: wp.array2d[float],
    flags: wp.array[wp.int32],
    deck: wp.array2d[float],
    thrust: wp.array2d[float],
    time_since_valid: wp.array[float],
    frame_yaw: wp.array[float],
    critic: wp.array2d[float],
):
    """Privileged critic observation (``tasks.observations.critic_layout``): the clean state vector, deck velocity
    (observation frame) and yaw rate, rotor thrusts / T_max, on-deck and ground flags, time since the last valid
    policy observation [s]."""
    e = wp.tid()
    for i in range(STATE_DIM):
        critic[e, i] = clean[e, i]
    v_deck = wp.quat_rotate(world_to_obs_frame(frame_yaw[e]), deck_velocity(deck, e))
    critic[e, OFS_DECK_VEL] = v_deck[0] * p.scale_vel
    critic[e, OFS_DECK_VEL + 1] = v_deck[1] * p.scale_vel
    critic[e, OFS_DECK_YAW_RATE] = deck_yaw_rate(deck, e) * p.scale_ang_vel
    for i in range(4):
        critic[e, OFS_THRUST + i] = thrust[e, i] / p.thrust_max
    f = flags[e]
    critic[e, OFS_ON_DECK] = wp.where((f & EVENT_ON_DECK) != 0, 1.0, 0.0)
    critic[e, OFS_ON_GROUND] = wp.where((f & EVENT_GROUND) != 0, 1.0, 0.0)
    critic[e, OFS_TIME_SINCE_VALID] = time_since_valid[e]


@wp.kernel
def privileged_conditions_kernel(
    p: TaskParams,
    dyn_scale: wp.array2d[float],
    air_vel: wp.array[wp.vec3],
    delay: wp.array[wp.int32],
    flicker: wp.array[float],
    noise: wp.array[float],
    sensor_rate: wp.array2d[float],
    frame_yaw: wp.array[float],
    critic: wp.array2d[float],
):
    """The critic's privileged episode conditions (``tasks.observations.CONDITION_SPECS``): drawn airframe scales
    - 1, the air velocity (observation frame, scaled), the policy group's delay [s], the flicker probability, the
    noise ratio and the sensor rates as fractions of the control rate."""
    e = wp.tid()
    for i in range(dyn_scale.shape[1]):
        critic[e, OFS_AIRFRAME + i] = dyn_scale[e, i] - 1.0
    w = wp.quat_rotate(world_to_obs_frame(frame_yaw[e]), air_vel[e])
    for i in range(3):
        critic[e, OFS_AIR_VEL + i] = w[i] * p.scale_vel
    critic[e, OFS_OBS_LATENCY] = float(delay[e]) * p.dt
    critic[e, OFS_SENSOR_FAULTS] = flicker[e]
    critic[e, OFS_SENSOR_FAULTS + 1] = noise[e]
    for g in range(sensor_rate.shape[1]):
        critic[e, OFS_SENSOR_FAULTS + 2 + g] = sensor_rate[e, g] * p.dt


@wp.kernel
def land_state_kernel(
    p: TaskParams,
    latch: wp.array[wp.int32],
    latch_vals: wp.array2d[float],
    rest_time: wp.array[float],
    ofs: int,
    critic: wp.array2d[float],
):
    """The critic's land-detector state (``tasks.observations.LAND_STATE_SPECS``) from column ``ofs``: touched the
    deck, first touchdown within the reward's safe speed (``reward_safe_speed``: what the bonus will be paid for) and
    the safe tilt and not off the deck since, landed, settled (each 0 or 1), and the rest timer / ``settle_time``."""
    e = wp.tid()
    lt = latch[e]
    touched = (lt & LATCH_TOUCHED) != 0
    safe_so_far = touched and first_touchdown_kept_safe(lt, latch_vals[e, 0], latch_vals[e, 3],
                                                        p.reward_safe_speed, p)
    critic[e, ofs] = wp.where(touched, 1.0, 0.0)
    critic[e, ofs + 1] = wp.where(safe_so_far, 1.0, 0.0)
    critic[e, ofs + 2] = wp.where((lt & LATCH_LANDED) != 0, 1.0, 0.0)
    critic[e, ofs + 3] = wp.where((lt & LATCH_SETTLED) != 0, 1.0, 0.0)
    critic[e, ofs + 4] = rest_time[e] / p.settle_time


@wp.kernel
def log_kernel(decay: float, log_step: wp.array[float], log_ema: wp.array[float], nonfinite_total: wp.array[float],
               step_count: wp.array[wp.int64], out: wp.array[float]):
    """Exponential moving averages (factor ``decay`` per step) of the ended episodes' statistics, and the running
    totals of non-finite states and actions (``nonfinite_total[0]``, ``[1]``); counts the control steps taken
    (``step_count``)."""
    step_count[0] = step_count[0] + wp.int64(1)
    for i in range(LOG_SUMS):
        log_ema[i] = decay * log_ema[i] + log_step[i]
    n = wp.max(log_ema[LOG_DONE], 1.0e-6)
    nonfinite_total[0] = nonfinite_total[0] + log_step[LOG_NONFINITE]
    nonfinite_total[1] = nonfinite_total[1] + log_step[LOG_NONFINITE_ACTION]
    out[0] = log_ema[LOG_SUCCESS] / n
    out[1] = log_ema[LOG_CRASH] / n
    out[2] = log_ema[LOG_OUT_OF_RANGE] / n
    out[3] = log_ema[LOG_TIME_OUT] / n
    out[4] = log_ema[LOG_STAYED] / n
    out[5] = log_ema[LOG_TOUCH_SPEED] / wp.max(log_ema[LOG_TOUCHED], 1.0e-6)
    out[6] = log_ema[LOG_FINAL_DIST] / wp.max(log_ema[LOG_DONE] - log_ema[LOG_NONFINITE], 1.0e-6)
    out[7] = nonfinite_total[0]
    out[8] = nonfinite_total[1]
    out[9] = log_ema[LOG_SAFE] / n
