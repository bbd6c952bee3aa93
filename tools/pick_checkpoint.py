"""Pick a training run's best saved checkpoint on validation trials (model selection by evaluation).

A fine-tuning run's training success often peaks before its last iteration and then slides (e.g. the
H100 ``ppo`` noise-0.15 run: 0.85 at iteration 150, 0.14 at 450, ``docs/results.md`` section 3). This
evaluates the rsl_rl checkpoints ``model_<it>.pt`` that ``tools/train.py`` saved every ``save_interval``
iterations, with ``tools/play.py``'s evaluation (deterministic policy, recurrent state reset per trial) on
``--trials`` held-out trials of ``--seed`` (a *validation* set: the tables are evaluated on seed 1, the
default here is 11), and keeps the one with the most successes; ties go to the later iteration::

    python tools/pick_checkpoint.py --log_dir L --scenario flicker_0.3 --trials 100 --seed 11 --every 100

Writes ``L/pick.json`` (successes per evaluated iteration, the choice) and ``L/policy_best.pt`` (the choice
as a small checkpoint, the format ``play.py`` and ``train.py --init_from`` take).

``--incumbent C`` (e.g. the committed ``checkpoints/<algo>_<scenario>.pt``) is evaluated on the same trials and
kept instead when it lands strictly more than the run's best, so that a new run never replaces a policy that
validates better; ``pick.json`` then names it under ``incumbent`` with ``"chosen": "incumbent"``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rl.checkpoint import load_checkpoint, small_copy  # noqa: E402
from tools.play import evaluate  # noqa: E402
from tools.train import check_scenario, resolve_device  # noqa: E402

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
    """The iteration with the most successes; the later one on ties."""
    return max(scores, key=lambda it: (scores[it], it))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--log_dir", required=True, help="a tools/train.py log directory (model_<it>.pt, params/)")
    p.add_argument("--scenario", required=True, help="the scenario to validate on (the run's own)")
    p.add_argument("--trials", type=int, default=100, help="validation trials per checkpoint (default 100)")
    p.add_argument("--seed", type=int, default=11, help="held-out seed of the validation trials (default 11; "
                   "the tables use seed 1)")
    p.add_argument("--every", type=int, default=100, help="evaluate every N-th iteration (default 100) and the last")
    p.add_argument("--min_iteration", type=int, default=100, help="first iteration considered (default 100)")
    p.add_argument("--device", default="auto", help="cpu, cuda[:i] or auto (default)")
    p.add_argument("--episode_length_s", type=float, default=None,
                   help="episode limit of the validation trials [s] (default: the env's 20 s)")
    p.add_argument("--incumbent", default=None, metavar="CHECKPOINT",
                   help="a policy the run must beat on the same trials (kept when it lands strictly more)")
    args = p.parse_args(argv)
    for name in ("trials", "every"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.episode_length_s is not None and args.episode_length_s <= 0:
        p.error(f"--episode_length_s must be > 0, got {args.episode_length_s}")
    if args.min_iteration < 0:
        p.error(f"--min_iteration must be >= 0, got {args.min_iteration}")
    check_scenario(args.scenario, p)
    log_dir = Path(args.log_dir)
    if not log_dir.is_dir():
        p.error(f"--log_dir: no such directory {log_dir}")
    if args.incumbent is not None and not Path(args.incumbent).is_file():
        p.error(f"--incumbent: no such checkpoint {args.incumbent}")
    device = resolve_device(args.device, p)
    overrides = {} if args.episode_length_s is None else {"episode_length_s": args.episode_length_s}
    paths = dict(candidates(log_dir, args.every, args.min_iteration))

    def successes(path: str, label: str) -> int:
        """Successes of the policy at ``path`` on the validation trials (the same trials for every candidate)."""
        row = evaluate(path, [args.scenario], trials=args.trials, seed=args.seed, device=device,
                       env_overrides=overrides)
        n = row["scenarios"][args.scenario]["successes"]
        print(f"[pick] {label}: {n}/{args.trials} on {args.scenario} (seed {args.seed})", flush=True)
        return n

    scores = {it: successes(str(path), f"iteration {it}") for it, path in paths.items()}
    best = pick(scores)
    info = {"scenario": args.scenario, "trials": args.trials, "seed": args.seed, "device": device,
            "successes": {str(it): n for it, n in scores.items()}, "iteration": best,
            "last_iteration": max(scores), "checkpoint": paths[best].name}
    chosen_path = paths[best]
    if args.incumbent is not None:
        held = successes(args.incumbent, f"incumbent {args.incumbent}")
        info["incumbent"] = {"checkpoint": args.incumbent, "successes": held}
        info["chosen"] = "incumbent" if held > scores[best] else "run"
        if info["chosen"] == "incumbent":
            chosen_path = Path(args.incumbent)
    small_copy(load_checkpoint(str(chosen_path)), str(log_dir / "policy_best.pt"), infos={"pick": info})
    (log_dir / "pick.json").write_text(json.dumps(info, indent=1) + "\n")
    kept = "the incumbent" if info.get("chosen") == "incumbent" else f"iteration {best}"
    print(f"[pick] chose {kept} (run's best {scores[best]}/{args.trials}; last {scores[max(scores)]}) -> "
          f"{log_dir / 'policy_best.pt'}", flush=True)
    return info


if __name__ == "__main__":
    main()
