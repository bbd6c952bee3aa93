#!/usr/bin/env python
"""Train a landing policy with rsl_rl (PPO / RPO / RPO-LSTM ablations).

Examples (from the repository root)::

    python tools/train.py                                   # rpo_full, mdp, 4096 envs, 500 iterations
    python tools/train.py --algo ppo --num_envs 1024 --max_iterations 200 --run_name baseline
    python tools/train.py --scenario flicker_0.3 --init_from logs/rpo_full/mdp/<run>/policy_small.pt
    python tools/train.py --resume logs/rpo_full/mdp/<run>/model_250.pt
    python tools/train.py --algo rpo --env spawn_radius=2.0 --agent algorithm.rpo_alpha=0.3 save_interval=25

Outputs in ``--log_dir`` (default ``logs/<algo>/<scenario>/<timestamp>[_<run_name>]``):

- ``model_<it>.pt``: rsl_rl checkpoints (every ``save_interval`` iterations and at the end / on Ctrl-C),
- ``params/env.json``, ``params/agent.json``: the full env and agent (runner) configs,
- TensorBoard (or W&B) scalars: rsl_rl's losses, rewards and ``Episode/*`` env logs, plus
  ``Landing/success_rate``, ``Landing/crash_rate``, ... exact per-iteration outcome rates,
- ``policy_small.pt``: actor + critic weights (with normalisers), agent and env config; no optimizer,
- ``summary.json``: what started it (``--init_from`` / ``--resume``, ``--agent`` overrides, observation frame),
  iterations, env steps, wall time, steps/s, final success / crash rates.

Ctrl-C stops training after saving a checkpoint, the small checkpoint and the summary (exit status 130).
The logic lives in :func:`train` / :func:`main` so tests and scripts can call it in-process.
"""

from __future__ import annotations

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import argparse  # noqa: E402
import ast  # noqa: E402
import dataclasses  # noqa: E402
import datetime  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import random  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from rl.checkpoint import SMALL_FORMAT, load_checkpoint, save_small_checkpoint  # noqa: E402
from rl.configs import ALGOS, DEFAULT_ALGO, make_agent_cfg  # noqa: E402
from rl.episode_stats import LandingStatsEnv  # noqa: E402

LOGGERS = ("tensorboard", "wandb")
WANDB_PROJECT = "uav-warp"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="train.py", description="Train a UAV landing policy with rsl_rl.")
    p.add_argument("--num_envs", type=int, default=4096, help="parallel environments (default 4096)")
    p.add_argument("--algo", default=DEFAULT_ALGO, help=f"one of {', '.join(ALGOS)} (default {DEFAULT_ALGO})")
    p.add_argument("--scenario", default="mdp", help="observation scenario, e.g. mdp, flicker_0.3, noise_0.2")
    p.add_argument("--max_iterations", type=int, default=500, help="learning iterations (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of torch, numpy and the env (default 0)")
    p.add_argument("--device", default="auto", help="torch device; auto = cuda:0 if available else cpu")
    p.add_argument("--run_name", default="", help="suffix of the default log dir; shown in the console log")
    p.add_argument("--log_dir", default=None, help="output dir (default logs/<algo>/<scenario>/<time>[_<run>])")
    p.add_argument("--init_from", default=None, metavar="CKPT",
                   help="initialise actor (and critic if compatible) from a full or small checkpoint; "
                        "fresh optimizer and iteration counter (fine-tuning)")
    p.add_argument("--resume", default=None, metavar="CKPT",
                   help="resume an rsl_rl checkpoint (weights, optimizer, iteration)")
    p.add_argument("--logger", default="tensorboard", help="tensorboard or wandb")
    p.add_argument("--episode_length_s", type=float, default=None, help="episode limit in s (env default 20)")
    p.add_argument("--distributed", action="store_true",
                   help="multi-GPU via torchrun: one process and one env batch per GPU, rsl_rl averages gradients")
    p.add_argument("--env", nargs="+", default=[], metavar="KEY=VALUE",
                   help="LandingEnvCfg overrides, e.g. --env spawn_radius=2.0 yaw_term=yaw_angle "
                        "(values parsed as JSON / Python literals, else strings)")
    p.add_argument("--agent", nargs="+", default=[], metavar="KEY=VALUE",
                   help="agent config overrides with dotted keys, e.g. --agent algorithm.learning_rate=3e-4 "
                        "actor.distribution_cfg.init_std=0.3 num_steps_per_env=24")
    return p


def parse_value(text: str) -> Any:
    """``KEY=VALUE`` value: JSON, else a Python literal, else the string itself; lists become tuples."""
    for parse in (json.loads, ast.literal_eval):
        try:
            value = parse(text)
            break
        except (ValueError, SyntaxError):
            continue
    else:
        value = text
    return tuple(value) if isinstance(value, list) else value


def parse_overrides(items: list[str], option: str, parser: argparse.ArgumentParser,
                    nested: bool = False) -> dict[str, Any]:
    """``["a.b=1", "c=x"]`` -> ``{"a": {"b": 1}, "c": "x"}`` (dotted keys only if ``nested``)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            parser.error(f"{option}: expected KEY=VALUE, got {item!r}")
        value = parse_value(text)
        parts = key.split(".") if nested else [key]
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                parser.error(f"{option}: {key!r} conflicts with another override")
        if nested and isinstance(value, tuple):
            value = list(value)  # agent configs are JSON-like
        node[parts[-1]] = value
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse and validate options; invalid ones exit with status 2 and a message naming the option."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.num_envs < 1:
        parser.error(f"--num_envs must be >= 1 (got {args.num_envs})")
    if args.algo not in ALGOS:
        parser.error(f"--algo {args.algo!r} is unknown; valid: {', '.join(ALGOS)}")
    if args.max_iterations < 0:
        parser.error(f"--max_iterations must be >= 0 (got {args.max_iterations})")
    if args.logger not in LOGGERS:
        parser.error(f"--logger {args.logger!r} is unknown; valid: {', '.join(LOGGERS)}")
    if args.logger == "wandb" and importlib.util.find_spec("wandb") is None:
        parser.error("--logger wandb needs the 'wandb' package, which is not installed")
    if args.episode_length_s is not None and not args.episode_length_s > 0:
        parser.error(f"--episode_length_s must be > 0 (got {args.episode_length_s})")
    if args.init_from and args.resume:
        parser.error("--init_from and --resume are exclusive")
    for opt in ("init_from", "resume"):
        path = getattr(args, opt)
        if path and not os.path.isfile(path):
            parser.error(f"--{opt}: checkpoint not found: {path}")
    check_scenario(args.scenario, parser)
    args.env_overrides = parse_overrides(args.env, "--env", parser)
    if args.episode_length_s is not None:
        args.env_overrides["episode_length_s"] = args.episode_length_s
    args.agent_overrides = parse_overrides(args.agent, "--agent", parser, nested=True)
    try:
        make_agent_cfg(args.algo, **args.agent_overrides)
    except ValueError as e:
        parser.error(f"--agent: {e}")
    args.dist = distributed_setup(args, parser)
    args.device = resolve_device(args.device, parser)
    return args


def distributed_setup(args: argparse.Namespace, parser: argparse.ArgumentParser | None = None,
                      environ=None) -> dict[str, int | bool]:
    """Per-rank settings for ``torchrun --nproc_per_node=K tools/train.py --distributed``.

    Reads torchrun's ``WORLD_SIZE``, ``RANK`` and ``LOCAL_RANK``; sets ``args.device`` to ``cuda:<LOCAL_RANK>``
    (rsl_rl's multi-GPU mode requires it and uses NCCL, so there is no CPU variant) and
    ``args.seed`` to ``seed + RANK`` (each rank simulates different episodes). Only rank 0 logs and writes
    files (``is_main``). Without ``--distributed`` a ``WORLD_SIZE`` > 1 is an error, since rsl_rl would
    silently switch to distributed mode.
    """
    env = os.environ if environ is None else environ

    def fail(msg: str):
        if parser is None:
            raise ValueError(msg)
        parser.error(msg)

    world = int(env.get("WORLD_SIZE", "1"))
    if not args.distributed:
        if world > 1:
            fail(f"WORLD_SIZE={world} is set (torchrun?) but --distributed is not given")
        return {"rank": 0, "local_rank": 0, "world_size": 1, "is_main": True}
    if "RANK" not in env or "LOCAL_RANK" not in env or "WORLD_SIZE" not in env:
        fail("--distributed must run under torchrun (WORLD_SIZE, RANK and LOCAL_RANK are not set)")
    rank, local = int(env["RANK"]), int(env["LOCAL_RANK"])
    if not (0 <= rank < world and 0 <= local < world):
        fail(f"--distributed: RANK={rank} / LOCAL_RANK={local} must be in [0, WORLD_SIZE={world})")
    if args.device not in ("auto", f"cuda:{local}"):
        fail(f"--device {args.device!r} conflicts with --distributed (rank {rank} uses cuda:{local})")
    args.device = f"cuda:{local}"
    args.seed = args.seed + rank
    return {"rank": rank, "local_rank": local, "world_size": world, "is_main": rank == 0}


def check_scenario(name: str, parser: argparse.ArgumentParser, option: str = "--scenario") -> None:
    """Fail fast on a malformed scenario name (before building any env)."""
    from tasks.scenarios import scenario_sensor_cfg

    try:
        scenario_sensor_cfg(name)
    except ValueError as e:
        parser.error(f"{option}: {e}")


def resolve_device(device: str, parser: argparse.ArgumentParser | None = None) -> str:
    """``auto`` -> ``cuda:0`` if CUDA is available else ``cpu``; validates explicit devices."""
    def fail(msg: str):
        if parser is None:
            raise ValueError(msg)
        parser.error(msg)

    if device == "auto":
        return "cuda:0" if torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(device)
    except (RuntimeError, ValueError) as e:
        fail(f"--device {device!r} is not a torch device ({e})")
    if dev.type == "cuda" and not torch.cuda.is_available():
        fail(f"--device {device!r}: CUDA is not available")
    return device


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if torch.cuda.is_available():
        torch.cuda.manual_seed_all(seed)


def default_log_dir(algo: str, scenario: str, run_name: str = "") -> str:
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    return os.path.join(ROOT, "logs", algo, scenario, stamp + (f"_{run_name}" if run_name else ""))


def env_cfg_dict(env) -> dict[str, Any]:
    """The env config as a JSON-able dict (``cfg.to_dict()`` of ``LandingEnvCfg``)."""
    cfg = env.cfg
    if hasattr(cfg, "to_dict"):
        d = cfg.to_dict()
    elif dataclasses.is_dataclass(cfg):
        d = dataclasses.asdict(cfg)
    else:
        d = dict(cfg)
    return json.loads(json.dumps(d, default=str))


def write_json(path: str, data: Any) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2, default=str)
        f.write("\n")


def make_training_env(args: argparse.Namespace):
    """Build the env from the CLI options; env-side option errors exit naming the option."""
    from tasks import make_env

    overrides = dict(getattr(args, "env_overrides", {}))
    try:
        return make_env(scenario=args.scenario, num_envs=args.num_envs, device=args.device, seed=args.seed,
                        **overrides)
    except (ValueError, TypeError) as e:
        opts = "--scenario" + (" / --env / --episode_length_s" if overrides else "")
        build_parser().error(f"{opts}: invalid env option: {e}")


def _init_from(runner, path: str) -> None:
    """Load actor (strict) and, when shapes match, critic weights of another policy for fine-tuning."""
    ckpt = load_checkpoint(path, map_location=runner.device)
    try:
        runner.alg._raw_actor.load_state_dict(ckpt["actor_state_dict"], strict=True)
    except RuntimeError as e:
        raise SystemExit(f"train.py: error: --init_from {path}: actor does not match --algo's actor: {e}")
    critic_sd = ckpt.get("critic_state_dict")
    try:
        if critic_sd is None:
            raise RuntimeError("checkpoint has no critic")
        runner.alg._raw_critic.load_state_dict(critic_sd, strict=True)
        print(f"[train] --init_from: loaded actor and critic from {path} ({ckpt['kind']} checkpoint)")
    except RuntimeError as e:
        print(f"[train] --init_from: loaded actor from {path}; critic left fresh ({' '.join(str(e).split())[:200]})")


def train(args: argparse.Namespace):
    """Run training for parsed ``args``; returns ``(summary, runner)``."""
    from rsl_rl.runners import OnPolicyRunner

    seed_everything(args.seed)
    log_dir = os.path.abspath(args.log_dir or default_log_dir(args.algo, args.scenario, args.run_name))
    logger_cfg: Any = "tensorboard"
    if args.logger == "wandb":
        logger_cfg = {"class_name": "WandbLogWriter", "project_name": WANDB_PROJECT}
    overrides = getattr(args, "agent_overrides", {})
    agent_cfg = make_agent_cfg(args.algo, **overrides)
    agent_cfg.update(max_iterations=args.max_iterations, seed=args.seed, run_name=args.run_name, logger=logger_cfg)

    env = make_training_env(args)
    dist_over = overrides.get("actor", {}).get("distribution_cfg", {})
    q = getattr(env.cfg, "quadrotor", None)
    if q is not None and "init_mean" not in dist_over and "init_mean" in agent_cfg["actor"].get("distribution_cfg", {}):
        agent_cfg["actor"]["distribution_cfg"]["init_mean"] = q.hover_action
    stats_env = LandingStatsEnv(env, agent_cfg["num_steps_per_env"])
    runner = OnPolicyRunner(stats_env, agent_cfg, log_dir=log_dir, device=args.device)
    runner.add_git_repo_to_log(ROOT)

    if args.resume:
        raw = torch.load(args.resume, map_location=args.device, weights_only=False)
        if isinstance(raw, dict) and raw.get("format") == SMALL_FORMAT:
            build_parser().error(f"--resume {args.resume}: a small checkpoint has no optimizer state; "
                                 "use --init_from to fine-tune from it")
        runner.load(args.resume, map_location=args.device)
        print(f"[train] resumed {args.resume} at iteration {runner.current_learning_iteration}")
    elif args.init_from:
        _init_from(runner, args.init_from)

    dist = getattr(args, "dist", {"is_main": True, "world_size": 1})
    env_cfg = env_cfg_dict(env)
    if dist["is_main"]:
        write_json(os.path.join(log_dir, "params", "env.json"), env_cfg)
        write_json(os.path.join(log_dir, "params", "agent.json"), runner.cfg)

    # Count completed policy updates (exact even when interrupted mid-iteration).
    updates = {"n": 0}
    alg_update = runner.alg.update

    def counting_update():
        out = alg_update()
        updates["n"] += 1
        return out

    runner.alg.update = counting_update  # type: ignore[method-assign]

    interrupted = False
    checkpoint = None
    t0 = time.time()
    try:
        runner.learn(num_learning_iterations=args.max_iterations, init_at_random_ep_len=True)
        checkpoint = os.path.join(log_dir, f"model_{runner.current_learning_iteration}.pt")
    except KeyboardInterrupt:
        interrupted = True
        checkpoint = os.path.join(log_dir, f"model_{runner.current_learning_iteration}_interrupted.pt")
        if getattr(args, "dist", {"is_main": True})["is_main"]:
            runner.save(checkpoint)
        print(f"\n[train] interrupted: saved {checkpoint}")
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
        env_cfg, runner.current_learning_iteration,
        infos={"algo": args.algo, "scenario": args.scenario, "seed": args.seed},
    )

    env_steps = stats_env._steps * env.num_envs * dist["world_size"]
    stats = stats_env.summary(last=10)
    final = stats["final"]
    summary = {
        "algo": args.algo,
        "scenario": args.scenario,
        "num_envs": env.num_envs,
        "world_size": dist["world_size"],
        "device": args.device,
        "seed": args.seed,
        "init_from": args.init_from,
        "resume": args.resume,
        "agent_overrides": overrides,
        "obs_frame": env_cfg.get("obs_frame"),
        "iterations": updates["n"],
        "last_iteration": runner.current_learning_iteration,
        "env_steps": env_steps,
        "wall_time_s": wall,
        "steps_per_s": env_steps / wall if wall > 0 else None,
        "success_rate": final["success_rate"],
        "crash_rate": final["crash_rate"],
        "out_of_range_rate": final["out_of_range_rate"],
        "time_out_rate": final["time_out_rate"],
        "final_window": {"iterations": stats["window_iterations"], "episodes": final["episodes"]},
        "whole_run": stats["whole_run"],
        "mean_episode_reward": statistics.mean(runner.logger.rewbuffer) if runner.logger.rewbuffer else None,
        "mean_step_reward_first": stats["mean_step_reward_first"],
        "mean_step_reward_last": stats["mean_step_reward_last"],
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


def main(argv: list[str] | None = None) -> dict:
    """CLI entry point: parse ``argv``, train, return the summary dict."""
    summary, _ = train(parse_args(argv))
    return summary


if __name__ == "__main__":
    result = main()
    sys.exit(130 if result and result.get("interrupted") else 0)
