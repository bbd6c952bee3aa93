"""``uav-warp-pick`` / ``python tools/pick_checkpoint.py``: keep a run's best saved checkpoint on validation trials.

    uav-warp-pick --log_dir L --scenario flicker_0.3 --trials 100 --seed 11 --every 100 \\
        [--incumbent checkpoints/rpo_full_flicker_0.3.pt]
    uav-warp-pick --log_dir L --scenario mdp,flicker_0.3,flicker_0.5,noise_0.2 --metric safe_landings --every 50

Writes ``L/pick.json`` (the score per evaluated iteration, the choice) and ``L/policy_best.pt`` (the choice as a
small checkpoint, which ``uav-warp-play`` and ``uav-warp-train --init_from`` take). See :mod:`rl.selection`.
"""

from __future__ import annotations

import os

from rl.cli.common import CliParser, resolve_device, run
from rl.names import METRICS


def build_parser() -> CliParser:
    p = CliParser(prog="uav-warp-pick", description="Pick a training run's best saved checkpoint on validation trials.")
    p.add_argument("--log_dir", required=True, help="a training log directory (model_<it>.pt, params/)")
    p.add_argument("--scenario", required=True,
                   help="the scenario to validate on (the run's own), or several, comma-separated (scores add up)")
    p.add_argument("--metric", default="successes",
                   help=f"what to count: {' or '.join(METRICS)} (default successes, the paper's landings)")
    p.add_argument("--trials", type=int, default=100, help="validation trials per checkpoint (default 100)")
    p.add_argument("--seed", type=int, default=11, help="held-out seed of the validation trials (default 11; "
                   "the tables use test seed 1)")
    p.add_argument("--every", type=int, default=100, help="evaluate every N-th iteration (default 100) and the last")
    p.add_argument("--min_iteration", type=int, default=100, help="first iteration considered (default 100)")
    p.add_argument("--device", default="auto", help="cpu, cuda[:i] or auto (default)")
    p.add_argument("--episode_length_s", type=float, default=None,
                   help="episode limit of the validation trials [s] (default: the run's)")
    p.add_argument("--incumbent", default=None, metavar="CHECKPOINT",
                   help="a policy the run must beat on the same trials (kept when it lands strictly more)")
    return p


def main(argv: list[str] | None = None) -> dict:
    p = build_parser()
    args = p.parse_args(argv)
    from rl.checkpoint import CheckpointError, load_checkpoint
    from rl.selection import pick_checkpoint
    from tasks.scenarios import scenario_sensor_cfg

    for name in ("trials", "every"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1 (got {getattr(args, name)})")
    if args.episode_length_s is not None and args.episode_length_s <= 0:
        p.error(f"--episode_length_s must be > 0 (got {args.episode_length_s})")
    if args.min_iteration < 0:
        p.error(f"--min_iteration must be >= 0 (got {args.min_iteration})")
    for name in args.scenario.split(","):
        try:
            scenario_sensor_cfg(name)
        except ValueError as e:
            p.error(f"--scenario: {e}")
    if args.metric not in METRICS:
        p.error(f"--metric {args.metric!r} is unknown; valid: {', '.join(METRICS)}")
    if not os.path.isdir(args.log_dir):
        p.error(f"--log_dir: no such directory {args.log_dir}")
    if args.incumbent is not None:
        try:
            load_checkpoint(args.incumbent)
        except CheckpointError as e:
            p.error(f"--incumbent: {e}")
    try:
        device = resolve_device(args.device)
    except ValueError as e:
        p.error(str(e))
    overrides = {} if args.episode_length_s is None else {"episode_length_s": args.episode_length_s}
    try:
        return pick_checkpoint(args.log_dir, args.scenario, args.trials, args.seed, args.every, args.min_iteration,
                               device, overrides, args.incumbent, log=lambda msg: print(msg, flush=True),
                               metric=args.metric)
    except (FileNotFoundError, CheckpointError) as e:
        p.error(str(e))


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
