"""The vectorised landing task (rsl_rl ``VecEnv``), its observation layouts and its named scenarios.

The names below load their module on first use (PEP 562), so that ``import tasks.names`` and the command-line
parsers stay free of torch and warp.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "TASKS": ".landing", "LandingEnv": ".landing", "LandingEnvCfg": ".landing",
    "CRITIC_DIM": ".observations", "OBS_DIM": ".observations", "critic_layout": ".observations",
    "policy_layout": ".observations",
    "ABLATION_SCENARIOS": ".names", "ROBUSTNESS_SCENARIOS": ".names", "SCENARIOS": ".names",
    "SCENARIO_GROUPS": ".names",
    "expand_scenarios": ".scenarios", "make_env": ".scenarios", "make_env_cfg": ".scenarios",
    "scenario_cfg": ".scenarios", "scenario_sensor_cfg": ".scenarios",
}
"""Public name -> the submodule that defines it."""

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
