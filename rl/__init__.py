"""Learning side of uav-warp: RPO for rsl_rl, agent configs, checkpoints and training statistics.

- :mod:`rl.rpo`: :class:`~rl.rpo.RPO` (a ``PPO`` subclass) and :class:`~rl.rpo.RPOGaussianDistribution`.
- :mod:`rl.distributions`: :class:`~rl.distributions.BoundedGaussianDistribution` (tanh-bounded mean).
- :mod:`rl.configs`: ``make_agent_cfg(algo, **overrides)`` for ``ALGOS`` = ppo, rpo, rpo_critic, rpo_lstm, rpo_full.
- :mod:`rl.checkpoint`: full rsl_rl and small checkpoints, actor reconstruction.
- :mod:`rl.episode_stats`: per-rollout landing outcome rates for the training logs.
"""

from rl.configs import ALGOS, DEFAULT_ALGO, make_agent_cfg

__all__ = ["ALGOS", "DEFAULT_ALGO", "make_agent_cfg"]
