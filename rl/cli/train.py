"""``uav-warp-train`` / ``python tools/train.py``: train a landing policy with rsl_rl from a named recipe.

Examples::

    uav-warp-train                                          # the default recipe (robust), 4096 envs
    uav-warp-train --print_config                           # what it would train, as JSON; builds nothing
    uav-warp-train --recipe paper                           # the reference paper's MDP stage
    uav-warp-train --recipe paper --scenario flicker_0.3 --init_from checkpoints/rpo_full_mdp.pt --max_iterations 500
                                                            # a per-row fine-tune
    uav-warp-train --recipe paper --algo ppo --num_envs 1024 --max_iterations 200 --run_name baseline
    uav-warp-train --num_envs 1024 --device cpu --max_iterations 300 --eval_start 100   # a shorter robust run
    uav-warp-train --teacher none --curriculum none --eval_every 0   # the robust recipe without its three parts
    uav-warp-train --resume logs/rpo_full/robust/<run>/model_250.pt
    uav-warp-train --recipe paper --algo rpo --env spawn_radius=2.0 sim.solver=mujoco --agent algorithm.rpo_alpha=0.3
    torchrun --nproc_per_node=2 tools/train.py --distributed --num_envs 4096   # one env batch per GPU (NCCL)

Recipes: :mod:`rl.recipes`. Outputs: see :mod:`rl.training`. Ctrl-C saves a checkpoint and exits with status 130.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
from typing import TYPE_CHECKING, Any

from rl.cli.common import CliParser, check_env_overrides, parse_overrides, resolve_device, run, typed_values
from rl.configs import ALGOS, DEFAULT_ALGO, make_agent_cfg
from rl.curriculum_cfg import CurriculumCfg, CurriculumStage
from rl.imitation_cfg import ImitationCfg, imitation_cfg
from rl.periodic_eval_cfg import EvalCfg
from rl.recipes import DEFAULT_RECIPE, RECIPES, get_recipe, merge, resolved_config
from tasks.names import TASK_NAMES

if TYPE_CHECKING:
    from rl.training import TrainOptions

LOGGERS = ("tensorboard", "wandb")


def build_parser() -> CliParser:
    width = max(len(name) for name in RECIPES)
    recipes = "\n".join(f"  {r.name:<{width}}  {r.summary}" for r in RECIPES.values())
    p = CliParser(prog="uav-warp-train", formatter_class=argparse.RawDescriptionHelpFormatter,
                  description="Train a UAV landing policy with rsl_rl from a named recipe (rl.recipes); each option\n"
                              "below changes one part of it.",
                  epilog=f"recipes (--recipe NAME; docs/recipes.md):\n{recipes}")
    p.add_argument("--recipe", default=DEFAULT_RECIPE,
                   help=f"named training configuration: {', '.join(RECIPES)} (default {DEFAULT_RECIPE})")
    p.add_argument("--print_config", action="store_true",
                   help="print the resolved configuration (recipe, env, agent, teacher, curriculum, validation) as "
                        "JSON and exit without building an env")
    p.add_argument("--num_envs", type=int, default=None, help="parallel environments (default: the recipe's, 4096)")
    p.add_argument("--algo", default=None, help=f"one of {', '.join(ALGOS)} (default: the recipe's, {DEFAULT_ALGO})")
    p.add_argument("--scenario", default=None,
                   help="observation scenario, e.g. mdp, flicker_0.3, robust (default: the recipe's)")
    p.add_argument("--task", default=None,
                   help=f"task variant: {', '.join(TASK_NAMES)} (default: the recipe's; paper: the reference reward, "
                        "no land detector); the recipe's and --env overrides apply on top")
    p.add_argument("--max_iterations", type=int, default=None, help="learning iterations (default: the recipe's)")
    p.add_argument("--seed", type=int, default=0, help="seed of torch, numpy and the env (default 0)")
    p.add_argument("--device", default="auto", help="cpu, cuda[:i] or auto (default: cuda:0 if available)")
    p.add_argument("--run_name", default="", help="suffix of the default log dir; shown in the console log")
    p.add_output("--log_dir", default=None, help="output dir (default logs/<algo>/<scenario>/<time>[_<run>])")
    p.add_argument("--init_from", default=None, metavar="CKPT|DIR",
                   help="initialise actor (and critic if compatible) from a full or small checkpoint, or a run "
                        "folder's pick (policy_best.pt); fresh optimizer and iteration counter (fine-tuning)")
    p.add_argument("--resume", default=None, metavar="CKPT|DIR",
                   help="resume a training checkpoint (weights, optimizer, iteration, env and random states), or the "
                        "latest one in a log dir; the log continues in the checkpoint's folder unless --log_dir is "
                        "given")
    p.add_argument("--logger", default="tensorboard", help="tensorboard or wandb (default tensorboard)")
    p.add_argument("--episode_length_s", type=float, default=None, help="episode limit in s (default: the env's, 20)")
    p.add_argument("--distributed", action="store_true",
                   help="multi-GPU via torchrun: one process and one env batch per GPU, rsl_rl averages gradients")
    p.add_argument("--env", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                   help="env overrides on top of the recipe's (LandingEnvCfg fields, dotted for nested ones), e.g. "
                        "--env spawn_radius=2.0 sim.solver=mujoco quadrotor.mass=2.2 (values: JSON / Python literals, "
                        "else strings)")
    p.add_argument("--teacher", default=None, metavar="CONTROLLER",
                   help="clone this controller into the actor before RL (behaviour cloning, rl.imitation) and "
                        "optionally keep imitating it during RL (--bc rl_coef=...): lee_ekf:gated, lee_ekf:naive, "
                        "lee_ekf, or none (default: the recipe's)")
    p.add_argument("--bc", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                   help="teacher settings on top of the recipe's (rl.imitation.ImitationCfg fields), e.g. --bc "
                        "iterations=100 steps_per_iteration=64 epochs=4 learning_rate=1e-3 action_std=0.2 "
                        "critic_warmup=20; rl_coef=10 keeps the teacher's imitation term in the RL loss "
                        "(rl_coef_decay_iterations=N fades it out); iterations=0 skips the cloning")
    p.add_argument("--agent", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                   help="agent config overrides on top of the recipe's (rl.configs.AgentCfg fields, dotted keys), "
                        "e.g. --agent algorithm.learning_rate=3e-4 actor.distribution_cfg.init_std=0.3 "
                        "num_steps_per_env=24")
    p.add_argument("--eval_every", type=int, default=None, metavar="N",
                   help="evaluate the policy on held-out validation trials after the iterations that are multiples "
                        "of N and the last (rl.periodic_eval); the best is kept as policy_best.pt; 0: off "
                        "(default: the recipe's, 50)")
    p.add_argument("--eval_start", type=int, default=None, metavar="IT",
                   help="first iteration evaluated; the last one always is (default: the recipe's)")
    p.add_argument("--eval_scenarios", default=None,
                   help="comma-separated scenarios of the validation trials (default: the recipe's, else --scenario)")
    p.add_argument("--eval_trials", type=int, default=None,
                   help="trials per validation scenario (default: the recipe's, 100)")
    p.add_argument("--eval_seed", type=int, default=None,
                   help="held-out seed of the validation trials (default: the recipe's, 11; the tables use test "
                        "seeds 1 and 2)")
    p.add_argument("--eval_metric", default=None,
                   help="what policy_best.pt maximises, summed over the scenarios: successes (paper landings) or "
                        "safe_landings (default: the recipe's)")
    p.add_argument("--eval_target", type=float, default=None,
                   help="success rate every scenario must reach to report the training time to first reach it "
                        "(default: the recipe's, 0.98)")
    p.add_argument("--eval_background", default=None, choices=("on", "off"),
                   help="on: run the validations in a process of their own beside the learning loop "
                        "(rl.eval_worker; the same results); default: on for a CUDA device, off on the CPU")
    p.add_argument("--curriculum", nargs="+", default=None, metavar="ITER:KEY=VALUE",
                   help="env options that change at a learning iteration of the run (rl.curriculum), replacing the "
                        "recipe's stages, e.g. --curriculum 500:soft_landing.safe_landing_bonus=800 or 200:wind.speed="
                        "[0,4] (KEY: a soft_landing.*, wind.*, dynamics.* field or sensors.latency_ms, "
                        "flicker_p_range, noise_s_range, rate_range); none: no curriculum (default: the recipe's)")
    p.add_argument("--curriculum_warmup", type=int, default=None, metavar="N",
                   help="updates after each curriculum switch that train only the critic (default: the recipe's)")
    return p


def parse_curriculum(items: list[str] | None, warmup: int | None, base: CurriculumCfg | None,
                     base_env: dict[str, Any], parser: argparse.ArgumentParser) -> CurriculumCfg | None:
    """The run's curriculum: the recipe's (``base``), its stages replaced by ``--curriculum`` items
    (``["500:soft_landing.safe_landing_bonus=800"]``; ``["none"]``: no curriculum), its warm-up by
    ``--curriculum_warmup``. Each stage's options are checked on top of ``base_env`` and of the stages before it; a
    bad item exits naming ``--curriculum``."""
    if warmup is not None and warmup < 0:
        parser.error(f"--curriculum_warmup must be >= 0 (got {warmup})")
    if items == ["none"] or (items is None and base is None):
        if warmup:
            parser.error("--curriculum_warmup needs --curriculum stages")
        return None
    if items is None:
        stages = list(base.stages)
    else:
        grouped: dict[int, list[str]] = {}
        for item in items:
            it, sep, kv = item.partition(":")
            if not sep or not it.strip().isdigit() or int(it) < 1:
                parser.error(f"--curriculum: expected ITER:KEY=VALUE with ITER an int >= 1, or none, got {item!r}")
            grouped.setdefault(int(it), []).append(kv)
        stages = [CurriculumStage(iteration=it, env=parse_overrides(grouped[it], "--curriculum", parser))
                  for it in sorted(grouped)]
    if base_env.get("reward", "paper") != "soft_landing" and any("soft_landing" in s.env for s in stages):
        parser.error("--curriculum changes soft_landing.* reward weights, which only --task soft_landing (or --env "
                     "reward=soft_landing) uses; --curriculum none drops the recipe's")
    from tasks.landing import LIVE_FIELDS

    env = dict(base_env)
    typed = []
    for stage in stages:
        fixed = sorted(set(stage.env) - set(LIVE_FIELDS))
        if fixed:
            parser.error(f"--curriculum {fixed[0]}: cannot change during a run (only {', '.join(LIVE_FIELDS)}.* "
                         "fields can)")
        env = check_env_overrides(merge(env, stage.env), "--curriculum", parser)
        typed.append(CurriculumStage(iteration=stage.iteration, env=typed_values(stage.env, env)))
    if warmup is None:
        warmup = base.critic_warmup if base is not None else 0
    return CurriculumCfg(stages=typed, critic_warmup=warmup)


def parse_imitation(teacher: str | None, items: list[str], base: ImitationCfg | None,
                    parser: argparse.ArgumentParser) -> ImitationCfg | None:
    """The run's teacher: the recipe's (``base``) with ``--teacher`` (a controller, or none) and the ``--bc`` fields
    on top; a bad value exits naming the option."""
    bc = parse_overrides(items, "--bc", parser)
    if teacher == "none" or (teacher is None and base is None):
        if bc:
            parser.error("--bc needs --teacher (the controller to clone)")
        return None
    fields = {} if base is None else {k: v for k, v in base.to_dict().items() if k != "teacher"}
    try:
        return imitation_cfg(teacher or base.teacher, **{**fields, **bc})
    except ValueError as e:
        parser.error(f"{'--teacher' if str(e).startswith('teacher must') else '--bc'}: {e}")


def parse_evaluation(a: argparse.Namespace, base: EvalCfg | None, parser: argparse.ArgumentParser) -> EvalCfg | None:
    """The run's validation: the recipe's (``base``) with the ``--eval_*`` options on top (None: no validation;
    ``--eval_every 0`` turns the recipe's off). Empty ``scenarios`` validate on the training scenario."""
    given = {k: getattr(a, f"eval_{k}") for k in ("start", "scenarios", "trials", "seed", "metric", "target")
             if getattr(a, f"eval_{k}") is not None}
    if a.eval_every is not None and a.eval_every < 0:
        parser.error(f"--eval_every must be >= 0 (got {a.eval_every})")
    if a.eval_every == 0 or (a.eval_every is None and base is None):
        if given or a.eval_background is not None:
            parser.error(f"--eval_{next(iter(given), 'background')} needs --eval_every >= 1")
        return None
    if "scenarios" in given:
        from tasks.scenarios import expand_scenarios

        try:
            given["scenarios"] = tuple(expand_scenarios(given["scenarios"]))
        except ValueError as e:
            parser.error(f"--eval_scenarios: {e}")
        if not given["scenarios"]:
            parser.error("--eval_scenarios: give at least one scenario")
    if a.eval_every is not None:
        given["every"] = a.eval_every
    if a.eval_background is not None:
        given["background"] = a.eval_background == "on"
    cfg = dataclasses.replace(base if base is not None else EvalCfg(every=a.eval_every, scenarios=()), **given)
    try:
        dataclasses.replace(cfg, scenarios=cfg.scenarios or ("mdp",)).validate()
    except ValueError as e:
        parser.error(str(e))
    return cfg


@dataclasses.dataclass
class ParsedArgs:
    """What the command line asks for: the run's options and whether to print them instead."""

    options: TrainOptions
    print_config: bool = False


def parse_args(argv: list[str] | None = None) -> TrainOptions:
    """Parse and validate options into the :class:`TrainOptions` of a run of the chosen recipe; an invalid one exits
    with status 2 and one line naming it."""
    return parse_command(argv).options


def parse_command(argv: list[str] | None = None) -> ParsedArgs:
    """:func:`parse_args` with the ``--print_config`` flag."""
    parser = build_parser()
    a = parser.parse_args(argv)
    from rl.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint
    from rl.training import TrainError, check_resumable, distributed_setup
    from tasks.landing import TASKS
    from tasks.scenarios import scenario_sensor_cfg

    try:
        recipe = get_recipe(a.recipe)
    except ValueError as e:
        parser.error(f"--recipe: {e}")
    if a.num_envs is not None and a.num_envs < 1:
        parser.error(f"--num_envs must be >= 1 (got {a.num_envs})")
    if a.max_iterations is not None and a.max_iterations < 0:
        parser.error(f"--max_iterations must be >= 0 (got {a.max_iterations})")
    if a.algo is not None and a.algo not in ALGOS:
        parser.error(f"--algo {a.algo!r} is unknown; valid: {', '.join(ALGOS)}")
    if a.logger not in LOGGERS:
        parser.error(f"--logger {a.logger!r} is unknown; valid: {', '.join(LOGGERS)}")
    if a.logger == "wandb" and importlib.util.find_spec("wandb") is None:
        parser.error("--logger wandb needs the 'wandb' package, which is not installed")
    if a.episode_length_s is not None and not a.episode_length_s > 0:
        parser.error(f"--episode_length_s must be > 0 (got {a.episode_length_s})")
    if a.init_from and a.resume:
        parser.error("--init_from and --resume are exclusive")
    if a.scenario is not None:
        try:
            scenario_sensor_cfg(a.scenario)
        except ValueError as e:
            parser.error(f"--scenario: {e}")
    if a.task is not None and a.task not in TASKS:
        parser.error(f"--task {a.task!r} is unknown; valid: {', '.join(TASKS)}")

    env = merge(recipe.env, parse_overrides(a.env, "--env", parser))
    if a.episode_length_s is not None:
        env["episode_length_s"] = a.episode_length_s
    changes = {k: getattr(a, k) for k in ("num_envs", "algo", "scenario", "task", "max_iterations")
               if getattr(a, k) is not None}
    agent = merge(recipe.agent, parse_overrides(a.agent, "--agent", parser))
    recipe = dataclasses.replace(recipe, env=env, agent=agent, **changes)
    env_overrides = check_env_overrides(merge(TASKS[recipe.task], recipe.env), "--env", parser)
    try:
        make_agent_cfg(recipe.algo, **recipe.agent)
    except ValueError as e:
        parser.error(f"--agent {e}")
    recipe = dataclasses.replace(
        recipe, imitation=parse_imitation(a.teacher, a.bc, recipe.imitation, parser),
        curriculum=parse_curriculum(a.curriculum, a.curriculum_warmup, recipe.curriculum, env_overrides, parser),
        validation=parse_evaluation(a, recipe.validation, parser))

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
            a.init_from = load_checkpoint(a.init_from)["path"]  # a run folder stands for its pick
        except CheckpointError as e:
            parser.error(f"--init_from: {e}")
    if a.resume:
        try:
            check_resumable(a.resume)  # reads the file: a missing, corrupt or small checkpoint is named here
        except TrainError as e:
            parser.error(str(e))
    opts = recipe.train_options(seed=seed, device=device, run_name=a.run_name, log_dir=a.log_dir,
                                init_from=a.init_from, resume=a.resume, logger=a.logger, dist=dist,
                                verbose=a.verbose)
    return ParsedArgs(options=opts, print_config=a.print_config)


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and train; exit status 0, or 130 when interrupted with Ctrl-C. ``--print_config`` prints the
    resolved configuration instead."""
    parsed = parse_command(argv)
    if parsed.print_config:
        print(json.dumps(resolved_config(parsed.options), indent=2))
        return 0
    from rl.training import TrainError, train

    try:
        summary, _ = train(parsed.options)
    except TrainError as e:
        build_parser().error(str(e))
    return 130 if summary and summary.get("interrupted") else 0


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
