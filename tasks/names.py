"""Names of the landing task's scenario lists and task variants, as plain tables importable without torch or warp
(the command-line programs list them in ``--help``).

The scenario grammar and the env configs behind the names live in :mod:`tasks.scenarios`, the task variants'
overrides in :data:`tasks.landing.TASKS`; both re-export or match these tables.
"""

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
"""The ten rows of the reference results table (Table 2)."""
ABLATION_SCENARIOS = ("flicker_0.3", "noise_0.25", "flicker_0.1_noise_0.25")
"""The three rows of the reference ablation table."""
WIND_SWEEP = ("wind_0", "wind_2", "wind_4", "wind_6", "wind_8", "wind_10")
"""Mean wind speeds [m/s] of the robustness sweep."""
MASS_SWEEP = ("mass_0.6", "mass_0.7", "mass_0.8", "mass_0.9", "mass_1.0", "mass_1.1", "mass_1.2", "mass_1.3",
              "mass_1.4")
"""Mass (and inertia) scales of the robustness sweep, times nominal."""
LATENCY_SWEEP = ("latency_0ms", "latency_20ms", "latency_40ms", "latency_60ms", "latency_80ms", "latency_100ms",
                 "latency_120ms")
"""Observation latencies [ms] of the robustness sweep."""
FLICKER_SWEEP = ("flicker_0", "flicker_0.1", "flicker_0.2", "flicker_0.3", "flicker_0.4", "flicker_0.5", "flicker_0.6",
                 "flicker_0.7")
"""Flicker probabilities of the robustness sweep (100 Hz sensors, no noise)."""
ROBUSTNESS_SCENARIOS = WIND_SWEEP + MASS_SWEEP + LATENCY_SWEEP + FLICKER_SWEEP
SCENARIO_GROUPS = {"table2": SCENARIOS, "ablation": ABLATION_SCENARIOS, "robustness": ROBUSTNESS_SCENARIOS,
                   "robustness_wind": WIND_SWEEP, "robustness_mass": MASS_SWEEP, "robustness_latency": LATENCY_SWEEP,
                   "robustness_flicker": FLICKER_SWEEP}
"""Names that expand to several scenarios (``--scenarios table2``)."""

SOAK_SCENARIOS = ("mdp", "flicker_0.3_rates", "noise_0.25_sync", "flicker_0.1_noise_0.2_ramp500",
                  "flicker_0.5_noise_0.15_rates", "robust_dr_wind_0-8_latency_0-80ms")
"""Scenarios ``uav-warp-soak`` runs by default (:data:`tasks.soak.DEFAULT_SCENARIOS`)."""

TASK_NAMES = ("paper", "soft_landing")
"""Task variants (``uav-warp-train --task``): the keys of :data:`tasks.landing.TASKS`, in order."""

__all__ = ["ABLATION_SCENARIOS", "FLICKER_SWEEP", "LATENCY_SWEEP", "MASS_SWEEP", "ROBUSTNESS_SCENARIOS", "SCENARIOS",
           "SCENARIO_GROUPS",
           "SOAK_SCENARIOS", "TASK_NAMES", "WIND_SWEEP"]
