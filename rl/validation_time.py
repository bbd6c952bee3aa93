"""How long a training run's validation takes (``uav-warp-benchmark --validation CHECKPOINT``).

A run with ``--eval_every`` evaluates its policy on the same held-out trials many times (:mod:`rl.periodic_eval`).
:func:`time_validation` times one such evaluation of a checkpoint two ways, alternately, ``repeats`` times each:

* ``fresh``: every evaluation builds its envs (one per scenario: the Newton model, the sensor and task buffers and,
  on CUDA, the captured step graph), as ``uav-warp-play`` does;
* ``kept``: the envs are built once (an untimed evaluation first) and restored to their initial state for every
  later one (:class:`rl.evaluate.TrialEnvCache`), as a training run's validations are.

It reports the times, their medians and the ratio kept / fresh, and whether both ways gave the same results.
"""

from __future__ import annotations

import json
import statistics
import time
from typing import Any

from rl.evaluate import TrialEnvCache, evaluate
from tasks.benchmark import sync_device


def _timed(run, device: str) -> tuple[float, dict]:
    sync_device(device)
    t0 = time.perf_counter()
    result = run()
    sync_device(device)
    return time.perf_counter() - t0, result


def time_validation(checkpoint: str, scenarios: list[str], trials: int = 100, seed: int = 11, device: str = "cpu",
                    repeats: int = 3, log=print) -> dict[str, Any]:
    """Seconds per evaluation of ``checkpoint`` on ``trials`` trials of each of ``scenarios`` (held-out ``seed``),
    with envs built each time and with kept envs (see the module docstring)."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1 (got {repeats})")
    cache = TrialEnvCache()
    run = lambda env_cache=None: evaluate(checkpoint, scenarios, trials=trials, seed=seed, device=device,  # noqa: E731
                                          log=lambda m: None, env_cache=env_cache)
    first_s, first = _timed(lambda: run(cache), device)  # builds the kept envs (and, on a fresh machine, the kernels)
    log(f"[validation] first evaluation (builds the kept envs): {first_s:.2f} s")
    times: dict[str, list[float]] = {"fresh": [], "kept": []}
    same = True
    reference = json.dumps(first["scenarios"], sort_keys=True, default=str)
    for _ in range(repeats):
        for mode in ("fresh", "kept"):
            dt, result = _timed(lambda: run(cache if mode == "kept" else None), device)
            times[mode].append(round(dt, 3))
            same &= json.dumps(result["scenarios"], sort_keys=True, default=str) == reference
            log(f"[validation] {mode}: {dt:.2f} s")
    fresh, kept = statistics.median(times["fresh"]), statistics.median(times["kept"])
    return {"checkpoint": checkpoint, "scenarios": list(scenarios), "trials": trials, "seed": seed,
            "device": str(device), "repeats": repeats, "first_s": round(first_s, 3), "fresh_s": times["fresh"],
            "kept_s": times["kept"], "fresh_median_s": fresh, "kept_median_s": kept,
            "kept_over_fresh": round(kept / fresh, 3), "same_results": same,
            "landed": {s: m["successes"] for s, m in first["scenarios"].items()}}


__all__ = ["time_validation"]
