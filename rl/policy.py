"""A trained policy, step by step: ``load_policy(path)`` -> :class:`Policy` with ``act(obs)`` and ``reset(dones)``.

The deterministic actor of a checkpoint (the Gaussian mean, tanh-bounded) with its recurrent state kept between
calls, and the env settings it was trained with, for flying it in the simulator or checking a deployment::

    from rl.policy import load_policy

    policy = load_policy("checkpoints/rpo_full_robust.pt")
    env = policy.make_env("flicker_0.3", num_envs=16, seed=1)      # the env as the policy was trained in
    obs = env.get_observations()
    for _ in range(int(env.cfg.episode_length_s / env.cfg.sim.dt)):
        obs, reward, dones, extras = env.step(policy.act(obs))
        policy.reset(dones)                                           # a new landing attempt starts from zeros

``act`` takes the env's observation ``TensorDict`` or the ``policy`` group alone, a ``(N, 13)`` tensor (N fixed
after the first call, as the recurrent state is per env); it returns ``(N, 4)`` rotor commands in [-1, 1].
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDict

from rl.checkpoint import build_actor, load_checkpoint, require_agent_cfg
from rl.evaluate import stored_env_overrides
from rl.hidden_state import zero_done_states


class Policy:
    """A loaded policy (see the module docstring). ``env_overrides``: the ``make_env`` options that rebuild its
    training env (observation frame, scales, land detector, airframe, episode length; not the scenario)."""

    def __init__(self, checkpoint: dict[str, Any], device: str | torch.device = "cpu") -> None:
        self.checkpoint = require_agent_cfg(checkpoint)
        self.path = checkpoint["path"]
        self.device = torch.device(device)
        self.env_overrides = stored_env_overrides(checkpoint.get("env_cfg"), log=lambda msg: None)
        self._actor = None

    def make_env(self, scenario: str = "mdp", num_envs: int = 1, seed: int = 0, **overrides: Any):
        """A ``LandingEnv`` of ``scenario`` configured as this policy was trained (``overrides`` on top)."""
        from tasks import make_env

        return make_env(scenario, num_envs=num_envs, device=str(self.device), seed=seed,
                        **{**self.env_overrides, **overrides})

    def act(self, obs: TensorDict | torch.Tensor) -> torch.Tensor:
        """Rotor commands ``(N, 4)`` in [-1, 1] for observations ``obs`` (the env's ``TensorDict``, or its ``policy``
        group as an ``(N, 13)`` tensor); advances the recurrent state."""
        if isinstance(obs, torch.Tensor):
            if obs.ndim != 2:
                raise ValueError(f"obs must have shape (N, 13), got {tuple(obs.shape)}")
            # the critic group is never read by the actor: a placeholder of the stored width builds it
            obs = TensorDict({"policy": obs, "critic": torch.zeros(obs.shape[0], 1, device=obs.device)},
                             [obs.shape[0]])
        obs = obs.to(self.device)
        if self._actor is None:  # built from the first observations (their group widths)
            self._actor = build_actor(self.checkpoint["agent_cfg"], obs, 4, self.device,
                                      self.checkpoint["actor_state_dict"])
        with torch.no_grad():
            return self._actor(obs)

    def reset(self, dones: torch.Tensor | None = None) -> None:
        """Zero the recurrent state of the envs where ``dones`` is set (all of them for ``None``)."""
        if self._actor is not None:
            zero_done_states(self._actor, dones)


def load_policy(path: str, device: str | torch.device = "cpu") -> Policy:
    """The policy in a checkpoint file or a training run's folder (its validation pick); loaded with
    ``weights_only=True`` (:func:`rl.checkpoint.safe_torch_load`)."""
    return Policy(load_checkpoint(path, map_location=device), device)


__all__ = ["Policy", "load_policy"]
