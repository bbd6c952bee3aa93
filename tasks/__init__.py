"""The vectorised landing task (rsl_rl ``VecEnv``), its observation layouts and its named scenarios."""

from .landing import TASKS, LandingEnv, LandingEnvCfg
from .observations import CRITIC_DIM, OBS_DIM, critic_layout, policy_layout
from .scenarios import (ABLATION_SCENARIOS, ROBUSTNESS_SCENARIOS, SCENARIO_GROUPS, SCENARIOS, expand_scenarios,
                        make_env, make_env_cfg, scenario_cfg, scenario_sensor_cfg)

__all__ = ["ABLATION_SCENARIOS", "CRITIC_DIM", "LandingEnv", "LandingEnvCfg", "OBS_DIM", "ROBUSTNESS_SCENARIOS",
           "SCENARIOS", "SCENARIO_GROUPS", "TASKS", "critic_layout", "expand_scenarios", "make_env", "make_env_cfg",
           "policy_layout", "scenario_cfg", "scenario_sensor_cfg"]
