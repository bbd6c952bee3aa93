"""``uav-warp-play`` / ``python tools/play.py``: success table of a policy or the Lee-EKF over held-out trials.

Example::

    uav-warp-play --checkpoint checkpoints/rpo_full_mdp.pt --scenarios table2 --trials 100 --seed 1 \\
        --out eval/rpo_full --plot eval/rpo_full --usd eval/rpo_full/rollout.usdc --usd_envs 16
    uav-warp-play --controller lee_ekf:gated --scenarios table2 --trials 100 --seed 1 --out eval/lee_ekf_gated

The policy is evaluated with the env configuration stored in its checkpoint (observation frame, scales,
airframe, spawn, episode length); ``--env`` / ``--episode_length_s`` override it, and every difference from
the stored configuration is printed. See :mod:`rl.evaluate` for the trials and :mod:`tasks.evaluation` for the
outputs: a Markdown table on stdout and ``<out>/play.json``, ``play.md``, ``play.csv`` and ``trials.csv``
(one row per trial: outcome, start distance and height, episode length, touchdown values).
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

from rl.cli.common import CliParser, parse_eval_overrides, resolve_device, run
from rl.names import CONTROLLER_NAMES
from tasks.names import SCENARIO_GROUPS


def build_parser() -> CliParser:
    p = CliParser(prog="uav-warp-play", description="Evaluate a landing controller on held-out trajectories.")
    p.add_argument("--checkpoint", default=None,
                   help="full (model_<it>.pt) or small (policy_small.pt) checkpoint, or a training run's folder "
                        "(its validation pick policy_best.pt, else policy_small.pt)")
    p.add_argument("--controller", default="policy", help=f"one of {', '.join(CONTROLLER_NAMES)} (default policy)")
    p.add_argument("--scenarios", default="mdp",
                   help=f"comma-separated scenario names, or {' / '.join(SCENARIO_GROUPS)} (default mdp)")
    p.add_argument("--trials", type=int, default=100, help="trials (parallel envs) per scenario (default 100)")
    p.add_argument("--seed", type=int, default=0, help="env seed and held-out trajectory seed (default 0)")
    p.add_argument("--device", default="auto", help="cpu, cuda[:i] or auto (default: cuda:0 if available)")
    p.add_output("--out", default=None, help="output dir (default <checkpoint dir or run folder>/play)")
    p.add_argument("--episode_length_s", type=float, default=None,
                   help="episode limit in s (default: the checkpoint's, else 20)")
    p.add_argument("--env", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                   help="env overrides of the evaluation envs (LandingEnvCfg fields, dotted for nested ones), e.g. "
                        "--env obs_frame=world sim.solver=mujoco")
    p.add_output("--usd", kind="file", default=None, help="record the first trials to this USD stage (.usdc, or .usda)")
    p.add_argument("--usd_envs", type=int, default=16, help="trials recorded with --usd (default 16)")
    p.add_output("--video", kind="file", default=None, metavar="FILE",
                 help="write an animation of the first trials of each scenario here (.gif; .mp4 with ffmpeg)")
    p.add_argument("--video_trials", type=int, default=4, help="trials in the animation, 1-8 (default 4)")
    p.add_output("--plot", default=None, metavar="DIR", help="write landing-path and success-rate PNGs here")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def parse_args(argv: list[str] | None = None):
    parser = build_parser()
    args = parser.parse_args(argv)
    from rl.checkpoint import CheckpointError, check_policy_checkpoint
    from rl.evaluate import check_usd, check_video
    from tasks.scenarios import expand_scenarios

    if args.controller not in CONTROLLER_NAMES:
        parser.error(f"--controller {args.controller!r} is unknown; valid: {', '.join(CONTROLLER_NAMES)}")
    if args.controller == "policy":
        if not args.checkpoint:
            parser.error("--checkpoint is required for --controller policy")
        try:
            check_policy_checkpoint(args.checkpoint)
        except CheckpointError as e:
            parser.error(f"--checkpoint: {e}")
    if args.trials < 1:
        parser.error(f"--trials must be >= 1 (got {args.trials})")
    try:
        args.scenarios = expand_scenarios(args.scenarios)
    except ValueError as e:
        parser.error(f"--scenarios: {e}")
    if not args.scenarios:
        parser.error("--scenarios is empty")
    if args.episode_length_s is not None and not args.episode_length_s > 0:
        parser.error(f"--episode_length_s must be > 0 (got {args.episode_length_s})")
    extra = {} if args.episode_length_s is None else {"episode_length_s": args.episode_length_s}
    args.env_overrides = parse_eval_overrides(
        args.env, parser, "the evaluation itself (use --trials, --seed and --scenarios)", extra)
    try:
        check_usd(args.usd, args.usd_envs)
        check_video(args.video, args.video_trials)
        args.device = resolve_device(args.device)
    except ValueError as e:
        parser.error(str(e))
    if args.out is None:
        ckpt = os.path.abspath(args.checkpoint) if args.checkpoint else None
        base = (ckpt if os.path.isdir(ckpt) else os.path.dirname(ckpt)) if ckpt else os.getcwd()
        args.out = os.path.join(base, "play")
        parser.check_output(args.out, "--out (default)")
    return args


class Progress:
    """``[play] <scenario>: <done>/<total> trials`` on stderr, at most once a second and at the end."""

    def __init__(self, every_s: float = 1.0):
        self.every_s, self.last = every_s, 0.0

    def __call__(self, scenario: str, done: int, total: int) -> None:
        now = time.monotonic()
        if done == total or now - self.last >= self.every_s:
            self.last = now
            print(f"[play] {scenario}: {done}/{total} trials done", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Evaluate, print the Markdown table, write the outputs; returns play.json's dict."""
    args = parse_args(argv)
    from rl.evaluate import evaluate
    from tasks.evaluation import failure_table, markdown_table, write_outputs

    per_trial: dict = {}
    result = evaluate(args.checkpoint, args.scenarios, trials=args.trials, seed=args.seed, device=args.device,
                      controller=args.controller, env_overrides=args.env_overrides, usd=args.usd,
                      usd_envs=args.usd_envs, plot_dir=args.plot, video=args.video,
                      video_trials=args.video_trials, per_trial=per_trial,
                      progress=None if args.quiet else Progress())
    paths = write_outputs(result, args.out, per_trial)
    print(markdown_table(result))
    print("\n" + failure_table(result))
    print(f"\n[play] wrote {paths['json']}")
    return result


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
