"""Learning curves of two groups of training runs (e.g. a speed option against the default, three seeds each).

    python tools/research/curve_compare.py --a logs/base_s0 logs/base_s1 logs/base_s2 \
        --b logs/bf16_s0 logs/bf16_s1 logs/bf16_s2 \
        --every 50 --window 10 --out compare.md

Each run is a log dir of ``uav-warp-train`` (its ``events.out.tfevents.*`` file) or an event file. For every tag
(default ``Train/mean_reward`` and ``Landing/success_rate``) and every ``every``-th learning iteration the curve is
averaged over the ``window`` iterations up to it (TensorBoard's per-iteration values are noisy), then summarised
per group as the mean and the min-max over its runs. At each point B's mean lies *inside* A's min-max, *above* or
*below* it; the summary counts each per tag. With three seeds per group that is the run-to-run noise the comparison
can resolve: a change whose B means all lie inside A's spread is not distinguishable from a different seed, and
one whose means lie below it at many points learns worse.
"""

from __future__ import annotations

import os, sys  # noqa: E401 - run from a checkout: the repository root on the path, so that the packages import
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

import argparse
import glob
import statistics
from typing import Any

from rl.tables import CURVE_TAGS, read_scalars

SIDES = ("inside", "above", "below")
"""Where group B's mean lies against group A's min-max at a point."""


def event_file(path: str) -> str:
    """The event file of a run: ``path`` itself, or the newest ``events.out.tfevents.*`` in the log dir ``path``."""
    if os.path.isfile(path):
        return path
    files = sorted(glob.glob(os.path.join(path, "events.out.tfevents.*")), key=os.path.getmtime)
    if not files:
        raise FileNotFoundError(f"{path}: no events.out.tfevents.* file (pass a uav-warp-train log dir or event file)")
    return files[-1]


def windowed(steps: list[int], values: list[float], at: int, window: int) -> float | None:
    """Mean of the values logged at iterations ``at - window + 1 .. at``; ``None`` when there are none."""
    picked = [v for s, v in zip(steps, values) if at - window < s <= at]
    return statistics.fmean(picked) if picked else None


def compare(runs_a: dict[str, dict], runs_b: dict[str, dict], tags=CURVE_TAGS, every: int = 50,
            window: int = 10) -> dict[str, Any]:
    """Per tag, the rows ``{"iteration", "a": [per run], "b": [per run], "b_vs_a": "inside" | "above" | "below"}``
    at every ``every``-th iteration that every run reached, and the count of each of the three with ``points``.
    ``runs_*`` map a run name to :func:`rl.tables.read_scalars`' ``{tag: (steps, values)}``."""
    if every < 1 or window < 1:
        raise ValueError(f"every and window must be >= 1 (got every={every}, window={window})")
    out: dict[str, Any] = {}
    for tag in tags:
        missing = [n for n, r in {**runs_a, **runs_b}.items() if tag not in r]
        if missing:
            raise ValueError(f"tag {tag!r} is missing from {', '.join(missing)}")
        last = min(max(r[tag][0]) for r in (*runs_a.values(), *runs_b.values()))
        rows = []
        for it in range(every - 1, last + 1, every):
            a = [windowed(*r[tag], it, window) for r in runs_a.values()]
            b = [windowed(*r[tag], it, window) for r in runs_b.values()]
            if None in a or None in b:
                continue
            mean_b = statistics.fmean(b)
            where = "below" if mean_b < min(a) else "above" if mean_b > max(a) else "inside"
            rows.append({"iteration": it, "a": a, "b": b, "b_vs_a": where})
        out[tag] = {"rows": rows, "points": len(rows), **{k: sum(r["b_vs_a"] == k for r in rows) for k in SIDES}}
    return out


def markdown(result: dict[str, Any], name_a: str = "A", name_b: str = "B") -> str:
    lines = []
    for tag, res in result.items():
        counts = ", ".join(f"{res[k]} {k}" for k in SIDES)
        lines += [f"**{tag}** (mean [min, max] over runs; {name_b}'s mean against {name_a}'s min-max at "
                  f"{res['points']} points: {counts})", "",
                  f"| iteration | {name_a} | {name_b} | {name_b}'s mean |", "|---:|---:|---:|:---:|"]
        for r in res["rows"]:
            cells = [f"{statistics.fmean(x):.3g} [{min(x):.3g}, {max(x):.3g}]" for x in (r["a"], r["b"])]
            lines.append(f"| {r['iteration']} | {cells[0]} | {cells[1]} | {r['b_vs_a']} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(prog="curve_compare.py", description=__doc__.splitlines()[0])
    ap.add_argument("--a", nargs="+", required=True, help="the reference runs (log dirs or event files)")
    ap.add_argument("--b", nargs="+", required=True, help="the runs compared with them")
    ap.add_argument("--names", nargs=2, default=("A", "B"), metavar=("NAME_A", "NAME_B"), help="column names")
    ap.add_argument("--tags", default=",".join(CURVE_TAGS), help="comma-separated scalar tags")
    ap.add_argument("--every", type=int, default=50, help="compare at every N-th iteration (default 50)")
    ap.add_argument("--window", type=int, default=10, help="iterations averaged up to each point (default 10)")
    ap.add_argument("--out", default=None, help="write the Markdown tables here")
    args = ap.parse_args(argv)
    for opt in ("every", "window"):
        if getattr(args, opt) < 1:
            ap.error(f"--{opt} must be >= 1 (got {getattr(args, opt)})")
    tags = tuple(t for t in args.tags.split(",") if t)
    try:
        runs = [{p: read_scalars(event_file(p), tags) for p in group} for group in (args.a, args.b)]
        text = markdown(compare(*runs, tags=tags, every=args.every, window=args.window), *args.names)
    except (FileNotFoundError, ValueError) as e:
        ap.error(str(e))
    if args.out:
        from uav_warp.atomic import write_text
        write_text(args.out, text)
    print(text)
    return text


if __name__ == "__main__":
    main()
