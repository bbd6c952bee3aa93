"""Small builders shared by the tests (CPU, few envs)."""

import numpy as np
import torch
import warp as wp

from uav_warp.params import default_husky, default_quadrotor
from uav_warp.trajectories import training_library
from uav_warp.world import SimCfg, World

PAPER_RUN = ["--recipe", "paper", "--eval_every", "0"]
"""``uav-warp-train`` options of a bare RL run: the paper recipe without its validation (in a tiny test run the
validation trials would take most of the time)."""


def make_world(num_envs=2, quad=None, sim=None, traj_ids=None, dynamics=None, wind=None, seed=0):
    quad = quad or default_quadrotor()
    w = World(num_envs, "cpu", training_library().to_device("cpu"), quad, default_husky(), sim or SimCfg(),
              dynamics=dynamics, wind=wind, seed=seed)
    if traj_ids is not None:
        w.traj_id.assign(np.asarray(traj_ids, dtype=np.int32))
        w.write_platform(advance=False)
    return w


def hover_action(quad) -> float:
    """Closed form of the hover command (kept apart from QuadrotorParams.hover_action, which a test checks)."""
    return 2.0 * quad.hover_thrust / quad.thrust_max - 1.0


def hover(env):
    """Hover commands for every env of a task, (num_envs, 4) torch tensor."""
    return torch.full((env.num_envs, 4), hover_action(env.cfg.quadrotor))


def set_actions(world, value):
    a = np.broadcast_to(np.asarray(value, dtype=np.float32), (world.num_envs, 4))
    world.actions.assign(np.ascontiguousarray(a))


def drone_pose(world):
    return world.drone_state()[0].numpy()


def drone_twist(world):
    return world.drone_state()[1].numpy()


def husky_pose(world):
    return world.platform_state()[0].numpy()


def husky_twist(world):
    return world.platform_state()[1].numpy()


def run(world, steps):
    for _ in range(steps):
        world.simulate()
    wp.synchronize()


def reset_all(world, pos=(0.0, 0.0, 5.0)):
    """Start a new episode in every env of ``world`` with the UAV at rest, level, at ``pos`` (world frame) [m]:
    draws the airframe and the wind where those are on."""
    n, dev = world.num_envs, world.device
    pose = np.tile(np.asarray([*pos, 0.0, 0.0, 0.0, 1.0], np.float32), (n, 1))
    zeros = wp.zeros(n, dtype=wp.vec3, device=dev)
    world.reset_envs(wp.ones(n, dtype=wp.bool, device=dev), wp.array(pose, dtype=wp.transform, device=dev), zeros,
                     wp.zeros(n, dtype=wp.vec3, device=dev), wp.zeros(n, dtype=wp.int32, device=dev),
                     wp.zeros(n, dtype=float, device=dev), wp.zeros(n, dtype=float, device=dev))


def collect_rollout(runner) -> None:
    """One rollout of an rsl_rl ``OnPolicyRunner`` into its algorithm's storage, returns computed (what
    ``OnPolicyRunner.learn`` does before ``alg.update()``)."""
    alg, env = runner.alg, runner.env
    obs = env.get_observations()
    alg.train_mode()
    with torch.inference_mode():
        for _ in range(runner.cfg["num_steps_per_env"]):
            obs, rewards, dones, extras = env.step(alg.act(obs))
            alg.process_env_step(obs, rewards, dones, extras)
        alg.compute_returns(obs)


def deck_target(env):
    p = env.platform_state()
    h = env.cfg.husky.deck_height + env.cfg.quadrotor.gear_height
    return torch.stack([p[:, 0], p[:, 1], torch.full_like(p[:, 0], h)], 1)


def two_touchdowns(episode_length_s: float, offset_x: float = 0.0, **kw):
    """A 2-env ``mdp`` env (seed 4) whose UAVs start on the deck target: env 0 resting 2 mm above it, env 1 6 cm
    above it descending at 1.5 m/s relative to the deck; rotors at zero thrust. ``offset_x``: both start that far
    from the target along the world x axis [m] (still over the deck)."""
    from tasks import make_env

    env = make_env("mdp", num_envs=2, device="cpu", seed=4, episode_length_s=episode_length_s, **kw)
    husky, hv = (x.numpy() for x in env.world.platform_state())
    tgt = deck_target(env).numpy()
    vel = hv[:, :3].copy()
    vel[1, 2] -= 1.5
    env.world.set_drone_state([0, 1], [tgt[0] + (offset_x, 0, 0.002), tgt[1] + (offset_x, 0, 0.06)], husky[:, 3:7], vel)
    env.world.thrust.zero_()
    return env


def tiny_runner(algo: str = "rpo_full", num_envs: int = 8, **options):
    """The rsl_rl runner of a training run on ``num_envs`` CPU envs of the landing task, without a log dir
    (:func:`rl.training.make_runner`): ``(runner, env, agent_cfg)``. ``options``: other
    :class:`rl.training.TrainOptions` fields (``scenario``, ``seed``, ``max_iterations``, ``agent_overrides``,
    ``env_overrides``, ``imitation``, ...)."""
    from rl.training import TrainOptions, make_runner

    return make_runner(TrainOptions(num_envs=num_envs, algo=algo, device="cpu", **options), log_dir=None)


def tiny_train(log_dir, iterations: int, algo: str = "rpo", options=(), agent=(), resume=None, save_interval=None,
               num_envs: int = 16, seed: int = 3, episode_length_s: float = 0.5):
    """A tiny training run through ``uav-warp-train``'s path (its parser, then :func:`rl.training.train`): the
    paper recipe without validation (:data:`PAPER_RUN`), ``iterations`` learning iterations of ``algo`` on
    ``num_envs`` CPU envs, episodes of ``episode_length_s`` [s], written to ``log_dir``. ``options``: more
    ``uav-warp-train`` options; ``agent``: ``--agent KEY=VALUE`` items; ``save_interval``: save a ``model_<it>.pt``
    every that many iterations; ``resume``: a checkpoint or run folder to resume. Returns ``(summary, runner)``."""
    from rl import training
    from rl.cli import train

    argv = [*PAPER_RUN, "--num_envs", str(num_envs), "--algo", algo, "--max_iterations", str(iterations),
            "--seed", str(seed), "--device", "cpu", "--episode_length_s", str(episode_length_s),
            "--log_dir", str(log_dir), *options]
    agent = [*agent, *([] if save_interval is None else [f"save_interval={save_interval}"])]
    if agent:
        argv += ["--agent", *agent]
    if resume is not None:
        argv += ["--resume", str(resume)]
    return training.train(train.parse_args(argv))
