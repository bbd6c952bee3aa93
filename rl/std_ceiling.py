"""A ceiling on the actor's action std over the learning iterations (the agent key ``std_ceiling``).

``--agent "std_ceiling=[[200,2.0],[400,0.6]]"``: no ceiling before iteration 200 (the distribution's own
``std_range`` only), from there one that falls linearly from 2.0 at iteration 200 to 0.6 at iteration 400, and 0.6
from 400 on. Iterations count as rsl_rl counts them (0-based; a resumed run continues the count), the std is the
state-independent std of the actor's Gaussian (in action units, the actions being in [-1, 1]).

:class:`StdCeiling`, an update callback of the algorithm (:class:`rl.algorithm.UpdateCallback`), clamps the std
parameter in place after each update to the ceiling of the next iteration, whose rollout then samples with it (and
once when the run starts). The parameter is clamped, not only its use: a std held at the ceiling keeps its
gradient, and a later ceiling above it does not raise it. Each update's dict gains ``std_ceiling`` (the ceiling of the
iteration that follows; 0 while there is none), which rsl_rl logs as ``Loss/std_ceiling``.

Why a ceiling that comes down late rather than a fixed one: RPO fits each stored action under a shifted mean, which
widens the std early in a run; a fixed low ceiling starves that phase, while a policy whose std stays wide against
the rotor limits learns to fly with its noise, and its deterministic mean is a worse controller
(docs/recipes/paper.md).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import torch

from rl.algorithm import UpdateCallback, require_extension_points
from rl.configs import STD_CEILING_OPTION as OPTION
from rl.configs import check_std_ceiling


def ceiling_at(points: Sequence[Sequence[float]], iteration: int) -> float | None:
    """The ceiling of learning iteration ``iteration``: None before the first point, linear between two points,
    the last point's std after it."""
    if iteration < points[0][0]:
        return None
    for (i0, s0), (i1, s1) in zip(points, points[1:]):
        if i0 <= iteration < i1:
            return float(s0) + (float(s1) - float(s0)) * (iteration - i0) / (i1 - i0)
    return float(points[-1][1])


def clamp_action_std(actor, max_std: float) -> None:
    """Clamp the state-independent std parameter of ``actor``'s distribution to at most ``max_std``, in place."""
    dist = actor.distribution
    with torch.no_grad():
        if getattr(dist, "std_type", "scalar") == "log":
            dist.log_std_param.clamp_(max=math.log(max_std))
        else:
            dist.std_param.clamp_(max=max_std)


class StdCeiling(UpdateCallback):
    """Holds the actor of ``alg`` under ``points`` (see the module) in a run whose first update is ``first_update``
    (0, or the iteration a resumed run continues at); applies that iteration's ceiling at once."""

    def __init__(self, alg, points: Sequence[Sequence[float]], first_update: int,
                 log: Callable[[str], None] = print) -> None:
        check_std_ceiling(points)
        self.points = [(int(i), float(s)) for i, s in points]
        self.updates = int(first_update)
        self.log = log
        self._apply(alg, self.updates)

    def _apply(self, alg, iteration: int) -> float | None:
        c = ceiling_at(self.points, iteration)
        if c is not None:
            clamp_action_std(alg._raw_actor, c)
        return c

    def on_update_end(self, alg, losses: dict[str, float]) -> None:
        self.updates += 1
        c = self._apply(alg, self.updates)
        losses["std_ceiling"] = 0.0 if c is None else c
        if self.updates == self.points[0][0]:
            self.log(f"[std_ceiling] from iteration {self.updates}: the action std is held at most {c:g}")


def add_std_ceiling(alg, points: Sequence[Sequence[float]] | None, first_update: int,
                    log: Callable[[str], None] = print) -> None:
    """Add :class:`StdCeiling` to ``alg``'s update callbacks (nothing if ``points`` is None)."""
    if points is None:
        return
    require_extension_points(alg, OPTION)
    alg.callbacks.append(StdCeiling(alg, points, first_update, log))


__all__ = ["OPTION", "StdCeiling", "add_std_ceiling", "ceiling_at", "check_std_ceiling", "clamp_action_std"]
