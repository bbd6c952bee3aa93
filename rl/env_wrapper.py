"""``VecEnvWrapper``: a transparent rsl_rl ``VecEnv`` around another one.

The landing env's training wrappers (:class:`rl.episode_stats.LandingStatsEnv`,
:class:`rl.imitation.TeacherLabelEnv`) each change one thing about ``step``; everything else (the ``VecEnv``
attributes, ``episode_length_buf`` assignment, ``cfg``, ``last_episode``, ``state_dict``...) reaches the wrapped
env through this base class.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDict

from rsl_rl.env import VecEnv


class VecEnvWrapper(VecEnv):
    """Forward the ``VecEnv`` API and every other attribute to ``env``; subclasses override what they change."""

    def __init__(self, env: VecEnv) -> None:
        self.env = env

    @property
    def num_envs(self) -> int:  # type: ignore[override]
        return self.env.num_envs

    @property
    def num_actions(self) -> int:  # type: ignore[override]
        return self.env.num_actions

    @property
    def max_episode_length(self):  # type: ignore[override]
        return self.env.max_episode_length

    @property
    def device(self):  # type: ignore[override]
        return self.env.device

    @property
    def cfg(self):  # type: ignore[override]
        return self.env.cfg

    @property
    def episode_length_buf(self) -> torch.Tensor:  # type: ignore[override]
        return self.env.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.episode_length_buf = value

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes not found on the wrapper itself.
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    def get_observations(self) -> TensorDict:
        return self.env.get_observations()

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        return self.env.step(actions)


__all__ = ["VecEnvWrapper"]
