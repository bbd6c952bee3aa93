"""The teacher settings of a training run (``uav-warp-train --teacher ... --bc KEY=VALUE``): :class:`ImitationCfg`.

Plain data, importable without torch: the command-line parser and the recipes build it; :mod:`rl.imitation` clones
the teacher and keeps it in the RL loss as it says.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from rl.names import CONTROLLER_NAMES
from uav_warp.config import apply_overrides


@dataclass
class ImitationCfg:
    """Behaviour cloning of a teacher controller before RL, and its imitation term during RL (:mod:`rl.imitation`).
    Lengths in iterations (cloning iterations, or rsl_rl's learning iterations for the RL fields)."""

    teacher: str = "lee_ekf:gated"
    """Controller name of :data:`rl.names.CONTROLLER_NAMES` (not ``policy``)."""
    iterations: int = 100
    """Cloning iterations (each one chunk of teacher flight per env and ``epochs`` gradient steps), >= 0. 0: no
    cloning (e.g. RL from an ``--init_from`` clone with the imitation term of ``rl_coef``; then ``rl_coef`` > 0)."""
    steps_per_iteration: int = 64
    """Teacher control steps per env per iteration, >= 1 (64: 0.64 s at 100 Hz); also the BPTT length."""
    epochs: int = 4
    """Adam steps on each chunk, >= 1."""
    teacher_decay_iterations: int = 30
    """Iterations over which the probability that the teacher flies a new episode falls linearly from 1 to
    ``teacher_share_final``, >= 0 (0: ``teacher_share_final`` from the start)."""
    teacher_share_final: float = 0.5
    """Probability that the teacher flies an episode after the decay, in [0, 1] (the actor flies the others; the
    teacher labels all). 1: plain behaviour cloning."""
    learning_rate: float = 1.0e-3
    """Adam learning rate of the cloning, in (0, 1]."""
    action_std: float | None = 0.2
    """Action std the RL rollouts start with after cloning [action units], in [0.001, 2]; None keeps the agent
    config's ``init_std`` (whose 0.5 explores around hover from scratch and would mostly undo a cloned landing)."""
    critic_warmup: int = 20
    """First RL iterations in which only the critic learns (the actor is frozen, the lr schedule held), >= 0."""
    rl_coef: float = 0.0
    """Weight of the imitation term kept in the RL loss, in [0, 1e4]: ``rl_coef * MSE(actor mean, teacher action)``
    over every sample of each PPO mini-batch, the teacher labelling the RL rollouts' own observations (0: off)."""
    rl_coef_decay_iterations: int = 0
    """RL iterations after the critic warm-up over which ``rl_coef`` falls linearly to 0, >= 0 (0: it stays)."""
    teacher_join_descent: bool = False
    """The teacher's landing planner with ``join_descent``
    (:attr:`uav_warp.control.planner.PlannerParams.join_descent`): where the actor flies, a UAV already under the
    hover point and on the deck axis is labelled with the descent from its own height, not with the climb back to
    the hover point that the teacher would fly itself (the actor seldom meets the teacher's settle condition)."""
    teacher_join_speed: float = 0.0
    """With ``teacher_join_descent``: the planner's :attr:`~uav_warp.control.planner.PlannerParams.join_speed`
    [m/s], in [0, 5] (0: join the full profile mid-way; > 0: a profile of its own from the UAV's height, passing the
    deck at this speed)."""
    teacher_join_speed_gain: float = 0.0
    """With ``teacher_join_speed`` > 0: the planner's :attr:`~uav_warp.control.planner.PlannerParams.join_speed_gain`
    [1/s], in [0, 10] (> 0: no descent profile; every descent label asks for the UAV's own height, falling at
    ``teacher_join_speed + teacher_join_speed_gain * h`` [m/s], capped at 0.75 m/s, ``h`` its height above the deck
    [m])."""
    teacher_join_radius: float = 0.0
    """With ``teacher_join_descent``: the planner's :attr:`~uav_warp.control.planner.PlannerParams.join_radius` [m],
    in [0, 0.35) (0: the settle radius for the join, the hold radius for the descent's pause, both 0.15 m; wider:
    a UAV hovering off-centre by up to this much is labelled with a descent that centres on the way down)."""

    graph_teacher: bool | None = None
    """Run the teacher's per-step calls on static buffers, each one CUDA-graph replay on a CUDA device
    (:mod:`rl.teacher_graph`): the same actions without the eager teacher's hundreds of launches per step. None (the
    default): on for a CUDA device, off on the CPU (where the same code runs eagerly and gains nothing); true or
    false forces it. Emitted only when set."""

    def validate(self) -> None:
        """``ValueError`` naming the field and its range."""
        teachers = [k for k in CONTROLLER_NAMES if k != "policy"]
        if self.teacher not in teachers:
            raise ValueError(f"teacher must be one of {', '.join(teachers)} (got {self.teacher!r})")
        for name, lo in (("iterations", 0), ("steps_per_iteration", 1), ("epochs", 1), ("teacher_decay_iterations", 0),
                         ("critic_warmup", 0), ("rl_coef_decay_iterations", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo} (got {v!r})")
        if not (isinstance(self.learning_rate, (int, float)) and 0.0 < self.learning_rate <= 1.0):
            raise ValueError(f"learning_rate must be in (0, 1] (got {self.learning_rate!r})")
        if not (isinstance(self.teacher_share_final, (int, float)) and 0.0 <= self.teacher_share_final <= 1.0):
            raise ValueError(f"teacher_share_final must be in [0, 1] (got {self.teacher_share_final!r})")
        if isinstance(self.rl_coef, bool) or not (isinstance(self.rl_coef, (int, float))
                                                  and 0.0 <= self.rl_coef <= 1e4):
            raise ValueError(f"rl_coef must be in [0, 1e4] (got {self.rl_coef!r})")
        if not isinstance(self.teacher_join_descent, bool):
            raise ValueError(f"teacher_join_descent must be true or false (got {self.teacher_join_descent!r})")
        if isinstance(self.teacher_join_speed, bool) or not (isinstance(self.teacher_join_speed, (int, float))
                                                             and 0.0 <= self.teacher_join_speed <= 5.0):
            raise ValueError(f"teacher_join_speed must be in [0, 5] m/s (got {self.teacher_join_speed!r})")
        if self.teacher_join_speed > 0.0 and not self.teacher_join_descent:
            raise ValueError("teacher_join_speed > 0 needs teacher_join_descent=true")
        if isinstance(self.teacher_join_speed_gain, bool) or not (
                isinstance(self.teacher_join_speed_gain, (int, float)) and 0.0 <= self.teacher_join_speed_gain <= 10.0):
            raise ValueError(f"teacher_join_speed_gain must be in [0, 10] 1/s (got {self.teacher_join_speed_gain!r})")
        if self.teacher_join_speed_gain > 0.0 and not self.teacher_join_speed > 0.0:
            raise ValueError("teacher_join_speed_gain > 0 needs teacher_join_speed > 0 (the speed at the deck)")
        if isinstance(self.teacher_join_radius, bool) or not (
                isinstance(self.teacher_join_radius, (int, float)) and 0.0 <= self.teacher_join_radius < 0.35):
            raise ValueError(f"teacher_join_radius must be in [0, 0.35) m (got {self.teacher_join_radius!r})")
        if self.teacher_join_radius > 0.0 and not self.teacher_join_descent:
            raise ValueError("teacher_join_radius > 0 needs teacher_join_descent=true")
        if self.iterations == 0 and not self.rl_coef > 0.0:
            raise ValueError("iterations=0 (no cloning) needs rl_coef > 0, else the teacher is not used")
        if self.graph_teacher is not None and not isinstance(self.graph_teacher, bool):
            raise ValueError(f"graph_teacher must be true, false or None (got {self.graph_teacher!r})")
        if self.action_std is not None and not (isinstance(self.action_std, (int, float))
                                                and 1e-3 <= self.action_std <= 2.0):
            raise ValueError(f"action_std must be in [0.001, 2] or None (got {self.action_std!r})")

    def planner_params(self):
        """The teacher planner's :class:`~uav_warp.control.planner.PlannerParams` of ``teacher_join_*`` (None: the
        teacher's defaults)."""
        if not self.teacher_join_descent:
            return None
        from uav_warp.control.planner import PlannerParams

        return PlannerParams(join_descent=True, join_speed=float(self.teacher_join_speed),
                             join_speed_gain=float(self.teacher_join_speed_gain),
                             join_radius=float(self.teacher_join_radius))

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if d["graph_teacher"] is None:
            del d["graph_teacher"]  # configs stored before the option read the same
        return d


def imitation_cfg(teacher: str, **overrides: Any) -> ImitationCfg:
    """An :class:`ImitationCfg` for ``teacher`` with field overrides, through the typed engine of every
    configuration (:func:`uav_warp.config.apply_overrides`); ``ValueError`` naming a bad field."""
    if "teacher" in overrides:
        raise ValueError("teacher: set by the teacher argument (--teacher), not as a field")
    cfg = apply_overrides(ImitationCfg(teacher=teacher), overrides)
    cfg.validate()
    return cfg


__all__ = ["ImitationCfg", "imitation_cfg"]
