"""The results tables (Table-2 and ablation layouts) from play.json files or a checkpoint manifest, next to the
reference numbers, and training-curve figures.

Budget tags: a learned cell reads ``94/100 [GPU 4096x500]`` (device, envs x iterations of the training that made
the checkpoint) and ``98/100 [CPU 4096x500, from flicker_0.4]`` when the fine-tuning started from another row's
committed policy (a curriculum: ``init_from`` is ``checkpoints/<algo>_<scenario>.pt`` of another Table-2 row than
``mdp``). The tags come from ``checkpoints/MANIFEST.json`` (:func:`manifest_budgets`) or from train summaries.
Curves come from TensorBoard event files or their ``curves.json`` extracts (:func:`load_curves`).
"""

from __future__ import annotations

import glob
import json
import os

from rl.configs import ALGOS
from tasks.names import ABLATION_SCENARIOS as ABLATION_ROWS
from tasks.names import SCENARIOS as TABLE2_ROWS
from uav_warp.atomic import write_text

TABLE2_COLUMNS = ("ppo", "rpo_full", "lee_ekf", "lee_ekf_gated")
ABLATION_COLUMNS = ("ppo", "rpo", "rpo_critic", "rpo_lstm", "rpo_full")
ROBUST_SCENARIO = "robust"
ROBUST_COLUMNS = tuple(f"{a}_{ROBUST_SCENARIO}" for a in reversed(ALGOS))
"""Table-2 columns of one policy per algorithm trained on ``--scenario robust`` and flown on every row; in the
table only where they have results."""

REFERENCE_TABLE2 = {  # successful landings out of 100 (the reference paper's Table 2): PPO, RPO-LSTM, Lee-EKF
    "mdp": (100, 100, 100), "flicker_0.3": (82, 100, 37), "flicker_0.4": (41, 100, 18),
    "flicker_0.5": (19, 92, 15), "noise_0.15": (96, 99, 97), "noise_0.2": (96, 97, 98),
    "noise_0.25": (87, 98, 98), "flicker_0.1_noise_0.15": (99, 99, 54), "flicker_0.1_noise_0.2": (88, 100, 66),
    "flicker_0.1_noise_0.25": (79, 98, 59),
}
REFERENCE_ABLATION = {  # PPO, RPO, RPO+Critic, RPO+LSTM, Full
    "flicker_0.3": (82, 81, 80, 92, 100), "noise_0.25": (87, 92, 87, 94, 98),
    "flicker_0.1_noise_0.25": (79, 92, 96, 83, 98),
}


def load_results(paths: list[str]) -> dict[str, dict]:
    """Merge the ``scenarios`` of several play.json files."""
    merged: dict[str, dict] = {}
    for p in paths:
        with open(p, encoding="utf-8") as f:
            data = json.load(f)
        if "scenarios" not in data:
            raise ValueError(f"{p}: not a play.json (no 'scenarios')")
        merged.update(data["scenarios"])
    return merged


def _cell(entry: dict | None) -> str:
    if entry is None:
        return "-"
    return f"{entry['successes']}/{entry['trials']}"


def curriculum_start(summary: dict) -> str | None:
    """The scenario whose committed policy a fine-tuning started from, when that is not the MDP policy.

    ``init_from`` names ``<dir>/<algo>_<scenario>.pt`` for a committed row's policy (``<scenario>`` one of
    ``TABLE2_ROWS``); any other start (the MDP policy, a log-dir checkpoint, another algo's policy, no
    ``init_from`` at all) gives None."""
    name = os.path.basename(str(summary.get("init_from") or ""))
    prefix = f"{summary['algo']}_"
    if not (name.startswith(prefix) and name.endswith(".pt")):
        return None
    start = name[len(prefix):-len(".pt")]
    return start if start in TABLE2_ROWS and start not in ("mdp", summary["scenario"]) else None


BUDGET_KEYS = ("algo", "scenario", "device", "num_envs", "iterations")


def table_column(algo: str, scenario: str) -> str:
    """The table column of a policy trained on ``scenario``: the algorithm's, or ``<algo>_robust`` for the one
    policy of ``--scenario robust``."""
    return f"{algo}_{ROBUST_SCENARIO}" if scenario == ROBUST_SCENARIO else algo


def table_rows(scenario: str) -> list[str]:
    """The table rows a policy trained on ``scenario`` is evaluated on: its own, or every Table-2 row for the one
    policy of ``--scenario robust``."""
    return list(TABLE2_ROWS) if scenario == ROBUST_SCENARIO else [scenario]


def in_tables(scenario: str) -> bool:
    """Whether a policy trained on ``scenario`` fills table cells: a Table-2 or ablation row, or ``robust``. Others
    (e.g. ``allweather``'s ``robust_dr_wind_0-8_latency_0-80ms``) are reported by their own docs, not the tables."""
    return scenario == ROBUST_SCENARIO or scenario in TABLE2_ROWS or scenario in ABLATION_ROWS


def budget_cells(s: dict) -> list[tuple[str, str]]:
    """The ``(column, row)`` cells a training record's policy fills (:func:`table_column`, :func:`table_rows`);
    none outside the tables (:func:`in_tables`)."""
    if not in_tables(s["scenario"]):
        return []
    col = table_column(s["algo"], s["scenario"])
    return [(col, r) for r in table_rows(s["scenario"])]


def budget_tag(s: dict) -> str:
    """``"GPU 4096x500"`` of a training record (a train summary or a manifest entry); ``", from <row>"`` is
    appended for a curriculum (:func:`curriculum_start`)."""
    dev = "GPU" if str(s["device"]).startswith("cuda") else "CPU"
    start = curriculum_start(s)
    return f"{dev} {s['num_envs']}x{s['iterations']}" + (f", from {start}" if start else "")


def load_budgets(dirs: list[str]) -> dict[tuple[str, str], str]:
    """``{(column, row): tag}`` from the train summaries ``*_summary.json`` in ``dirs`` (a later dir wins; see
    :func:`budget_cells`)."""
    budgets = {}
    for d in dirs:
        for path in sorted(glob.glob(os.path.join(d, "*_summary.json"))):
            with open(path, encoding="utf-8") as f:
                s = json.load(f)
            if not set(BUDGET_KEYS) <= s.keys():
                raise ValueError(f"{path}: not a train summary.json")
            budgets.update(dict.fromkeys(budget_cells(s), budget_tag(s)))
    return budgets


MANIFEST_FORMAT = "uav-warp/manifest/1"


def load_manifest(path: str) -> dict:
    """A checkpoint manifest (``checkpoints/MANIFEST.json``); ``ValueError`` naming the file if malformed."""
    with open(path, encoding="utf-8") as f:
        try:
            m = json.load(f)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not JSON ({e})") from None
    if not isinstance(m, dict) or m.get("format") != MANIFEST_FORMAT or not isinstance(m.get("checkpoints"), dict):
        raise ValueError(f"{path}: not a uav-warp checkpoint manifest (format {MANIFEST_FORMAT!r})")
    for name, entry in m["checkpoints"].items():
        missing = [k for k in ("file", *BUDGET_KEYS) if k not in entry]
        if missing:
            raise ValueError(f"{path}: entry {name!r} lacks {missing}")
    return m


def manifest_budgets(manifest: dict) -> dict[tuple[str, str], str]:
    """``{(column, row): tag}`` of the manifest's checkpoints whose training is known (:func:`budget_cells`)."""
    return {cell: budget_tag(e) for e in manifest["checkpoints"].values() if e.get("budget_known", True)
            for cell in budget_cells(e)}


def build_table(rows, columns, results: dict[str, dict[str, dict]], reference: dict, ref_names,
                budgets: dict[tuple[str, str], str] | None = None, optional=()) -> dict:
    """``{"columns": [...], "rows": [{"scenario", <col>: cell, "ref <name>": n}]}``; with ``budgets`` a
    learned cell reads ``"94/100 [GPU 4096x500]"``. Where the results hold the safe-landing count, the safe
    landings of all columns follow the paper-metric columns as ``"<col> safe"``. An ``optional`` column is in
    the table only where it has a result."""
    columns = [c for c in columns if c not in optional or results.get(c)]
    entries = [e for c in columns for e in results.get(c, {}).values()]
    with_safe = any("safe_landings" in e for e in entries)
    out = []
    for r in rows:
        row = {"scenario": r}
        for c in columns:
            entry = results.get(c, {}).get(r)
            row[c] = _cell(entry)
            if budgets and row[c] != "-" and (c, r) in budgets:
                row[c] += f" [{budgets[(c, r)]}]"
            if with_safe:
                row[f"{c} safe"] = (f"{entry['safe_landings']}/{entry['trials']}" if entry and "safe_landings" in entry
                                    else "-")
        for name, v in zip(ref_names, reference.get(r, ())):
            row[f"ref {name}"] = v
        out.append(row)
    safe_cols = [f"{c} safe" for c in columns] if with_safe else []
    return {"columns": ["scenario", *columns, *safe_cols, *[f"ref {n}" for n in ref_names]], "rows": out}


def to_markdown(table: dict) -> str:
    cols = table["columns"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in table["rows"]:
        lines.append("| " + " | ".join(str(row.get(c, "-")) for c in cols) + " |")
    return "\n".join(lines)


def write_table(table: dict, stem: str) -> None:
    """``<stem>.md`` and ``<stem>.csv``, each written atomically."""
    from tasks.evaluation.report import csv_text

    write_text(stem + ".md", to_markdown(table) + "\n")
    cols = table["columns"]
    write_text(stem + ".csv", csv_text(cols, [[row.get(c, "") for c in cols] for row in table["rows"]]))


CURVE_TAGS = ("Train/mean_reward", "Landing/success_rate")


def read_scalars(event_file: str, tags=CURVE_TAGS) -> dict[str, tuple[list[int], list[float]]]:
    """``{tag: (steps, values)}`` of the scalar ``tags`` in a TensorBoard event file, read once; a tag the
    file lacks (e.g. a run too short to finish any episode) is reported and left out."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(event_file, size_guidance={"scalars": 0})
    acc.Reload()
    have = acc.Tags().get("scalars", [])
    out = {}
    for tag in tags:
        if tag not in have:
            print(f"[tables] skipped: {event_file}: no scalar {tag!r}; has {sorted(have)[:20]}")
            continue
        ev = acc.Scalars(tag)
        out[tag] = ([e.step for e in ev], [e.value for e in ev])
    return out


def run_name(path: str) -> str:
    """``<algo>_<scenario>`` of an event file: its name without ``.tfevents`` (or, for rsl_rl's
    ``events.out.tfevents.*``, the name of its log dir)."""
    base = os.path.basename(path)
    if base.startswith("events.out.tfevents"):
        return os.path.basename(os.path.dirname(os.path.abspath(path)))
    return base[: -len(".tfevents")] if base.endswith(".tfevents") else os.path.splitext(base)[0]


def split_run_name(name: str) -> tuple[str, str]:
    """``("rpo_full", "flicker_0.3")`` from ``rpo_full_flicker_0.3`` (longest algorithm prefix wins)."""
    for algo in sorted(ALGOS, key=len, reverse=True):
        if name.startswith(algo + "_"):
            return algo, name[len(algo) + 1:]
    raise ValueError(f"run {name!r} is not named <algo>_<scenario> (algos: {', '.join(ALGOS)})")


def load_curves(paths: list[str], tags=CURVE_TAGS) -> dict[str, dict[str, list[list[float]]]]:
    """``{run name: {tag: [[iteration, value], ...]}}`` from event files and/or curves.json files."""
    curves: dict[str, dict[str, list[list[float]]]] = {}
    for p in paths:
        if p.endswith(".json"):
            with open(p, encoding="utf-8") as f:
                curves.update(json.load(f))
            continue
        curves[run_name(p)] = {tag: [[s, v] for s, v in zip(*sv)] for tag, sv in read_scalars(p, tags).items()}
    return curves


def plot_scenario_curves(curves: dict, path: str, tag: str = "Train/mean_reward") -> str:
    """One panel per scenario (ordered as Table 2), one line per algorithm."""
    from tasks.evaluation.plots import plt, save_figure

    by_scen: dict[str, dict[str, list]] = {}
    for name, series in curves.items():
        algo, scen = split_run_name(name)
        if tag in series:
            by_scen.setdefault(scen, {})[algo] = series[tag]
    order = [s for s in TABLE2_ROWS if s in by_scen] + sorted(set(by_scen) - set(TABLE2_ROWS))
    if not order:
        raise ValueError(f"no run has the scalar {tag!r}")
    cols = min(3, len(order))
    rows = -(-len(order) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.4 * rows), squeeze=False)
    for ax in axes.flat[len(order):]:
        ax.set_visible(False)
    for ax, scen in zip(axes.flat, order):
        for algo, pts in sorted(by_scen[scen].items()):  # one colour per algorithm in every panel
            ax.plot([p[0] for p in pts], [p[1] for p in pts], label=algo, color=f"C{ALGOS.index(algo)}")
        ax.set_title(scen)
        ax.set_xlabel("iteration")
        ax.set_ylabel(tag)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_curves(curves: dict, path: str, tags=CURVE_TAGS) -> str:
    """One panel per tag, one line per run, from :func:`load_curves`' dict."""
    from tasks.evaluation.plots import plt, save_figure

    fig, axes = plt.subplots(1, len(tags), figsize=(6 * len(tags), 4))
    for ax, tag in zip(axes, tags):
        for name, series in curves.items():
            if tag in series:
                ax.plot([p[0] for p in series[tag]], [p[1] for p in series[tag]], label=name)
        ax.set_xlabel("iteration")
        ax.set_title(tag)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def write_tables(results: dict[str, dict[str, dict]], budgets: dict[tuple[str, str], str], out: str) -> dict:
    """Table 2 and the ablation from ``{column: {scenario: play.json entry}}`` into ``out`` (Markdown + CSV)."""
    os.makedirs(out, exist_ok=True)
    t2 = build_table(TABLE2_ROWS, (*TABLE2_COLUMNS[:2], *ROBUST_COLUMNS, *TABLE2_COLUMNS[2:]), results,
                     REFERENCE_TABLE2, ("PPO", "RPO-LSTM", "Lee-EKF"), budgets, optional=ROBUST_COLUMNS)
    ab = build_table(ABLATION_ROWS, ABLATION_COLUMNS, results, REFERENCE_ABLATION,
                     ("PPO", "RPO", "RPO+Critic", "RPO+LSTM", "Full"), budgets)
    write_table(t2, os.path.join(out, "table2"))
    write_table(ab, os.path.join(out, "ablation"))
    return {"table2": t2, "ablation": ab}
