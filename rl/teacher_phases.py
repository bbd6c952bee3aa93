"""What the teacher's landing planner tells a policy on the policy's own flights (``python -m rl.teacher_phases``).

    python -m rl.teacher_phases --checkpoint checkpoints/rpo_full_robust.pt --scenario flicker_0.5 \
        --trials 48 --seed 11 --device cpu [--join_descent [--join_speed V [--join_speed_gain K]]] [--out FILE]

The policy flies one held-out episode per env of one scenario (the trials of ``uav-warp-play``) while the gated
Lee-EKF labels every step beside it, as :class:`rl.imitation.TeacherLabelEnv` does in training with ``--bc
rl_coef=...`` (the teacher flies nothing and is told the applied action). Reported over the steps that the
episodes fly (JSON with ``--out``):

* ``phase_share``: the share of steps in each phase of the teacher's planner (approach, descend, landed, wait);
* ``never_descended``: the episodes in which the teacher's descent never started;
* ``approach_under_hover``: of the approach steps with a filter estimate, the share where the UAV is already lower
  than the hover point by more than the planner's height tolerance (the label then asks for a climb back to it),
  and ``..._on_axis`` the share of those within the planner's settle radius (the states that
  ``--bc teacher_join_descent=true`` labels with the descent instead);
* ``label_gap``: the mean absolute difference between the policy's and the teacher's actions.

Heights and radii are the teacher's estimates (relative to the estimated deck target, world axes) [m].
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import torch

from rl.checkpoint import load_checkpoint
from rl.evaluate import CONTROLLERS, stored_env_overrides
from rl.imitation import TEACHER_GROUP, TeacherLabelEnv
from tasks import make_env
from uav_warp.atomic import write_json
from uav_warp.control.planner import APPROACH, DESCEND, LANDED, PHASES, PlannerParams


@torch.no_grad()
def teacher_phases(checkpoint: str | dict, scenario: str, trials: int = 48, seed: int = 11, device: str = "cpu",
                   join_descent: bool = False, episode_length_s: float | None = None,
                   join_speed: float = 0.0, join_speed_gain: float = 0.0) -> dict[str, Any]:
    """Fly ``trials`` held-out episodes of ``scenario`` with the checkpoint's policy, the gated Lee-EKF labelling
    beside it (``join_descent``, ``join_speed``, ``join_speed_gain``: its planner's
    :attr:`~uav_warp.control.planner.PlannerParams.join_descent`, ``join_speed`` and ``join_speed_gain``;
    ``episode_length_s``: instead of the checkpoint's); returns the figures of the module docstring."""
    ckpt = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint, map_location=device)
    extra = {} if episode_length_s is None else {"episode_length_s": float(episode_length_s)}
    overrides = stored_env_overrides(ckpt["env_cfg"], extra, lambda _msg: None)
    torch.manual_seed(seed)
    env = make_env(scenario=scenario, num_envs=trials, device=device, seed=seed, trajectory_set="heldout",
                   heldout_seed=seed, **overrides)
    policy = CONTROLLERS["policy"](env, ckpt, device)
    planner = (PlannerParams(join_descent=True, join_speed=join_speed, join_speed_gain=join_speed_gain)
               if join_descent else None)
    labelled = TeacherLabelEnv(env, "lee_ekf:gated", planner)
    teacher = labelled.teacher
    pp = teacher.planner.p
    obs = labelled.reset()
    policy.reset()
    n = env.num_envs
    flying = torch.ones(n, dtype=torch.bool, device=env.device)
    phase_steps = torch.zeros(len(PHASES), device=env.device)
    descended = torch.zeros(n, dtype=torch.bool, device=env.device)
    approach, under, on_axis, gap_sum, steps = (torch.zeros((), device=env.device) for _ in range(5))
    for _ in range(int(env.max_episode_length) + 1):
        actions = policy(obs)
        gap_sum += ((actions.clamp(-1, 1) - obs[TEACHER_GROUP]).abs().mean(1) * flying).sum()
        phase = teacher.planner.phase  # the phase that labelled this step's observation
        for k in range(len(PHASES)):
            phase_steps[k] += (flying & (phase == k)).sum()
        descended |= flying & ((phase == DESCEND) | (phase == LANDED))
        pos = -teacher.ekf.r  # UAV relative to the estimated target
        a = flying & (phase == APPROACH) & teacher.ekf.initialized
        low = a & (pos[:, 2] < pp.hover_height - pp.settle_height_tol)
        approach += a.sum()
        under += low.sum()
        on_axis += (low & (pos[:, :2].norm(dim=1) < pp.settle_radius)).sum()
        steps += flying.sum()
        obs, _, dones, _ = labelled.step(actions)
        policy.reset(dones.bool())
        flying &= ~dones.bool()
        if not bool(flying.any()):
            break
    return {
        "scenario": scenario, "trials": trials, "seed": seed, "device": str(device), "join_descent": join_descent,
        "join_speed": join_speed, "join_speed_gain": join_speed_gain,
        "checkpoint": ckpt.get("path") if isinstance(checkpoint, dict) else checkpoint,
        "phase_share": dict(zip(PHASES, (phase_steps / steps).tolist())),
        "never_descended": int((~descended).sum()),
        "approach_under_hover": float(under / approach.clamp(min=1)),
        "approach_under_hover_on_axis": float(on_axis / under.clamp(min=1)),
        "label_gap": float(gap_sum / steps),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m rl.teacher_phases", description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--scenario", default="flicker_0.5")
    ap.add_argument("--trials", type=int, default=48)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--join_descent", action="store_true", help="the teacher's planner with join_descent")
    ap.add_argument("--join_speed", type=float, default=0.0,
                    help="with --join_descent: the joined profile's peak speed [m/s] (0: join the full profile)")
    ap.add_argument("--join_speed_gain", type=float, default=0.0,
                    help="with --join_speed: descend at join_speed + gain * height [1/s], no profile (0: the profile)")
    ap.add_argument("--out", default=None, help="write the figures here (JSON)")
    a = ap.parse_args(argv)
    if a.trials < 1:
        ap.error(f"--trials must be >= 1 (got {a.trials})")
    if a.join_speed and not a.join_descent:
        ap.error("--join_speed needs --join_descent")
    if a.join_speed_gain and not a.join_speed:
        ap.error("--join_speed_gain needs --join_speed")
    result = teacher_phases(a.checkpoint, a.scenario, a.trials, a.seed, a.device, a.join_descent,
                            join_speed=a.join_speed, join_speed_gain=a.join_speed_gain)
    result["command"] = "python -m rl.teacher_phases " + " ".join(sys.argv[1:] if argv is None else argv)
    if a.out:
        write_json(a.out, result)
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
