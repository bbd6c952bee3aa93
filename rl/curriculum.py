"""A reward curriculum: env options that change at given learning iterations of one run
(``uav-warp-train --curriculum 500:soft_landing.safe_landing_bonus=800 --curriculum_warmup 50``).

A :class:`CurriculumStage` sets ``env`` overrides (fields of :data:`tasks.landing.LIVE_FIELDS`, the soft-landing
reward's weights) from learning iteration ``iteration`` on (0-based, as rsl_rl counts them: the rollout of that
iteration is the first to see them). :func:`attach_curriculum` wraps the algorithm's update so that the stage is
applied right after the update of iteration ``iteration - 1``, before that iteration's checkpoint is written; a run
resumed from any checkpoint therefore rebuilds the same env configuration (:func:`apply_stages_until`) and resumes
exactly. After each switch :attr:`CurriculumCfg.critic_warmup` updates train only the critic
(:func:`rl.imitation.critic_only_update`): the value scale changes with the reward, and the actor should not follow
the advantages of a critic that has not caught up yet.

Each update's dict gains ``curriculum_stage`` (how many stages the iteration's rollout ran with; rsl_rl logs it
as ``Loss/curriculum_stage``).
"""

from __future__ import annotations

from typing import Callable

from rl.curriculum_cfg import CurriculumCfg, CurriculumStage  # noqa: F401 - re-exported
from rl.imitation import critic_only_update


def apply_stages_until(env, cfg: CurriculumCfg, iteration: int) -> int:
    """Apply every stage of ``cfg`` with ``stage.iteration <= iteration`` to ``env`` (the state a run starting or
    resuming at ``iteration`` must begin in); returns how many were applied."""
    done = [s for s in cfg.stages if s.iteration <= iteration]
    for stage in done:
        env.update_cfg(stage.env)
    return len(done)


def attach_curriculum(alg, env, cfg: CurriculumCfg, first_update: int, log: Callable[[str], None] = print) -> None:
    """Wrap ``alg.update`` to run ``cfg`` on ``env`` (the raw landing env) in a run whose first update is
    ``first_update`` (0, or the iteration a resumed run continues at; call :func:`apply_stages_until` with it
    first)."""
    if not cfg.stages:
        return
    update = alg.update
    state = {"n": int(first_update), "applied": sum(s.iteration <= first_update for s in cfg.stages)}
    by_iteration = {s.iteration: s for s in cfg.stages}

    def curriculum_update():
        n = state["n"]
        warm = any(s.iteration <= n < s.iteration + cfg.critic_warmup for s in cfg.stages)
        losses = critic_only_update(alg, update) if warm else update()
        losses["curriculum_stage"] = float(state["applied"])  # the stages this iteration's rollout ran with
        state["n"] = n + 1
        stage = by_iteration.get(n + 1)
        if stage is not None:
            env.update_cfg(stage.env)
            state["applied"] += 1
            log(f"[curriculum] from iteration {n + 1}: {stage.env}"
                + (f"; the next {cfg.critic_warmup} updates train the critic only" if cfg.critic_warmup else ""))
        return losses

    alg.update = curriculum_update


__all__ = ["CurriculumCfg", "CurriculumStage", "apply_stages_until", "attach_curriculum"]
