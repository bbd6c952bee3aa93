"""``LandingEnv``: a quadrotor lands on a moving Husky, as an rsl_rl ``VecEnv``.

One control step (100 Hz by default) is a single device program — captured as a CUDA graph on CUDA
devices — of: physics substeps (platform kinematics, rotor model, Newton collision + solver), event
flags, reward and terminations, masked reset of the ended envs, fresh events, observations and sensor
corruption. ``step()`` only copies the actions in, launches it and clones the outputs: no host syncs,
no per-env Python.

Observation groups (TensorDict), laid out by :mod:`tasks.observations` and published as ``env.obs_layouts``
(names, slices, frames, units, scales):

* ``policy`` (N, 13): the corrupted (scenario) vector ``target_rel_pos, lin_vel, ang_vel, quat``: deck target
  minus UAV position and UAV COM velocity in the observation frame (``obs_frame``), body angular velocity
  (body frame), attitude quaternion (x, y, z, w) with w >= 0; scaled by ``obs_scale_*``.
* ``critic`` (N, 23): the clean 13-vector, then ``deck_lin_vel``, ``deck_yaw_rate``, ``rotor_thrust`` / T_max,
  ``on_deck``, ``on_ground`` and ``time_since_valid`` [s].

Actions (N, 4) in [-1, 1] (clipped): thrust command ``(a + 1) / 2 * T_max`` per rotor 1..4.

Reward: a sum of named terms (:data:`tasks.landing_kernels.REWARD_TERMS`; ``env.reward_terms`` after a step), each
logged as ``extras["log"]["Episode_Reward/<term>"]``: its sum over an episode, averaged over the episodes that ended
on the step (Isaac Lab's convention; rsl_rl writes it to TensorBoard). The kernels' constants, ``TaskParams``, are
generated from :class:`LandingEnvCfg` (:data:`tasks.landing_kernels.TASK_PARAMS`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np
import torch
import warp as wp
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from uav_warp.cfg_struct import bundle
from uav_warp.config import apply_overrides
from uav_warp.dynamics import DynamicsCfg
from uav_warp.events import make_event_geometry
from uav_warp.params import HuskyParams, QuadrotorParams, default_husky, default_quadrotor
from uav_warp.rng import STREAM_RESET, STREAM_SENSOR, check_seed, env_streams
from uav_warp.sensors import (SensorCfg, SensorState, corrupt_kernel, delay_kernel, make_sensor_params,
                              sensor_reset_kernel)
from uav_warp.trajectories import make_trajectory_set
from uav_warp.wind import WindCfg
from uav_warp.world import SimCfg, World, check_disturbance_change, episode_start

from . import landing_kernels as K
from .landing_kernels import OBS_FRAMES, REWARD_TERMS, REWARDS, TILT_TERMS, YAW_TERMS  # noqa: F401 (re-exported)
from .observations import OBS_DIM, critic_layout, policy_layout, sensor_groups

LIVE_FIELDS = ("soft_landing", "wind", "dynamics", "sensors")
"""Config fields :meth:`LandingEnv.update_cfg` can change while the env runs: the soft-landing reward's weights and
the ranges the disturbances are drawn from (wind, the airframe, and of the sensors :data:`LIVE_SENSOR_FIELDS`)."""
LIVE_SENSOR_FIELDS = ("latency_ms", "flicker_p_range", "noise_s_range", "rate_range")
"""The :class:`uav_warp.sensors.SensorCfg` fields :meth:`LandingEnv.update_cfg` can change: per-episode ranges."""
TERM_BUFFERS = ("env._reward_terms", "env._reward_sums", "env._latch_rise", "env._log_reward_step",
                "env._log_reward_out")
"""Snapshot buffers of the reward's named terms (:meth:`LandingEnv.load_state_dict` zeroes them when missing)."""


@dataclass
class LandDetectCfg:
    """The flight stack's landing detector (docs/task.md section 5): the UAV counts as settled once it has been on the
    deck, moving slower than ``settle_speed`` relative to it, for ``settle_time`` without a break; with
    ``enabled`` the motors are then cut (zero-thrust command) for the rest of the episode, as an autopilot disarms
    after touchdown. Off in the paper's task."""

    enabled: bool = False
    """Cut the motors once settled (False: the detector only times the rest, for the soft-landing reward)."""
    end_episode: bool = False
    """End the episode (terminated, no bootstrap) when the detector fires: the trial is over once the UAV has
    settled, and counts as having stayed on the deck. With the soft-landing reward the episode's remaining reward
    is then paid at once as ``SoftLandingRewardCfg.rest_bonus`` (if landed)."""
    settle_time: float = 1.0
    """Time on the deck below ``settle_speed`` before the detector fires [s]."""
    settle_speed: float = 0.25
    """Largest speed relative to the deck that counts as resting [m/s]."""

    def validate(self) -> None:
        if not (0.05 <= self.settle_time <= 10.0):
            raise ValueError(f"LandDetectCfg.settle_time must be in [0.05, 10] s (got {self.settle_time})")
        if not (0.0 < self.settle_speed <= 2.0):
            raise ValueError(f"LandDetectCfg.settle_speed must be in (0, 2] m/s (got {self.settle_speed})")


@dataclass
class SoftLandingRewardCfg:
    """Terms the ``"soft_landing"`` reward adds to the paper's per-step reward (docs/task.md §4): one-time terms at
    the first contact and at the land detector, and optional per-step speed terms (off by default)."""

    touchdown_penalty: float = 100.0
    """Penalty per m/s of speed relative to the deck above ``safe_touchdown_speed`` at the first deck contact. A crash
    onto the ground pays no such penalty, so a value far above the per-step reward a crash gives up teaches the
    policy to crash (docs/robust/README.md)."""
    safe_landing_bonus: float = 200.0
    """Bonus when the land detector fires after a safe first contact (within ``safe_touchdown_speed`` and
    ``safe_touchdown_tilt``, landed, no break from the deck) — the reward of the safe-landing metric itself."""

    approach_speed_penalty: float = 0.0
    """Per-step penalty per m/s of UAV speed relative to the deck point below it, weighted by ``r_dist``
    (1 at the target, 0.5 at 1 m): ``-approach_speed_penalty * r_dist * |v - v_deck|``. It asks the policy to
    match the deck's motion as it closes in, so that it touches down slowly and can come to rest."""
    speed_envelope_gain: float = 0.0
    """Per-step factor on the paper's R for flying faster than a speed envelope that closes in on the deck:
    ``R / (1 + speed_envelope_gain * max(0, |v - v_deck| - (safe_touchdown_speed + speed_envelope_slope * |d|)))``
    [1 / (m/s)]; ``v_deck`` is the velocity of the deck point under the UAV, ``|d|`` the distance to the target [m].
    A factor, not a penalty: the reward stays positive, so ending the episode early never pays."""
    speed_envelope_slope: float = 1.0
    """Growth of the allowed deck-relative speed with the distance to the target [(m/s) / m]: 0.5 m/s at the
    target (``safe_touchdown_speed``), 1.5 m/s at 1 m with the default."""
    rest_bonus: float = 400.0
    """(``land_detect.end_episode`` only) Paid when the detector ends the episode of a landed UAV: the per-step
    reward it gives up by ending, ``R_max / (1 - gamma) = 4 / (1 - 0.99)`` for the default agent. Without it
    ending the episode would make hovering over the deck worth more than landing."""
    safe_landing_bonus_grade: float = 0.0
    """Share of ``safe_landing_bonus`` lost per unit of touchdown speed over the reward's safe speed: the bonus paid
    is ``safe_landing_bonus * (1 - safe_landing_bonus_grade * v_td / v_safe)`` (v_td: first-contact speed relative
    to the deck, v_safe: ``reward_touchdown_speed`` or the metric's) [1]. 0: the whole bonus for any safe touchdown;
    0.5: the whole at rest, half at v_safe. A lump sum paid later is worth less under the discount, so a
    constant bonus pays for hurrying down; a graded one pays back for touching down slower (docs/task.md §4)."""
    safe_landing_bonus_error_grade: float = 0.0
    """Share of ``safe_landing_bonus`` lost per unit of touchdown error over the landing radius: the bonus is also
    multiplied by ``1 - safe_landing_bonus_error_grade * e_td / landing_radius`` (e_td: distance from the deck
    target when the UAV first counted as landed, the metric's touchdown error [m]; ``landing_radius``: the metric's,
    0.2 m by default) [1]. 0: the same bonus anywhere inside the radius. The paper's reward is flat near the target
    (``1 / (1 + d^2)`` loses 4 % at 0.2 m), so without it only the bonus's cliff at the landing radius asks for
    centring; a graded bonus pays for every centimetre (docs/task.md §4)."""
    centring_bonus: float = 0.0
    """Per-step bonus for being close to the deck target: ``+centring_bonus * exp(-|d|^2 / centring_radius^2)``
    (|d|: distance to the target [m]), nearly 0 beyond twice ``centring_radius``. The paper's ``r_dist`` is flat
    near the target (it loses 1 % at 0.1 m), so only the landing radius's edge asks for centring; this term pays for
    every centimetre on the approach and at rest. It raises the per-step reward's maximum by ``centring_bonus``, so
    with ``land_detect.end_episode`` raise ``rest_bonus`` by ``centring_bonus / (1 - gamma)`` (100 per unit for the
    default agent), or ending a centred rest would pay less than hovering on (docs/task.md §4)."""
    centring_radius: float = 0.1
    """Width of ``centring_bonus``'s bell [m]: the bonus falls to 37 % at this distance from the target."""
    rest_bonus_safe_only: bool = False
    """Pay ``rest_bonus`` only when the landing it ends is safe (the condition of ``safe_landing_bonus``); False pays
    it for any landed UAV the detector stops. With False, ending an episode sooner discounts its value less, so a
    fast touchdown that settles earns the stake near the deck early; True leaves a fast touchdown with nothing for
    the episode's remaining time (docs/task.md §4)."""
    reward_touchdown_speed: float = 0.0
    """The touchdown speed relative to the deck [m/s] up to which the reward counts a first contact as safe (for
    ``safe_landing_bonus``) and above which ``touchdown_penalty`` applies. 0: the metric's ``safe_touchdown_speed``.
    A value below it asks the policy for a margin under the metric's threshold, so that the spread of its
    touchdowns stays inside the metric's (docs/robust/README.md)."""

    def validate(self) -> None:
        for name in ("touchdown_penalty", "safe_landing_bonus", "approach_speed_penalty", "rest_bonus",
                     "speed_envelope_gain", "centring_bonus"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1e4):
                raise ValueError(f"SoftLandingRewardCfg.{name} must be in [0, 1e4] (got {v})")
        if not (0.0 <= self.speed_envelope_slope <= 100.0):
            raise ValueError(f"SoftLandingRewardCfg.speed_envelope_slope must be in [0, 100] 1/s "
                             f"(got {self.speed_envelope_slope})")
        if not (0.01 <= self.centring_radius <= 2.0):
            raise ValueError(f"SoftLandingRewardCfg.centring_radius must be in [0.01, 2] m "
                             f"(got {self.centring_radius})")
        if not (0.0 <= self.safe_landing_bonus_grade <= 1.0):
            raise ValueError(f"SoftLandingRewardCfg.safe_landing_bonus_grade must be in [0, 1] "
                             f"(got {self.safe_landing_bonus_grade})")
        if not (0.0 <= self.safe_landing_bonus_error_grade <= 1.0):
            raise ValueError(f"SoftLandingRewardCfg.safe_landing_bonus_error_grade must be in [0, 1] "
                             f"(got {self.safe_landing_bonus_error_grade})")
        if not (0.0 <= self.reward_touchdown_speed <= 10.0):
            raise ValueError(f"SoftLandingRewardCfg.reward_touchdown_speed must be in [0, 10] m/s (0: the metric's "
                             f"safe_touchdown_speed; got {self.reward_touchdown_speed})")


TASKS: dict[str, dict] = {
    "paper": {},
    "soft_landing": {"reward": "soft_landing", "land_detect": {"enabled": True, "end_episode": True},
                     "privileged_critic": True},
}
"""Named task variants as ``LandingEnvCfg`` overrides: ``paper`` (the reference task: Table 2) and ``soft_landing``
(the soft-landing reward; the land detector cuts the motors and ends the episode; the episode's conditions in the
critic; docs/task.md sections 4-5). ``end_episode`` was chosen over running on to the time-out on validation trials
(seed 11): docs/robust/README.md."""


@dataclass
class LandingEnvCfg:
    """Configuration of the landing task. Lengths in m, times in s, angles in rad."""

    num_envs: int = 4096
    seed: int = 0
    scenario: str = "mdp"
    """Named sensor scenario for the ``policy`` group (see ``tasks.scenarios``)."""
    episode_length_s: float = 20.0
    sim: SimCfg = field(default_factory=SimCfg)
    quadrotor: QuadrotorParams = field(default_factory=default_quadrotor)
    husky: HuskyParams = field(default_factory=default_husky)
    sensors: SensorCfg = field(default_factory=SensorCfg)
    """Corruption of the ``policy`` group (flicker, noise, sensor rates, latency); set by the scenario."""
    dynamics: DynamicsCfg = field(default_factory=DynamicsCfg)
    """Per-env airframe randomisation (:mod:`uav_warp.dynamics`); off unless the scenario turns it on."""
    wind: WindCfg = field(default_factory=WindCfg)
    """Mean wind and gusts (:mod:`uav_warp.wind`); still air unless the scenario sets it."""
    privileged_critic: bool = False
    """Append the episode's drawn conditions — airframe scales, air velocity, observation delay, sensor fault levels
    — to the ``critic`` group (``tasks.observations.CONDITION_SPECS``); the ``policy`` group never sees them."""
    critic_land_state: bool = False
    """Append the land detector's latches and rest timer to the ``critic`` group
    (``tasks.observations.LAND_STATE_SPECS``), so that the soft-landing reward's one-time terms are a function of
    the critic's input (docs/task.md section 4); the ``policy`` group never sees them."""

    trajectory_set: str = "train"
    """``"train"``: the 30-trajectory library; ``"heldout"``: ``heldout_count`` evaluation trajectories
    drawn from ``heldout_seed`` (never equal to a training one)."""
    heldout_seed: int = 0
    heldout_count: int = 256

    spawn_radius: float = 5.0
    """UAV start: uniform over a disc of this radius (horizontal) around the Husky [m]."""
    spawn_height: tuple[float, float] = (1.0, 4.0)
    """UAV start height range above the ground [m]."""
    spawn_tilt: float = 0.2
    """Initial roll and pitch uniform in [-spawn_tilt, spawn_tilt] [rad]; yaw uniform."""
    spawn_lin_vel: float = 0.5
    """Initial linear velocity, uniform per axis in [-v, v] [m/s]."""
    spawn_ang_vel: float = 0.3
    """Initial angular velocity, uniform per axis in [-w, w] [rad/s]."""

    out_of_range: float = 8.0
    """Terminate when |d| exceeds this distance [m]."""
    landing_radius: float = 0.2
    """Success (the paper's metric): on the deck with |d| below this [m], once, before any crash or out-of-range."""
    safe_touchdown_speed: float = 0.5
    """Safe landing: the largest speed relative to the deck at the first deck contact [m/s]."""
    safe_touchdown_tilt: float = math.radians(15.0)
    """Safe landing: the largest tilt (angle of the body z axis from vertical) at the first deck contact [rad].
    A safe landing also lands (``landing_radius``) and stays in contact with the deck, inside its footprint, from
    the first contact to the end of the episode."""
    reward: str = "paper"
    """``"paper"`` (default; the reference reward, section 4 of docs/task.md, that Table 2 uses) or
    ``"soft_landing"`` (the paper's reward plus the :class:`SoftLandingRewardCfg` terms)."""
    soft_landing: SoftLandingRewardCfg = field(default_factory=SoftLandingRewardCfg)
    land_detect: LandDetectCfg = field(default_factory=LandDetectCfg)
    """Landing detector and motor cut-off (off by default)."""
    yaw_term: str = "yaw_rate"
    """Reward yaw term: ``"yaw_rate"`` (default; body yaw rate — the deck is symmetric enough that any
    heading lands, so only spinning is penalised) or ``"yaw_angle"`` (heading error to the Husky)."""
    tilt_term: str = "tilt"
    """Reward tilt term: ``"tilt"`` (default; 1 - up_z, penalises roll and pitch alike, as suits a
    symmetric X airframe) or ``"pitch"`` (the pitch angle only, as in the reference's choice)."""

    obs_frame: str = "heading"
    """Frame of the observation's world-frame entries (d, v, q and the critic's deck velocity): ``"heading"``
    (default): the world frame yawed about z so that the UAV's spawn heading is 0, fixed for the episode
    (inertial, z up; the physics and the reward are unchanged), or ``"world"``: the simulation frame. The
    attitude quaternion has no sign convention without a jump somewhere: with w >= 0 it jumps at 180 deg of
    rotation, which a level UAV meets at yaw +-180 deg. In ``"world"``, with uniform spawn yaw, a quarter of
    the episodes start next to that jump, and the policies trained there fail mostly in those (the
    rpo_full MDP policy: 16 of 300 trials, all 16 at |yaw| > 90 deg); ``"heading"`` starts every episode at
    observed yaw 0 (docs/results.md section 1)."""

    obs_scale_pos: float = 0.2
    """Scale of d in the observation [1/m] (5 m -> 1)."""
    obs_scale_vel: float = 0.5
    """Scale of velocities [s/m] (2 m/s -> 1)."""
    obs_scale_ang_vel: float = 1.0 / math.pi
    """Scale of angular velocities [s/rad] (pi rad/s -> 1)."""
    log_decay: float = 0.98
    """Per-step decay of the moving averages of episode statistics in ``extras["log"]``."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field outside its valid range."""
        if self.num_envs < 1:
            raise ValueError(f"num_envs must be >= 1 (got {self.num_envs})")
        check_seed(self.seed, "seed")
        check_seed(self.heldout_seed, "heldout_seed")
        if not (0.0 < self.episode_length_s <= 600.0):
            raise ValueError(f"episode_length_s must be in (0, 600] s (got {self.episode_length_s})")
        if self.yaw_term not in YAW_TERMS:
            raise ValueError(f"yaw_term must be one of {YAW_TERMS} (got {self.yaw_term!r})")
        if self.obs_frame not in OBS_FRAMES:
            raise ValueError(f"obs_frame must be one of {OBS_FRAMES} (got {self.obs_frame!r})")
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS} (got {self.reward!r})")
        self.soft_landing.validate()
        self.land_detect.validate()
        if self.tilt_term not in TILT_TERMS:
            raise ValueError(f"tilt_term must be one of {TILT_TERMS} (got {self.tilt_term!r})")
        if self.trajectory_set not in ("train", "heldout"):
            raise ValueError(f"trajectory_set must be 'train' or 'heldout' (got {self.trajectory_set!r})")
        lo, hi = self.spawn_height
        if not (self.husky.deck_height + self.quadrotor.gear_height < lo <= hi):
            raise ValueError("spawn_height must satisfy deck_height + gear_height < min <= max "
                             f"(got {self.spawn_height})")
        if not (0.0 <= self.spawn_radius < self.out_of_range):
            raise ValueError(f"spawn_radius must be in [0, out_of_range) (got {self.spawn_radius})")
        if not (0.0 <= self.spawn_tilt < 0.5 * math.pi):
            raise ValueError(f"spawn_tilt must be in [0, pi/2) rad (got {self.spawn_tilt})")
        if self.spawn_lin_vel < 0 or self.spawn_ang_vel < 0:
            raise ValueError("spawn_lin_vel and spawn_ang_vel must be >= 0")
        if not (0.0 < self.landing_radius < 1.0):
            raise ValueError(f"landing_radius must be in (0, 1) m (got {self.landing_radius})")
        if not (0.0 < self.safe_touchdown_speed <= 10.0):
            raise ValueError(f"safe_touchdown_speed must be in (0, 10] m/s (got {self.safe_touchdown_speed})")
        if not (0.0 < self.safe_touchdown_tilt < 0.5 * math.pi):
            raise ValueError(f"safe_touchdown_tilt must be in (0, pi/2) rad (got {self.safe_touchdown_tilt})")
        if not (0.0 <= self.log_decay < 1.0):
            raise ValueError(f"log_decay must be in [0, 1) (got {self.log_decay})")
        self.sim.validate()
        self.sensors.validate(1.0 / self.sim.dt)
        self.dynamics.validate(self.quadrotor)
        self.wind.validate()

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


K.check_task_params(LandingEnvCfg)  # every field reaches TaskParams or is declared to go elsewhere


class LandingEnv(VecEnv):
    """Vectorised landing task; see the module docstring for observations and actions."""

    def __init__(self, cfg: LandingEnvCfg, device: str | torch.device = "cpu"):
        cfg.validate()
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.num_actions = 4
        self.device = torch.device(device)
        self.max_episode_length = K.episode_steps(cfg.episode_length_s, cfg.sim.dt)
        self.wp_device = wp.get_device(str(self.device) if self.device.type == "cuda" else "cpu")
        if self.device.type == "cuda":
            # One stream for Warp and torch: ordering without host syncs.
            torch.cuda.set_stream(wp.stream_to_torch(self.wp_device.stream))

        q, h = cfg.quadrotor, cfg.husky
        self.trajectories = make_trajectory_set(cfg.trajectory_set, cfg.heldout_count, cfg.heldout_seed, h.max_speed)
        self._traj = self.trajectories.to_device(self.wp_device)
        self.world = World(cfg.num_envs, self.wp_device, self._traj, q, h, cfg.sim, dynamics=cfg.dynamics,
                           wind=cfg.wind, seed=cfg.seed, preload=(K.reset_kernel.module, corrupt_kernel.module))
        self._geo = make_event_geometry(q, h, landing_radius=cfg.landing_radius)
        self._params = self._make_params()
        self._sensor_params = make_sensor_params(cfg.sensors, cfg.sim.dt, cfg.seed)
        self.obs_layouts = {"policy": policy_layout(cfg), "critic": critic_layout(cfg)}
        """Named layouts of the observation groups (:class:`uav_warp.obs_layout.ObsLayout`)."""
        self._alloc()
        self._graph = None

        use_graph = cfg.sim.use_cuda_graph
        if use_graph is None:
            use_graph = self.wp_device.is_cuda
        if use_graph:
            self._capture()
        self._reset_mask.fill_(True)
        self._reset_and_observe()

    # -- setup --------------------------------------------------------------------------------------

    def _make_params(self) -> K.TaskParams:
        return K.make_task_params(self.cfg)

    def _alloc(self) -> None:
        n, dev = self.num_envs, self.wp_device
        z = lambda *shape, dtype=float: wp.zeros(shape, dtype=dtype, device=dev)  # noqa: E731
        self._flags = z(n, dtype=wp.int32)
        self._deck = z(n, 6)
        self._ep_len = z(n, dtype=wp.int32)
        self._latch = z(n, dtype=wp.int32)
        self._latch_vals = z(n, 4)
        self._rest_time = z(n)
        self._reward = z(n)
        self._terminated = z(n, dtype=wp.bool)
        self._time_out = z(n, dtype=wp.bool)
        self._done = z(n, dtype=wp.bool)
        self._reset_mask = z(n, dtype=wp.bool)
        self._frame_yaw = z(n)
        self._record = wp.full((n, len(K.REC_COLUMNS)), wp.nan, dtype=float, device=dev)
        self._log_step = z(K.LOG_SUMS)
        self._log_ema = z(K.LOG_SUMS)
        self._nonfinite_total = z(2)
        self._action_fault = z(n, dtype=wp.int32)
        self._log_out = z(len(K.LOG_KEYS))
        self._clean = z(n, OBS_DIM)
        self._policy = z(n, OBS_DIM)
        self._critic = z(n, self.obs_layouts["critic"].dim)
        self._time_since_valid = z(n)
        groups = sensor_groups(self.obs_layouts["policy"])
        self._sensor_group = wp.array(np.asarray(groups, dtype=np.int32), dtype=wp.int32, device=dev)
        self._sensor_rate = z(n, max(groups) + 1)
        self._sensor_phase = z(n, max(groups) + 1)
        sc = self.cfg.sensors
        self._sensor_flicker = wp.full(n, sc.flicker_p, dtype=float, device=dev)
        self._sensor_noise = wp.full(n, sc.noise_s, dtype=float, device=dev)
        depth = sc.max_latency_steps(self.cfg.sim.dt) + 1
        self._obs_delay = z(n, dtype=wp.int32)
        self._delay_count = z(n, dtype=wp.int32)
        self._delay_head = z(n, dtype=wp.int32)
        self._delay_ring = z(n, depth, OBS_DIM) if depth > 1 else None
        self._measured = z(n, OBS_DIM) if depth > 1 else self._policy
        self._spawn_pose = z(n, dtype=wp.transform)
        self._spawn_lin_vel = z(n, dtype=wp.vec3)
        self._spawn_ang_vel = z(n, dtype=wp.vec3)
        self._spawn_traj = z(n, dtype=wp.int32)
        self._spawn_t0 = z(n)
        self._spawn_theta = z(n)
        self._sensor_held = z(n, OBS_DIM)
        self._step_count = z(1, dtype=wp.int64)
        # independent per-env streams for resets and for sensor corruption
        self._rng_reset = env_streams(self.cfg.seed, STREAM_RESET, n, dev)
        self._rng_sensor = env_streams(self.cfg.seed, STREAM_SENSOR, n, dev)
        # the reward's terms: this step's, each episode's sums, the sums over this step's ended episodes, their means
        self._reward_terms = z(n, K.NUM_TERMS)
        self._reward_sums = z(n, K.NUM_TERMS)
        self._latch_rise = z(n, dtype=wp.int32)
        self._log_reward_step = z(K.NUM_TERMS)
        self._log_reward_out = z(K.NUM_TERMS)
        self._bundle()

        t = wp.to_torch
        self._ep_len_t = t(self._ep_len)
        self._reward_t = t(self._reward)
        self._done_t = t(self._done)
        self._time_out_t = t(self._time_out)
        self._terminated_t = t(self._terminated)
        self._policy_t = t(self._policy)
        self._critic_t = t(self._critic)
        self._log_out_t = t(self._log_out)
        self._log_reward_out_t = t(self._log_reward_out)
        self._reward_terms_t = t(self._reward_terms)
        self._record_t = t(self._record)
        self._actions_t = t(self.world.actions)

    def _bundle(self) -> None:
        """The kernels' struct arguments over the buffers above and the world's (built once: the arrays never move)."""
        w = self.world
        self._world_view = bundle(K.WorldView, drone=w.drone_bodies, state=w.states(), deck=self._deck,
                                  flags=self._flags, env_time=w.env_time, thrust=w.thrust, airframe=w.airframe,
                                  air_vel=w.air_vel)
        self._episode = bundle(K.EpisodeState, length=self._ep_len, latch=self._latch, latch_rise=self._latch_rise,
                               touchdown=self._latch_vals, rest_time=self._rest_time, frame_yaw=self._frame_yaw,
                               reward_sums=self._reward_sums)
        self._step_buffers = bundle(K.StepBuffers, action_fault=self._action_fault, reward=self._reward,
                                    reward_terms=self._reward_terms, terminated=self._terminated,
                                    time_out=self._time_out, done=self._done, reset_mask=self._reset_mask)
        self._episode_log = bundle(K.EpisodeLog, record=self._record, step_sums=self._log_step,
                                   reward_step_sums=self._log_reward_step, ema=self._log_ema,
                                   nonfinite_total=self._nonfinite_total, out=self._log_out,
                                   reward_out=self._log_reward_out)
        self._sensor_state = bundle(SensorState, ("delay_ring",), rng=self._rng_sensor, rate=self._sensor_rate,
                                    phase=self._sensor_phase, held=self._sensor_held,
                                    time_since_valid=self._time_since_valid, flicker=self._sensor_flicker,
                                    noise=self._sensor_noise, delay=self._obs_delay, delay_count=self._delay_count,
                                    delay_head=self._delay_head,
                                    **({} if self._delay_ring is None else {"delay_ring": self._delay_ring}))
        self._start = episode_start(self._spawn_pose, self._spawn_lin_vel, self._spawn_ang_vel, self._spawn_traj,
                                    self._spawn_t0, self._spawn_theta)

    # -- device program -----------------------------------------------------------------------------

    def _launch(self, kernel, *inputs, dim: int | None = None) -> None:
        wp.launch(kernel, dim=self.num_envs if dim is None else dim, device=self.wp_device, inputs=list(inputs))

    def _reset_and_observe(self) -> None:
        """Start new episodes in the envs flagged in ``_reset_mask``, then observe every env."""
        p, ep, world, sensors = self._params, self._episode, self._world_view, self._sensor_state
        self._launch(K.reset_kernel, p, self._reset_mask, self._rng_reset, self._traj.count, self._start, ep)
        self.world.start_episodes(self._reset_mask, self._start)
        self._launch(sensor_reset_kernel, self._sensor_params, self._reset_mask, sensors)
        self._events()
        self._launch(K.clean_obs_kernel, p, self._geo, world, ep, self._clean)
        self._launch(corrupt_kernel, self._sensor_params, self._sensor_group, self._step_count, self._clean, sensors,
                     self._measured)
        if self._delay_ring is not None:
            self._launch(delay_kernel, sensors, self._measured, self._policy)
        self._launch(K.critic_obs_kernel, p, world, ep, sensors, self._clean, self._critic)
        if self.cfg.privileged_critic:
            self._launch(K.privileged_conditions_kernel, p, world, ep, sensors, self._critic)
        if self.cfg.critic_land_state:
            self._launch(K.land_state_kernel, p, ep, self.obs_layouts["critic"]["land_state"].start, self._critic)

    def _events(self) -> None:
        self.world.eval_events(self._geo, self._flags, self._deck)

    def _step_device(self) -> None:
        """One control step: guard the actions, the physics, events, the land detector, the reward's terms, the
        terminations and records, the log; then reset the ended envs and observe."""
        p, geo, world, ep, step = self._params, self._geo, self._world_view, self._episode, self._step_buffers
        self._launch(K.action_guard_kernel, p, ep, self.world.actions, step)
        self.world.simulate()
        self._events()
        self._log_step.zero_()
        self._log_reward_step.zero_()
        self._launch(K.land_detector_kernel, p, geo, world, ep)
        self._launch(K.reward_kernel, p, geo, world, ep, step)
        self._launch(K.termination_kernel, p, geo, world, ep, step, self._episode_log)
        self._launch(K.log_kernel, p, self._episode_log, self._step_count, dim=1)
        self._reset_and_observe()

    def _capture(self) -> None:
        """Capture one control step as a graph. A warm-up step first loads every module; it consumes
        random numbers and advances counters, which are then restored, so that the captured env starts
        from exactly the state an eager env with the same seed starts from."""
        saved = [(a, wp.clone(a)) for a in (self._rng_reset, self._rng_sensor, self._step_count)]
        self._reset_mask.fill_(True)
        self._reset_and_observe()
        self._step_device()
        with wp.ScopedCapture(device=self.wp_device) as cap:
            self._step_device()
        self._graph = cap.graph
        for a, copy in saved:
            wp.copy(a, copy)
        for a in (self._log_ema, self._nonfinite_total, self._log_out, self._log_reward_out, self._ep_len):
            a.zero_()

    # -- VecEnv API ---------------------------------------------------------------------------------

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps since each env's last reset (int32, (N,)); assignment copies into the device buffer."""
        return self._ep_len_t

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self._ep_len_t.copy_(value)

    def get_observations(self) -> TensorDict:
        return TensorDict({"policy": self._policy_t.clone(), "critic": self._critic_t.clone()},
                          batch_size=[self.num_envs], device=self.device)

    def step(self, actions: torch.Tensor):
        """One control step for every env (see the module docstring); returns ``(obs, rewards, dones, extras)``.

        ``actions``: a float32 tensor (num_envs, 4) on the env's device (anything else raises naming what was
        expected). A row holding NaN or inf ends that env's episode — it is reset and counted in
        ``extras["log"]["nonfinite_actions"]`` — on the device, without a host sync; the other envs are unaffected.
        """
        if not isinstance(actions, torch.Tensor):
            raise TypeError(f"actions must be a torch.Tensor (got {type(actions).__name__})")
        if actions.shape != (self.num_envs, self.num_actions):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.num_actions}), "
                             f"got {tuple(actions.shape)}")
        if actions.dtype != torch.float32:
            raise TypeError(f"actions must be float32 (got {actions.dtype}); convert with actions.float()")
        if actions.device != self.device:
            raise ValueError(f"actions must be on the env's device {self.device} (got {actions.device})")
        self._actions_t.copy_(actions)
        if self._graph is not None:
            wp.capture_launch(self._graph)
        else:
            self._step_device()
        log = self._log_out_t.clone()
        terms = self._log_reward_out_t.clone()
        extras = {
            "time_outs": self._time_out_t.clone(),
            "log": {**{k: log[i] for i, k in enumerate(K.LOG_KEYS)},
                    **{f"Episode_Reward/{k}": terms[K.REWARD_TERMS.index(k)] for k in self.reward_term_names}},
        }
        return self.get_observations(), self._reward_t.clone(), self._done_t.clone(), extras

    @property
    def reward_term_names(self) -> tuple[str, ...]:
        """The reward's terms under this config (:data:`tasks.landing_kernels.TERMS_OF_REWARD`)."""
        return K.TERMS_OF_REWARD[self.cfg.reward]

    @property
    def reward_terms(self) -> dict[str, torch.Tensor]:
        """This step's reward by term (views of (N,) device buffers, valid until the next step): the reward returned
        by :meth:`step` is their sum, in :data:`tasks.landing_kernels.REWARD_TERMS` order. ``extras["log"]`` carries
        ``Episode_Reward/<term>``: the term's sum over an episode, averaged over the episodes that ended on the step
        (held from the last step that ended any, 0 before the first)."""
        return {k: self._reward_terms_t[:, K.REWARD_TERMS.index(k)] for k in self.reward_term_names}

    # -- episode records and state access (evaluation, tests) ---------------------------------------

    @property
    def last_episode(self) -> dict[str, torch.Tensor]:
        """Outcome of each env's most recently ended episode, valid where ``["done"]`` (ended this step).

        Float columns (NaN where undefined): landed, crashed, out_of_range, time_out, stayed_on_deck (0/1);
        touchdown_speed [m/s] relative to the deck at first contact; touchdown_error [m] |d| at landing;
        time_to_land [s]; final_distance [m]; nonfinite (0/1: non-finite state); nonfinite_action (0/1: ended by
        a NaN / inf action); safe_landing (0/1: landed, first contact within ``safe_touchdown_speed`` /
        ``safe_touchdown_tilt``, on the deck without a break from it to the end); touchdown_tilt [rad] at the first
        deck contact.
        """
        rec = {k: self._record_t[:, i] for i, k in enumerate(K.REC_COLUMNS)}
        for k in ("landed", "crashed", "out_of_range", "time_out", "stayed_on_deck", "nonfinite", "nonfinite_action",
                  "safe_landing"):
            rec[k] = rec[k] > 0.5
        rec["done"] = self._done_t
        return rec

    @property
    def terminated(self) -> torch.Tensor:
        return self._terminated_t

    def observation_delay(self) -> torch.Tensor:
        """(N,) int32: how many control steps ago the current ``policy`` observation was measured (the episode's
        drawn delay, less while fewer steps of the episode are held; zeros without latency). A copy."""
        k = self.max_observation_delay
        if k == 0:
            return torch.zeros(self.num_envs, dtype=torch.int32, device=self.device)
        delay, count = wp.to_torch(self._obs_delay), wp.to_torch(self._delay_count)
        return torch.where(count >= k, delay, torch.minimum(delay, count - 1)).clamp_min(0)

    @property
    def max_observation_delay(self) -> int:
        """The longest delay :meth:`observation_delay` can return [control steps] (0 without latency)."""
        return 0 if self._delay_ring is None else self._delay_ring.shape[1] - 1

    def drone_state(self) -> dict[str, torch.Tensor]:
        """Current UAV state (copies): ``pose`` (N, 7) position [m] + quaternion xyzw, ``twist`` (N, 6) COM linear
        [m/s] + angular [rad/s] velocity, world frame."""
        pose, twist = self.world.drone_state()
        return {"pose": pose, "twist": twist}

    def platform_state(self) -> torch.Tensor:
        """(N, 6) platform state (x, y, vx, vy, heading, yaw_rate) at the current env time."""
        return wp.to_torch(self._deck)

    # -- snapshots (exact resumes) ---------------------------------------------------------------------

    def _state_arrays(self) -> dict[str, wp.array]:
        """Every device array that changes while the env runs: this env's buffers and random streams, the world's
        per-env arrays and both Newton state buffers."""
        out = {f"env.{k}": v for k, v in vars(self).items() if isinstance(v, wp.array)}
        out.update({f"world.{k}": v for k, v in vars(self.world).items() if isinstance(v, wp.array)})
        for name in ("state_0", "state_1"):
            st = getattr(self.world, name)
            for k in ("body_q", "body_qd", "body_f", "joint_q", "joint_qd"):
                out[f"world.{name}.{k}"] = getattr(st, k)
        if self.cfg.dynamics.enabled:  # the drawn airframes live in the model
            for k in ("body_mass", "body_inv_mass", "body_inertia", "body_inv_inertia", "body_com"):
                out[f"world.model.{k}"] = getattr(self.world.model, k)
        return out

    def state_dict(self) -> dict:
        """A host copy of the env's whole dynamic state (numpy arrays by name) and its configuration."""
        return {"cfg": self.cfg.to_dict(), "arrays": {k: a.numpy().copy() for k, a in self._state_arrays().items()}}

    def load_state_dict(self, state: dict) -> None:
        """Restore a :meth:`state_dict` of an env of the same configuration (``ValueError`` naming what differs);
        the solver then re-reads every world. A state saved before the reward had named terms lacks their buffers
        (:data:`TERM_BUFFERS`): they restart from zero, which changes only ``Episode_Reward/*`` of the episodes
        under way."""
        mine = self.cfg.to_dict()
        diff = sorted(k for k in mine
                      if json.dumps(mine[k], default=str) != json.dumps(state["cfg"].get(k), default=str))
        if diff:
            raise ValueError(f"the saved env state is of another configuration (differs in {diff})")
        arrays = self._state_arrays()
        saved = dict(state["arrays"])
        for k in TERM_BUFFERS:
            if k not in saved and k in arrays:
                saved[k] = np.zeros(arrays[k].shape, dtype=arrays[k].numpy().dtype)
        if set(arrays) != set(saved):
            raise ValueError("the saved env state has other buffers than this env")
        for k, a in arrays.items():
            v = saved[k]
            if v.shape != a.numpy().shape:
                raise ValueError(f"the saved env state's {k} has shape {v.shape}, this env's {a.shape}")
            a.assign(v)
        self.world.world_mask.fill_(True)
        self.world.reset_solver()
        self.world.world_mask.assign(state["arrays"]["world.world_mask"])

    def update_cfg(self, overrides: dict) -> None:
        """Change the reward's weights or the disturbance ranges while the env runs (a training curriculum,
        :mod:`rl.curriculum`).

        ``overrides`` are :class:`LandingEnvCfg` fields as for :func:`tasks.make_env`, limited to
        :data:`LIVE_FIELDS`, e.g. ``{"soft_landing": {"safe_landing_bonus": 800.0}}`` or ``{"wind": {"speed": (0.0,
        4.0)}, "sensors": {"latency_ms": (0.0, 40.0)}}``. The reward's weights take effect at the next step; a range
        at each env's next episode (the wind, the airframe, the fault levels and the delay are drawn per episode).
        No reset and no host sync on the step (a captured CUDA graph is captured again). What the env was built
        with stays: wind and airframe randomisation stay on or off, a range stays a range, and the delay stays
        within the delay buffer (at most the ``latency_ms`` maximum it was built with, and on where it was).
        Another field, or a value out of range, raises ``ValueError`` naming it; the env is then unchanged.
        """
        cfg = self.live_cfg(overrides)
        self.world.set_disturbances(cfg.wind, cfg.dynamics)
        self.cfg = cfg
        self._params = self._make_params()
        self._sensor_params = make_sensor_params(cfg.sensors, cfg.sim.dt, cfg.seed)
        if self._graph is not None:  # the graph holds the old parameters: record the step again (nothing runs)
            with wp.ScopedCapture(device=self.wp_device) as cap:
                self._step_device()
            self._graph = cap.graph

    def live_cfg(self, overrides: dict, base: LandingEnvCfg | None = None) -> LandingEnvCfg:
        """The configuration :meth:`update_cfg` would switch to from ``base`` (default: the current one), checked
        (``ValueError`` naming the first field it cannot change), without changing the env: a curriculum checks its
        stages with it before the run starts."""
        fixed = sorted(set(overrides) - set(LIVE_FIELDS))
        if fixed:
            raise ValueError(f"{fixed[0]} cannot change while the env runs (only {', '.join(LIVE_FIELDS)} can)")
        sensors = overrides.get("sensors") or {}
        fixed = sorted(set(sensors) - set(LIVE_SENSOR_FIELDS)) if isinstance(sensors, dict) else ["*"]
        if fixed:
            raise ValueError(f"sensors.{fixed[0]} cannot change while the env runs (only "
                             f"sensors.{', sensors.'.join(LIVE_SENSOR_FIELDS)} can)")
        old = base or self.cfg
        cfg = apply_overrides(old, overrides)
        cfg.validate()
        check_disturbance_change(old.wind, old.dynamics, cfg.wind, cfg.dynamics)
        for name in ("flicker_p_range", "noise_s_range"):
            if (getattr(old.sensors, name) is None) != (getattr(cfg.sensors, name) is None):
                raise ValueError(f"sensors.{name}: stays {'unset' if getattr(old.sensors, name) is None else 'a range'}"
                                 " while the env runs")
        dt, built = cfg.sim.dt, self.max_observation_delay
        want = cfg.sensors.max_latency_steps(dt)
        if want > built or (want > 0) != (built > 0):
            span = f"(0, {built * dt * 1e3:g}] ms" if built else "0 ms (the env has no delay buffer)"
            raise ValueError(f"sensors.latency_ms: while the env runs its maximum must stay in {span} (got "
                             f"{cfg.sensors.latency_ms})")
        return cfg

    def reset(self) -> TensorDict:
        """Reset every env (outside of training: rsl_rl resets envs inside ``step``)."""
        self._reset_mask.fill_(True)
        self._reset_and_observe()
        return self.get_observations()

