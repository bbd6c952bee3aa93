"""A policy's deterministic mean against its own sampled actions on held-out trials.

    python tools/research/action_noise.py --checkpoint RUN_DIR_OR_PT --scenario mdp --trials 100 --seed 11 \
        --device cpu --out noise.json

The same trials are flown three times: with the actor's deterministic mean (what ``uav-warp-play`` and the
validation fly), with actions sampled from its Gaussian and clipped to [-1, 1] as the env clips them (what the
training rollouts fly), and with the expected clipped action ``E[clip(mu + std * eps, -1, 1)]`` (closed form).
Per mode: landings, safe landings, the actor's std, the share of mean action components beyond +-0.9, and the mean
absolute gap between the mean and the expected clipped action. A policy trained with a wide std against the thrust
limits can fly well with its noise and worse without it: the mean is then a different controller from the one the
rollouts trained.
"""

from __future__ import annotations

import os, sys  # noqa: E401 - run from a checkout: the repository root on the path, so that the packages import
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

import argparse
import json
from typing import Any

import torch

MODES = ("mean", "sample", "clipped_mean")


def expected_clipped(mu: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """``E[clip(mu + std * eps, -1, 1)]`` for ``eps ~ N(0, 1)``, elementwise (a Gaussian clipped at both ends)."""
    normal = torch.distributions.Normal(torch.zeros((), dtype=mu.dtype, device=mu.device), 1.0)
    lo, hi = (-1.0 - mu) / std, (1.0 - mu) / std
    p_lo, p_hi = normal.cdf(lo), normal.cdf(hi)
    pdf = lambda x: torch.exp(normal.log_prob(x))  # noqa: E731
    return -p_lo + (1.0 - p_hi) + mu * (p_hi - p_lo) + std * (pdf(lo) - pdf(hi))


class NoiseProbe:
    """The checkpoint's actor flying in one of :data:`MODES`, counting its mean's saturation and gap per step."""

    def __init__(self, checkpoint: dict, env, device: str, mode: str) -> None:
        from rl.evaluate import PolicyController

        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)} (got {mode!r})")
        self.policy = PolicyController(checkpoint, env, device)
        self.mode = mode
        self.saturated: list[torch.Tensor] = []
        self.gap: list[torch.Tensor] = []

    def reset(self, dones: torch.Tensor | None = None) -> None:
        self.policy.reset(dones)

    def __call__(self, obs) -> torch.Tensor:
        actor = self.policy.actor
        out = actor.mlp(actor.get_latent(obs.to(self.policy.device)))  # advances the recurrent state once
        mu = actor.distribution.deterministic_output(out)
        actor.distribution.update(out)
        std = actor.distribution.std.expand_as(mu)
        clipped_mean = expected_clipped(mu, std)
        self.saturated.append((mu.abs() > 0.9).float().mean())
        self.gap.append((clipped_mean - mu).abs().mean())
        if self.mode == "mean":
            return mu
        if self.mode == "clipped_mean":
            return clipped_mean
        return (mu + std * torch.randn_like(mu)).clamp(-1.0, 1.0)


def probe(checkpoint: str, scenario: str = "mdp", trials: int = 100, seed: int = 11, device: str = "cpu",
          episode_length_s: float | None = None) -> dict[str, Any]:
    """Each mode's figures on the same ``trials`` held-out trials of ``seed`` (as ``uav-warp-play`` draws them);
    ``episode_length_s``: a shorter time-out than the checkpoint's env [s] (None: its own)."""
    from rl.checkpoint import load_checkpoint, policy_path
    from rl.evaluate import stored_env_overrides
    from tasks import make_env
    from tasks.evaluation import run_trials, trial_metrics

    ckpt = load_checkpoint(policy_path(checkpoint), map_location=device)
    given = {} if episode_length_s is None else {"episode_length_s": float(episode_length_s)}
    overrides = stored_env_overrides(ckpt["env_cfg"], given, lambda msg: None)
    out: dict[str, Any] = {"checkpoint": ckpt["path"], "scenario": scenario, "trials": trials, "seed": seed,
                           "device": device, "modes": {}}
    for mode in MODES:
        torch.manual_seed(seed)
        env = make_env(scenario=scenario, num_envs=trials, device=device, seed=seed, trajectory_set="heldout",
                       heldout_seed=seed, **overrides)
        ctrl = NoiseProbe(ckpt, env, device, mode)
        with torch.no_grad():
            m = trial_metrics(run_trials(env, ctrl))
        out["modes"][mode] = {"landed": int(m["successes"]), "safe": int(m["safe_landings"]),
                              "std": ctrl.policy.actor.distribution.std.mean().item(),
                              "mean_beyond_0.9": torch.stack(ctrl.saturated).mean().item(),
                              "mean_gap_to_clipped_mean": torch.stack(ctrl.gap).mean().item()}
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", required=True, help="a checkpoint file or a run folder (its policy_best.pt)")
    ap.add_argument("--scenario", default="mdp")
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=11, help="held-out trial seed (11: the validation seed)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--episode_length_s", type=float, default=None, help="time-out [s] (default: the checkpoint's)")
    ap.add_argument("--out", default=None, help="write the figures as JSON here")
    a = ap.parse_args(argv)
    if a.episode_length_s is not None and not a.episode_length_s > 0:
        ap.error(f"--episode_length_s must be > 0 (got {a.episode_length_s})")
    res = probe(a.checkpoint, a.scenario, a.trials, a.seed, a.device, a.episode_length_s)
    for mode, r in res["modes"].items():
        print(f"{mode:>12}: landed {r['landed']}/{a.trials}, safe {r['safe']}; std {r['std']:.2f}, mean beyond 0.9 "
              f"{r['mean_beyond_0.9']:.2f}, gap to the clipped mean {r['mean_gap_to_clipped_mean']:.3f}")
    if a.out:
        with open(a.out, "w") as f:
            json.dump(res, f, indent=1)
    return res


if __name__ == "__main__":
    main()
