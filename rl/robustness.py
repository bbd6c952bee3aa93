"""Robustness sweeps: success and safe-landing rates of several controllers versus mean wind speed, mass error,
observation latency and flicker probability (what ``uav-warp-robustness`` runs and plots).

Every point is :func:`rl.evaluate.evaluate` on one scenario of :data:`tasks.names.ROBUSTNESS_SCENARIOS`
(``wind_<v>``, ``mass_<m>``, ``latency_<ms>ms``, ``flicker_<p>``; clean sensors otherwise): ``trials`` held-out trials
of trial seed ``seed``, the same trials for every controller.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from tasks.names import FLICKER_SWEEP, LATENCY_SWEEP, MASS_SWEEP, WIND_SWEEP

SWEEPS: dict[str, tuple[tuple[str, ...], str]] = {
    "wind": (WIND_SWEEP, "mean wind speed [m/s]"),
    "mass": (MASS_SWEEP, "mass error [%]"),
    "latency": (LATENCY_SWEEP, "observation latency [ms]"),
    "flicker": (FLICKER_SWEEP, "flicker probability"),
}
"""Sweep name -> (its scenarios, the x-axis label)."""


LEE_EKF_BASELINES = ("naive", "gated", "adaptive")
"""Lee-EKF modes ``--lee_ekf`` takes: the ones a vehicle could fly (not the privileged teachers)."""


def sweep_value(sweep: str, scenario: str) -> float:
    """The x value of a sweep scenario: wind speed [m/s], mass error [%], latency [ms] or flicker probability."""
    v = float(re.search(r"_(\d+(?:\.\d*)?)", scenario).group(1))
    return round(100.0 * (v - 1.0), 6) if sweep == "mass" else v


def parse_controllers(policies: list[str], lee_ekf: list[str]) -> dict[str, tuple[str, str | None]]:
    """``LABEL=CHECKPOINT`` policy specs and Lee-EKF modes -> label -> (controller name, checkpoint or None)."""
    out: dict[str, tuple[str, str | None]] = {}
    for spec in policies:
        label, sep, path = spec.partition("=")
        if not sep or not label or not path:
            raise ValueError(f"--policy must be LABEL=CHECKPOINT (got {spec!r})")
        out[label] = ("policy", path)
    for mode in lee_ekf:
        if mode not in LEE_EKF_BASELINES:
            raise ValueError(f"--lee_ekf must be one of {', '.join(LEE_EKF_BASELINES)} (got {mode!r})")
        out[f"lee_ekf_{mode}"] = (f"lee_ekf:{mode}", None)
    if not out:
        raise ValueError("give at least one --policy or --lee_ekf")
    return out


def run_robustness(controllers: dict[str, tuple[str, str | None]], sweeps: list[str], trials: int = 100,
                   seed: int = 1, device: str = "cpu", env_overrides: dict[str, Any] | None = None,
                   log: Callable[[str], None] = print) -> dict[str, Any]:
    """Evaluate every controller on every point of every sweep; returns robustness.json's dict. ``env_overrides``
    apply to every point (as ``uav-warp-play --env``)."""
    for s in sweeps:
        if s not in SWEEPS:
            raise ValueError(f"unknown sweep {s!r}; valid: {', '.join(SWEEPS)}")
    from rl.evaluate import evaluate

    result: dict[str, Any] = {"trials": trials, "seed": seed, "device": device, "env_overrides": env_overrides or {},
                              "controllers": {}, "sweeps": {}}
    for label, (controller, ckpt) in controllers.items():
        result["controllers"][label] = {"controller": controller, "checkpoint": ckpt, "device": device}
        for sweep in sweeps:
            scenarios = list(SWEEPS[sweep][0])
            res = evaluate(ckpt, scenarios, trials=trials, seed=seed, device=device, controller=controller,
                           env_overrides=env_overrides, log=log)
            points = []
            for scenario in scenarios:
                m = res["scenarios"][scenario]
                points.append({"scenario": scenario, "x": sweep_value(sweep, scenario),
                               "success_rate": m["success_rate"], "success_ci95": m["success_ci95"],
                               "safe_landing_rate": m["safe_landing_rate"],
                               "touchdown_speed_mps": m["touchdown_speed_mps"]})
                log(f"[robustness] {label} {scenario}: {m['successes']}/{trials} landed, "
                    f"{m['safe_landings']}/{trials} safe")
            result["sweeps"].setdefault(sweep, {})[label] = points
    return result


def merge(results: list[dict[str, Any]]) -> dict[str, Any]:
    """One result from several runs of the same trials (e.g. one per controller, run in parallel, or on different
    machines): each controller keeps the device it ran on; the top-level ``device`` is the runs' one device, or
    ``"mixed"``."""
    first = results[0]
    out = {k: first.get(k) for k in ("trials", "seed", "device", "env_overrides")}
    out["controllers"], out["sweeps"] = {}, {}
    for r in results:
        if (r["trials"], r["seed"], r.get("env_overrides")) != (first["trials"], first["seed"],
                                                                first.get("env_overrides")):
            raise ValueError("results to merge must have the same trials, seed and env overrides")
        for label, c in r["controllers"].items():
            out["controllers"][label] = {**c, "device": c.get("device", r.get("device"))}
        if r.get("device") != out["device"]:
            out["device"] = "mixed"
        for sweep, by_label in r["sweeps"].items():
            out["sweeps"].setdefault(sweep, {}).update(by_label)
    return out


def markdown(result: dict[str, Any]) -> str:
    """One table per sweep: rows = sweep points, columns = controllers, cells = landed / safe (of the trials)."""
    n = result["trials"]
    lines = [f"Held-out trials per point: {n} (trial seed {result['seed']}); cells: landed (paper metric) / safe "
             "landings."]
    for sweep, by_label in result["sweeps"].items():
        labels = list(by_label)
        lines += ["", f"**{SWEEPS[sweep][1]}**", "",
                  "| " + SWEEPS[sweep][1] + " | " + " | ".join(labels) + " |",
                  "|---:|" + "---:|" * len(labels)]
        for i, p in enumerate(by_label[labels[0]]):
            cells = []
            for lb in labels:
                q = by_label[lb][i]
                cells.append(f"{round(q['success_rate'] * n)} / {round(q['safe_landing_rate'] * n)}")
            lines.append(f"| {p['x']:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(result: dict[str, Any], path: str) -> str:
    """Success (solid) and safe-landing (dashed) rate curves, one panel per sweep."""
    from tasks.evaluation.plots import plt, save_figure

    sweeps = list(result["sweeps"])
    fig, axes = plt.subplots(1, len(sweeps), figsize=(5.2 * len(sweeps), 4.2), squeeze=False)
    for ax, sweep in zip(axes[0], sweeps):
        for k, (label, points) in enumerate(result["sweeps"][sweep].items()):
            x = [p["x"] for p in points]
            color = f"C{k}"
            ax.plot(x, [100 * p["success_rate"] for p in points], "o-", color=color, label=f"{label}: landed")
            ax.plot(x, [100 * p["safe_landing_rate"] for p in points], "s--", color=color, label=f"{label}: safe")
        ax.set_xlabel(SWEEPS[sweep][1])
        ax.set_ylabel("trials [%]")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Robustness ({result['trials']} held-out trials per point, trial seed {result['seed']})")
    return save_figure(fig, path)


__all__ = ["LEE_EKF_BASELINES", "SWEEPS", "markdown", "merge", "parse_controllers", "plot", "run_robustness",
           "sweep_value"]
