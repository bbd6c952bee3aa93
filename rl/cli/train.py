"""``uav-warp-train`` / ``python tools/train.py``: train a landing policy with rsl_rl (PPO / RPO / ablations).

Examples::

    uav-warp-train                                          # rpo_full, mdp, 4096 envs, 500 iterations
    uav-warp-train --algo ppo --num_envs 1024 --max_iterations 200 --run_name baseline
    uav-warp-train --scenario flicker_0.3 --init_from checkpoints/rpo_full_mdp.pt
    uav-warp-train --scenario robust --task soft_landing          # one policy for every sensor fault, soft landings
    uav-warp-train --scenario robust --task soft_landing --teacher lee_ekf:gated   # cloned from the Lee-EKF first
    uav-warp-train --scenario robust --task soft_landing --max_iterations 1000 \
        --curriculum 500:soft_landing.safe_landing_bonus=800 --curriculum_warmup 50   # larger bonus from iteration 500
    uav-warp-train --resume logs/rpo_full/mdp/<run>/model_250.pt
    uav-warp-train --algo rpo --env spawn_radius=2.0 sim.solver=mujoco --agent algorithm.rpo_alpha=0.3
    torchrun --nproc_per_node=2 tools/train.py --distributed --num_envs 4096   # one env batch per GPU (NCCL)

Outputs: see :mod:`rl.training`. Ctrl-C saves a checkpoint and exits with status 130.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
from typing import Any

from rl.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint
from rl.cli.common import CliParser, check_env_overrides, parse_overrides, resolve_device, run
from rl.configs import ALGOS, DEFAULT_ALGO, make_agent_cfg
from rl.curriculum import CurriculumCfg, CurriculumStage
from rl.imitation import imitation_cfg
from rl.periodic_eval import EvalCfg
from rl.training import TrainError, TrainOptions, check_resumable, distributed_setup, train
from tasks import scenario_sensor_cfg
from tasks.scenarios import expand_scenarios
from tasks.landing import LIVE_FIELDS, TASKS

LOGGERS = ("tensorboard", "wandb")


def build_parser() -> CliParser:
    p = CliParser(prog="uav-warp-train", description="Train a UAV landing policy with rsl_rl.")
    p.add_argument("--num_envs", type=int, default=4096, help="parallel environments (default 4096)")
    p.add_argument("--algo", default=DEFAULT_ALGO, help=f"one of {', '.join(ALGOS)} (default {DEFAULT_ALGO})")
    p.add_argument("--scenario", default="mdp", help="observation scenario, e.g. mdp, flicker_0.3, noise_0.2")
    p.add_argument("--task", default="paper",
                   help=f"task variant: {', '.join(TASKS)} (default paper: the reference reward, no land detector); "
                        "--env overrides apply on top")
    p.add_argument("--max_iterations", type=int, default=500, help="learning iterations (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of torch, numpy and the env (default 0)")
    p.add_argument("--device", default="auto", help="cpu, cuda[:i] or auto (default: cuda:0 if available)")
    p.add_argument("--run_name", default="", help="suffix of the default log dir; shown in the console log")
    p.add_argument("--log_dir", default=None, help="output dir (default logs/<algo>/<scenario>/<time>[_<run>])")
    p.add_argument("--init_from", default=None, metavar="CKPT",
                   help="initialise actor (and critic if compatible) from a full or small checkpoint; "
                        "fresh optimizer and iteration counter (fine-tuning)")
    p.add_argument("--resume", default=None, metavar="CKPT|DIR",
                   help="resume a training checkpoint (weights, optimizer, iteration, env and random states), or the "
                        "latest one in a log dir; the log continues in the checkpoint's folder unless --log_dir is "
                        "given")
    p.add_argument("--logger", default="tensorboard", help="tensorboard or wandb")
    p.add_argument("--episode_length_s", type=float, default=None, help="episode limit in s (env default 20)")
    p.add_argument("--distributed", action="store_true",
                   help="multi-GPU via torchrun: one process and one env batch per GPU, rsl_rl averages gradients")
    p.add_argument("--env", nargs="+", default=[], metavar="KEY=VALUE",
                   help="env overrides (LandingEnvCfg fields, dotted for nested ones), e.g. --env spawn_radius=2.0 "
                        "sim.solver=mujoco quadrotor.mass=2.2 (values: JSON / Python literals, else strings)")
    p.add_argument("--teacher", default=None, metavar="CONTROLLER",
                   help="clone this controller into the actor before RL (behaviour cloning, rl.imitation) and "
                        "optionally keep imitating it during RL (--bc rl_coef=...): "
                        "lee_ekf:gated, lee_ekf:naive or lee_ekf")
    p.add_argument("--bc", nargs="+", default=[], metavar="KEY=VALUE",
                   help="behaviour-cloning settings with --teacher (rl.imitation.ImitationCfg), e.g. --bc "
                        "iterations=100 steps_per_iteration=64 epochs=4 learning_rate=1e-3 action_std=0.2 "
                        "critic_warmup=20; rl_coef=10 keeps the teacher's imitation term in the RL loss "
                        "(rl_coef_decay_iterations=N fades it out); iterations=0 skips the cloning")
    p.add_argument("--agent", nargs="+", default=[], metavar="KEY=VALUE",
                   help="agent config overrides with dotted keys, e.g. --agent algorithm.learning_rate=3e-4 "
                        "actor.distribution_cfg.init_std=0.3 num_steps_per_env=24")
    p.add_argument("--eval_every", type=int, default=0, metavar="N",
                   help="evaluate the policy on held-out validation trials after the iterations that are multiples "
                        "of N and the last "
                        "(rl.periodic_eval; default 0: off); the best is kept as policy_best.pt")
    p.add_argument("--eval_start", type=int, default=0, metavar="IT",
                   help="with --eval_every: first iteration evaluated (default 0; the last one always is)")
    p.add_argument("--eval_scenarios", default=None,
                   help="with --eval_every: comma-separated scenarios of the validation trials (default: --scenario)")
    p.add_argument("--eval_trials", type=int, default=100, help="with --eval_every: trials per scenario (default 100)")
    p.add_argument("--eval_seed", type=int, default=11,
                   help="with --eval_every: held-out seed of the validation trials (default 11; the tables use test "
                        "seeds 1 and 2)")
    p.add_argument("--eval_metric", default="successes",
                   help="with --eval_every: what policy_best.pt maximises, successes (paper landings) or "
                        "safe_landings, summed over the scenarios (default successes)")
    p.add_argument("--eval_target", type=float, default=0.98,
                   help="with --eval_every: success rate every scenario must reach to report the training time to "
                        "first reach it (default 0.98)")
    p.add_argument("--curriculum", nargs="+", default=[], metavar="ITER:KEY=VALUE",
                   help="reward weights that change at a learning iteration of the run (rl.curriculum), e.g. "
                        "--curriculum 500:soft_landing.safe_landing_bonus=800 (KEY: a soft_landing.* field)")
    p.add_argument("--curriculum_warmup", type=int, default=0, metavar="N",
                   help="updates after each --curriculum switch that train only the critic (default 0)")
    return p


def parse_curriculum(items: list[str], warmup: int, base_env: dict[str, Any],
                     parser: argparse.ArgumentParser) -> CurriculumCfg | None:
    """``["500:soft_landing.safe_landing_bonus=800"]`` -> a :class:`CurriculumCfg` (None without items); each
    stage's options are checked on top of ``base_env`` and of the stages before it. A bad item exits naming
    ``--curriculum``."""
    if warmup < 0:
        parser.error(f"--curriculum_warmup must be >= 0 (got {warmup})")
    if not items:
        if warmup:
            parser.error("--curriculum_warmup needs --curriculum")
        return None
    grouped: dict[int, list[str]] = {}
    for item in items:
        it, sep, kv = item.partition(":")
        if not sep or not it.strip().isdigit() or int(it) < 1:
            parser.error(f"--curriculum: expected ITER:KEY=VALUE with ITER an int >= 1, got {item!r}")
        grouped.setdefault(int(it), []).append(kv)
    if base_env.get("reward", "paper") != "soft_landing":
        parser.error("--curriculum changes soft_landing.* reward weights, which only --task soft_landing (or --env "
                     "reward=soft_landing) uses")
    stages, env = [], dict(base_env)
    for it in sorted(grouped):
        over = parse_overrides(grouped[it], "--curriculum", parser)
        fixed = sorted(set(over) - set(LIVE_FIELDS))
        if fixed:
            parser.error(f"--curriculum {fixed[0]}: cannot change during a run (only {', '.join(LIVE_FIELDS)}.* "
                         "fields can)")
        env = _merge(env, over)
        check_env_overrides(env, "--curriculum", parser)
        stages.append(CurriculumStage(iteration=it, env=over))
    return CurriculumCfg(stages=stages, critic_warmup=warmup)


def parse_args(argv: list[str] | None = None) -> TrainOptions:
    """Parse and validate options; an invalid one exits with status 2 and one line naming it."""
    parser = build_parser()
    a = parser.parse_args(argv)
    if a.num_envs < 1:
        parser.error(f"--num_envs must be >= 1 (got {a.num_envs})")
    if a.algo not in ALGOS:
        parser.error(f"--algo {a.algo!r} is unknown; valid: {', '.join(ALGOS)}")
    if a.max_iterations < 0:
        parser.error(f"--max_iterations must be >= 0 (got {a.max_iterations})")
    if a.logger not in LOGGERS:
        parser.error(f"--logger {a.logger!r} is unknown; valid: {', '.join(LOGGERS)}")
    if a.logger == "wandb" and importlib.util.find_spec("wandb") is None:
        parser.error("--logger wandb needs the 'wandb' package, which is not installed")
    if a.episode_length_s is not None and not a.episode_length_s > 0:
        parser.error(f"--episode_length_s must be > 0 (got {a.episode_length_s})")
    if a.init_from and a.resume:
        parser.error("--init_from and --resume are exclusive")
    try:
        scenario_sensor_cfg(a.scenario)
    except ValueError as e:
        parser.error(f"--scenario: {e}")
    if a.task not in TASKS:
        parser.error(f"--task {a.task!r} is unknown; valid: {', '.join(TASKS)}")
    env_overrides = _merge(TASKS[a.task], parse_overrides(a.env, "--env", parser))
    if a.episode_length_s is not None:
        env_overrides["episode_length_s"] = a.episode_length_s
    check_env_overrides(env_overrides, "--env", parser)
    curriculum = parse_curriculum(a.curriculum, a.curriculum_warmup, env_overrides, parser)
    agent_overrides = parse_overrides(a.agent, "--agent", parser)
    try:
        make_agent_cfg(a.algo, **agent_overrides)
    except ValueError as e:
        parser.error(f"--agent {e}")
    imitation = None
    bc = parse_overrides(a.bc, "--bc", parser)
    if bc and a.teacher is None:
        parser.error("--bc needs --teacher (the controller to clone)")
    if a.teacher is not None:
        try:
            imitation = imitation_cfg(a.teacher, **bc)
        except ValueError as e:
            parser.error(f"{'--teacher' if str(e).startswith('teacher must') else '--bc'}: {e}")
    evaluation = parse_evaluation(a, parser)
    try:
        dist, device, seed = distributed_setup(a.distributed, a.device, a.seed)
        device = resolve_device(device)
    except ValueError as e:
        parser.error(str(e))
    if a.resume and os.path.isdir(a.resume):
        try:
            a.resume = latest_checkpoint(a.resume)
        except CheckpointError as e:
            parser.error(f"--resume: {e}")
    if a.init_from:
        try:
            load_checkpoint(a.init_from)
        except CheckpointError as e:
            parser.error(f"--init_from: {e}")
    if a.resume:
        try:
            check_resumable(a.resume)  # reads the file: a missing, corrupt or small checkpoint is named here
        except TrainError as e:
            parser.error(str(e))
    return TrainOptions(num_envs=a.num_envs, algo=a.algo, scenario=a.scenario, max_iterations=a.max_iterations,
                        seed=seed, device=device, run_name=a.run_name, log_dir=a.log_dir, init_from=a.init_from,
                        resume=a.resume, logger=a.logger, env_overrides=env_overrides,
                        agent_overrides=agent_overrides, imitation=imitation, curriculum=curriculum,
                        evaluation=evaluation, dist=dist)


def parse_evaluation(a: argparse.Namespace, parser: argparse.ArgumentParser) -> EvalCfg | None:
    """The ``--eval_*`` options as an :class:`~rl.periodic_eval.EvalCfg` (None without ``--eval_every``)."""
    given = [f"--eval_{k}" for k in ("start", "scenarios", "trials", "seed", "metric", "target")
             if getattr(a, f"eval_{k}") != parser.get_default(f"eval_{k}")]
    if a.eval_every < 0:
        parser.error(f"--eval_every must be >= 0 (got {a.eval_every})")
    if a.eval_every == 0:
        if given:
            parser.error(f"{given[0]} needs --eval_every")
        return None
    try:
        scenarios = expand_scenarios(a.eval_scenarios) if a.eval_scenarios else [a.scenario]
        for s in scenarios:
            scenario_sensor_cfg(s)
    except ValueError as e:
        parser.error(f"--eval_scenarios: {e}")
    cfg = EvalCfg(every=a.eval_every, start=a.eval_start, scenarios=tuple(scenarios), trials=a.eval_trials,
                  seed=a.eval_seed, metric=a.eval_metric, target=a.eval_target)
    try:
        cfg.validate()
    except ValueError as e:
        parser.error(str(e))
    return cfg


def _merge(base: dict, top: dict) -> dict:
    """Nested dict ``top`` over ``base`` (a nested key in ``top`` changes only that key)."""
    out = dict(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv``, train; exit status 0, or 130 when interrupted with Ctrl-C."""
    opts = parse_args(argv)
    try:
        summary, _ = train(opts)
    except TrainError as e:
        build_parser().error(str(e))
    return 130 if summary and summary.get("interrupted") else 0


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
