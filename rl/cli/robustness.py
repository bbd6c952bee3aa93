"""``uav-warp-robustness`` / ``python tools/robustness.py``: success and safe-landing rates versus wind, mass error,
latency and flicker, for policies and the Lee-EKF baseline on the same held-out trials.

    uav-warp-robustness --policy rpo_full=checkpoints/rpo_full_mdp.pt --policy ppo=checkpoints/ppo_mdp.pt \\
        --lee_ekf gated --trials 100 --seed 1 --device cpu --out docs/robustness

Writes ``robustness.json``, ``robustness.md`` and ``robustness.png`` into ``--out``; ``--merge a.json b.json``
joins runs of the same trials (e.g. one per controller, run in parallel) instead of evaluating.
See :mod:`rl.robustness`.
"""

from __future__ import annotations

import json
import os
import sys

from rl.cli.common import CliParser, parse_eval_overrides, resolve_device, run
from rl.robustness import LEE_EKF_BASELINES, SWEEPS, markdown, merge, parse_controllers, plot, run_robustness
from uav_warp.atomic import write_text


def build_parser() -> CliParser:
    p = CliParser(prog="uav-warp-robustness",
                  description="Success and safe landings versus wind, mass, latency and flicker.")
    p.add_argument("--policy", action="append", default=[], metavar="LABEL=CHECKPOINT",
                   help="a policy to evaluate (repeatable)")
    p.add_argument("--lee_ekf", action="append", default=[], metavar="MODE",
                   help=f"the Lee-EKF baseline in mode {', '.join(LEE_EKF_BASELINES)} (repeatable)")
    p.add_argument("--sweeps", default=",".join(SWEEPS), help=f"comma-separated sweeps of {', '.join(SWEEPS)}")
    p.add_argument("--trials", type=int, default=100, help="held-out trials per point (default 100)")
    p.add_argument("--seed", type=int, default=1, help="trial seed (default 1)")
    p.add_argument("--device", default="auto", help="cpu, cuda[:i] or auto (default)")
    p.add_argument("--env", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                   help="env overrides for every point (not the fields the sweep sets), e.g. episode_length_s=10")
    p.add_output("--out", required=True, help="output folder")
    p.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                   help="merge these robustness.json files into --out instead of evaluating")
    return p


def main(argv=None) -> dict:
    p = build_parser()
    a = p.parse_args(argv)
    if a.merge:
        try:
            result = merge([json.load(open(f)) for f in a.merge])
        except (OSError, ValueError, KeyError) as e:
            p.error(f"--merge: {e}")
    else:
        if a.trials < 1:
            p.error(f"--trials must be >= 1 (got {a.trials})")
        sweeps = [s.strip() for s in a.sweeps.split(",") if s.strip()]
        bad = [s for s in sweeps if s not in SWEEPS]
        if bad or not sweeps:
            p.error(f"--sweeps: unknown {bad or 'empty list'}; valid: {', '.join(SWEEPS)}")
        try:
            controllers = parse_controllers(a.policy, a.lee_ekf)
            device = resolve_device(a.device)
        except ValueError as e:
            p.error(str(e))
        from rl.checkpoint import CheckpointError, check_policy_checkpoint

        for label, (_, ckpt) in controllers.items():
            if ckpt is None:
                continue
            try:
                check_policy_checkpoint(ckpt)
            except CheckpointError as e:
                p.error(f"--policy {label}: {e}")
        overrides = parse_eval_overrides(a.env, p, "the sweep itself")
        result = run_robustness(controllers, sweeps, a.trials, a.seed, device, env_overrides=overrides,
                                log=lambda m: print(m, flush=True))
        result["command"] = "uav-warp-robustness " + " ".join(argv if argv is not None else sys.argv[1:])
    write_text(os.path.join(a.out, "robustness.json"), json.dumps(result, indent=1) + "\n")
    md = markdown(result)
    write_text(os.path.join(a.out, "robustness.md"), md)
    plot(result, os.path.join(a.out, "robustness.png"))
    print(md)
    return result


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
