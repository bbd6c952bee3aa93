"""``uav-warp-benchmark`` / ``python tools/benchmark.py``: simulator throughput vs the number of envs, or (``--train``)
where a training iteration's time goes.

    uav-warp-benchmark --num_envs 1024,4096,16384,65536 --out docs/benchmarks_h100.json
    uav-warp-benchmark --num_envs 4096,65536 --scenarios mdp,robust_dr_wind_0-8_latency_0-80ms   # model overhead
    uav-warp-benchmark --num_envs 1024 --compare_env sim.deterministic_contacts=true              # an option's cost
    uav-warp-benchmark --train --algos ppo,rpo_full --num_envs 4096,16384 --out docs/benchmarks/train_profile.json
    uav-warp-benchmark --train --algos rpo_full --num_envs 4096 --agent fused_optimizer=true   # a speed option
    uav-warp-benchmark --train --algos ppo,rpo_full --num_envs 4096 --graph_update   # eager vs CUDA-graph update
    uav-warp-benchmark --validation checkpoints/rpo_full_robust.pt   # a run's validation: envs rebuilt vs kept

See :mod:`tasks.benchmark` (simulator), :mod:`rl.profile` (``--train``) and :mod:`rl.validation_time`
(``--validation``) for what is timed.
"""

from __future__ import annotations

import json
import sys

from rl.cli.common import CliParser, int_list, resolve_device, run
from uav_warp.atomic import write_text


def build_parser() -> CliParser:
    ap = CliParser(prog="uav-warp-benchmark", description="Simulator throughput vs the number of envs.")
    ap.add_argument("--num_envs", default=None,
                    help="comma-separated env counts (default 1024,4096,16384,65536; with --train 4096,16384)")
    ap.add_argument("--train", action="store_true",
                    help="profile training iterations (env step, inference, storage, returns, mini-batches, "
                         "forward/backward, optimizer, logging) instead of the simulator")
    ap.add_argument("--algos", default="ppo,rpo_full",
                    help="with --train: comma-separated algos (default ppo,rpo_full)")
    ap.add_argument("--agent", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                    help="with --train: agent config overrides (dotted keys, as uav-warp-train --agent), e.g. the "
                         "speed options --agent fused_optimizer=true torch_compile_mode=default")
    ap.add_argument("--graph_update", action="store_true",
                    help="with --train: profile every row twice, with --agent graph_update=false graph_act=false "
                         "(rsl_rl's eager update and act) and =true (on CUDA the default), and compare one update of "
                         "both engines from the same state (rl.profile.compare_update_engines)")
    ap.add_argument("--iterations", type=int, default=3,
                    help="with --train: timed iterations after one warm-up iteration; the median is reported "
                         "(default 3)")
    ap.add_argument("--validation", default=None, metavar="CHECKPOINT",
                    help="time one validation of this policy as a training run makes it (--eval_trials trials of each "
                         "of --eval_scenarios, seed 11), with its envs built every time and kept between evaluations "
                         "(rl.validation_time), --repeats times each")
    ap.add_argument("--eval_scenarios", default="mdp,flicker_0.3,flicker_0.5,noise_0.2",
                    help="with --validation: comma-separated scenarios (default: the robust recipe's)")
    ap.add_argument("--eval_trials", type=int, default=100, help="with --validation: trials per scenario (default 100)")
    ap.add_argument("--steps", type=int, default=200, help="control steps per timed run (default 200)")
    ap.add_argument("--warmup", type=int, default=20, help="untimed steps first (default 20)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs; the median is reported (default 3)")
    ap.add_argument("--device", default="auto", help="cpu, cuda[:i] or auto (default)")
    ap.add_argument("--scenarios", default="mdp",
                    help="comma-separated scenarios; the env step of each after the first is also timed and compared "
                         "with the first (default mdp)")
    ap.add_argument("--compare_env", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                    help="also time the first scenario with these env overrides (LandingEnvCfg fields, dotted for "
                         "nested ones), alternately with it, e.g. --compare_env sim.deterministic_contacts=true")
    ap.add_output("--out", kind="file", default=None, help="write the results as JSON here")
    return ap


def main(argv=None) -> dict:
    ap = build_parser()
    args = ap.parse_args(argv)
    import torch

    from tasks.scenarios import expand_scenarios

    try:
        counts = int_list(args.num_envs or ("4096,16384" if args.train else "1024,4096,16384,65536"), "--num_envs")
        device = torch.device(resolve_device(args.device))
    except ValueError as e:
        ap.error(str(e))
    try:
        scenarios = expand_scenarios(args.scenarios)
    except ValueError as e:
        ap.error(f"--scenarios: {e}")
    if not scenarios:
        ap.error("--scenarios: give at least one scenario")
    compare = _compare(ap, args.compare_env, scenarios[0])
    if args.agent and not args.train:
        ap.error("--agent applies to --train only")
    if args.validation is not None:
        if args.train or compare:
            ap.error("--validation times evaluations; --train and --compare_env do not apply to it")
        return _validation(ap, args, device, argv)
    if args.train:
        if compare:
            ap.error("--compare_env times the env step; it does not apply to --train")
        return _train_profile(ap, args, counts, device, argv)
    for name, low in (("steps", 1), ("warmup", 0), ("repeats", 1)):
        if getattr(args, name) < low:
            ap.error(f"--{name} must be >= {low} (got {getattr(args, name)})")
    from tasks.benchmark import markdown, run_benchmark

    result = run_benchmark(counts, device, args.steps, args.warmup, args.repeats, log=lambda m: print(m, flush=True),
                           scenarios=tuple(scenarios), compare=compare)
    result["command"] = "uav-warp-benchmark " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"\ndevice: {result['device']}")
    print(markdown(result))
    if args.out:
        write_text(args.out, json.dumps(result, indent=2))
    return result


def _compare(ap, items: list[str], scenario: str) -> tuple[str, dict] | None:
    """``--compare_env`` items -> (label, overrides), checked against ``LandingEnvCfg``; None without items."""
    if not items:
        return None
    from rl.cli.common import check_env_overrides, parse_overrides

    overrides = check_env_overrides(parse_overrides(items, "--compare_env", ap), "--compare_env", ap)
    return f"{scenario} + {' '.join(items)}", overrides


def _validation(ap, args, device, argv) -> dict:
    from rl.checkpoint import CheckpointError, load_checkpoint
    from rl.validation_time import time_validation
    from tasks.benchmark import device_name

    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1 (got {args.repeats})")
    if args.eval_trials < 1:
        ap.error(f"--eval_trials must be >= 1 (got {args.eval_trials})")
    from tasks.scenarios import expand_scenarios

    try:
        scenarios = expand_scenarios(args.eval_scenarios)
    except ValueError as e:
        ap.error(f"--eval_scenarios: {e}")
    try:
        load_checkpoint(args.validation)
    except CheckpointError as e:
        ap.error(f"--validation: {e}")
    result = time_validation(args.validation, scenarios, trials=args.eval_trials, device=str(device),
                             repeats=args.repeats, log=lambda m: print(m, flush=True))
    result.update(device=device_name(device),
                  command="uav-warp-benchmark " + " ".join(argv if argv is not None else sys.argv[1:]))
    print(f"\ndevice: {result['device']}: one validation ({len(scenarios)} x {args.eval_trials} trials) "
          f"{result['fresh_median_s']:.2f} s with its envs built, {result['kept_median_s']:.2f} s with them kept "
          f"(x{result['kept_over_fresh']:.2f}; same results: {result['same_results']})")
    if args.out:
        write_text(args.out, json.dumps(result, indent=2))
    return result


def _train_profile(ap, args, counts, device, argv) -> dict:
    import torch

    from rl.configs import ALGOS
    from rl.profile import markdown as profile_markdown
    from rl.profile import profile_training

    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    bad = [a for a in algos if a not in ALGOS]
    if bad or not algos:
        ap.error(f"--algos: unknown {bad or 'empty list'}; valid: {', '.join(ALGOS)}")
    if args.iterations < 1:
        ap.error(f"--iterations must be >= 1 (got {args.iterations})")
    from rl.cli.common import parse_overrides
    from rl.configs import make_agent_cfg
    from rl.training import TrainError

    overrides = parse_overrides(args.agent, "--agent", ap)
    for algo in algos:
        try:
            make_agent_cfg(algo, **overrides)
        except ValueError as e:
            ap.error(f"--agent {e}")
    variants = [(overrides, " ".join(args.agent))]
    if args.graph_update:
        variants = [({**overrides, "graph_update": False, "graph_act": False},
                     " ".join([*args.agent, "graph_update=false", "graph_act=false"]))]
        variants.append(({**overrides, "graph_update": True, "graph_act": True},
                         " ".join([*args.agent, "graph_update=true", "graph_act=true"])))
    rows, checks = [], []
    for algo in algos:
        for n in counts:
            for over, label in variants:
                try:
                    rows.append(profile_training(algo, n, str(device), iterations=args.iterations,
                                                 agent_overrides=over, label=label))
                except TrainError as e:
                    ap.error(str(e))
                print(f"{algo} {n} envs{f' ({label})' if label else ''}: {rows[-1]['total_ms']:.0f} ms per "
                      "iteration", flush=True)
            if args.graph_update:
                from rl.profile import compare_update_engines

                checks.append(compare_update_engines(algo, n, str(device), agent_overrides=overrides))
                print(f"{algo} {n} envs: graph_update vs eager, largest parameter difference "
                      f"{checks[-1]['relative_diff']:.2e} of the largest step", flush=True)
    from tasks.benchmark import device_name

    result = {"device": device_name(device), "torch": torch.__version__, "iterations": args.iterations, "rows": rows,
              **({"graph_update_vs_eager": checks} if checks else {}),
              "command": "uav-warp-benchmark " + " ".join(argv if argv is not None else sys.argv[1:])}
    print(f"\ndevice: {result['device']}")
    print(profile_markdown(rows))
    if args.out:
        write_text(args.out, json.dumps(result, indent=2))
    return result


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
