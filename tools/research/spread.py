"""Seed spread: min / median / max per scenario of several policies' ``play.json`` (training seeds of one recipe).

    python tools/research/spread.py --out spread.md logs/robust/play/rpo_full_s0/play.json \
        logs/robust/play/rpo_full_s1/play.json

Each file is one policy's evaluation on the same scenarios and trials; the table gives, per scenario, the spread
of successful landings (paper metric) and of safe landings over the files.
"""

from __future__ import annotations

import os, sys  # noqa: E401 - run from a checkout: the repository root on the path, so that the packages import
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

import argparse
import json
import statistics
from typing import Any


def spread(results: list[dict[str, Any]]) -> dict[str, dict[str, list[int]]]:
    """scenario -> {"successes": [...], "safe_landings": [...]} over ``results`` (play.json dicts); a scenario missing
    from any of them raises ``ValueError``."""
    names = list(results[0]["scenarios"])
    out: dict[str, dict[str, list[int]]] = {}
    for name in names:
        if any(name not in r["scenarios"] for r in results):
            raise ValueError(f"scenario {name!r} is not in every play.json")
        out[name] = {k: [r["scenarios"][name][k] for r in results] for k in ("successes", "safe_landings")}
    return out


def markdown(table: dict[str, dict[str, list[int]]], trials: int) -> str:
    lines = [f"| scenario | landed min / median / max (of {trials}) | safe min / median / max |", "|---|---:|---:|"]
    for name, v in table.items():
        cells = [f"{min(x)} / {statistics.median(x):g} / {max(x)}" for x in (v["successes"], v["safe_landings"])]
        lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(prog="spread.py", description=__doc__.splitlines()[0])
    ap.add_argument("play_json", nargs="+")
    ap.add_argument("--out", default=None, help="write the Markdown table here")
    a = ap.parse_args(argv)
    results = [json.load(open(f)) for f in a.play_json]
    md = markdown(spread(results), results[0]["trials"])
    if a.out:
        from uav_warp.atomic import write_text

        write_text(a.out, md)
    print(md)
    return md


if __name__ == "__main__":
    main()
