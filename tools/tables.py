#!/usr/bin/env python
"""Assemble the results tables (Table-2 and ablation layouts) from play.json files, next to the
reference numbers, and draw training-reward curves from TensorBoard event files.

    python tools/tables.py --ppo results/ppo/play.json --rpo_full results/rpo_full/play.json \\
        --lee_ekf results/lee_ekf_naive/play.json --out docs/tables
    python tools/tables.py --curves docs/runs/rpo_full_mdp.tfevents docs/runs/ppo_mdp.tfevents --out docs/tables
    python tools/tables.py --scenario_curves runs/*_flicker_0.3.tfevents ... --out docs/tables

Each ``--<column>`` takes one or more play.json files (their scenarios are merged; a later file wins).
``--summaries DIR ...`` (folders of train.py's ``<algo>_<scenario>_summary.json``) tags every learned cell
with the budget that trained it, e.g. ``94/100 [GPU 4096x500]`` (device, envs x iterations), for tables
whose rows come from different machines; a fine-tuning that started from another row's committed policy (a
curriculum: the summary's ``init_from`` is ``checkpoints/<algo>_<scenario>.pt`` of another POMDP scenario)
adds it, e.g. ``98/100 [CPU 4096x500, from flicker_0.4]``.
Outputs in ``--out``: ``table2.md``/``.csv``, ``ablation.md``/``.csv``, ``tables.json``, ``training_curves.png``
(``--curves``: reward and success rate of each run), ``scenario_curves.png`` (``--scenario_curves``: one panel
per scenario, one line per algorithm; the runs are named ``<algo>_<scenario>.tfevents``) with ``curves.json``,
the plotted series, which ``--scenario_curves`` also accepts in place of event files (the figure then
regenerates without the multi-MB event files).
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

TABLE2_ROWS = ("mdp", "flicker_0.3", "flicker_0.4", "flicker_0.5", "noise_0.15", "noise_0.2", "noise_0.25",
               "flicker_0.1_noise_0.15", "flicker_0.1_noise_0.2", "flicker_0.1_noise_0.25")
ABLATION_ROWS = ("flicker_0.3", "noise_0.25", "flicker_0.1_noise_0.25")
TABLE2_COLUMNS = ("ppo", "rpo_full", "lee_ekf", "lee_ekf_gated")
ABLATION_COLUMNS = ("ppo", "rpo", "rpo_critic", "rpo_lstm", "rpo_full")

REFERENCE_TABLE2 = {  # successful landings out of 100 (SPEC section 5): PPO, RPO-LSTM, Lee-EKF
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


def load_budgets(dirs: list[str]) -> dict[tuple[str, str], str]:
    """``{(algo, scenario): "GPU 4096x500"}`` from the train.py summaries in ``dirs`` (a later dir wins);
    ``"CPU 4096x500, from flicker_0.4"`` for a curriculum (``curriculum_start``)."""
    budgets = {}
    for d in dirs:
        for path in sorted(glob.glob(os.path.join(d, "*_summary.json"))):
            with open(path, encoding="utf-8") as f:
                s = json.load(f)
            if not {"algo", "scenario", "device", "num_envs", "iterations"} <= s.keys():
                raise ValueError(f"{path}: not a train.py summary.json")
            dev = "GPU" if str(s["device"]).startswith("cuda") else "CPU"
            start = curriculum_start(s)
            budgets[(s["algo"], s["scenario"])] = f"{dev} {s['num_envs']}x{s['iterations']}" + (
                f", from {start}" if start else "")
    return budgets


def build_table(rows, columns, results: dict[str, dict[str, dict]], reference: dict, ref_names,
                budgets: dict[tuple[str, str], str] | None = None) -> dict:
    """``{"columns": [...], "rows": [{"scenario", <col>: cell, "ref <name>": n}]}``; with ``budgets`` a
    learned cell reads ``"94/100 [GPU 4096x500]"``."""
    out = []
    for r in rows:
        row = {"scenario": r}
        for c in columns:
            row[c] = _cell(results.get(c, {}).get(r))
            if budgets and row[c] != "-" and (c, r) in budgets:
                row[c] += f" [{budgets[(c, r)]}]"
        for name, v in zip(ref_names, reference.get(r, ())):
            row[f"ref {name}"] = v
        out.append(row)
    return {"columns": ["scenario", *columns, *[f"ref {n}" for n in ref_names]], "rows": out}


def to_markdown(table: dict) -> str:
    cols = table["columns"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in table["rows"]:
        lines.append("| " + " | ".join(str(row.get(c, "-")) for c in cols) + " |")
    return "\n".join(lines)


def write_table(table: dict, stem: str) -> None:
    with open(stem + ".md", "w", encoding="utf-8") as f:
        f.write(to_markdown(table) + "\n")
    with open(stem + ".csv", "w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=table["columns"])
        w.writeheader()
        w.writerows(table["rows"])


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
    from rl.configs import ALGOS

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
    from rl.configs import ALGOS
    from tools.plots import plt, save_figure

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


def plot_curves(event_files: list[str], path: str, tags=CURVE_TAGS) -> str:
    from tools.plots import plt, save_figure

    runs = [(run_name(ev), read_scalars(ev, tags)) for ev in event_files]  # each file read once
    fig, axes = plt.subplots(1, len(tags), figsize=(6 * len(tags), 4))
    for ax, tag in zip(axes, tags):
        for name, found in runs:
            if tag in found:
                ax.plot(*found[tag], label=name)
        ax.set_xlabel("iteration")
        ax.set_title(tag)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for c in sorted(set(TABLE2_COLUMNS) | set(ABLATION_COLUMNS)):
        ap.add_argument(f"--{c}", nargs="+", default=[], metavar="PLAY_JSON", help=f"play.json file(s) of {c}")
    ap.add_argument("--curves", nargs="+", default=[], metavar="TFEVENTS", help="TensorBoard event files to plot")
    ap.add_argument("--scenario_curves", nargs="+", default=[], metavar="FILE",
                    help="<algo>_<scenario>.tfevents files and/or curves.json: reward per scenario panel")
    ap.add_argument("--summaries", nargs="+", default=[], metavar="DIR",
                    help="folders of <algo>_<scenario>_summary.json: tag each learned cell with its budget")
    ap.add_argument("--out", required=True, help="output directory")
    args = ap.parse_args(argv)
    for c in set(TABLE2_COLUMNS) | set(ABLATION_COLUMNS):
        for p in getattr(args, c):
            if not os.path.isfile(p):
                ap.error(f"--{c}: no such file {p!r}")
    for opt in ("curves", "scenario_curves"):
        for p in getattr(args, opt):
            if not os.path.isfile(p):
                ap.error(f"--{opt}: no such file {p!r}")
    for d in args.summaries:
        if not os.path.isdir(d):
            ap.error(f"--summaries: no such directory {d!r}")
    budgets = load_budgets(args.summaries)
    os.makedirs(args.out, exist_ok=True)
    results = {c: load_results(getattr(args, c)) for c in set(TABLE2_COLUMNS) | set(ABLATION_COLUMNS)}
    t2 = build_table(TABLE2_ROWS, TABLE2_COLUMNS, results, REFERENCE_TABLE2, ("PPO", "RPO-LSTM", "Lee-EKF"),
                     budgets)
    ab = build_table(ABLATION_ROWS, ABLATION_COLUMNS, results, REFERENCE_ABLATION,
                     ("PPO", "RPO", "RPO+Critic", "RPO+LSTM", "Full"), budgets)
    write_table(t2, os.path.join(args.out, "table2"))
    write_table(ab, os.path.join(args.out, "ablation"))
    out = {"table2": t2, "ablation": ab}
    if args.curves:
        out["curves"] = plot_curves(args.curves, os.path.join(args.out, "training_curves.png"))
    if args.scenario_curves:
        curves = load_curves(args.scenario_curves)
        with open(os.path.join(args.out, "curves.json"), "w", encoding="utf-8") as f:
            json.dump(curves, f, separators=(",", ":"))
        out["scenario_curves"] = plot_scenario_curves(curves, os.path.join(args.out, "scenario_curves.png"))
    with open(os.path.join(args.out, "tables.json"), "w", encoding="utf-8") as f:
        json.dump(out, f, indent=2)
    print(to_markdown(t2))
    print()
    print(to_markdown(ab))
    return out


if __name__ == "__main__":
    main()
