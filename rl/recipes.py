"""Named training recipes: one typed configuration of a whole training run (``uav-warp-train --recipe NAME``).

A :class:`Recipe` holds everything a run needs besides its seed and device: the algorithm (:mod:`rl.configs`), the
scenario and the task variant (:data:`tasks.landing.TASKS`), the env and agent overrides on top of them, the teacher
to clone and keep in the loss (:class:`rl.imitation.ImitationCfg`), the reward curriculum
(:class:`rl.curriculum.CurriculumCfg`), the validation during the run (:class:`rl.periodic_eval.EvalCfg`) and the
budget (envs x iterations). :meth:`Recipe.train_options` turns it into the :class:`rl.training.TrainOptions` of a
run, and :func:`resolved_config` gives the complete configuration that run will use (every env and agent field,
as ``uav-warp-train --print_config`` prints it and ``params/config.json`` records it).

==============  ==========================================================================================
``robust``      the default: one policy for every sensor fault, soft landings
``paper``       the reference paper's MDP stage: paper reward and protocol
``allweather``  the robust recipe under wind, airframe error and latency too, an adaptive delay-aware teacher
==============  ==========================================================================================

What each part of a recipe does and why: docs/recipes.md.

Every field can be changed on the command line (``--num_envs``, ``--env``, ``--agent``, ``--bc``, ``--curriculum``,
``--eval_*``; ``--teacher none`` and ``--curriculum none`` drop a part), or in Python with
``dataclasses.replace(RECIPES["robust"], max_iterations=300)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from rl.configs import DEFAULT_ALGO, make_agent_cfg
from rl.curriculum_cfg import CurriculumCfg, CurriculumStage
from rl.imitation_cfg import ImitationCfg
from rl.periodic_eval_cfg import EvalCfg
from rl.train_options import TrainOptions


def merge(base: dict, top: dict) -> dict:
    """Nested dict ``top`` over ``base`` (a nested key in ``top`` changes only that key)."""
    out = dict(base)
    for k, v in top.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


@dataclass(frozen=True)
class Recipe:
    """A named training configuration (see the module docstring). Lengths in iterations of rsl_rl's runner."""

    name: str
    summary: str
    """One line: what the recipe trains and how (``--help`` and docs/recipes list it)."""
    algo: str = DEFAULT_ALGO
    """Agent configuration of :data:`rl.configs.ALGOS`."""
    scenario: str = "mdp"
    """Training scenario (:mod:`tasks.scenarios`)."""
    task: str = "paper"
    """Task variant of :data:`tasks.landing.TASKS` (reward, land detector, critic inputs)."""
    num_envs: int = 4096
    max_iterations: int = 500
    env: dict[str, Any] = field(default_factory=dict)
    """``LandingEnvCfg`` overrides on top of the task's (nested ones as dicts)."""
    agent: dict[str, Any] = field(default_factory=dict)
    """:class:`rl.configs.AgentCfg` overrides (nested ones as dicts)."""
    imitation: ImitationCfg | None = None
    """Clone this teacher into the actor before RL (and keep it in the loss with ``rl_coef``); None: RL alone."""
    curriculum: CurriculumCfg | None = None
    """Env options that change at given iterations; None: none."""
    validation: EvalCfg | None = None
    """Held-out validation trials during the run, the best kept as ``policy_best.pt``; None: none. Empty
    ``scenarios`` validate on the training scenario."""

    def train_options(self, seed: int = 0, device: str = "cpu", **run: Any):
        """The :class:`rl.training.TrainOptions` of one run of this recipe (``run``: the other ``TrainOptions``
        fields, e.g. ``log_dir``, ``init_from``, ``resume``)."""
        from tasks.landing import TASKS

        if self.task not in TASKS:
            raise ValueError(f"task {self.task!r} is unknown; valid: {', '.join(TASKS)}")
        validation = self.validation
        if validation is not None and not validation.scenarios:
            validation = dataclasses.replace(validation, scenarios=(self.scenario,))
        return TrainOptions(num_envs=self.num_envs, algo=self.algo, scenario=self.scenario,
                            max_iterations=self.max_iterations, seed=seed, device=device, recipe=self.name,
                            task=self.task, env_overrides=merge(TASKS[self.task], self.env),
                            agent_overrides=dict(self.agent), imitation=self.imitation, curriculum=self.curriculum,
                            evaluation=validation, **run)


ROBUST = Recipe(
    name="robust",
    summary="default: one policy for every sensor fault, soft landings; Lee-EKF cloned and kept in the loss, "
            "validation pick",
    scenario="robust",
    task="soft_landing",
    max_iterations=1000,
    agent={"algorithm": {"learning_rate": 1e-4, "desired_kl": 0.002}},
    imitation=ImitationCfg(teacher="lee_ekf:gated", action_std=0.05, rl_coef=300.0, critic_warmup=50,
                           teacher_join_descent=True, teacher_join_speed=0.2, teacher_join_speed_gain=0.5),
    curriculum=CurriculumCfg(stages=[CurriculumStage(iteration=500,
                                                     env={"soft_landing": {"safe_landing_bonus": 800.0}})],
                             critic_warmup=50),
    validation=EvalCfg(every=50, start=500, scenarios=("mdp", "flicker_0.3", "flicker_0.5", "noise_0.2"),
                       metric="safe_landings"),
)

PAPER_STD_CEILING = [[500, 2.0], [700, 0.6]]
"""The paper recipe's action-std ceiling (``AgentCfg.std_ceiling``): free (the distribution's own 2.0) up to
iteration 500, then down to 0.6 by iteration 700 and held there; why: docs/recipes/paper.md."""

PAPER = Recipe(
    name="paper",
    summary="the reference paper's MDP stage: paper reward, clean observations, RPO-LSTM from scratch, the action "
            "std held <= 0.6 from iteration 700, validation pick",
    max_iterations=1000,
    agent={"std_ceiling": PAPER_STD_CEILING},
    validation=EvalCfg(every=50, scenarios=(), metric="successes"),
)

ALLWEATHER_SCENARIO = "robust_dr_wind_0-8_latency_0-80ms"
"""The allweather training distribution: the robust sensor faults, the airframe draw (``dr``, mass widened to
0.7-1.3 by the recipe), mean wind 0-8 m/s with gusts and observation latency 0-80 ms, per env and episode."""

ALLWEATHER = dataclasses.replace(
    ROBUST,
    name="allweather",
    summary="sensor faults + airframe error (mass 0.7-1.3) + wind 0-8 m/s + latency 0-80 ms; the gated Lee-EKF "
            "with a disturbance observer, told the delay, cloned and kept in the loss, validation pick",
    scenario=ALLWEATHER_SCENARIO,
    env={"dynamics": {"mass_scale": (0.7, 1.3)}},
    imitation=dataclasses.replace(ROBUST.imitation, teacher="lee_ekf:adaptive_delay", teacher_join_speed=0.1,
                                  teacher_join_speed_gain=0.3, teacher_join_radius=0.3),
    validation=dataclasses.replace(ROBUST.validation, scenarios=(ALLWEATHER_SCENARIO, "mass_0.7-1.3",
                                                                  "latency_0-80ms", "flicker_0.5")),
)

RECIPES: dict[str, Recipe] = {r.name: r for r in (ROBUST, PAPER, ALLWEATHER)}
"""Recipe name -> :class:`Recipe`; :data:`DEFAULT_RECIPE` first."""

DEFAULT_RECIPE = "robust"
"""The recipe ``uav-warp-train`` trains without ``--recipe``: the best validated one (docs/results.md)."""


def get_recipe(name: str) -> Recipe:
    """The recipe ``name``; ``ValueError`` listing the valid names."""
    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; valid: {', '.join(RECIPES)}")
    return RECIPES[name]


def resolve_env_cfg(opts, iteration: int = 0):
    """The ``LandingEnvCfg`` a run of ``opts`` trains in at learning ``iteration`` (the curriculum's stages up to
    it applied); builds no env."""
    from tasks.scenarios import make_env_cfg

    env = dict(opts.env_overrides)
    if opts.curriculum is not None:
        for stage in opts.curriculum.stages:
            if stage.iteration <= iteration:
                env = merge(env, stage.env)
    return make_env_cfg(scenario=opts.scenario, num_envs=opts.num_envs, seed=opts.seed, **env)


def resolve_agent_cfg(opts, env_cfg) -> dict[str, Any]:
    """The rsl_rl runner config of a run of ``opts`` in ``env_cfg``: :func:`rl.configs.make_agent_cfg` with the
    run's iterations and seed, and the actor's initial mean at the env's hover command unless overridden."""
    cfg = make_agent_cfg(opts.algo, **opts.agent_overrides)
    cfg.update(max_iterations=opts.max_iterations, seed=opts.seed, run_name=opts.run_name)
    dist_over = opts.agent_overrides.get("actor", {}).get("distribution_cfg", {})
    dist = cfg["actor"].get("distribution_cfg") or {}
    quadrotor = getattr(env_cfg, "quadrotor", None)  # None: an env config without an airframe (a test's fake task)
    if quadrotor is not None and "init_mean" not in dist_over and "init_mean" in dist:
        dist["init_mean"] = quadrotor.hover_action
    return cfg


def resolved_config(opts) -> dict[str, Any]:
    """Everything a run of ``opts`` is configured with, as JSON-able data: the recipe and run options, the complete
    env config (at iteration 0) and agent config, and the teacher, curriculum and validation."""
    import json

    env_cfg = resolve_env_cfg(opts)
    out = {
        "recipe": opts.recipe,
        "algo": opts.algo,
        "scenario": opts.scenario,
        "task": opts.task,
        "num_envs": opts.num_envs,
        "max_iterations": opts.max_iterations,
        "seed": opts.seed,
        "device": opts.device,
        "init_from": opts.init_from,
        "resume": opts.resume,
        "env": env_cfg.to_dict(),
        "agent": resolve_agent_cfg(opts, env_cfg),
        "imitation": opts.imitation.to_dict() if opts.imitation is not None else None,
        "curriculum": opts.curriculum.to_dict() if opts.curriculum is not None else None,
        "validation": opts.evaluation.to_dict() if opts.evaluation is not None else None,
    }
    return json.loads(json.dumps(out, default=str))


__all__ = ["ALLWEATHER", "DEFAULT_RECIPE", "PAPER", "PAPER_STD_CEILING", "RECIPES", "ROBUST", "Recipe", "get_recipe",
           "merge", "resolve_agent_cfg", "resolve_env_cfg", "resolved_config"]
