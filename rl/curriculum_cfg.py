"""The stages of a reward curriculum (``uav-warp-train --curriculum ITER:KEY=VALUE``): :class:`CurriculumCfg`.

Plain data, importable without torch: the command-line parser and the recipes build it; :mod:`rl.curriculum`
applies the stages during the run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


@dataclass
class CurriculumStage:
    """From learning iteration ``iteration`` on, the env runs with ``env`` applied (nested ``LandingEnvCfg`` fields:
    ``{"soft_landing": {"safe_landing_bonus": 800.0}}``)."""

    iteration: int
    env: dict[str, Any]


@dataclass
class CurriculumCfg:
    """The stages of one run, in order of their iteration, and the critic-only updates after each switch."""

    stages: list[CurriculumStage] = field(default_factory=list)
    critic_warmup: int = 0
    """Updates after each switch that train only the critic (0: none)."""

    def validate(self) -> None:
        if not (isinstance(self.critic_warmup, int) and self.critic_warmup >= 0):
            raise ValueError(f"curriculum critic_warmup must be an int >= 0 (got {self.critic_warmup!r})")
        its = [s.iteration for s in self.stages]
        if any(not isinstance(i, int) or i < 1 for i in its):
            raise ValueError(f"curriculum stage iterations must be ints >= 1 (got {its}); set iteration-0 values "
                             "with --env")
        if its != sorted(set(its)):
            raise ValueError(f"curriculum stage iterations must be distinct and increasing (got {its})")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


__all__ = ["CurriculumCfg", "CurriculumStage"]
