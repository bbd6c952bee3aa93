"""Unpack ``tools/run_queue.py`` result archives into the repository layout.

Each GPU call of the queue returns ``results.tar.gz`` holding, per finished training job ``<stem>``
(``<algo>_<scenario>``, e.g. ``rpo_full_flicker_0.3`` or ``rpo_mdp``), the small checkpoint ``<stem>.pt``,
the train.py ``<stem>_summary.json`` and the tensorboard ``<stem>.tfevents``. This puts them where
``tools/evaluate_checkpoints.sh`` and ``tools/tables.py --summaries`` read them::

    python tools/collect_results.py call1/results.tar.gz call2/results.tar.gz --events /tmp/uav_events

* ``<stem>.pt`` -> ``checkpoints/`` (an existing file of that name is replaced: a queue run is the newer result);
* ``<stem>_summary.json`` -> ``docs/runs/`` for MDP trainings, ``docs/runs/finetune/`` for fine-tunings, with the
  queue machine's log root replaced by ``<log_root>`` (the paths do not exist anywhere else);
* ``<stem>_pick.json`` (``--validate_trials``: the validation successes per checkpoint) -> beside the summary;
* ``<stem>.tfevents`` -> ``--events`` (not committed: ~0.76 MB each, and every GPU call carries the tree);
* anything else (``select.json``, the gamma and seed variants of the MDP selection, the benchmark) -> ``--other``;
* every file of a run whose ``<stem>_pick.json`` says ``"chosen": "incumbent"`` (``run_queue.py --incumbents``:
  the row's committed checkpoint validated better than the run) -> ``--other`` as well, so that the row's
  checkpoint, summary and pick stay as committed.

Prints one line per file. Files are never merged: the newest archive named last wins.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rl.configs import ALGOS  # noqa: E402

LOG_ROOT = "<log_root>"
_PATH_KEYS = ("checkpoint", "small_checkpoint", "log_dir")
_TRAINING = re.compile(rf"^(?P<stem>({'|'.join(ALGOS)})_.+?)(?P<kind>\.pt|_summary\.json|_pick\.json|\.tfevents)$")


def _anonymise_summary(src: Path, dst: Path) -> None:
    """Copy a train.py summary with its log directory replaced by ``<log_root>/<stem>``."""
    summary = json.loads(src.read_text())
    log_dir = summary.get("log_dir")
    if not isinstance(log_dir, str):
        raise ValueError(f"{src}: not a train.py summary (no log_dir)")
    parent = str(Path(log_dir).parent)
    for key in _PATH_KEYS:
        if isinstance(summary.get(key), str):
            summary[key] = summary[key].replace(parent, LOG_ROOT, 1)
    dst.write_text(json.dumps(summary, indent=2) + "\n")


def destination(name: str, root: Path, events: Path, other: Path, not_kept: frozenset[str] = frozenset()) -> Path:
    """Where the archive member ``name`` goes (see the module docstring); ``not_kept``: the stems whose
    incumbent stayed."""
    m = _TRAINING.match(name)
    if m is None or name.startswith(("rpo_full_mdp_g", "rpo_full_mdp_s")) or m["stem"] in not_kept:
        return other / name  # MDP variants and runs that lost to their incumbent: candidates, not rows
    stem, kind = m["stem"], m["kind"]
    if kind == ".pt":
        return root / "checkpoints" / name
    if kind == ".tfevents":
        return events / name
    return root / "docs" / "runs" / ("" if stem.endswith("_mdp") else "finetune") / name


def incumbent_kept(folder: Path) -> frozenset[str]:
    """Stems in ``folder`` whose ``<stem>_pick.json`` kept the incumbent (the row's committed checkpoint)."""
    return frozenset(f.name[: -len("_pick.json")] for f in folder.glob("*_pick.json")
                     if json.loads(f.read_text()).get("chosen") == "incumbent")


def collect(archives: list[str], root: Path, events: Path, other: Path) -> list[tuple[str, Path]]:
    """Unpack ``archives`` in order; returns ``(member, destination)`` pairs."""
    placed = []
    for archive in archives:
        with tempfile.TemporaryDirectory() as tmp, tarfile.open(archive) as tar:
            tar.extractall(tmp, filter="data")
            not_kept = incumbent_kept(Path(tmp))
            for src in sorted(Path(tmp).iterdir()):
                dst = destination(src.name, root, events, other, not_kept)
                dst.parent.mkdir(parents=True, exist_ok=True)
                if src.name.endswith("_summary.json") and root / "docs" in dst.parents:  # a row's summary
                    _anonymise_summary(src, dst)
                else:
                    shutil.copyfile(src, dst)
                placed.append((src.name, dst))
    return placed


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("archives", nargs="+", help="results.tar.gz files of run_queue.py calls, oldest first")
    p.add_argument("--events", default="/tmp/uav_events", help="where the .tfevents go (default /tmp/uav_events)")
    p.add_argument("--other", default="/tmp/uav_queue_other",
                   help="where other files go (default /tmp/uav_queue_other)")
    p.add_argument("--root", default=str(ROOT), help="repository root (default this checkout)")
    args = p.parse_args(argv)
    missing = [a for a in args.archives if not Path(a).is_file()]
    if missing:
        p.error(f"archives: no such file {', '.join(missing)}")
    for name, dst in collect(args.archives, Path(args.root), Path(args.events), Path(args.other)):
        print(f"{name:48s} -> {dst}")


if __name__ == "__main__":
    sys.exit(main())
