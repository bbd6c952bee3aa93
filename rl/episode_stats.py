"""Per-iteration landing statistics for training, as a transparent ``VecEnv`` wrapper.

The landing env publishes, after every step, ``env.last_episode``: per-env outcome tensors valid where
``done`` is True. :class:`LandingStatsEnv` counts those outcomes on the device (no host sync per step) and,
once every ``num_steps_per_env`` steps (one rsl_rl rollout), adds the exact rates over the episodes that
ended during that rollout to ``extras["log"]`` as ``Landing/<name>`` (rsl_rl logs "/"-keys verbatim to
TensorBoard / W&B). It also keeps the per-iteration counts for the run summary.

Everything else is forwarded to the wrapped env (:class:`rl.env_wrapper.VecEnvWrapper`).
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDict

from rsl_rl.env import VecEnv

from rl.env_wrapper import VecEnvWrapper

OUTCOMES = ("landed", "crashed", "out_of_range", "time_out", "safe_landing")
"""Episode outcome flags counted (keys of ``env.last_episode``; one it lacks counts 0): ``landed`` is the paper's
success criterion, ``safe_landing`` the soft landing that stays on the deck."""

RATE_NAMES = {"landed": "success_rate", "crashed": "crash_rate", "out_of_range": "out_of_range_rate",
              "time_out": "time_out_rate", "safe_landing": "safe_landing_rate"}


class LandingStatsEnv(VecEnvWrapper):
    """Wrap a landing ``VecEnv`` and log landing outcome rates once per rollout.

    Args:
        env: The env; it must expose ``last_episode`` after ``step`` (if it does not, only step counts are kept).
        num_steps_per_env: Rollout length; rates are published every this many steps.
    """

    def __init__(self, env: VecEnv, num_steps_per_env: int) -> None:
        super().__init__(env)
        self.num_steps_per_env = int(num_steps_per_env)
        self._steps = 0
        self._acc: torch.Tensor | None = None  # [episodes, *OUTCOMES, reward_sum] on the env device
        self.history: list[dict[str, float]] = []
        """One dict per completed rollout: ``episodes``, outcome counts, ``mean_step_reward``."""

    # --- VecEnv API ---------------------------------------------------------------------------------------
    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        obs, rewards, dones, extras = self.env.step(actions)
        self._accumulate(rewards)
        self._steps += 1
        if self._steps % self.num_steps_per_env == 0:
            rates = self._close_rollout()
            extras = dict(extras)
            extras["log"] = {**extras.get("log", {}), **rates}
        return obs, rewards, dones, extras

    # --- bookkeeping --------------------------------------------------------------------------------------
    def _accumulate(self, rewards: torch.Tensor) -> None:
        if self._acc is None:
            self._acc = torch.zeros(len(OUTCOMES) + 2, dtype=torch.float64, device=rewards.device)
        ep = getattr(self.env, "last_episode", None)
        parts = [torch.zeros((), dtype=torch.float64, device=rewards.device)] * (len(OUTCOMES) + 1)
        if ep is not None:
            done = ep["done"].bool()
            zero = torch.zeros_like(done)
            parts = [done.sum().double()] + [(ep.get(k, zero).bool() & done).sum().double() for k in OUTCOMES]
        parts.append(rewards.double().mean())
        self._acc = self._acc + torch.stack(parts)  # out of place: works in and out of inference mode

    def _close_rollout(self) -> dict[str, float]:
        values = self._acc.tolist() if self._acc is not None else [0.0] * (len(OUTCOMES) + 2)
        self._acc = None
        n = values[0]
        record = {"episodes": n, **{k: values[1 + i] for i, k in enumerate(OUTCOMES)},
                  "mean_step_reward": values[-1] / self.num_steps_per_env}
        self.history.append(record)
        rates = {"Landing/episodes": n, "Landing/mean_step_reward": record["mean_step_reward"]}
        if n > 0:
            rates.update({f"Landing/{RATE_NAMES[k]}": record[k] / n for k in OUTCOMES})
        return rates

    def summary(self, last: int = 10) -> dict[str, Any]:
        """Outcome rates over the episodes that ended in the last ``last`` rollouts (and over the whole run)."""
        def rates(records: list[dict[str, float]]) -> dict[str, Any]:
            n = sum(r["episodes"] for r in records)
            out: dict[str, Any] = {"episodes": int(n)}
            for k in OUTCOMES:
                out[RATE_NAMES[k]] = (sum(r[k] for r in records) / n) if n > 0 else None
            return out

        window = self.history[-last:]
        return {
            "window_iterations": len(window),
            "final": rates(window),
            "whole_run": rates(self.history),
            "mean_step_reward_first": self.history[0]["mean_step_reward"] if self.history else None,
            "mean_step_reward_last": self.history[-1]["mean_step_reward"] if self.history else None,
        }
