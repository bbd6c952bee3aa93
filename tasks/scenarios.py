"""Named scenarios — sensor faults, airframe and wind — and ``make_env``.

A scenario name is a base and then ``_``-separated terms (any order, each at most once)::

    name := base ("_" term)*          base := "mdp" | "robust" | term
    term := "flicker_" P | "noise_" S | "wind_" V | "mass_" M | "latency_" T "ms"
          | "dr" | "rates" | "sync" | "ramp" N

* ``flicker_<p>``: each step zeroes the whole policy vector with probability p in [0, 1);
* ``noise_<s>``: proportional Gaussian noise of ratio s >= 0;
* ``rates``: per-episode sensor rates in [10, 60] Hz with sample-and-hold; ``sync``: all envs flicker on the same
  steps; ``ramp<N>``: the noise ramps up over N control steps;
* ``latency_<ms>ms``: the policy observations arrive ms later (rounded to control steps), e.g. ``latency_40ms``;
* ``wind_<v>``: a mean wind of v m/s (random direction) with gusts of 0.2 v standard deviation
  (:mod:`uav_warp.wind`), e.g. ``wind_5``;
* ``mass_<m>``: the airframe's mass and inertia are m times nominal (a mass error the controller does not know),
  e.g. ``mass_1.3``;
* ``dr``: dynamics randomisation with the default ranges of :class:`uav_warp.dynamics.DynamicsCfg`.

Values of ``wind``, ``mass`` and ``latency`` may be ranges ``<lo>-<hi>`` drawn per env and episode (``wind_0-8``,
``mass_0.7-1.3``, ``latency_0-80ms``; a wind range gusts with 0.2 * hi). ``robust`` is the training
distribution of the one-policy recipe: per env and episode, flicker p ~ U[0, 0.5], noise s ~ U[0, 0.25], sensor
rates U[10, 100] Hz; terms after it add to it (``robust_dr_wind_0-5_latency_0-40ms``).

Examples: ``mdp``, ``flicker_0.3``, ``noise_0.25``, ``flicker_0.1_noise_0.2``, ``flicker_0.3_rates``, ``mdp_dr``,
``flicker_0.3_wind_5``, ``noise_0.2_latency_40ms``. :data:`SCENARIOS` lists the ten rows of the reference results
table (Table 2), :data:`ABLATION_SCENARIOS` the three rows of its ablation, :data:`ROBUSTNESS_SCENARIOS` the
wind, mass and latency sweeps; :data:`SCENARIO_GROUPS` names them for :func:`expand_scenarios`.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field

import torch

from uav_warp.config import ConfigError, apply_overrides
from uav_warp.dynamics import DynamicsCfg
from uav_warp.sensors import SensorCfg
from uav_warp.wind import WindCfg

from .landing import LandingEnv, LandingEnvCfg
from .names import (ABLATION_SCENARIOS, LATENCY_SWEEP, MASS_SWEEP, ROBUSTNESS_SCENARIOS, SCENARIO_GROUPS,  # noqa: F401
                    SCENARIOS, WIND_SWEEP)

ROBUST_SENSORS = SensorCfg(flicker_p_range=(0.0, 0.5), noise_s_range=(0.0, 0.25), sensor_rates=True,
                           rate_range=(10.0, 100.0))
"""The sensor part of the ``robust`` base: per-env flicker, noise and sensor rates."""
GUST_RATIO = 0.2
"""Gust standard deviation per m/s of mean wind in ``wind_<v>``."""

_FORMS = ("base ('mdp', 'robust' or a term) then '_'-separated terms: flicker_<p> (0 <= p < 1), noise_<s> (s >= 0), "
          "wind_<v> [m/s], mass_<scale>, latency_<ms>ms, dr, rates, sync, ramp<steps>; wind/mass/latency take "
          "<lo>-<hi> ranges; e.g. flicker_0.3, flicker_0.1_noise_0.2, mdp_dr, flicker_0.3_wind_5, "
          "noise_0.2_latency_40ms")
_NUM = r"(?:\d+(?:\.\d*)?|\.\d+)"
_VALUE = re.compile(rf"^({_NUM})$")
_RANGE = re.compile(rf"^({_NUM})(?:-({_NUM}))?$")
_VALUED = ("flicker", "noise", "wind", "mass", "latency")


@dataclass
class ScenarioCfg:
    """What a scenario name sets in :class:`LandingEnvCfg`: the sensor model, the airframe draw and the wind."""

    sensors: SensorCfg = field(default_factory=SensorCfg)
    dynamics: DynamicsCfg = field(default_factory=DynamicsCfg)
    wind: WindCfg = field(default_factory=WindCfg)


def _bad(full: str, why: str = "") -> ValueError:
    return ValueError(f"unknown scenario {full!r}{': ' + why if why else ''}; valid forms: {_FORMS}")


def _range(full: str, key: str, text: str, unit: str = "") -> tuple[float, float]:
    if unit:
        if not text.endswith(unit):
            raise _bad(full, f"{key} needs a value in {unit}, e.g. {key}_40{unit}")
        text = text[: -len(unit)]
    m = _RANGE.match(text)
    if m is None:
        raise _bad(full, f"{key}_{text}{unit} is not a number or a <lo>-<hi> range")
    lo = float(m.group(1))
    hi = float(m.group(2)) if m.group(2) is not None else lo
    if hi < lo:
        raise _bad(full, f"{key} range {lo}-{hi} has max < min")
    return lo, hi


def scenario_cfg(name: str) -> ScenarioCfg:
    """The :class:`ScenarioCfg` of a scenario name; raises ``ValueError`` naming the valid forms."""
    if not isinstance(name, str) or not name:
        raise _bad(str(name))
    tokens = name.split("_")
    sensors: dict = {}
    out = ScenarioCfg()
    seen: set[str] = set()
    i = 0
    if tokens[0] in ("mdp", "robust"):
        if tokens[0] == "robust":
            sensors.update(dataclasses.asdict(ROBUST_SENSORS))
        i = 1
    while i < len(tokens):
        tok = tokens[i]
        key = "ramp" if re.fullmatch(r"ramp\d+", tok) else tok
        if key in seen:
            raise _bad(name, f"{key} given twice")
        seen.add(key)
        if tok in _VALUED:
            if i + 1 >= len(tokens):
                raise _bad(name, f"{tok} needs a value")
            text = tokens[i + 1]
            i += 2
            if tok in ("flicker", "noise"):
                if _VALUE.match(text) is None:
                    raise _bad(name, f"{tok}_{text} is not a number")
                field_name = "flicker_p" if tok == "flicker" else "noise_s"
                sensors[field_name] = float(text)
                sensors[field_name + "_range"] = None  # a fixed value replaces robust's range
            elif tok == "wind":
                lo, hi = _range(name, tok, text)
                out.wind = WindCfg(speed=(lo, hi), gust_std=GUST_RATIO * hi)
            elif tok == "mass":
                lo, hi = _range(name, tok, text)
                out.dynamics = DynamicsCfg.fixed(lo) if lo == hi else dataclasses.replace(
                    DynamicsCfg.fixed(1.0), mass_scale=(lo, hi), inertia_scale=(lo, hi))
            else:
                sensors["latency_ms"] = _range(name, tok, text, unit="ms")
            continue
        i += 1
        if tok == "dr":
            out.dynamics = DynamicsCfg(enabled=True)
        elif tok == "rates":
            sensors["sensor_rates"] = True
        elif tok == "sync":
            sensors["flicker_sync"] = True
        elif key == "ramp":
            sensors["noise_ramp_steps"] = int(tok[4:])
        else:
            raise _bad(name, f"{tok!r} is not a term")
    if "mass" in seen and "dr" in seen:
        raise _bad(name, "dr and mass_<m> both set the airframe")
    out.sensors = SensorCfg(**sensors)
    try:
        out.sensors.validate()
        out.dynamics.validate()
        out.wind.validate()
    except ValueError as err:
        raise ValueError(f"scenario {name!r}: {err}; valid forms: {_FORMS}") from None
    return out


def scenario_sensor_cfg(name: str) -> SensorCfg:
    """The ``SensorCfg`` of a scenario name (:func:`scenario_cfg`'s sensor part)."""
    return scenario_cfg(name).sensors


def expand_scenarios(text: str) -> list[str]:
    """Comma-separated scenario names, with the :data:`SCENARIO_GROUPS` expanded (duplicates dropped); every name
    is validated (``ValueError`` listing the valid forms)."""
    out: list[str] = []
    for name in (s.strip() for s in text.split(",")):
        for n in SCENARIO_GROUPS.get(name, (name,) if name else ()):
            scenario_cfg(n)
            if n not in out:
                out.append(n)
    return out


def default_device() -> str:
    return "cuda:0" if torch.cuda.is_available() else "cpu"


def make_env_cfg(scenario: str = "mdp", num_envs: int = 4096, seed: int = 0, **overrides) -> LandingEnvCfg:
    """The :class:`LandingEnvCfg` that :func:`make_env` builds (validated; no env is built).

    ``overrides`` are :class:`LandingEnvCfg` fields (e.g. ``episode_length_s=10.0``, ``trajectory_set="heldout"``);
    nested configurations take a dict of their own fields or an instance (``sim={"solver": "mujoco"}``,
    ``quadrotor={"mass": 2.2}``, ``sensors={"sensor_rates": True}`` — ``sensors``, ``dynamics`` and ``wind`` dicts
    are merged onto what the scenario sets).
    A wrong name or type raises ``ValueError`` naming the option and the expected type; an out-of-range value
    raises ``ValueError`` naming the field and its range.
    """
    if not isinstance(scenario, str):
        raise ConfigError(f"scenario: expected str, got {scenario!r} ({type(scenario).__name__})")
    sc = scenario_cfg(scenario)
    overrides = dict(overrides)
    for key in ("sensors", "dynamics", "wind"):
        base = getattr(sc, key)
        if isinstance(overrides.get(key), dict):
            base = apply_overrides(base, overrides.pop(key), prefix=f"{key}.")
        overrides.setdefault(key, base)
    cfg = apply_overrides(LandingEnvCfg(), {"num_envs": num_envs, "seed": seed, "scenario": scenario, **overrides})
    cfg.validate()
    return cfg


def make_env(scenario: str = "mdp", num_envs: int = 4096, device: str | None = None, seed: int = 0,
             **overrides) -> LandingEnv:
    """Build a :class:`LandingEnv` for a named scenario on ``device`` (default: ``cuda:0`` if available, else
    ``cpu``); ``scenario``, ``num_envs``, ``seed`` and ``overrides`` as :func:`make_env_cfg`."""
    return LandingEnv(make_env_cfg(scenario, num_envs, seed, **overrides), device=device or default_device())
