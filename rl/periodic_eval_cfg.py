"""When and on what a training run evaluates its policy (``uav-warp-train --eval_*``): :class:`EvalCfg`.

Plain data, importable without torch: the command-line parser and the recipes build it; :mod:`rl.periodic_eval`
runs the evaluations it describes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from rl.names import METRICS


@dataclass
class EvalCfg:
    """When and on what a training run evaluates its policy (``uav-warp-train --eval_*``)."""

    every: int
    """Evaluate after the iterations that are multiples of this (and after the last one)."""

    scenarios: tuple[str, ...]
    """Scenario names of the validation trials (each ``trials`` envs)."""

    start: int = 0
    """First iteration evaluated (the last one always is)."""

    trials: int = 100
    """Held-out trials (parallel envs) per scenario."""

    seed: int = 11
    """Env seed and held-out trajectory seed of the trials: a validation seed (the published tables use 1 and 2)."""

    metric: str = "successes"
    """What ``policy_best.pt`` maximises: ``successes`` (the paper's landings) or ``safe_landings``, summed over
    the scenarios."""

    target: float = 0.98
    """Success rate (paper metric) every scenario must reach for ``first_reached``, in [0, 1]."""

    background: bool | None = None
    """Run the evaluations in a process of their own while the learning loop goes on (:mod:`rl.eval_worker`):
    the same records, each written (and the pick kept) when its result is back; the last evaluation is waited for.
    None (the default): on for a CUDA device, where the validation's small envs and the training share the card;
    off on the CPU, where on a few cores the two processes slow each other; true or false forces it. Emitted only
    when set."""

    def validate(self) -> None:
        if self.every < 1:
            raise ValueError(f"--eval_every must be >= 1 (got {self.every})")
        if not self.scenarios:
            raise ValueError("--eval_scenarios: give at least one scenario")
        if self.start < 0:
            raise ValueError(f"--eval_start must be >= 0 (got {self.start})")
        if self.trials < 1:
            raise ValueError(f"--eval_trials must be >= 1 (got {self.trials})")
        if self.metric not in METRICS:
            raise ValueError(f"--eval_metric must be one of {', '.join(METRICS)} (got {self.metric!r})")
        if not 0.0 <= self.target <= 1.0:
            raise ValueError(f"--eval_target must be in [0, 1] (got {self.target})")
        if self.background is not None and not isinstance(self.background, bool):
            raise ValueError(f"--eval_background must be on or off (got {self.background!r})")

    def in_background(self, device) -> bool:
        """Whether a run on ``device`` (a torch device or its name) evaluates in the background (``background``; None:
        on a CUDA device)."""
        if self.background is not None:
            return self.background
        return str(device).startswith("cuda")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["scenarios"] = list(self.scenarios)
        if d["background"] is None:
            del d["background"]  # configs stored before the option read the same
        return d


__all__ = ["EvalCfg"]
