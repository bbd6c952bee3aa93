"""The vectorised landing task (rsl_rl ``VecEnv``) and its named scenarios."""

from .landing import CRITIC_DIM, LandingEnv, LandingEnvCfg
from .scenarios import SCENARIOS, make_env, scenario_sensor_cfg

__all__ = ["CRITIC_DIM", "LandingEnv", "LandingEnvCfg", "SCENARIOS", "make_env", "scenario_sensor_cfg"]
