"""Named partial-observability scenarios and ``make_env``.

Scenario names: ``mdp`` (clean), ``flicker_<p>`` (p in [0, 1)), ``noise_<s>`` (s >= 0) and
``flicker_<p>_noise_<s>``, e.g. ``flicker_0.3``, ``noise_0.25``, ``flicker_0.1_noise_0.2``, each with
optional modifiers: ``_rates`` (per-episode sensor rates in [10, 60] Hz with sample-and-hold),
``_sync`` (all envs flicker on the same steps) and ``_ramp<N>`` (noise ramped up over N control steps),
e.g. ``flicker_0.3_rates``, ``noise_0.2_ramp1000000``, ``mdp_rates``.
``SCENARIOS`` lists the ten rows of the reference results table (Table 2), ``ABLATION_SCENARIOS`` the three
rows of its ablation; :data:`SCENARIO_GROUPS` names both for :func:`expand_scenarios`.
"""

from __future__ import annotations

import re

import torch

from uav_warp.config import ConfigError, apply_overrides
from uav_warp.sensors import SensorCfg

from .landing import LandingEnv, LandingEnvCfg

SCENARIOS = (
    "mdp",
    "flicker_0.3",
    "flicker_0.4",
    "flicker_0.5",
    "noise_0.15",
    "noise_0.2",
    "noise_0.25",
    "flicker_0.1_noise_0.15",
    "flicker_0.1_noise_0.2",
    "flicker_0.1_noise_0.25",
)
ABLATION_SCENARIOS = ("flicker_0.3", "noise_0.25", "flicker_0.1_noise_0.25")
SCENARIO_GROUPS = {"table2": SCENARIOS, "ablation": ABLATION_SCENARIOS}
"""Names that expand to several scenarios (``--scenarios table2``)."""

_NUM = r"(\d+(?:\.\d*)?|\.\d+)"
_PATTERN = re.compile(rf"^(?:flicker_{_NUM})?(?:_?noise_{_NUM})?$")
_MODIFIER = re.compile(r"_(rates|sync|ramp\d+)$")
_FORMS = ("mdp, flicker_<p> (0 <= p < 1), noise_<s> (s >= 0), flicker_<p>_noise_<s>; optional suffixes "
          "_rates, _sync, _ramp<steps>")


def scenario_sensor_cfg(name: str) -> SensorCfg:
    """The ``SensorCfg`` of a scenario name; raises ``ValueError`` listing the valid forms."""
    mods: dict = {}
    base = name
    while (mm := _MODIFIER.search(base)) is not None:
        tok = mm.group(1)
        if tok == "rates":
            mods["sensor_rates"] = True
        elif tok == "sync":
            mods["flicker_sync"] = True
        else:
            mods["noise_ramp_steps"] = int(tok[4:])
        base = base[: mm.start()]
    if base == "mdp":
        return SensorCfg(**mods)
    cfg = _base_sensor_cfg(base, name)
    return SensorCfg(flicker_p=cfg.flicker_p, noise_s=cfg.noise_s, **mods)


def _base_sensor_cfg(name: str, full: str) -> SensorCfg:
    m = _PATTERN.match(name)
    if not name or m is None or (m.group(1) is None and m.group(2) is None) or name.startswith("_"):
        raise ValueError(f"unknown scenario {full!r}; valid forms: {_FORMS}")
    p = float(m.group(1)) if m.group(1) is not None else 0.0
    s = float(m.group(2)) if m.group(2) is not None else 0.0
    cfg = SensorCfg(flicker_p=p, noise_s=s)
    try:
        cfg.validate()
    except ValueError as err:
        raise ValueError(f"scenario {full!r}: {err}; valid forms: {_FORMS}") from None
    return cfg


def expand_scenarios(text: str) -> list[str]:
    """Comma-separated scenario names, with the :data:`SCENARIO_GROUPS` expanded (duplicates dropped); every name
    is validated (``ValueError`` listing the valid forms)."""
    out: list[str] = []
    for name in (s.strip() for s in text.split(",")):
        for n in SCENARIO_GROUPS.get(name, (name,) if name else ()):
            scenario_sensor_cfg(n)
            if n not in out:
                out.append(n)
    return out


def default_device() -> str:
    return "cuda:0" if torch.cuda.is_available() else "cpu"


def make_env(scenario: str = "mdp", num_envs: int = 4096, device: str | None = None, seed: int = 0,
             **overrides) -> LandingEnv:
    """Build a :class:`LandingEnv` for a named scenario.

    ``overrides`` are :class:`LandingEnvCfg` fields (e.g. ``episode_length_s=10.0``, ``trajectory_set="heldout"``);
    nested configurations take a dict of their own fields or an instance (``sim={"solver": "mujoco"}``,
    ``quadrotor={"mass": 2.2}``, ``sensors={"sensor_rates": True}`` — merged onto the scenario's sensors).
    A wrong name or type raises ``ValueError`` naming the option and the expected type; an out-of-range value
    raises ``ValueError`` naming the field and its range.
    """
    if not isinstance(scenario, str):
        raise ConfigError(f"scenario: expected str, got {scenario!r} ({type(scenario).__name__})")
    sensors = scenario_sensor_cfg(scenario)
    if isinstance(overrides.get("sensors"), dict):
        sensors = apply_overrides(sensors, overrides.pop("sensors"), prefix="sensors.")
    overrides.setdefault("sensors", sensors)
    cfg = apply_overrides(LandingEnvCfg(), {"num_envs": num_envs, "seed": seed, "scenario": scenario, **overrides})
    return LandingEnv(cfg, device=device or default_device())
