"""The landing task's observation layouts: the one source of every observation index.

``policy`` (13, corrupted by the scenario) and ``critic`` (23, always clean) are published as
:class:`uav_warp.obs_layout.ObsLayout` objects by :func:`policy_layout` / :func:`critic_layout` (and on every
env as ``env.obs_layouts``). The Warp kernels that fill the vectors use the offsets below, derived from the
same specs, so a change here moves the kernels, the Lee-EKF controller, the evaluator and the recorders
together.

Frames: ``"obs"`` is the task's observation frame (``LandingEnvCfg.obs_frame``: the world frame, or the world
frame yawed to the UAV's spawn heading; inertial, z up); ``"body"`` is the UAV body frame (FLU). The attitude
quaternion is (x, y, z, w), body to observation frame, with w >= 0.
"""

from __future__ import annotations

import warp as wp

from uav_warp.obs_layout import ObsLayout

# (name, size, frame, unit, scale key of LandingEnvCfg or a number, description)
STATE_SPECS = (
    ("target_rel_pos", 3, "obs", "m", "obs_scale_pos", "deck target minus UAV position"),
    ("lin_vel", 3, "obs", "m/s", "obs_scale_vel", "UAV centre-of-mass velocity"),
    ("ang_vel", 3, "body", "rad/s", "obs_scale_ang_vel", "UAV angular velocity"),
    ("quat", 4, "obs", "1", 1.0, "UAV attitude quaternion (x, y, z, w), body to observation frame, w >= 0"),
)
"""The 13-vector both groups start with (the ``policy`` group is its corrupted copy)."""

PRIVILEGED_SPECS = (
    ("deck_lin_vel", 2, "obs", "m/s", "obs_scale_vel", "deck (Husky) velocity vx, vy"),
    ("deck_yaw_rate", 1, "-", "rad/s", "obs_scale_ang_vel", "deck (Husky) yaw rate"),
    ("rotor_thrust", 4, "body", "N", "1/thrust_max", "actual rotor thrusts 1..4 / T_max"),
    ("on_deck", 1, "-", "1", 1.0, "1 if a landing-gear point touches the deck"),
    ("on_ground", 1, "-", "1", 1.0, "1 if the UAV touches the ground"),
    ("time_since_valid", 1, "-", "s", 1.0, "time since the last unflickered policy observation"),
)
"""What the ``critic`` group adds after the clean 13-vector."""

CONDITION_SPECS = (
    ("airframe_scale", 8, "-", "1", 1.0, "drawn airframe scales minus 1 (uav_warp.dynamics.DYN_COLUMNS)"),
    ("air_vel", 3, "obs", "m/s", "obs_scale_vel", "air (wind) velocity, mean + gust"),
    ("obs_latency", 1, "-", "s", 1.0, "delay of the policy observations"),
    ("sensor_faults", 6, "-", "1", 1.0,
     "this episode's flicker probability, noise ratio and the four sensor rates / control rate"),
)
"""What the ``critic`` group adds when ``LandingEnvCfg.privileged_critic`` is on: the episode's drawn
conditions."""

LAND_STATE_SPECS = (
    ("land_state", 5, "-", "1", 1.0,
     "touched the deck; first touchdown safe and not off the deck since; landed (paper metric); settled "
     "(motors cut); rest time / settle_time"),
)
"""What the ``critic`` group adds last when ``LandingEnvCfg.critic_land_state`` is on: the latches the
soft-landing reward and the land detector keep (0 or 1) and the detector's rest timer. Without them the
one-time terms are not a function of the critic's input: a UAV resting on the deck after a safe touchdown,
which the safe-landing bonus still awaits, looks the same as one that touched down too fast."""


def _resolve(specs, cfg) -> list[tuple]:
    """Specs with the scales of ``cfg`` (a ``LandingEnvCfg``); ``cfg=None`` gives scale 1 (offsets only)."""
    out = []
    for name, size, frame, unit, scale, desc in specs:
        if cfg is None:
            scale = 1.0
        elif scale == "1/thrust_max":
            scale = 1.0 / cfg.quadrotor.thrust_max
        elif isinstance(scale, str):
            scale = getattr(cfg, scale)
        out.append((name, size, frame, unit, scale, desc))
    return out


def policy_layout(cfg) -> ObsLayout:
    """The ``policy`` group's layout for a ``LandingEnvCfg`` (its observation scales)."""
    return ObsLayout.from_specs("policy", _resolve(STATE_SPECS, cfg))


def critic_layout(cfg) -> ObsLayout:
    """The ``critic`` group's layout for a ``LandingEnvCfg`` (its observation scales; with
    ``privileged_critic``, :data:`CONDITION_SPECS` appended, then with ``critic_land_state``
    :data:`LAND_STATE_SPECS`)."""
    extra = CONDITION_SPECS if cfg is not None and cfg.privileged_critic else ()
    if cfg is not None and cfg.critic_land_state:
        extra = extra + LAND_STATE_SPECS
    return ObsLayout.from_specs("critic", _resolve(STATE_SPECS + PRIVILEGED_SPECS + extra, cfg))


_POLICY = ObsLayout.from_specs("policy", _resolve(STATE_SPECS, None))
_CRITIC = ObsLayout.from_specs("critic", _resolve(STATE_SPECS + PRIVILEGED_SPECS + CONDITION_SPECS, None))
OBS_DIM = _POLICY.dim
CRITIC_DIM = _CRITIC["time_since_valid"].stop
"""Size of the critic group without the privileged conditions."""

# Offsets for the kernels (sizes do not depend on the configuration).
OFS_POS = wp.constant(_POLICY["target_rel_pos"].start)
OFS_VEL = wp.constant(_POLICY["lin_vel"].start)
OFS_ANG_VEL = wp.constant(_POLICY["ang_vel"].start)
OFS_QUAT = wp.constant(_POLICY["quat"].start)
OFS_DECK_VEL = wp.constant(_CRITIC["deck_lin_vel"].start)
OFS_DECK_YAW_RATE = wp.constant(_CRITIC["deck_yaw_rate"].start)
OFS_THRUST = wp.constant(_CRITIC["rotor_thrust"].start)
OFS_ON_DECK = wp.constant(_CRITIC["on_deck"].start)
OFS_ON_GROUND = wp.constant(_CRITIC["on_ground"].start)
OFS_TIME_SINCE_VALID = wp.constant(_CRITIC["time_since_valid"].start)
OFS_AIRFRAME = wp.constant(_CRITIC["airframe_scale"].start)
OFS_AIR_VEL = wp.constant(_CRITIC["air_vel"].start)
OFS_OBS_LATENCY = wp.constant(_CRITIC["obs_latency"].start)
OFS_SENSOR_FAULTS = wp.constant(_CRITIC["sensor_faults"].start)

SENSOR_GROUP_OF_TERM = {"target_rel_pos": 0, "lin_vel": 1, "ang_vel": 2, "quat": 3}
"""Which sensor (relative position, velocity, gyro, attitude) produces each policy term: the sensor-rate
model samples each sensor at its own rate (``uav_warp.sensors``)."""


def sensor_groups(layout: ObsLayout) -> list[int]:
    """Per element of the policy vector, the index of the sensor that produces it."""
    out = []
    for t in layout.terms:
        out += [SENSOR_GROUP_OF_TERM[t.name]] * t.size
    return out


__all__ = ["CONDITION_SPECS", "CRITIC_DIM", "LAND_STATE_SPECS", "OBS_DIM", "PRIVILEGED_SPECS", "STATE_SPECS",
           "critic_layout", "policy_layout", "sensor_groups"]
