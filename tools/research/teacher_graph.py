"""The Lee-EKF teacher's per-step calls on static buffers, replayed as CUDA graphs, against the eager teacher.

    python tools/research/teacher_graph.py --num_envs 4096 --steps 300 --device cuda:0 --out teacher_graph.json

Flies one env of the robust recipe with the eager teacher's actions, feeds the same observations, dones and applied
actions to an eager teacher and to :class:`rl.teacher_graph.GraphedTeacher` (what ``ImitationCfg.graph_teacher``
trains with), and reports the largest action difference over the steps and the time per step of each (the mean
over ``--steps`` after ``--warmup`` untimed steps, the device synchronised).
"""

from __future__ import annotations

import os, sys  # noqa: E401 - run from a checkout: the repository root on the path, so that the packages import
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

import argparse
import json
import time
from typing import Any

import torch

def compare(num_envs: int = 256, steps: int = 100, warmup: int = 10, device: str = "cpu", seed: int = 0,
            scenario: str = "robust", env_overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Fly ``steps + warmup`` steps of ``scenario`` (the robust recipe's env, ``env_overrides`` on top) with the
    eager teacher's actions; both teachers see the same inputs. Returns the largest action difference, the episodes
    that ended, and the seconds per step of each teacher."""
    from rl.imitation import make_teacher
    from rl.recipes import ROBUST
    from tasks import make_env
    from tasks.benchmark import sync_device

    dev = torch.device(device)
    overrides = {**ROBUST.train_options(device=device).env_overrides, **(env_overrides or {})}
    env = make_env(scenario=scenario, num_envs=num_envs, device=device, seed=seed, **overrides)
    planner = ROBUST.imitation.planner_params()
    eager = make_teacher(env, ROBUST.imitation.teacher, planner, graphed=False)
    graphed = make_teacher(env, ROBUST.imitation.teacher, planner, graphed=True)  # rl.teacher_graph.GraphedTeacher
    group = eager.obs_group
    obs = env.get_observations()[group][:, : eager.layout.dim]
    dones = torch.ones(num_envs, dtype=torch.bool, device=dev)
    times = {"eager": 0.0, "graphed": 0.0}
    worst = 0.0
    ended = torch.zeros((), dtype=torch.long, device=dev)
    for k in range(warmup + steps):
        timed = k >= warmup
        sync_device(dev)
        t0 = time.perf_counter()
        eager.reset(dones)
        a = eager.act(obs)
        sync_device(dev)
        t1 = time.perf_counter()
        graphed.reset(dones)
        b = graphed.act(obs)
        sync_device(dev)
        t2 = time.perf_counter()
        worst = max(worst, float((a - b).abs().max()))
        actions = a.float().clamp(-1.0, 1.0)
        eager.applied(actions)
        graphed.applied(actions)
        if timed:
            times["eager"] += t1 - t0
            times["graphed"] += t2 - t1
        out, _, dones, _ = env.step(actions)
        obs = out[group][:, : eager.layout.dim]
        dones = dones.bool()
        ended += dones.sum()
    per = {k: v / steps for k, v in times.items()}
    return {"num_envs": num_envs, "steps": steps, "warmup": warmup, "device": str(dev), "scenario": scenario,
            "teacher": ROBUST.imitation.teacher, "max_abs_action_diff": worst, "episodes_ended": int(ended),
            "eager_s_per_step": per["eager"], "graphed_s_per_step": per["graphed"],
            "graphed_over_eager": per["graphed"] / per["eager"] if per["eager"] > 0 else None,
            "slots": len(graphed.slots), "slots_bound": graphed.bound(), "cuda_graphs": len(graphed.graphs.graphs)}


def main(argv=None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--num_envs", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--scenario", default="robust")
    ap.add_argument("--out", default=None, help="write the result as JSON here")
    args = ap.parse_args(argv)
    if args.num_envs < 1 or args.steps < 1 or args.warmup < 0:
        ap.error("--num_envs and --steps must be >= 1, --warmup >= 0")
    result = compare(args.num_envs, args.steps, args.warmup, args.device, scenario=args.scenario)
    print(json.dumps(result, indent=1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
