"""Per-trial outcomes and the per-scenario aggregate of ``play.json``."""

from __future__ import annotations

import math
from typing import Any

import torch


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95% for the default ``z``)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact bounds at the ends (no rounding)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def _deg(x: float | None) -> float | None:
    return None if x is None else math.degrees(x)


def _mean(x: torch.Tensor) -> float | None:
    x = x[torch.isfinite(x)]
    return float(x.mean()) if x.numel() > 0 else None


FAILURE_MODES = ("crash_before_deck", "crash_after_deck", "out_of_range", "time_out_touched_deck",
                 "time_out_never_touched", "other")
"""How a trial that did not land ended: ground contact before / after its first deck contact, out of range, the
time-out after touching the deck without ever being within the success radius of the target (off-target or
bounced off), the time-out without any deck contact (hovering), or neither (non-finite state, unfinished, or a
land detector with ``end_episode`` ending the episode of a UAV that settled on the deck outside the success
radius)."""


def _flags(records: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: (records[k].nan_to_num(0.0) > 0.5) for k in ("landed", "crashed", "out_of_range", "time_out",
                                                            "stayed_on_deck", "safe_landing")}


def trial_outcomes(records: dict[str, torch.Tensor]) -> list[str]:
    """Per trial: ``landed``, or the first of :data:`FAILURE_MODES` that describes how it ended."""
    flag = _flags(records)
    touched = torch.isfinite(records["touchdown_speed"])  # recorded at the first deck contact
    masks = (("landed", flag["landed"]),
             ("crash_before_deck", flag["crashed"] & ~touched), ("crash_after_deck", flag["crashed"] & touched),
             ("out_of_range", flag["out_of_range"]),
             ("time_out_touched_deck", flag["time_out"] & touched),
             ("time_out_never_touched", flag["time_out"] & ~touched))
    hits = torch.stack([m for _, m in masks] + [torch.ones_like(flag["landed"])])  # "other" matches everything
    names = [name for name, _ in masks] + ["other"]
    return [names[i] for i in hits.int().argmax(dim=0).tolist()]  # argmax: the first match


PER_TRIAL_COLUMNS = ("outcome", "start_distance_xy", "start_height", "episode_s", "touchdown_speed",
                     "touchdown_error", "time_to_land", "final_distance", "safe_landing", "touchdown_tilt")
"""Columns of ``trials.csv`` after scenario and trial index (units of :func:`run_trials`' records)."""


def per_trial_rows(records: dict[str, torch.Tensor]) -> list[dict[str, Any]]:
    """One dict per trial with :data:`PER_TRIAL_COLUMNS` (floats rounded to 1e-3; None where undefined)."""
    cols = {k: records[k].cpu().tolist() for k in PER_TRIAL_COLUMNS[1:]}
    return [{"outcome": o, **{k: (None if math.isnan(v[i]) else round(v[i], 3)) for k, v in cols.items()}}
            for i, o in enumerate(trial_outcomes(records))]


def trial_metrics(records: dict[str, torch.Tensor]) -> dict[str, Any]:
    """Aggregate per-trial records into the per-scenario entry of ``play.json``."""
    n = int(records["landed"].numel())
    flag = _flags(records)
    landed = flag["landed"]
    k = int(landed.sum())
    lo, hi = wilson_interval(k, n)
    unfinished = int(n - records["finished"].sum())
    outcomes = trial_outcomes(records)
    return {
        "trials": n,
        "successes": k,
        "success_rate": k / n if n else None,
        "success_ci95": [lo, hi],
        "crash_rate": int(flag["crashed"].sum()) / n if n else None,
        "out_of_range_rate": int(flag["out_of_range"].sum()) / n if n else None,
        "time_out_rate": int(flag["time_out"].sum()) / n if n else None,
        "stayed_on_deck_rate": int((flag["stayed_on_deck"] & landed).sum()) / k if k else None,
        "safe_landings": int((flag["safe_landing"] & landed).sum()),
        "safe_landing_rate": int((flag["safe_landing"] & landed).sum()) / n if n else None,
        "safe_landing_ci95": list(wilson_interval(int((flag["safe_landing"] & landed).sum()), n)),
        "touchdown_error_m": _mean(records["touchdown_error"][landed]),
        "touchdown_speed_mps": _mean(records["touchdown_speed"][landed]),
        "touchdown_tilt_deg": _deg(_mean(records["touchdown_tilt"][landed])),
        "time_to_land_s": _mean(records["time_to_land"][landed]),
        "final_distance_m": _mean(records["final_distance"]),
        "unfinished": unfinished,
        "failures": {mode: outcomes.count(mode) for mode in FAILURE_MODES},
    }
