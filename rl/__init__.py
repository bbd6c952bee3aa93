"""Learning side of uav-warp: RPO for rsl_rl, agent configs, training, evaluation and the command-line programs.

- :mod:`rl.rpo`: :class:`~rl.rpo.RPO` (a ``PPO`` subclass) and :class:`~rl.rpo.RPOGaussianDistribution`.
- :mod:`rl.distributions`: :class:`~rl.distributions.BoundedGaussianDistribution` (tanh-bounded mean).
- :mod:`rl.configs`: ``make_agent_cfg(algo, **overrides)`` for ``ALGOS`` = ppo, rpo, rpo_critic, rpo_lstm, rpo_full.
- :mod:`rl.training`: ``train(TrainOptions)``, the run's artefacts; :mod:`rl.runner`: crash-safe, exactly
  resumable checkpoints; :mod:`rl.episode_stats`: per-rollout landing outcome rates for the training logs.
- :mod:`rl.checkpoint`: full rsl_rl and small checkpoints, actor reconstruction.
- :mod:`rl.evaluate`: seeded held-out trials of a policy or the Lee-EKF; :mod:`rl.selection`: validation picks;
  :mod:`rl.tables`: Table 2 and the ablation.
- :mod:`rl.cli`: the ``uav-warp-*`` programs.
"""

from rl.configs import ALGOS, DEFAULT_ALGO, make_agent_cfg

__all__ = ["ALGOS", "DEFAULT_ALGO", "make_agent_cfg"]
