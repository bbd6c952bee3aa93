"""``uav-warp-soak`` / ``python tools/soak.py``: soak the landing env under hostile actions and injected faults.

    uav-warp-soak --num_envs 4096 --steps 500 --device cpu --out docs/soak_cpu.json

Exit status 1 if any fault was lost, any non-finite value leaked, or a healthy env differed from its clean twin.
See :mod:`tasks.soak` for what runs and what is checked.
"""

from __future__ import annotations

import json
import sys

from rl.cli.common import CliParser, resolve_device, run
from tasks.names import SOAK_SCENARIOS
from uav_warp.atomic import write_text


def build_parser() -> CliParser:
    p = CliParser(prog="uav-warp-soak", description="Soak the landing env under hostile actions and injected faults.")
    p.add_argument("--num_envs", type=int, default=256, help="envs per env instance (default 256)")
    p.add_argument("--steps", type=int, default=800, help="control steps per scenario (default 800)")
    p.add_argument("--scenarios", default=",".join(SOAK_SCENARIOS), help="comma-separated scenario names")
    p.add_argument("--fault_fraction", type=float, default=0.05, help="fraction of envs with NaN/inf bursts")
    p.add_argument("--fault_rate", type=float, default=0.02, help="fraction of steps a faulty env gets a burst")
    p.add_argument("--time_limit_s", type=float, default=None,
                   help="bound the wall time [s]: each scenario gets an equal share of the time left and may run "
                        "fewer than --steps (the report's steps_run); default: no limit")
    p.add_argument("--no_isolation_check", action="store_true",
                   help="step the faulty env alone, with the default sim settings (no clean twin, no deterministic "
                        "contact sort or solver): every check but the healthy envs' bit-identity; much faster on CUDA")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the envs, of which envs are faulty and of the hostile actions (default 0)")
    p.add_argument("--device", default="auto", help="cpu, cuda[:i] or auto (default)")
    p.add_output("--out", kind="file", default=None, help="write the report as JSON here")
    return p


def main(argv=None) -> int:
    p = build_parser()
    a = p.parse_args(argv)
    for name in ("num_envs", "steps"):
        if getattr(a, name) < 1:
            p.error(f"--{name} must be >= 1 (got {getattr(a, name)})")
    for name in ("fault_fraction", "fault_rate"):
        if not 0.0 <= getattr(a, name) <= 1.0:
            p.error(f"--{name} must be in [0, 1] (got {getattr(a, name)})")
    if a.time_limit_s is not None and not a.time_limit_s > 0:
        p.error(f"--time_limit_s must be > 0 seconds (got {a.time_limit_s})")
    from tasks.scenarios import expand_scenarios
    from tasks.soak import soak

    try:
        scenarios = expand_scenarios(a.scenarios)
        device = resolve_device(a.device)
    except ValueError as e:
        p.error(str(e))
    rep = soak(a.num_envs, a.steps, scenarios, device, a.fault_fraction, a.fault_rate, a.seed,
               log=lambda m: print(m, flush=True), time_limit_s=a.time_limit_s,
               check_isolation=not a.no_isolation_check)
    out = rep.to_dict()
    out["command"] = "uav-warp-soak " + " ".join(argv if argv is not None else sys.argv[1:])
    print(json.dumps({k: out[k] for k in ("env_steps", "faults_injected", "faults_counted", "faults_lost",
                                          "faults_not_reset", "leaked_nonfinite", "healthy_mismatches",
                                          "bad_calls_rejected", "steps_run", "memory_growth_mib", "wall_s", "ok")},
                     indent=1))
    if a.out:
        write_text(a.out, json.dumps(out, indent=2) + "\n")
    return 0 if rep.ok else 1


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
