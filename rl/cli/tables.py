"""``uav-warp-tables`` / ``python tools/tables.py``: the results tables and training-curve figures.

From the committed checkpoints (evaluates each manifest entry on its scenario, the ``robust`` policy and the
Lee-EKF baseline in both modes on every Table-2 row, then tabulates; CPU, about an hour on 2 cores)::

    uav-warp-tables --manifest checkpoints/MANIFEST.json --trials 100 --seed 1 --device cpu --out docs/tables

Every cell's play.json is also collected into ``<out>/plays.json`` (``plays``: entry name -> that play.json; the
committed ``docs/tables/plays.json``). After adding or replacing one checkpoint, ``--entries NAME`` evaluates only
that entry and reads every other cell from the earlier run's ``<out>/play/<name>/play.json``, or from
``<out>/plays.json`` where that folder is gone (a fresh checkout)::

    uav-warp-tables --manifest checkpoints/MANIFEST.json --trials 100 --seed 1 --device cpu --out docs/tables \\
        --entries rpo_full_robust

From existing play.json files (each ``--<column>`` takes one or more; their scenarios are merged, a later file
wins), with budget tags from train summaries::

    uav-warp-tables --ppo a/play.json --rpo_full b/play.json --lee_ekf c/play.json --summaries runs --out docs/tables

Figures: ``--curves`` (TensorBoard event files or a curves JSON; reward and success rate of each run ->
``training_curves.png`` + ``training_curves.json``) and ``--scenario_curves`` (``<algo>_<scenario>`` runs -> one
panel per scenario, ``scenario_curves.png`` + ``curves.json``).
"""

from __future__ import annotations

import json
import os
import sys

from rl.cli.common import CliParser, resolve_device, run
from uav_warp.atomic import write_json, write_text
from rl.tables import (ABLATION_COLUMNS, ROBUST_COLUMNS, TABLE2_COLUMNS, TABLE2_ROWS, load_budgets, load_curves,
                       in_tables, load_manifest, load_results, manifest_budgets, plot_curves, plot_scenario_curves,
                       table_column, table_rows, to_markdown, write_tables)

COLUMNS = tuple(sorted(set(TABLE2_COLUMNS) | set(ABLATION_COLUMNS) | set(ROBUST_COLUMNS)))
LEE_EKF_COLUMNS = {"lee_ekf": "lee_ekf:naive", "lee_ekf_gated": "lee_ekf:gated"}


def build_parser() -> CliParser:
    ap = CliParser(prog="uav-warp-tables", description="Assemble the results tables and training-curve figures.")
    ap.add_argument("--manifest", default=None, metavar="JSON",
                    help="evaluate every checkpoint of this manifest (and the Lee-EKF) and tabulate the results")
    ap.add_argument("--trials", type=int, default=100, help="--manifest: trials per cell (default 100)")
    ap.add_argument("--seed", type=int, default=1, help="--manifest: held-out trial seed (default 1, the test seed)")
    ap.add_argument("--device", default="auto", help="--manifest: cpu, cuda[:i] or auto")
    ap.add_argument("--no_lee_ekf", action="store_true", help="--manifest: leave the Lee-EKF columns out")
    ap.add_argument("--entries", nargs="+", default=None, metavar="NAME",
                    help="--manifest: evaluate only these entries (manifest names, lee_ekf, lee_ekf_gated) and read "
                         "every other cell from <out>/play/<name>/play.json of an earlier --manifest run")
    for c in COLUMNS:
        ap.add_argument(f"--{c}", nargs="+", default=[], metavar="PLAY_JSON", help=f"play.json file(s) of {c}")
    ap.add_argument("--summaries", nargs="+", default=[], metavar="DIR",
                    help="folders of <algo>_<scenario>_summary.json: tag each learned cell with its budget")
    ap.add_argument("--curves", nargs="+", default=[], metavar="FILE",
                    help="TensorBoard event files or a curves JSON: reward and success rate per run")
    ap.add_argument("--scenario_curves", nargs="+", default=[], metavar="FILE",
                    help="<algo>_<scenario>.tfevents files and/or curves.json: reward per scenario panel")
    ap.add_output("--out", required=True, help="output directory")
    return ap


def manifest_jobs(manifest: dict, base: str, lee_ekf: bool = True) -> list[tuple]:
    """``(name, controller, checkpoint, scenarios, column)`` of every evaluation a manifest's tables need: each
    checkpoint on its scenario (the ``robust`` policy on every Table-2 row) and the Lee-EKF on the Table-2 rows."""
    jobs = [(name, "policy", os.path.join(base, e["file"]), table_rows(e["scenario"]),
             table_column(e["algo"], e["scenario"]))
            for name, e in sorted(manifest["checkpoints"].items()) if in_tables(e["scenario"])]
    if lee_ekf:
        jobs += [(col, ctrl, None, list(TABLE2_ROWS), col) for col, ctrl in LEE_EKF_COLUMNS.items()]
    return jobs


class EntriesError(ValueError):
    """A bad ``--entries`` request: an unknown name, or an earlier evaluation that is missing or was run with other
    trials or another seed. ``uav-warp-tables`` turns it into a usage error; other ``ValueError``s are not."""


def evaluate_manifest(manifest_path: str, trials: int, seed: int, device: str, out: str, lee_ekf: bool = True,
                      log=print, entries: list[str] | None = None) -> dict[str, dict[str, dict]]:
    """Evaluate every manifest checkpoint on its scenario (the ``robust`` policy on every Table-2 row, and the
    Lee-EKF there too); writes each play.json under ``out/play/<name>/`` and returns ``{column: {scenario: play.json
    entry}}``. With ``entries`` only those are evaluated and the others are read from ``out/play/<name>/play.json``,
    which must hold the same trials and seed (:class:`EntriesError` naming the file otherwise)."""
    from rl.evaluate import evaluate
    from tasks.evaluation import write_outputs

    manifest = load_manifest(manifest_path)
    results: dict[str, dict[str, dict]] = {c: {} for c in COLUMNS}
    plays: dict[str, dict] = {}
    jobs = manifest_jobs(manifest, os.path.dirname(os.path.abspath(manifest_path)), lee_ekf)
    if entries is not None:
        unknown = sorted(set(entries) - {j[0] for j in jobs})
        if unknown:
            raise EntriesError(f"--entries: {unknown[0]!r} is not in the manifest (or a Lee-EKF column); valid: "
                              f"{', '.join(j[0] for j in jobs)}")
        earlier = _read_plays(out)
        for name, _, _, scenarios, column in (j for j in jobs if j[0] not in entries):
            data = _earlier_play(out, name, earlier)
            plays[name] = data
            results[column].update(_earlier_cells(data, name, scenarios, trials, seed))
        jobs = [j for j in jobs if j[0] in entries]
    for i, (name, controller, path, scenarios, column) in enumerate(jobs, 1):
        log(f"[tables] {i}/{len(jobs)} {name}: {', '.join(scenarios)}")
        per_trial: dict = {}
        r = evaluate(path, scenarios, trials=trials, seed=seed, device=device, controller=controller,
                     per_trial=per_trial, log=log)
        if path is not None:
            r["checkpoint"] = os.path.relpath(path)
        write_outputs(r, os.path.join(out, "play", name), per_trial)
        with open(os.path.join(out, "play", name, "play.json"), encoding="utf-8") as f:
            plays[name] = json.load(f)  # as written, so that the collection reproduces the file
        if column in results:
            results[column].update(r["scenarios"])
    _write_plays(out, plays)
    return results


PLAYS_FILE = "plays.json"
PLAYS_FORMAT = "uav-warp/plays/1"


def _read_plays(out: str) -> dict:
    path = os.path.join(out, PLAYS_FILE)
    if not os.path.isfile(path):
        return {}
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    if data.get("format") != PLAYS_FORMAT:
        raise EntriesError(f"--entries: {path} is not a {PLAYS_FORMAT} file")
    return data


def _write_plays(out: str, plays: dict[str, dict]) -> None:
    """``<out>/plays.json``: every cell's play.json by entry name (other top-level keys of an existing file, such as
    a provenance note, are kept)."""
    data = {k: v for k, v in _read_plays(out).items() if k != "plays"}
    data.update(format=PLAYS_FORMAT, what=data.get("what", "every cell of Table 2 and the ablation: each entry is the "
                "play.json that uav-warp-tables --manifest writes to <out>/play/<name>/play.json (json.dumps(entry, "
                "indent=2) + newline reproduces that file byte for byte)"), plays=dict(sorted(plays.items())))
    write_text(os.path.join(out, PLAYS_FILE), _compact_json(data) + "\n")


def _compact_json(obj, level: int = 0) -> str:
    """JSON indented by one space per level, with every list or object of plain values on one line."""
    if isinstance(obj, (dict, list)) and all(not isinstance(v, (dict, list))
                                             for v in (obj.values() if isinstance(obj, dict) else obj)):
        return json.dumps(obj)
    pad, end = " " * (level + 1), " " * level
    if isinstance(obj, dict):
        items = [f"{pad}{json.dumps(k)}: {_compact_json(v, level + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + end + "}"
    if isinstance(obj, list):
        return "[\n" + ",\n".join(pad + _compact_json(v, level + 1) for v in obj) + "\n" + end + "]"
    return json.dumps(obj)


def _earlier_play(out: str, name: str, earlier: dict) -> dict:
    """Entry ``name``'s play.json of an earlier run into ``out``: its folder's file, else its ``plays.json`` cell."""
    path = os.path.join(out, "play", name, "play.json")
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    if name in earlier.get("plays", {}):
        return earlier["plays"][name]
    raise EntriesError(f"--entries: no earlier evaluation of {name} ({path} or {os.path.join(out, PLAYS_FILE)}; "
                       "evaluate that entry too, or run without --entries)")


def _earlier_cells(data: dict, name: str, scenarios: list[str], trials: int, seed: int) -> dict[str, dict]:
    """The ``scenarios`` of an earlier evaluation of ``name`` (its play.json), checked against this run's trials and
    seed."""
    if (data.get("trials"), data.get("seed")) != (trials, seed) or not set(scenarios) <= set(data["scenarios"]):
        raise EntriesError(f"--entries: the earlier evaluation of {name} holds {data.get('trials')} trials at seed "
                           f"{data.get('seed')} on {', '.join(data['scenarios'])}, not {trials} at seed {seed} on "
                           f"{', '.join(scenarios)}")
    return {s: data["scenarios"][s] for s in scenarios}


def main(argv=None) -> dict:
    ap = build_parser()
    args = ap.parse_args(argv)
    for c in COLUMNS:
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
    if args.trials < 1:
        ap.error(f"--trials must be >= 1 (got {args.trials})")
    if args.entries is not None and args.manifest is None:
        ap.error("--entries needs --manifest")
    manifest = None
    if args.manifest is not None:
        if any(getattr(args, c) for c in COLUMNS):
            ap.error("--manifest evaluates every column itself: give either --manifest or play.json files")
        try:
            manifest = load_manifest(args.manifest)
            args.device = resolve_device(args.device)
        except (OSError, ValueError) as e:
            ap.error(f"--manifest: {e}")
    try:
        results = {c: load_results(getattr(args, c)) for c in COLUMNS}
        budgets = load_budgets(args.summaries)
    except (OSError, ValueError) as e:
        ap.error(str(e))
    if manifest is not None:
        try:
            results = evaluate_manifest(args.manifest, args.trials, args.seed, args.device, args.out,
                                        lee_ekf=not args.no_lee_ekf, entries=args.entries,
                                        log=lambda msg: print(msg, file=sys.stderr, flush=True))
        except EntriesError as e:
            ap.error(str(e))
        budgets = {**budgets, **manifest_budgets(manifest)}
    out = write_tables(results, budgets, args.out)
    if args.curves:
        curves = load_curves(args.curves)
        write_json(os.path.join(args.out, "training_curves.json"), curves, indent=None, separators=(",", ":"))
        out["curves"] = plot_curves(curves, os.path.join(args.out, "training_curves.png"))
    if args.scenario_curves:
        curves = load_curves(args.scenario_curves)
        write_json(os.path.join(args.out, "curves.json"), curves, indent=None, separators=(",", ":"))
        out["scenario_curves"] = plot_scenario_curves(curves, os.path.join(args.out, "scenario_curves.png"))
    write_text(os.path.join(args.out, "tables.json"), json.dumps(out, indent=2))
    print(to_markdown(out["table2"]))
    print()
    print(to_markdown(out["ablation"]))
    return out


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
