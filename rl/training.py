"""Training glue: an rsl_rl ``OnPolicyRunner`` on the landing env, with the run's artefacts.

:func:`train` takes a :class:`TrainOptions` and writes into ``log_dir`` (default
``logs/<algo>/<scenario>/<timestamp>[_<run_name>]`` under the working directory):

- ``model_<it>.pt``: rsl_rl checkpoints (every ``save_interval`` iterations and at the end / on Ctrl-C),
- ``params/env.json``, ``params/agent.json``: the full env and agent (runner) configs,
- TensorBoard (or W&B) scalars: rsl_rl's losses, rewards and ``Episode/*`` env logs, plus
  ``Landing/success_rate``, ``Landing/crash_rate``, ... exact per-iteration outcome rates,
- ``policy_small.pt``: actor + critic weights (with normalisers), agent and env config; no optimizer,
- ``summary.json``: what started it (``init_from`` / ``resume``, agent overrides, observation frame, behaviour
  cloning), iterations, env steps, wall time, steps/s, final success / crash rates.

With :attr:`TrainOptions.evaluation` the policy is evaluated on held-out validation trials every N iterations
(:mod:`rl.periodic_eval`): ``evaluations.json``, ``Eval/*`` scalars, the best as ``policy_best.pt`` and the
summary's ``evaluation`` entry.

With :attr:`TrainOptions.imitation` a teacher controller is first cloned into the actor (:mod:`rl.imitation`);
its env steps and wall time are reported apart from RL's (``summary["imitation"]``).

Ctrl-C stops training after saving a checkpoint, the small checkpoint and the summary.
"""

from __future__ import annotations

import datetime
import os
import random
import statistics
import time
from typing import Any

import numpy as np
import torch

from rl.checkpoint import (SMALL_FORMAT, CheckpointError, env_cfg_dict, load_checkpoint, read_checkpoint_file,
                           save_small_checkpoint)
from rl.algorithm import UpdateCallback, require_extension_points
from rl.curriculum import add_curriculum, apply_stages_until, check_stages, env_cfg_after_update
from rl.std_ceiling import add_std_ceiling
from rl.episode_stats import LandingStatsEnv
from rl.periodic_eval import PeriodicEvaluator
from rl.recipes import resolved_config
from rl.train_options import TrainOptions  # noqa: F401 - re-exported (rl.training.TrainOptions)
from rl.imitation import TeacherLabelEnv, add_imitation, clone_teacher, set_action_std
from uav_warp import atomic

WANDB_PROJECT = "uav-warp"


class TrainError(ValueError):
    """A training option that cannot be honoured (the message names the option)."""


def distributed_setup(distributed: bool, device: str, seed: int, environ=None) -> tuple[dict[str, Any], str, int]:
    """Per-rank settings for ``torchrun --nproc_per_node=K tools/train.py --distributed``: ``(dist, device, seed)``.

    Reads torchrun's ``WORLD_SIZE``, ``RANK`` and ``LOCAL_RANK``; the device becomes ``cuda:<LOCAL_RANK>``
    (rsl_rl's multi-GPU mode requires it and uses NCCL, so there is no CPU variant) and the seed ``seed + RANK``
    (each rank simulates different episodes). Only rank 0 logs and writes files (``dist["is_main"]``). Without
    ``distributed`` a ``WORLD_SIZE`` > 1 is an error, since rsl_rl would silently switch to distributed mode.
    Raises :class:`TrainError` naming the option.
    """
    env = os.environ if environ is None else environ
    world = int(env.get("WORLD_SIZE", "1"))
    if not distributed:
        if world > 1:
            raise TrainError(f"WORLD_SIZE={world} is set (torchrun?) but --distributed is not given")
        return {"rank": 0, "local_rank": 0, "world_size": 1, "is_main": True}, device, seed
    if "RANK" not in env or "LOCAL_RANK" not in env or "WORLD_SIZE" not in env:
        raise TrainError("--distributed must run under torchrun (WORLD_SIZE, RANK and LOCAL_RANK are not set)")
    rank, local = int(env["RANK"]), int(env["LOCAL_RANK"])
    if not (0 <= rank < world and 0 <= local < world):
        raise TrainError(f"--distributed: RANK={rank} / LOCAL_RANK={local} must be in [0, WORLD_SIZE={world})")
    if device not in ("auto", f"cuda:{local}"):
        raise TrainError(f"--device {device!r} conflicts with --distributed (rank {rank} uses cuda:{local})")
    return {"rank": rank, "local_rank": local, "world_size": world, "is_main": rank == 0}, f"cuda:{local}", seed + rank


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if torch.cuda.is_available():
        torch.cuda.manual_seed_all(seed)


def default_log_dir(algo: str, scenario: str, run_name: str = "") -> str:
    """``logs/<algo>/<scenario>/<timestamp>[_<run_name>]`` under the working directory."""
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    return os.path.join(os.getcwd(), "logs", algo, scenario, stamp + (f"_{run_name}" if run_name else ""))


def write_json(path: str, data: Any) -> None:
    """JSON (indent 2, unknown types as strings) written atomically."""
    atomic.write_json(path, data, default=str)


def make_training_env(opts: TrainOptions):
    """Build the env of a run; a wrong env option raises :class:`TrainError` naming it."""
    from tasks import make_env

    try:
        return make_env(scenario=opts.scenario, num_envs=opts.num_envs, device=opts.device, seed=opts.seed,
                        **opts.env_overrides)
    except (ValueError, TypeError) as e:
        raise TrainError(f"--env: {e}") from None


def check_resumable(path: str, device: str = "cpu") -> int:
    """The learning iteration saved in ``path``; :class:`TrainError` naming ``--resume`` unless ``path`` is a full
    rsl_rl checkpoint (with optimizer state)."""
    try:
        raw = read_checkpoint_file(path, device)
    except CheckpointError as e:
        raise TrainError(f"--resume: {e}") from None
    if raw.get("format") == SMALL_FORMAT:
        raise TrainError(f"--resume {path}: a small checkpoint has no optimizer state; use --init_from to fine-tune "
                         "from it")
    missing = [k for k in ("actor_state_dict", "optimizer_state_dict", "iter") if k not in raw]
    if missing:
        raise TrainError(f"--resume {path}: not an rsl_rl training checkpoint (missing {missing})")
    return int(raw["iter"])


def _init_from(runner, path: str) -> None:
    """Load actor (strict) and, when shapes match, critic weights of another policy for fine-tuning."""
    try:
        ckpt = load_checkpoint(path, map_location=runner.device)
    except CheckpointError as e:
        raise TrainError(f"--init_from: {e}") from None
    try:
        runner.alg._raw_actor.load_state_dict(ckpt["actor_state_dict"], strict=True)
    except RuntimeError as e:
        raise TrainError(f"--init_from {path}: its actor does not match --algo's actor "
                         f"({' '.join(str(e).split())[:200]})") from None
    critic_sd = ckpt.get("critic_state_dict")
    try:
        if critic_sd is None:
            raise RuntimeError("checkpoint has no critic")
        runner.alg._raw_critic.load_state_dict(critic_sd, strict=True)
        print(f"[train] --init_from: loaded actor and critic from {path} ({ckpt['kind']} checkpoint)")
    except RuntimeError as e:
        print(f"[train] --init_from: loaded actor from {path}; critic left fresh ({' '.join(str(e).split())[:200]})")


class UpdateCounter(UpdateCallback):
    """Counts the policy updates that completed."""

    def __init__(self) -> None:
        self.n = 0

    def on_update_end(self, alg, losses: dict[str, float]) -> None:
        self.n += 1


def make_runner(args: TrainOptions, log_dir: str | None, logger_cfg: Any = "tensorboard"):
    """The env, agent config and :class:`rl.runner.LandingRunner` of a run (``log_dir=None``: no log writer);
    returns ``(runner, env, agent_cfg)``. The actor's initial mean is the env's hover command unless overridden."""
    from rl.recipes import resolve_agent_cfg
    from rl.runner import LandingRunner
    from rl.speed import apply_speed_options

    env = make_training_env(args)
    try:
        agent_cfg = resolve_agent_cfg(args, env.cfg)
    except ValueError as e:
        raise TrainError(f"--agent {e}") from None
    agent_cfg["logger"] = logger_cfg
    rollout_env = env
    if args.imitation is not None and args.imitation.rl_coef > 0.0:
        # the teacher labels the RL rollouts
        rollout_env = TeacherLabelEnv(env, args.imitation.teacher, args.imitation.planner_params(),
                                      args.imitation.graph_teacher)
    stats_env = LandingStatsEnv(rollout_env, agent_cfg["num_steps_per_env"])
    runner = LandingRunner(stats_env, agent_cfg, log_dir=log_dir, device=args.device, verbose=args.verbose)
    try:
        apply_speed_options(runner.alg, agent_cfg)
    except ValueError as e:
        raise TrainError(f"--agent: {e}") from None
    return runner, env, agent_cfg


def _before_learning(args: TrainOptions, runner, env, agent_cfg: dict, log_dir: str, dist: dict) -> dict | None:
    """Clone the teacher (``--bc``) and add the learning loop's callbacks (the teacher's term, the action-std
    ceiling, the curriculum); returns the summary's ``imitation`` entry (None without a teacher)."""
    imitation = None
    if args.imitation is not None:
        if dist["is_main"]:
            write_json(os.path.join(log_dir, "params", "imitation.json"), args.imitation.to_dict())
        cfg = args.imitation
        if args.resume:
            print("[train] --resume: the teacher was cloned at the start of the resumed run; not cloned again")
        elif cfg.iterations > 0:
            imitation = clone_teacher(runner.alg._raw_actor, env, cfg)
        else:  # RL with the teacher's term only (e.g. from an --init_from clone)
            if cfg.action_std is not None:
                set_action_std(runner.alg._raw_actor, float(cfg.action_std))
            imitation = {**cfg.to_dict(), "env_steps": 0, "wall_time_s": 0.0}
        if hasattr(runner.env, "restart_teacher"):  # a TeacherLabelEnv under the stats wrapper
            runner.env.restart_teacher()
        add_imitation(runner.alg, cfg, runner.current_learning_iteration)

    add_std_ceiling(runner.alg, agent_cfg.get("std_ceiling"), runner.current_learning_iteration)

    if args.curriculum is not None:
        if dist["is_main"]:
            write_json(os.path.join(log_dir, "params", "curriculum.json"), args.curriculum.to_dict())
        add_curriculum(runner.alg, env, args.curriculum, runner.current_learning_iteration)
    return imitation


def train(args: TrainOptions):
    """Run one training; returns ``(summary, runner)`` (``summary`` is None on ranks other than 0)."""
    resumed_iter = check_resumable(args.resume, args.device) if args.resume else None
    if args.curriculum is not None:
        try:
            args.curriculum.validate()
        except ValueError as e:
            raise TrainError(f"--curriculum: {e}") from None
    seed_everything(args.seed)
    if args.log_dir is None and args.resume:
        args.log_dir = os.path.dirname(os.path.abspath(args.resume))  # a resumed run continues its log
    log_dir = os.path.abspath(args.log_dir or default_log_dir(args.algo, args.scenario, args.run_name))
    logger_cfg: Any = "tensorboard"
    if args.logger == "wandb":
        logger_cfg = {"class_name": "WandbLogWriter", "project_name": WANDB_PROJECT}
    runner, env, agent_cfg = make_runner(args, log_dir, logger_cfg)
    runner.add_git_repo_to_log(os.path.dirname(os.path.abspath(__file__)))  # recorded if run from a checkout

    if args.curriculum is not None:  # the env a resumed run saved ran with the stages applied before it
        try:
            check_stages(env, args.curriculum)
        except ValueError as e:
            raise TrainError(str(e)) from None
        start = resumed_iter + 1 if resumed_iter is not None else 0
        apply_stages_until(env, args.curriculum, start)
    if args.resume:
        runner.load(args.resume, map_location=args.device)
        how = "env and random states restored" if runner.resumed_exactly else "weights and optimizer only"
        print(f"[train] resumed {args.resume}: continuing at iteration {runner.current_learning_iteration} ({how})")
    elif args.init_from:
        _init_from(runner, args.init_from)

    dist = args.dist
    env_cfg = env_cfg_dict(env)
    if dist["is_main"]:
        write_json(os.path.join(log_dir, "params", "env.json"), env_cfg)
        write_json(os.path.join(log_dir, "params", "agent.json"), runner.cfg)
        write_json(os.path.join(log_dir, "params", "config.json"), resolved_config(args))

    evaluator = None
    if args.evaluation is not None and dist["is_main"]:
        evaluator = PeriodicEvaluator(runner, env, args.evaluation, runner.current_learning_iteration,
                                      runner.current_learning_iteration + args.max_iterations - 1, log_dir)
        write_json(os.path.join(log_dir, "params", "evaluation.json"), args.evaluation.to_dict())
        # a background worker builds its validation envs while the teacher is cloned and the first iterations run
        evaluator.start_worker(env_cfg_after_update(env, args.curriculum, evaluator.first_due()))
    try:
        imitation = _before_learning(args, runner, env, agent_cfg, log_dir, dist)
    except BaseException:
        if evaluator is not None:
            evaluator.finish(wait=False)
        raise

    updates = UpdateCounter()  # completed policy updates (exact even when interrupted mid-iteration)
    require_extension_points(runner.alg, "uav-warp-train")
    runner.alg.callbacks.append(updates)
    if evaluator is not None:
        evaluator.attach()  # after the counter: an evaluation follows a counted update

    interrupted = False
    checkpoint = None
    t0 = time.time()
    try:
        runner.learn(num_learning_iterations=args.max_iterations, init_at_random_ep_len=not runner.resumed_exactly)
        if evaluator is not None:
            evaluator.finish(wait=True)
        checkpoint = os.path.join(log_dir, f"model_{runner.current_learning_iteration}.pt")
    except KeyboardInterrupt:
        interrupted = True
        checkpoint = os.path.join(log_dir, f"model_{runner.current_learning_iteration}_interrupted.pt")
        if dist["is_main"]:
            runner.save(checkpoint)
        print(f"\n[train] interrupted: saved {checkpoint}")
    finally:
        if evaluator is not None:
            evaluator.finish(wait=False)  # interrupted or failed: the validations that are back
    wall = time.time() - t0
    writer = runner.logger.writer
    if writer is not None:
        if interrupted:
            runner.logger.stop_logging_writer()  # learn() does this itself when it finishes
        if hasattr(writer, "close"):
            writer.close()  # flush TensorBoard events now

    if not dist["is_main"]:
        return None, runner  # rank 0 writes the checkpoint and the summary
    small = save_small_checkpoint(
        os.path.join(log_dir, "policy_small.pt"), runner.alg._raw_actor, runner.alg._raw_critic, runner.cfg,
        env_cfg_dict(env), runner.current_learning_iteration,  # with the curriculum's last stage
        infos={"algo": args.algo, "scenario": args.scenario, "seed": args.seed},
    )

    stats_env = runner.env
    env_steps = stats_env._steps * env.num_envs * dist["world_size"]
    stats = stats_env.summary(last=10)
    final = stats["final"]
    summary = {
        "recipe": args.recipe,
        "algo": args.algo,
        "scenario": args.scenario,
        "num_envs": env.num_envs,
        "world_size": dist["world_size"],
        "device": args.device,
        "seed": args.seed,
        "init_from": args.init_from,
        "resume": args.resume,
        "agent_overrides": args.agent_overrides,
        "imitation": imitation,
        "curriculum": args.curriculum.to_dict() if args.curriculum is not None else None,
        "obs_frame": env_cfg.get("obs_frame"),
        "iterations": updates.n,
        "last_iteration": runner.current_learning_iteration,
        "env_steps": env_steps,
        "wall_time_s": wall,
        "steps_per_s": env_steps / wall if wall > 0 else None,
        "success_rate": final["success_rate"],
        "crash_rate": final["crash_rate"],
        "out_of_range_rate": final["out_of_range_rate"],
        "time_out_rate": final["time_out_rate"],
        "safe_landing_rate": final["safe_landing_rate"],
        "final_window": {"iterations": stats["window_iterations"], "episodes": final["episodes"]},
        "whole_run": stats["whole_run"],
        "mean_episode_reward": statistics.mean(runner.logger.rewbuffer) if runner.logger.rewbuffer else None,
        "mean_step_reward_first": stats["mean_step_reward_first"],
        "mean_step_reward_last": stats["mean_step_reward_last"],
        "evaluation": evaluator.summary() if evaluator is not None else None,
        "interrupted": interrupted,
        "checkpoint": checkpoint,
        "small_checkpoint": small,
        "log_dir": log_dir,
    }
    write_json(os.path.join(log_dir, "summary.json"), summary)
    sr = summary["success_rate"]
    print(f"[train] {summary['iterations']} iterations, {env_steps} env steps in {wall:.1f} s "
          f"({summary['steps_per_s'] or 0:.0f} steps/s); success rate "
          f"{'n/a' if sr is None else f'{sr:.3f}'}; outputs in {log_dir}")
    return summary, runner


