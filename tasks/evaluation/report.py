"""Markdown tables and the result files of an evaluation (``play.json``, ``play.md``, ``play.csv``, ``trials.csv``)."""

from __future__ import annotations

import csv
import io
import json
import os
from typing import Any

from uav_warp.atomic import write_json, write_text

from .metrics import FAILURE_MODES, PER_TRIAL_COLUMNS


COLUMNS = (
    ("scenario", None), ("trials", "trials"), ("success", "successes"), ("95% CI", "success_ci95"),
    ("safe", "safe_landings"),
    ("crash", "crash_rate"), ("out of range", "out_of_range_rate"), ("time out", "time_out_rate"),
    ("td error [m]", "touchdown_error_m"), ("td speed [m/s]", "touchdown_speed_mps"),
    ("time to land [s]", "time_to_land_s"),
)


def _fmt(key: str | None, value: Any) -> str:
    if value is None:
        return "-"
    if key == "success_ci95":
        return f"[{value[0]:.2f}, {value[1]:.2f}]"
    if isinstance(value, float):
        return f"{value:.2f}" if key.endswith("rate") else f"{value:.3f}"
    return str(value)


def markdown_table(result: dict[str, Any]) -> str:
    """The success table (one row per scenario) in Markdown."""
    lines = ["| " + " | ".join(c for c, _ in COLUMNS) + " |", "|" + "|".join("---" for _ in COLUMNS) + "|"]
    for name, m in result["scenarios"].items():
        cells = [name] + [_fmt(k, m.get(k)) for _, k in COLUMNS[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def failure_table(result: dict[str, Any]) -> str:
    """How the trials that did not land ended (:data:`FAILURE_MODES`), one row per scenario, in Markdown, under
    its heading line."""
    modes = " | ".join(m.replace("_", " ") for m in FAILURE_MODES)
    lines = ["Failed trials by how they ended:", "", f"| scenario | failed | {modes} |",
             "|" + "|".join("---" for _ in range(len(FAILURE_MODES) + 2)) + "|"]
    for name, m in result["scenarios"].items():
        lines.append(f"| {name} | {m['trials'] - m['successes']} | "
                     + " | ".join(str(m["failures"][k]) for k in FAILURE_MODES) + " |")
    return "\n".join(lines)


def write_outputs(result: dict[str, Any], out_dir: str,
                  per_trial: dict[str, list[dict[str, Any]]] | None = None) -> dict[str, str]:
    """Write play.json, play.md and play.csv (and trials.csv from ``per_trial``) into ``out_dir``, each atomically;
    returns the paths."""
    paths = {ext: os.path.join(out_dir, f"play.{ext}") for ext in ("json", "md", "csv")}
    if per_trial:
        paths["trials"] = os.path.join(out_dir, "trials.csv")
        rows = [[name, i, *["" if row[k] is None else row[k] for k in PER_TRIAL_COLUMNS]]
                for name, trials in per_trial.items() for i, row in enumerate(trials)]
        write_text(paths["trials"], csv_text(["scenario", "trial", *PER_TRIAL_COLUMNS], rows))
    write_json(paths["json"], result)
    write_text(paths["md"], markdown_table(result) + "\n\n" + failure_table(result) + "\n")
    keys = sorted({k for m in result["scenarios"].values() for k in m})
    rows = [[name, *[json.dumps(m.get(k)) if isinstance(m.get(k), (list, dict)) else m.get(k) for k in keys]]
            for name, m in result["scenarios"].items()]
    write_text(paths["csv"], csv_text(["scenario", *keys], rows))
    return paths


def csv_text(header: list[str], rows: list[list[Any]]) -> str:
    """CSV text (``csv`` module dialect, ``\\r\\n`` line ends) of a header and rows."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()
