"""``TrainOptions``: everything one training run is given (what ``uav-warp-train`` parses its options into and
:meth:`rl.recipes.Recipe.train_options` builds); importable without torch. :func:`rl.training.train` runs it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rl.configs import DEFAULT_ALGO
from rl.curriculum_cfg import CurriculumCfg
from rl.imitation_cfg import ImitationCfg
from rl.periodic_eval_cfg import EvalCfg


@dataclass
class TrainOptions:
    """One training run (what ``uav-warp-train`` / ``tools/train.py`` parse their options into)."""

    num_envs: int = 4096
    algo: str = DEFAULT_ALGO
    scenario: str = "mdp"
    max_iterations: int = 500
    recipe: str | None = None
    """Name of the :mod:`rl.recipes` recipe these options came from (None: assembled by hand); recorded only."""
    task: str = "paper"
    """Task variant of ``tasks.landing.TASKS`` whose overrides ``env_overrides`` start from; recorded only."""
    seed: int = 0
    device: str = "cpu"
    run_name: str = ""
    log_dir: str | None = None
    init_from: str | None = None
    """Initialise actor (and critic if compatible) from a checkpoint; fresh optimizer and iteration counter."""
    resume: str | None = None
    """Resume an rsl_rl checkpoint (weights, optimizer, iteration)."""
    logger: str = "tensorboard"
    verbose: bool = False
    """rsl_rl's full console output (models, the per-iteration block) instead of one line per iteration."""
    env_overrides: dict[str, Any] = field(default_factory=dict)
    """``make_env`` overrides (``LandingEnvCfg`` fields; nested ones as dicts)."""
    agent_overrides: dict[str, Any] = field(default_factory=dict)
    """``make_agent_cfg`` overrides (nested dicts)."""
    imitation: ImitationCfg | None = None
    """Clone a teacher controller into the actor before RL (None: RL from the initial actor). Not repeated on
    ``resume``."""
    curriculum: CurriculumCfg | None = None
    """Env options that change at given iterations (:mod:`rl.curriculum`); None: none."""
    evaluation: EvalCfg | None = None
    """Held-out validation trials every N iterations, the best kept as ``policy_best.pt``
    (:mod:`rl.periodic_eval`); None: none."""
    dist: dict[str, Any] = field(default_factory=lambda: {"rank": 0, "local_rank": 0, "world_size": 1,
                                                          "is_main": True})
    """Multi-GPU rank settings (:func:`distributed_setup`)."""


__all__ = ["TrainOptions"]
