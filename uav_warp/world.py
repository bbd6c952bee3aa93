"""The Newton world: N replicated environments, each one quadrotor (free rigid body) and one kinematic
Husky, over a shared ground plane; the physics substep loop; masked resets.

Layout per environment (Newton world e, all worlds co-located at the origin for precision): one body
labelled ``uav`` (the quadrotor) and one labelled ``husky``; each has a FREE joint with 7 coordinates
(position, quaternion xyzw) and 6 velocities (COM linear, angular; world frame). The per-env index arrays
of :class:`World` are read from the finalized model (labels and worlds), not assumed; code outside reads
body state through :meth:`World.drone_state` / :meth:`World.platform_state` and writes it through
:meth:`World.reset_envs` / :meth:`World.set_drone_state`.

One physics substep (``dt / substeps`` seconds) is: platform kinematics (pose and matching velocity
from the scripted trajectory, into body and joint coordinates) -> rotor model (motor lag, wrench into
``body_f``) -> collision detection -> solver step -> swap states. The number of substeps is even so that
``state_0`` is the current state after every policy step, which keeps CUDA-graph replays valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import newton
import numpy as np
import warp as wp

from .bodies import BodyStates, FreeBodies, body_inertials, body_states, write_free_body
from .cfg_struct import bundle
from .dynamics import DynamicsCfg, draw_dynamics_kernel, make_dynamics_params, nominal_rows
from . import kernel_preload
from .events import EventGeometry, events_kernel
from .params import HuskyParams, QuadrotorParams
from .rng import STREAM_DYNAMICS, STREAM_WIND, env_streams
from .rotors import Airframe, make_rotor_model, rotor_kernel
from .trajectories import PlatformTrack, TrajectoryArrays, platform_now
from .wind import WindCfg, make_wind_params, wind_reset_kernel, wind_step_kernel

SOLVERS = ("xpbd", "mujoco")


@dataclass
class SimCfg:
    """Physics settings. Times in seconds."""

    dt: float = 0.01
    """Policy / control period [s] (100 Hz)."""
    substeps: int = 2
    """Physics substeps per control period; even, >= 2."""
    solver: str = "xpbd"
    """``"xpbd"`` (default: fastest, carries a resting drone on the moving deck) or ``"mujoco"``."""
    xpbd_iterations: int = 4
    """XPBD constraint iterations per substep."""
    friction: float = 0.8
    """Coulomb friction coefficient of the drone's and the deck's shapes (rubber skids on aluminium)."""
    collide_every_substep: bool = True
    """Run collision detection every substep (True) or once per control period (cheaper)."""
    use_cuda_graph: bool | None = None
    """Capture the step as a CUDA graph; None = on CUDA devices only."""
    deterministic_contacts: bool = False
    """Sort the contacts after collision detection (``newton.CollisionPipeline(deterministic=True)``). The solver
    accumulates each body's contact corrections in buffer order, and without the sort that order depends on the
    other envs' contacts (narrow-phase work queues filled by atomics; on CUDA also on thread scheduling), so an env's
    trajectory can differ in the last bits when other envs change. Sorted, every env's step depends on its own state
    only. It does not make CUDA runs bit-exact by itself: XPBD adds a body's contact corrections with atomics
    (``deterministic_solver``, docs/reliability.md)."""
    deterministic_solver: bool = False
    """Compile the solver's kernels in Warp's run-to-run deterministic mode (``wp.DeterministicMode.RUN_TO_RUN``,
    passed to ``SolverXPBD`` / ``SolverMuJoCo`` as ``deterministic``): their floating-point atomics (a body's
    contact corrections summed one thread per contact) are applied in a fixed order. With ``deterministic_contacts``
    a CUDA run then repeats bit for bit on the same GPU architecture (docs/reliability.md); on the CPU the kernels
    run their threads in order anyway. Off by default: it costs step time on CUDA (docs/reliability.md)."""

    def validate(self) -> None:
        if not (0 < self.dt <= 0.05):
            raise ValueError(f"SimCfg.dt must be in (0, 0.05] s (got {self.dt})")
        if self.substeps < 2 or self.substeps % 2:
            raise ValueError(f"SimCfg.substeps must be an even integer >= 2 (got {self.substeps})")
        if self.solver not in SOLVERS:
            raise ValueError(f"SimCfg.solver must be one of {SOLVERS} (got {self.solver!r})")
        if self.xpbd_iterations < 1:
            raise ValueError(f"SimCfg.xpbd_iterations must be >= 1 (got {self.xpbd_iterations})")
        if not (0.0 <= self.friction <= 2.0):
            raise ValueError(f"SimCfg.friction must be in [0, 2] (got {self.friction})")

    @property
    def substep_dt(self) -> float:
        return self.dt / self.substeps


# ---------------------------------------------------------------------------------------------------
# Kernels


@wp.struct
class EpisodeStart:
    """The start of a new episode, per env (N,), read where a reset mask is set: the UAV ``pose`` (body origin
    position, quaternion xyzw) and COM ``lin_vel`` / ``ang_vel`` (world frame), and the platform's trajectory
    ``traj_id``, start phase ``t0`` [s] and rotation ``theta`` [rad]."""

    pose: wp.array[wp.transform]
    lin_vel: wp.array[wp.vec3]
    ang_vel: wp.array[wp.vec3]
    traj_id: wp.array[wp.int32]
    t0: wp.array[float]
    theta: wp.array[float]


def episode_start(pose, lin_vel, ang_vel, traj_id, t0, theta) -> EpisodeStart:
    return bundle(EpisodeStart, pose=pose, lin_vel=lin_vel, ang_vel=ang_vel, traj_id=traj_id, t0=t0, theta=theta)


@wp.kernel
def platform_kernel(
    tr: TrajectoryArrays,
    track: PlatformTrack,
    dt: float,
    husky: FreeBodies,
    mask: wp.array[wp.bool],
    state: BodyStates,
):
    """Write the pose and velocity of every Husky flagged in ``mask`` at its env time, then advance its env
    time by ``dt``."""
    e = wp.tid()
    if not mask[e]:
        return
    t = track.env_time[e]
    pos, vel, heading, yaw_rate = platform_now(tr, track, e)
    pose = wp.transform(wp.vec3(pos[0], pos[1], 0.0), wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), heading))
    write_free_body(state, husky, e, pose, wp.vec3(vel[0], vel[1], 0.0), wp.vec3(0.0, 0.0, yaw_rate))
    track.env_time[e] = t + dt


@wp.kernel
def reset_envs_kernel(
    mask: wp.array[wp.bool],
    start: EpisodeStart,
    drone: FreeBodies,
    airframe: Airframe,
    track: PlatformTrack,
    thrust: wp.array2d[float],
    state: BodyStates,
    world_mask: wp.array[wp.bool],
):
    """Start a new episode in the envs flagged in ``mask``: UAV state, platform trajectory, env time 0, rotors at
    the env's hover thrust; flag their worlds for ``solver.reset``."""
    e = wp.tid()
    world_mask[e] = mask[e]
    if not mask[e]:
        return
    write_free_body(state, drone, e, start.pose[e], start.lin_vel[e], start.ang_vel[e])
    track.traj_id[e] = start.traj_id[e]
    track.t0[e] = start.t0[e]
    track.theta[e] = start.theta[e]
    track.env_time[e] = 0.0
    for i in range(4):
        thrust[e, i] = airframe.hover_thrust[e]


@wp.kernel
def set_drone_kernel(
    env_ids: wp.array[wp.int32],
    pose: wp.array[wp.transform],
    lin_vel: wp.array[wp.vec3],
    ang_vel: wp.array[wp.vec3],
    drone: FreeBodies,
    state: BodyStates,
):
    i = wp.tid()
    write_free_body(state, drone, env_ids[i], pose[i], lin_vel[i], ang_vel[i])


# ---------------------------------------------------------------------------------------------------


def check_disturbance_change(wind: WindCfg, dynamics: DynamicsCfg, new_wind: WindCfg,
                             new_dynamics: DynamicsCfg) -> None:
    """``ValueError`` naming ``wind`` or ``dynamics`` where the new configuration turns that randomisation on or off:
    a built :class:`World` chose its step's kernels by it, and only its ranges can change."""
    for name, was, now in (("wind", wind.enabled, new_wind.enabled),
                           ("dynamics", dynamics.enabled, new_dynamics.enabled)):
        if was != now:
            raise ValueError(f"{name}: randomisation was built {'on' if was else 'off'} and stays so while the env "
                             f"runs (got a configuration that turns it {'on' if now else 'off'})")


class World:
    """N landing environments in one Newton model, with all per-env state on ``device``.

    Per-env arrays (device): ``actions`` (N, 4) rotor commands in [-1, 1]; ``thrust`` (N, 4) actual rotor
    thrusts [N]; ``traj_id``, ``t0`` [s], ``theta`` [rad]: the platform's trajectory, start phase and
    rotation; ``env_time`` (N,) time since the env's last reset [s].

    The airframe of each env: ``rotor_thrust_max`` (N, 4) [N], ``motor_lag`` (N, 2) (per-substep rise and fall
    factors), ``drag`` (N,) vec3 [N s/m], ``com`` (N,) vec3 body-frame centre of mass [m], ``hover_thrust`` (N,)
    [N] and ``dyn_scale`` (N, 8) (the drawn scales, :data:`uav_warp.dynamics.DYN_COLUMNS`): the nominal airframe,
    or drawn at every reset when ``dynamics.enabled`` (mass and inertia then also in the Newton model). The air:
    ``wind_mean``, ``wind_gust`` and ``air_vel`` (N,) vec3, world frame [m/s]: zero, or the wind model of
    :mod:`uav_warp.wind` when ``wind.enabled``, advanced every substep.

    The constructor compiles (or reads from Warp's kernel cache) every Warp module a reset and a step launch, its
    own (:meth:`kernel_modules`), the caller's ``preload`` modules and, through one collision pass, the narrow phase
    Newton generated for the scene, in parallel threads (:func:`uav_warp.kernel_preload.preload`), before the first
    step.
    """

    def __init__(
        self,
        num_envs: int,
        device,
        trajectories: TrajectoryArrays,
        quad: QuadrotorParams,
        husky: HuskyParams,
        cfg: SimCfg | None = None,
        dynamics: DynamicsCfg | None = None,
        wind: WindCfg | None = None,
        seed: int = 0,
        preload: tuple[wp.Module, ...] = (),
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1 (got {num_envs})")
        self.cfg = cfg or SimCfg()
        self.cfg.validate()
        self.num_envs = num_envs
        self.device = wp.get_device(device)
        self.quad = quad
        self.husky = husky
        self.traj = trajectories
        self.dynamics = dynamics or DynamicsCfg()
        self.dynamics.validate(quad)
        self.wind = wind or WindCfg()
        self.wind.validate()

        self.model = self._build_model()
        self._index_bodies()
        det = wp.DeterministicMode.RUN_TO_RUN if self.cfg.deterministic_solver else None  # None: wp.config's mode
        if self.cfg.solver == "xpbd":
            self.solver = newton.solvers.SolverXPBD(self.model, iterations=self.cfg.xpbd_iterations, deterministic=det)
        else:
            self.solver = newton.solvers.SolverMuJoCo(self.model, use_mujoco_contacts=False, deterministic=det)
        self.state_0 = self.model.state()
        self.state_1 = self.model.state()
        self._state_views = {id(st): body_states(st) for st in (self.state_0, self.state_1)}
        self.control = self.model.control()
        self.pipeline = newton.CollisionPipeline(self.model, include_static_kinematic_pairs=False,
                                                 deterministic=self.cfg.deterministic_contacts)
        self.contacts = self.pipeline.contacts()
        self.rotor_model = make_rotor_model(quad, self.cfg.substep_dt)
        kernel_preload.preload(self.device, [*self.kernel_modules(), *preload],
                               warmups=[lambda: self.pipeline.collide(self.state_0, self.contacts)])

        n, dev = num_envs, self.device
        self.actions = wp.zeros((n, 4), dtype=float, device=dev)
        self.thrust = wp.full((n, 4), quad.hover_thrust, dtype=float, device=dev)
        self.traj_id = wp.zeros(n, dtype=wp.int32, device=dev)
        self.t0 = wp.zeros(n, dtype=float, device=dev)
        self.theta = wp.zeros(n, dtype=float, device=dev)
        self.env_time = wp.zeros(n, dtype=float, device=dev)
        self.world_mask = wp.zeros(n + 1, dtype=wp.bool, device=dev)
        """Worlds reset this step (length N + 1, last entry = global world), for ``solver.reset``."""
        self._all_envs = wp.ones(n, dtype=wp.bool, device=dev)
        self.track = bundle(PlatformTrack, traj_id=self.traj_id, t0=self.t0, theta=self.theta, env_time=self.env_time)
        """The platform's per-env trajectory, phase, rotation and env time as one kernel argument."""
        self._alloc_airframe(seed)
        self.write_platform(advance=False)

    def kernel_modules(self) -> list[wp.Module]:
        """The Warp modules of every kernel a reset and a step of this world launch: its own (the wind's and the
        drawn airframe's when they are on) and Newton's solver and collision modules (:mod:`uav_warp.kernel_preload`;
        the narrow-phase kernels the collision pipeline generated are typed at their first launch: a collision pass
        beside the loads compiles them)."""
        kernels = [platform_kernel, reset_envs_kernel, set_drone_kernel, rotor_kernel, events_kernel]
        if self.wind.enabled:
            kernels += [wind_reset_kernel, wind_step_kernel]
        if self.dynamics.enabled:
            kernels.append(draw_dynamics_kernel)
        newton_names = (*kernel_preload.NEWTON_MODULES["common"], *kernel_preload.NEWTON_MODULES[self.cfg.solver])
        return [*(k.module for k in kernels), *kernel_preload.named_modules(newton_names)]

    def set_disturbances(self, wind: WindCfg, dynamics: DynamicsCfg) -> None:
        """New ranges for the wind and the airframe draws, used from each env's next reset on; randomisation that
        was off stays off and on stays on (``ValueError`` naming it otherwise: the step's kernels were chosen by
        it)."""
        wind.validate()
        dynamics.validate(self.quad)
        check_disturbance_change(self.wind, self.dynamics, wind, dynamics)
        self.wind, self.dynamics = wind, dynamics
        self._dyn_params = make_dynamics_params(dynamics, self.quad, self.cfg.substep_dt)
        self._wind_params = make_wind_params(wind, self.cfg.substep_dt)

    def _alloc_airframe(self, seed: int) -> None:
        n, dev = self.num_envs, self.device
        rows = nominal_rows(self.quad, self.cfg.substep_dt, n)
        self.rotor_thrust_max = wp.array(rows["thrust_max"], dtype=float, device=dev)
        self.motor_lag = wp.array(rows["motor_lag"], dtype=float, device=dev)
        self.drag = wp.array(rows["drag"], dtype=wp.vec3, device=dev)
        self.com = wp.array(rows["com"], dtype=wp.vec3, device=dev)
        self.hover_thrust = wp.array(rows["hover_thrust"], dtype=float, device=dev)
        self.dyn_scale = wp.array(rows["dyn_scale"], dtype=float, device=dev)
        self.airframe = bundle(Airframe, thrust_max=self.rotor_thrust_max, motor_lag=self.motor_lag, drag=self.drag,
                               com=self.com, hover_thrust=self.hover_thrust, dyn_scale=self.dyn_scale)
        """The per-env airframe arrays above as one kernel argument."""
        self.wind_mean = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.wind_gust = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.air_vel = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.rng_dynamics = env_streams(seed, STREAM_DYNAMICS, n, dev)
        self.rng_wind = env_streams(seed, STREAM_WIND, n, dev)
        self._dyn_params = make_dynamics_params(self.dynamics, self.quad, self.cfg.substep_dt)
        self._wind_params = make_wind_params(self.wind, self.cfg.substep_dt)

    # -- construction -------------------------------------------------------------------------------

    def _build_model(self) -> newton.Model:
        q, h = self.quad, self.husky
        env = newton.ModelBuilder()
        shape = newton.ModelBuilder.ShapeConfig(density=0.0, mu=self.cfg.friction)

        drone = env.add_body(
            xform=wp.transform(wp.vec3(0.0, 0.0, 2.0), wp.quat_identity()),
            mass=q.mass,
            inertia=wp.mat33(np.diag(q.inertia).astype(np.float32)),
            lock_inertia=True,
            label="uav",
        )
        env.add_shape_box(drone, hx=q.body_half_extents[0], hy=q.body_half_extents[1],
                          hz=q.body_half_extents[2], cfg=shape, label="uav_frame")
        along_x = wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0), 0.5 * math.pi)
        for side, y in (("left", q.skid_offset_y), ("right", -q.skid_offset_y)):
            env.add_shape_capsule(
                drone,
                xform=wp.transform(wp.vec3(0.0, y, -q.gear_height + q.skid_radius), along_x),
                radius=q.skid_radius,
                half_height=q.skid_half_length,
                cfg=shape,
                label=f"uav_skid_{side}",
            )

        lx, ly, lz = h.base_size
        box_inertia = h.mass / 12.0 * np.diag([ly * ly + lz * lz, lx * lx + lz * lz, lx * lx + ly * ly])
        husky = env.add_body(
            xform=wp.transform(wp.vec3(0.0, 0.0, 0.0), wp.quat_identity()),
            mass=h.mass,
            inertia=wp.mat33(box_inertia.astype(np.float32)),
            lock_inertia=True,
            is_kinematic=True,
            label="husky",
        )
        env.add_shape_box(husky, xform=wp.transform(wp.vec3(0.0, 0.0, h.base_bottom + 0.5 * lz), wp.quat_identity()),
                          hx=0.5 * lx, hy=0.5 * ly, hz=0.5 * lz, cfg=shape, label="husky_base")
        t = h.deck_thickness
        env.add_shape_box(husky, xform=wp.transform(wp.vec3(0.0, 0.0, h.deck_height - 0.5 * t), wp.quat_identity()),
                          hx=0.5 * h.deck_size[0], hy=0.5 * h.deck_size[1], hz=0.5 * t, cfg=shape, label="husky_deck")

        scene = newton.ModelBuilder()
        scene.add_ground_plane(cfg=newton.ModelBuilder.ShapeConfig(mu=self.cfg.friction))
        scene.replicate(env, self.num_envs)
        return scene.finalize(device=self.device)

    def _index_bodies(self) -> None:
        """Per-env body and joint-coordinate indices of the UAV and the platform, found by label and world."""
        n = self.num_envs
        labels = list(self.model.body_label)
        world = self.model.body_world.numpy()
        q_start = self.model.joint_q_start.numpy()
        qd_start = self.model.joint_qd_start.numpy()
        child = self.model.joint_child.numpy()
        joint_of_body = np.full(self.model.body_count, -1, dtype=np.int64)
        joint_of_body[child] = np.arange(len(child))

        def bodies(label: str) -> np.ndarray:
            idx = np.array([b for b, lb in enumerate(labels) if lb == label], dtype=np.int64)
            if len(idx) != n or not np.array_equal(np.sort(world[idx]), np.arange(n)):
                raise RuntimeError(f"expected one body labelled {label!r} in each of the {n} worlds")
            return idx[np.argsort(world[idx])]

        drone, husky = bodies("uav"), bodies("husky")

        def arr(x):
            return wp.array(np.asarray(x, dtype=np.int32), dtype=wp.int32, device=self.device)

        self.drone_body, self.husky_body = arr(drone), arr(husky)
        self._drone_idx = wp.to_torch(self.drone_body).long()
        self._husky_idx = wp.to_torch(self.husky_body).long()
        self.drone_q, self.drone_qd = arr(q_start[joint_of_body[drone]]), arr(qd_start[joint_of_body[drone]])
        self.husky_q, self.husky_qd = arr(q_start[joint_of_body[husky]]), arr(qd_start[joint_of_body[husky]])
        self.drone_bodies = bundle(FreeBodies, body=self.drone_body, q_start=self.drone_q, qd_start=self.drone_qd)
        """The UAV's per-env body and joint-coordinate indices as one kernel argument."""
        self.husky_bodies = bundle(FreeBodies, body=self.husky_body, q_start=self.husky_q, qd_start=self.husky_qd)

    def states(self, state: newton.State | None = None) -> BodyStates:
        """The arrays of ``state`` (default ``state_0``, the current state) as one kernel argument."""
        return self._state_views[id(state or self.state_0)]

    # -- stepping -----------------------------------------------------------------------------------

    def write_platform(self, advance: bool = True, state: newton.State | None = None,
                       mask: wp.array | None = None) -> None:
        """Write the platform pose/velocity at ``env_time`` into ``state`` (default ``state_0``) and, if
        ``advance``, move ``env_time`` forward by one substep; only the envs flagged in ``mask`` ((N,) bool;
        default all)."""
        wp.launch(platform_kernel, dim=self.num_envs, device=self.device, inputs=[
            self.traj, self.track, self.cfg.substep_dt if advance else 0.0, self.husky_bodies,
            self._all_envs if mask is None else mask, self.states(state)])

    def simulate(self) -> None:
        """Enqueue one control period of physics (``substeps`` substeps); capture-safe."""
        for k in range(self.cfg.substeps):
            self.write_platform(advance=True)
            if self.wind.enabled:
                wp.launch(wind_step_kernel, dim=self.num_envs, device=self.device, inputs=[
                    self._wind_params, self.rng_wind, self.wind_mean, self.wind_gust, self.air_vel])
            wp.launch(rotor_kernel, dim=self.num_envs, device=self.device, inputs=[
                self.rotor_model, self.airframe, self.actions, self.air_vel, self.drone_bodies, self.states(),
                self.thrust])
            if k == 0 or self.cfg.collide_every_substep:
                self.pipeline.collide(self.state_0, self.contacts)
            self.solver.step(self.state_0, self.state_1, self.control, self.contacts, self.cfg.substep_dt)
            self.state_0, self.state_1 = self.state_1, self.state_0
        self.write_platform(advance=False)  # platform pose at the same instant as the UAV state

    def reset_envs(self, mask: wp.array, pose: wp.array, lin_vel: wp.array, ang_vel: wp.array, traj_id: wp.array,
                   t0: wp.array, theta: wp.array) -> None:
        """Start new episodes in the envs flagged in ``mask`` ((N,) bool); capture-safe, no host sync.

        Per env (N,) device arrays, read where ``mask``: the UAV ``pose`` (transform: body origin position, quaternion
        xyzw; world frame), ``lin_vel`` / ``ang_vel`` (COM linear and angular velocity, world frame), and the platform's
        trajectory ``traj_id``, start phase ``t0`` [s] and rotation ``theta`` [rad]. With dynamics randomisation or
        wind on, these envs draw a new airframe / wind first. The env time restarts at 0, the rotors at the env's
        hover thrust, the platform is placed at its pose for time 0 and the solver re-reads these worlds.
        """
        self.start_episodes(mask, episode_start(pose, lin_vel, ang_vel, traj_id, t0, theta))

    def start_episodes(self, mask: wp.array, start: EpisodeStart) -> None:
        """:meth:`reset_envs` with the new episodes' start as one :class:`EpisodeStart`."""
        if self.dynamics.enabled:
            wp.launch(draw_dynamics_kernel, dim=self.num_envs, device=self.device, inputs=[
                self._dyn_params, mask, self.rng_dynamics, self.drone_bodies, self.airframe,
                body_inertials(self.model)])
            self.solver.notify_model_changed(newton.ModelFlags.BODY_INERTIAL_PROPERTIES)
        if self.wind.enabled:
            wp.launch(wind_reset_kernel, dim=self.num_envs, device=self.device, inputs=[
                self._wind_params, mask, self.rng_wind, self.wind_mean, self.wind_gust, self.air_vel])
        wp.launch(reset_envs_kernel, dim=self.num_envs, device=self.device, inputs=[
            mask, start, self.drone_bodies, self.airframe, self.track, self.thrust, self.states(), self.world_mask])
        self.write_platform(advance=False, mask=mask)  # the others are in place since simulate()
        self.reset_solver()

    def eval_events(self, geo: EventGeometry, flags: wp.array, deck: wp.array) -> None:
        """Per env: the ``EVENT_*`` flags of the current state into ``flags`` (N,) and the platform row into
        ``deck`` (N, 6) (:mod:`uav_warp.events`); capture-safe."""
        wp.launch(events_kernel, dim=self.num_envs, device=self.device, inputs=[
            geo, self.traj, self.track, self.drone_bodies, self.states(), flags, deck])

    def drone_state(self) -> tuple:
        """(pose (N, 7): position [m] + quaternion xyzw, twist (N, 6): COM linear [m/s] + angular [rad/s] velocity),
        world frame, as torch tensors (copies) of the current state."""
        return self._body_state(self._drone_idx)

    def platform_state(self) -> tuple:
        """(pose (N, 7), twist (N, 6)) of the platforms, as :meth:`drone_state`."""
        return self._body_state(self._husky_idx)

    def _body_state(self, idx) -> tuple:
        q = wp.to_torch(self.state_0.body_q)
        qd = wp.to_torch(self.state_0.body_qd)
        return q[idx], qd[idx]

    def set_drone_state(self, env_ids, pos, quat_xyzw=None, lin_vel=None, ang_vel=None) -> None:
        """Place the UAVs of ``env_ids`` (host-side helper for tests and tools, not for the step loop).

        ``pos`` (K, 3) [m], ``quat_xyzw`` (K, 4), ``lin_vel``/``ang_vel`` (K, 3), all world frame.
        """
        ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int32))
        k = len(ids)
        if ids.min() < 0 or ids.max() >= self.num_envs:
            raise ValueError(f"env_ids must be in [0, {self.num_envs})")
        pos = np.broadcast_to(np.asarray(pos, dtype=np.float32), (k, 3))
        quat = np.broadcast_to(np.asarray((0, 0, 0, 1) if quat_xyzw is None else quat_xyzw, dtype=np.float32), (k, 4))
        lin = np.broadcast_to(np.asarray((0, 0, 0) if lin_vel is None else lin_vel, dtype=np.float32), (k, 3))
        ang = np.broadcast_to(np.asarray((0, 0, 0) if ang_vel is None else ang_vel, dtype=np.float32), (k, 3))
        dev = self.device
        wp.launch(set_drone_kernel, dim=k, device=dev, inputs=[
            wp.array(ids, dtype=wp.int32, device=dev),
            wp.array(np.concatenate([pos, quat], 1), dtype=wp.transform, device=dev),
            wp.array(np.ascontiguousarray(lin), dtype=wp.vec3, device=dev),
            wp.array(np.ascontiguousarray(ang), dtype=wp.vec3, device=dev),
            self.drone_bodies, self.states()])
        mask = np.zeros(self.num_envs + 1, dtype=bool)
        mask[ids] = True
        self.world_mask.assign(mask)
        self.reset_solver()

    def reset_solver(self) -> None:
        """Let the solver re-read the states of the worlds flagged in ``world_mask`` (after a reset)."""
        self.solver.reset(self.state_0, self.world_mask, flags=newton.StateFlags.NONE)
