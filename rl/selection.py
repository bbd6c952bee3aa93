"""Model selection on validation trials: the best of a run's saved checkpoints.

A run's last checkpoint is not necessarily its best on held-out trials. This evaluates the
rsl_rl checkpoints ``model_<it>.pt`` a run saved every ``save_interval`` iterations with :func:`rl.evaluate.evaluate`
on held-out trials of a *validation* seed (the published tables use test seed 1; selection uses seed 11) and
keeps the one with the highest score; ties go to the later iteration. The score is the count of ``metric``
(``successes``, the paper's landings, or ``safe_landings``) summed over the validation scenarios (one, or several
for a policy meant for all of them). An ``incumbent`` policy competes on the same trials and is kept only when it
scores strictly more. The trial envs are built for the first candidate and restored to their initial state for the
others (:class:`rl.evaluate.TrialEnvCache`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rl.checkpoint import load_checkpoint, small_copy
from rl.evaluate import TrialEnvCache, evaluate
from rl.names import METRICS
from uav_warp.atomic import write_json

_MODEL = re.compile(r"^model_(\d+)\.pt$")


def candidates(log_dir: Path, every: int, min_iteration: int) -> list[tuple[int, Path]]:
    """``(iteration, path)`` of the saved checkpoints to evaluate, oldest first: every ``every``-th iteration
    from ``min_iteration`` on, and always the last one."""
    saved = sorted((int(m[1]), log_dir / f) for f in os.listdir(log_dir) if (m := _MODEL.match(f)))
    if not saved:
        raise FileNotFoundError(f"--log_dir {log_dir}: no model_<iteration>.pt checkpoints")
    last = saved[-1][0]
    return [(it, p) for it, p in saved if it == last or (it >= min_iteration and it % every == 0)]


def pick(scores: dict[int, int]) -> int:
    """The iteration with the highest score; the later one on ties."""
    return max(scores, key=lambda it: (scores[it], it))


def pick_checkpoint(log_dir: str | Path, scenario: str | list[str], trials: int = 100, seed: int = 11,
                    every: int = 100, min_iteration: int = 100, device: str = "cpu",
                    env_overrides: dict | None = None, incumbent: str | None = None,
                    log: Callable[[str], None] = print, metric: str = "successes") -> dict[str, Any]:
    """Evaluate the candidates of ``log_dir`` (and ``incumbent``) on the same validation trials of ``scenario``
    (a name, a comma-separated list or a list); writes ``log_dir/pick.json`` and the choice as the small
    checkpoint ``log_dir/policy_best.pt``; returns pick.json's dict (``metric`` -> the score per iteration and,
    for several scenarios, ``per_scenario``)."""
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {', '.join(METRICS)} (got {metric!r})")
    scenarios = scenario.split(",") if isinstance(scenario, str) else list(scenario)
    log_dir = Path(log_dir)
    paths = dict(candidates(log_dir, every, min_iteration))
    per_scenario: dict[str, dict[str, int]] = {}
    envs = TrialEnvCache()  # every candidate flies the same trials: the envs are built once

    def score(path: str, label: str) -> int:
        res = evaluate(path, scenarios, trials=trials, seed=seed, device=device, env_overrides=env_overrides,
                       log=lambda msg: None, env_cache=envs)
        counts = {s: int(res["scenarios"][s][metric]) for s in scenarios}
        per_scenario[label] = counts
        n = sum(counts.values())
        rows = ", ".join(f"{s} {c}" for s, c in counts.items()) if len(scenarios) > 1 else scenarios[0]
        log(f"[pick] {label}: {metric} {n}/{trials * len(scenarios)} ({rows}; seed {seed})")
        return n

    scores = {it: score(str(path), str(it)) for it, path in paths.items()}
    best = pick(scores)
    info = {"scenario": ",".join(scenarios), "trials": trials, "seed": seed, "device": device, "metric": metric,
            metric: {str(it): n for it, n in scores.items()}, "iteration": best,
            "last_iteration": max(scores), "checkpoint": paths[best].name}
    chosen_path = paths[best]
    if incumbent is not None:
        held = score(incumbent, "incumbent")
        info["incumbent"] = {"checkpoint": incumbent, metric: held}
        info["chosen"] = "incumbent" if held > scores[best] else "run"
        if info["chosen"] == "incumbent":
            chosen_path = Path(incumbent)
    if len(scenarios) > 1:
        info["per_scenario"] = per_scenario
    small_copy(load_checkpoint(str(chosen_path)), str(log_dir / "policy_best.pt"), infos={"pick": info})
    write_json(log_dir / "pick.json", info, indent=1)
    kept = "the incumbent" if info.get("chosen") == "incumbent" else f"iteration {best}"
    log(f"[pick] chose {kept} (run's best {scores[best]}; last {scores[max(scores)]}) -> "
        f"{log_dir / 'policy_best.pt'}")
    return info
