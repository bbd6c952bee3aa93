"""A curriculum: env options that change at given learning iterations of one run
(``uav-warp-train --curriculum 500:soft_landing.safe_landing_bonus=800 --curriculum_warmup 50``, or disturbance
ranges that widen: ``--curriculum 200:wind.speed=[0,4] 400:wind.speed=[0,8] sensors.latency_ms=[0,80]``).

A :class:`CurriculumStage` sets ``env`` overrides (fields of :data:`tasks.landing.LIVE_FIELDS`: the soft-landing
reward's weights and the ranges of the wind, the airframe draws and the sensor faults; a range applies from each
env's next episode) from learning iteration ``iteration`` on (0-based, as rsl_rl counts them: the rollout of that
iteration is the first to see them). :class:`Curriculum`, an update callback of the algorithm
(:class:`rl.algorithm.UpdateCallback`), applies the stage right after the update of iteration ``iteration - 1``,
before that iteration's checkpoint is written; a run
resumed from any checkpoint therefore rebuilds the same env configuration (:func:`apply_stages_until`) and resumes
exactly. After each switch :attr:`CurriculumCfg.critic_warmup` updates train only the critic
(:attr:`rl.algorithm.LandingPPO.critic_only`): the value scale changes with the reward, and the actor should not follow
the advantages of a critic that has not caught up yet.

Each update's dict gains ``curriculum_stage`` (how many stages the iteration's rollout ran with; rsl_rl logs it
as ``Loss/curriculum_stage``).
"""

from __future__ import annotations

from typing import Callable

from rl.algorithm import UpdateCallback, require_extension_points
from rl.checkpoint import cfg_dict
from rl.curriculum_cfg import CurriculumCfg, CurriculumStage  # noqa: F401 - re-exported


def apply_stages_until(env, cfg: CurriculumCfg, iteration: int) -> int:
    """Apply every stage of ``cfg`` with ``stage.iteration <= iteration`` to ``env`` (the state a run starting or
    resuming at ``iteration`` must begin in); returns how many were applied."""
    done = [s for s in cfg.stages if s.iteration <= iteration]
    for stage in done:
        env.update_cfg(stage.env)
    return len(done)


def check_stages(env, cfg: CurriculumCfg) -> None:
    """``ValueError`` naming the first stage of ``cfg`` that ``env`` (the raw landing env) cannot switch to while it
    runs (:meth:`tasks.landing.LandingEnv.live_cfg`), before the run starts rather than at that stage."""
    base = env.cfg
    for stage in cfg.stages:
        try:
            base = env.live_cfg(stage.env, base)
        except ValueError as e:
            raise ValueError(f"--curriculum {stage.iteration}: {e}") from None


def env_cfg_after_update(env, cfg: CurriculumCfg | None, iteration: int) -> dict:
    """The env config (``env_cfg_dict`` form) ``env`` holds right after the update of learning iteration
    ``iteration`` of a run with ``cfg`` (None: no curriculum), worked out from its current config without changing
    it: :class:`Curriculum` applies a stage after the update before the stage's iteration, so the stages of
    iterations up to ``iteration + 1`` are in. What a validation after that update evaluates with (a background
    worker builds its envs from it ahead of time)."""
    env_cfg = env.cfg
    for stage in (cfg.stages if cfg is not None else ()):
        if stage.iteration <= iteration + 1:
            env_cfg = env.live_cfg(stage.env, env_cfg)
    return cfg_dict(env_cfg)


class Curriculum(UpdateCallback):
    """Runs ``cfg`` on ``env`` (the raw landing env) in a run whose first update is ``first_update`` (0, or the
    iteration a resumed run continues at; :func:`apply_stages_until` with it first)."""

    def __init__(self, env, cfg: CurriculumCfg, first_update: int, log: Callable[[str], None] = print) -> None:
        self.env, self.cfg, self.log = env, cfg, log
        self.updates = int(first_update)
        self.applied = sum(s.iteration <= first_update for s in cfg.stages)
        self.by_iteration = {s.iteration: s for s in cfg.stages}

    def on_update_start(self, alg) -> None:
        n, warm = self.updates, self.cfg.critic_warmup
        if any(s.iteration <= n < s.iteration + warm for s in self.cfg.stages):
            alg.critic_only = True

    def on_update_end(self, alg, losses: dict[str, float]) -> None:
        losses["curriculum_stage"] = float(self.applied)  # the stages this iteration's rollout ran with
        self.updates += 1
        stage = self.by_iteration.get(self.updates)
        if stage is not None:
            self.env.update_cfg(stage.env)
            self.applied += 1
            warm = self.cfg.critic_warmup
            self.log(f"[curriculum] from iteration {self.updates}: {stage.env}"
                     + (f"; the next {warm} updates train the critic only" if warm else ""))


def add_curriculum(alg, env, cfg: CurriculumCfg, first_update: int, log: Callable[[str], None] = print) -> None:
    """Add :class:`Curriculum` to ``alg``'s update callbacks (nothing if ``cfg`` has no stage)."""
    require_extension_points(alg, "--curriculum")
    if cfg.stages:
        alg.callbacks.append(Curriculum(env, cfg, first_update, log))


__all__ = ["Curriculum", "CurriculumCfg", "CurriculumStage", "add_curriculum", "apply_stages_until", "check_stages",
           "env_cfg_after_update"]
