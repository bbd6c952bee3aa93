"""Side-by-side first-second states of two MDP policies on the same held-out trials (session 8 diagnostic).

    python docs/runs/mdp_failures/diagnose.py --seed 4 --out docs/runs/mdp_failures/seed4.json

For every trial that ``checkpoints/rpo_full_mdp.pt`` fails, reports for both it and ``checkpoints/rpo_critic_mdp.pt``
the outcome, the lowest UAV height above ground [m], the largest tilt [deg] and the fastest descent [m/s]
over the trial's first episode (world frame, z up; body_q quaternion order x, y, z, w).
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

from tasks import make_env  # noqa: E402
from tools.play import PolicyController, _FirstTrials, _outcome, run_trials  # noqa: E402


class RotatedFrame:
    """Feeds the policy its observation expressed in a world frame yawed by ``alpha`` [rad] per env (a frame
    that is as inertial as the original, gravity still along -z): d and v rotated about z, q left-multiplied
    by the yaw quaternion and re-signed to w >= 0, omega (body frame) unchanged. The physics is untouched."""

    def __init__(self, inner: PolicyController, alpha: torch.Tensor):
        self.inner, self.c, self.s = inner, torch.cos(alpha), torch.sin(alpha)
        self.qc, self.qs = torch.cos(alpha / 2), torch.sin(alpha / 2)

    def reset(self, dones=None):
        self.inner.reset(dones)

    def __call__(self, obs):
        o = obs.clone()
        x = o["policy"]
        c, s = self.c, self.s
        for k in (0, 3):  # d and v, world frame
            a, b = x[:, k].clone(), x[:, k + 1].clone()
            x[:, k], x[:, k + 1] = c * a - s * b, s * a + c * b
        qx, qy, qz, qw = (x[:, 9 + i].clone() for i in range(4))
        q = torch.stack([self.qc * qx - self.qs * qy, self.qc * qy + self.qs * qx, self.qc * qz + self.qs * qw,
                         self.qc * qw - self.qs * qz], dim=1)
        x[:, 9:13] = torch.where(q[:, 3:4] < 0, -q, q)
        return self.inner(o)


class _AllTrials(_FirstTrials):
    def finish(self, records) -> None:
        pass


def rollout(ckpt: str, seed: int, trials: int, frame: str = "world"):
    torch.manual_seed(seed)
    env = make_env(scenario="mdp", num_envs=trials, device="cpu", seed=seed, trajectory_set="heldout",
                   heldout_seed=seed, obs_frame="heading" if frame == "heading" else "world")
    obs = _AllTrials(trials)
    ctrl = PolicyController(ckpt, env, "cpu")
    if frame == "yaw180":
        ctrl = RotatedFrame(ctrl, torch.full((trials,), torch.pi))
    rec = run_trials(env, ctrl, observers=(obs,))
    uav = np.stack(obs.uav)  # (T, N, 7): position, quaternion (x, y, z, w)
    alive = np.stack(obs.alive)
    x, y = uav[..., 3], uav[..., 4]
    up_z = 1.0 - 2.0 * (x * x + y * y)  # z-component of the body up axis
    tilt = np.degrees(np.arccos(np.clip(up_z, -1.0, 1.0)))
    z = uav[..., 2]
    vz = np.diff(z, axis=0, prepend=z[:1]) / env.cfg.sim.dt
    qz, qw = uav[0, :, 5], uav[0, :, 6]
    yaw0 = np.degrees(np.arctan2(2.0 * (qw * qz + x[0] * y[0]), 1.0 - 2.0 * (y[0] ** 2 + qz ** 2)))
    mask = lambda a, fill: np.where(alive, a, fill)  # noqa: E731
    return {i: {"outcome": _outcome(rec, i), "min_height_m": float(mask(z, np.inf)[:, i].min()),
                "max_tilt_deg": float(mask(tilt, -np.inf)[:, i].max()),
                "max_descent_mps": float(-mask(vz, np.inf)[:, i].min()),
                "start_yaw_deg": float(yaw0[i]), "start_distance_xy": float(rec["start_distance_xy"][i]), "start_height": float(rec["start_height"][i])}
            for i in range(trials)}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seed", type=int, default=4)
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--out", required=True)
    p.add_argument("--frame", choices=("world", "yaw180", "heading"), default="world",
                   help="the policy's observation frame: the world frame (obs_frame='world'), that frame yawed by "
                        "180 deg, or the env's heading frame (obs_frame='heading': yawed per trial to the spawn heading)")
    a = p.parse_args()
    full = rollout("checkpoints/rpo_full_mdp.pt", a.seed, a.trials, a.frame)
    critic = rollout("checkpoints/rpo_critic_mdp.pt", a.seed, a.trials, a.frame)
    failed = [i for i in full if full[i]["outcome"] != "landed"]
    rows = {i: {"rpo_full": full[i], "rpo_critic": critic[i]} for i in failed}
    landed = [i for i in full if full[i]["outcome"] == "landed"]
    yaw_all = np.abs([full[i]["start_yaw_deg"] for i in full])
    yaw_failed = np.abs([full[i]["start_yaw_deg"] for i in failed])
    summary = {"abs_start_yaw_deg_median": {"all": float(np.median(yaw_all)), "failed": float(np.median(yaw_failed))}}
    for name, r in (("rpo_full", full), ("rpo_critic", critic)):  # failures / trials per |start yaw| bin
        bins = {}
        for lo in (0, 45, 90, 135):
            ids = [i for i in r if lo <= abs(r[i]["start_yaw_deg"]) < lo + 45 + (lo == 135)]
            bins[f"{lo}-{lo + 45}"] = [sum(r[i]["outcome"] != "landed" for i in ids), len(ids)]
        summary[f"{name}_failed_of_trials_by_abs_start_yaw_deg"] = bins
    summary |= {name: {"max_tilt_deg_median_landed": float(np.median([r[i]["max_tilt_deg"] for i in landed])),
                      "max_descent_mps_median_landed": float(np.median([r[i]["max_descent_mps"] for i in landed]))}
               for name, r in (("rpo_full", full), ("rpo_critic", critic))}
    Path(a.out).write_text(json.dumps({"seed": a.seed, "frame": a.frame, "failed_by_rpo_full": rows, "summary": summary}, indent=1))
    for i in failed:
        f, c = full[i], critic[i]
        print(f"trial {i}: start {f['start_distance_xy']:.1f} m away, {f['start_height']:.2f} m above the deck, "
              f"yaw {f['start_yaw_deg']:.0f} deg | "
              f"rpo_full {f['outcome']}, tilt {f['max_tilt_deg']:.0f} deg, descent {f['max_descent_mps']:.1f} m/s | "
              f"rpo_critic {c['outcome']}, tilt {c['max_tilt_deg']:.0f} deg, descent {c['max_descent_mps']:.1f} m/s")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
