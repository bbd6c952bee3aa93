"""Session 10's per-row choice between the committed rpo_full rows and the new fine-tuning runs.

Reads this folder (``seed11_picks/``: each run's pick.json from the GPU, with the incumbent's successes on
the same 500 trials of seed 11; ``seed21/<run>/play.json``: 300 trials of seed 21 on the CPU for the runs
that beat the incumbent on seed 11; ``test_seed{1,2}/``) and session 9's choice
(``../heading_ft_selection/selection.json``, the incumbents' seed-21 successes), and writes
``selection.json`` and ``selection.md``. Rule: the row keeps the most successes over the 800 validation
trials (seed 11 + seed 21), ties to the incumbent; a run that lost on seed 11 is not validated further.

    python results/session10_selection/make_selection.py
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROWS = ("flicker_0.3", "flicker_0.5", "noise_0.2", "noise_0.25", "flicker_0.1_noise_0.2")


def successes(play: Path, row: str) -> int | None:
    return json.loads(play.read_text())["scenarios"][row]["successes"] if play.exists() else None


def run_dir(name: str, row: str) -> str:
    return f"s{name[-1]}_{row}"  # ft_seed1 -> s1_<row>


def choose(row: str, session9: dict) -> dict:
    inc = {"seed11": [], "seed21": session9[row]["validation"][session9[row]["kept"]]}
    runs = {}
    for pick_file in sorted(HERE.glob(f"seed11_picks/rpo_full_{row}_ft_seed*_pick.json")):
        name = pick_file.name[len(f"rpo_full_{row}_"):-len("_pick.json")]
        pick = json.loads(pick_file.read_text())
        inc["seed11"].append(pick["incumbent"]["successes"])
        d = run_dir(name, row)
        run = {"iteration": pick["iteration"], "seed11_per_iteration": pick["successes"],
               "seed11": pick["successes"][str(pick["iteration"])], "beat_incumbent_seed11": pick["chosen"] == "run",
               "seed21": successes(HERE / "seed21" / d / "play.json", row),
               "test_seed1": successes(HERE / "test_seed1" / d / "play.json", row),
               "test_seed2": successes(HERE / "test_seed2" / d / "play.json", row)}
        if run["beat_incumbent_seed11"]:
            run["total"] = run["seed11"] + run["seed21"]
        runs[name] = run
    # the incumbent was evaluated on seed 11 in every call that had a run of its row; two evaluations of the
    # same policy on the GPU differed by one trial once (flicker 0.5: 472, 471): the lower one counts
    inc["total"] = min(inc["seed11"]) + inc["seed21"]
    kept, best = "incumbent", inc["total"]
    for name, run in runs.items():
        if run.get("total", -1) > best:
            kept, best = name, run["total"]
    return {"incumbent": inc, "runs": runs, "kept": kept}


def main() -> None:
    session9 = json.loads((HERE.parent / "heading_ft_selection" / "selection.json").read_text())["rows"]
    rows = {row: choose(row, session9) for row in ROWS}
    out = {"validation": {"seed11": {"trials": 500, "device": "GPU, in each run's pick (NVIDIA H200)"},
                          "seed21": {"trials": 300, "device": "CPU (2-core x86_64)"}},
           "test": {"trials": 100, "seeds": [1, 2], "device": "CPU (2-core x86_64)"},
           "rule": "most successes over the 800 validation trials (seed 11 + seed 21), ties to the incumbent",
           "rows": rows}
    (HERE / "selection.json").write_text(json.dumps(out, indent=1) + "\n")
    lines = ["| row | incumbent: seed 11 / seed 21 / total | run | run: best iteration, seed 11 / seed 21 / total "
             "| kept | test, seed 1 / seed 2 |", "|---|---|---|---|---|---|"]
    for row, r in rows.items():
        inc = r["incumbent"]
        inc_s = f"{'/'.join(map(str, inc['seed11']))} / {inc['seed21']} / {inc['total']}"
        for name, run in r["runs"].items():
            run_s = (f"it {run['iteration']}: {run['seed11']} / {run['seed21']} / {run['total']}" if "total" in run
                     else f"it {run['iteration']}: {run['seed11']} (lost on seed 11)")
            test = " / ".join("-" if run[k] is None else str(run[k]) for k in ("test_seed1", "test_seed2"))
            lines.append(f"| {row} | {inc_s} | {name} | {run_s} | {'**run**' if name == r['kept'] else ''} | {test} |")
        if r["kept"] == "incumbent":
            lines.append(f"| {row} | | | | **incumbent** | (unchanged) |")
    (HERE / "selection.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
