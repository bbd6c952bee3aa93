"""Resumable job queue for the results pipeline on a time-limited GPU machine.

The device machine runs one command of at most ~10 minutes per call and keeps ``/tmp`` only while it stays
warm, so the pipeline of ``tools/reproduce.sh`` (MDP training, per-scenario fine-tuning, ablations) is cut
into jobs that each call runs until a deadline. Every call runs the *same* command; jobs already done (a
marker under ``--state``) are skipped, a job whose estimated duration does not fit the time left is left for
the next call, and the files of the jobs finished in this call are packed into ``OUT/results.tar.gz``
(with ``OUT/queue.log``), so that whatever ran comes back even if the machine is later lost::

    python tools/run_queue.py --out $OUT --deadline 540            # repeat while device time lasts
    python tools/run_queue.py --out $OUT --deadline 540 --parallel 3   # three trainings share the GPU
    python tools/run_queue.py --list                                # the plan, with estimates

``--parallel N`` runs up to N ready jobs at once (each job's estimate is scaled by ``--parallel_slowdown``;
give that at ``--parallel 1`` too when a second queue, e.g. another ``--state``, shares the GPU).
Measured on one H100 at 4096 envs (500 iterations each): three ``rpo_full`` fine-tunings side by side took
306 s each against 125.7 s alone (2.4x per run, 1.23x more env steps per second in all); three ``ppo`` runs
163 s against 56.7 s (2.9x, 1.04x). A single training already keeps the GPU ~99 % busy, so the gain is
small; it is worth having where the start-up and compile time of many short jobs dominate.
A job starts only once the jobs it needs are done (a fine-tuning run needs ``select``, an ablation's
fine-tuning its MDP training); the benchmark runs alone. On a fresh machine a one-iteration warm-up
compiles the CUDA kernels once before parallel jobs start. With ``--parallel`` > 1, a job that does not fit the
time left at the shared estimate but would alone (unscaled estimate) starts when nothing else of the queue runs,
and runs alone: after a fresh machine's warm-up (145-183 s) one run still fits the call.

The plan (in order):

1. ``eval_base``: the committed ``checkpoints/rpo_full_mdp.pt`` on ``--select_trials`` held-out trials of
   ``--select_seed`` (a set used for this selection only); planned only when ``--gammas`` or ``--mdp_seeds``
   name variants.
2. ``rpo_full_mdp_g<gamma>`` for each ``--gammas``: ``rpo_full`` on ``mdp`` from scratch (4096 envs, 500
   iterations) with that discount, evaluated on the same trials. ``rpo_full_mdp_s<seed>`` for each
   ``--mdp_seeds``: the same recipe (gamma 0.99) with that training seed, then ``tools/pick_checkpoint.py``
   over its checkpoints from iteration ``MDP_PICK_FROM`` on (every ``save_interval``) on the same trials; the
   variant's candidate is its best checkpoint.
3. ``select``: the MDP policy with the most successes (ties: the committed one) becomes the initial policy of
   every ``rpo_full`` fine-tuning run, and its gamma the gamma of every later run (fair ablations).
4. ``ft_rpo_full_<scenario>`` for each scenario: fine-tune for ``--ft_iterations`` (default 500, the
   reference recipe). With ``--validate_trials N`` every fine-tuning job then runs ``tools/pick_checkpoint.py``
   on its saved checkpoints (N trials of ``--select_seed`` each) and returns the best one instead of the last,
   with ``<stem>_pick.json`` (successes per iteration). With ``--incumbents`` the row's committed checkpoint
   competes on the same trials and stays unless the run lands strictly more (``--ft_seed`` gives new runs;
   ``tools/collect_results.py`` then leaves that row as committed). ``--ft_init C`` starts them from the
   policy ``C`` instead (a curriculum: flicker 0.5 from the flicker-0.4 policy).
5. ``ppo_mdp`` (retrained only if the selected gamma differs from the committed checkpoint's 0.99, if
   ``--agent`` overrides are given, or if ``--only`` names it: after a change to the ``ppo`` config), then
   ``ft_ppo_<scenario>``.
6. ablations ``rpo``, ``rpo_critic``, ``rpo_lstm``: MDP training, then fine-tuning on the three ablation
   scenarios, or on all nine Table-2 rows for those named by ``--all_rows`` (from the committed
   ``checkpoints/<algo>_mdp.pt`` where the MDP job is left out by ``--skip`` or ``--only`` and that file exists).
7. ``benchmark``: ``tools/benchmark.py`` at 1024 ... 65536 envs on the current step.

Training and evaluation go through ``tools/train.py`` and ``tools/play.py`` exactly as documented; this
module only orders them. Evaluation of the fine-tuned policies is left to ``tools/evaluate_checkpoints.sh``
(31 s per 100 trials on a 2-core CPU), which keeps device time for training.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import shutil
import subprocess
import sys
import tarfile
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rl.configs import AgentCfg  # noqa: E402
from tools.tables import ABLATION_ROWS as ABLATION_SCENARIOS  # noqa: E402
from tools.tables import TABLE2_ROWS  # noqa: E402

TABLE_SCENARIOS = tuple(s for s in TABLE2_ROWS if s != "mdp")
"""The nine POMDP rows of Table 2, each fine-tuned from the MDP policy."""
SECONDS_PER_ITERATION = {"rpo_full": 0.26, "rpo_lstm": 0.39, "ppo": 0.12, "rpo": 0.12, "rpo_critic": 0.12}
"""H100 seconds per training iteration at 4096 envs, measured on the MDP (500 iterations: rpo_full 125.7 s,
rpo_lstm 195.2 s, ppo 56.7 s; rpo and rpo_critic assumed like ppo)."""
FT_SECONDS_PER_ITERATION = {"ppo": 0.23, "rpo": 0.23, "rpo_critic": 0.23}
"""Fine-tuning on a corrupted scenario where it differs: a ``ppo`` noise fine-tuning alone took 113 s for 500
iterations on an H200 (0.23 s/it, twice its MDP rate); rpo and rpo_critic assumed like it."""
STARTUP_S = 20.0
"""Process start, imports and cached-kernel load per tools/*.py call (estimate)."""
COMPILE_S = 120.0
"""Extra first-call time on a fresh machine: CUDA kernel compilation (estimate)."""
PICK_EVAL_S = 15.0
"""One validation evaluation of ``tools/pick_checkpoint.py`` (100 trials, 2000 control steps) on the GPU
(estimate; the trials run as parallel envs, so 500 take about as long)."""
PICK_EVERY = 100
"""``pick_checkpoint.py --every``: iterations 100, 200, ... and the last one are candidates."""
PICK_EVERY_BY_ALGO = {"ppo": AgentCfg.save_interval}
"""Algorithms whose fine-tuning pick takes every saved checkpoint (iterations 100, 150, ...): ``ppo``'s
validation success under noise peaks for 50-100 iterations between the every-100 checkpoints (docs/results.md
section 3, session 16), where ``rpo_full``'s is flat."""
MDP_PICK_FROM, MDP_PICK_EVERY = 300, 50
"""Candidates of a seed variant's MDP pick: iterations 300, 350, ... and the last (the committed run's training
success reached 0.9 by iteration 300 and wandered between 0.86 and 0.93 after it)."""
COMMITTED_GAMMA = 0.99
COMMITTED_MDP = "checkpoints/rpo_full_mdp.pt"


@dataclass
class Job:
    name: str
    est_s: float
    commands: list[list[str]] = field(default_factory=list)
    outputs: dict[str, str] = field(default_factory=dict)
    """result file name -> produced path (copied into the state's results dir when the job succeeds)."""
    after: tuple[str, ...] = ()
    """Jobs that must be done before this one starts."""
    exclusive: bool = False
    """Run with no other job beside it (timings)."""


def _train(args, algo: str, scenario: str, iterations: int, log_dir: Path, gamma: float,
           init_from: str | None, seed: int = 0) -> list[str]:
    cmd = [sys.executable, "tools/train.py", "--num_envs", str(args.num_envs), "--algo", algo, "--scenario", scenario,
           "--max_iterations", str(iterations), "--seed", str(seed), "--log_dir", str(log_dir),
           "--agent", f"algorithm.gamma={gamma}", *args.agent]
    if init_from:
        cmd += ["--init_from", init_from]
    return cmd


def _play(ckpt: str, trials: int, seed: int, out: Path) -> list[str]:
    return [sys.executable, "tools/play.py", "--checkpoint", ckpt, "--scenarios", "mdp", "--trials", str(trials),
            "--seed", str(seed), "--out", str(out)]


def _pick(log_dir: Path, scenario: str, trials: int, seed: int, every: int = PICK_EVERY,
          min_iteration: int = PICK_EVERY) -> list[str]:
    return [sys.executable, "tools/pick_checkpoint.py", "--log_dir", str(log_dir), "--scenario", scenario,
            "--trials", str(trials), "--seed", str(seed), "--every", str(every), "--min_iteration", str(min_iteration)]


def _gamma_stem(gamma: float) -> str:
    """``rpo_full_mdp_g995`` for gamma 0.995."""
    return f"rpo_full_mdp_g{str(gamma).replace('0.', '')}"


def _seed_stem(seed: int) -> str:
    """``rpo_full_mdp_s3`` for training seed 3."""
    return f"rpo_full_mdp_s{seed}"


def _training_outputs(stem: str, log_dir: Path) -> dict[str, str]:
    return {f"{stem}.pt": str(log_dir / "policy_small.pt"), f"{stem}_summary.json": str(log_dir / "summary.json"),
            f"{stem}.tfevents": str(log_dir / "events.out.tfevents*")}


def plan(args, state: Path) -> list[Job]:
    """The job list; jobs after ``select`` read its choice from ``state/select.json`` (defaults before it)."""
    logs = state / "logs"
    sel = json.loads((state / "select.json").read_text()) if (state / "select.json").exists() else {}
    gamma = sel.get("gamma", COMMITTED_GAMMA)
    best = sel.get("checkpoint", COMMITTED_MDP)
    jobs = []
    if args.gammas or args.mdp_seeds:
        jobs.append(Job("eval_base", STARTUP_S + 10, [_play(COMMITTED_MDP, args.select_trials,
                                                           args.select_seed, logs / "eval_base")],
                        {"rpo_full_mdp_base_play.json": str(logs / "eval_base" / "play.json")}))
    for g in args.gammas:
        stem = _gamma_stem(g)
        log = logs / stem
        jobs.append(Job(stem, 2 * STARTUP_S + 10 + args.mdp_iterations * SECONDS_PER_ITERATION["rpo_full"],
                        [_train(args, "rpo_full", "mdp", args.mdp_iterations, log, g, None),
                         _play(str(log / "policy_small.pt"), args.select_trials, args.select_seed, log / "play")],
                        {**_training_outputs(stem, log), f"{stem}_play.json": str(log / "play" / "play.json")}))
    for seed in args.mdp_seeds:
        stem = _seed_stem(seed)
        log = logs / stem
        n_cands = (args.mdp_iterations - MDP_PICK_FROM) // MDP_PICK_EVERY + 1
        train = _train(args, "rpo_full", "mdp", args.mdp_iterations, log, COMMITTED_GAMMA, None, seed)
        jobs.append(Job(stem, 2 * STARTUP_S + args.mdp_iterations * SECONDS_PER_ITERATION["rpo_full"]
                        + n_cands * PICK_EVAL_S,
                        [train, _pick(log, "mdp", args.select_trials, args.select_seed, MDP_PICK_EVERY, MDP_PICK_FROM)],
                        {**_training_outputs(stem, log), f"{stem}.pt": str(log / "policy_best.pt"),
                         f"{stem}_pick.json": str(log / "pick.json")}))
    jobs.append(Job("select", 1.0, after=tuple(j.name for j in jobs)))

    def fine_tune(algo: str, init: str, scenarios, after: str) -> None:
        for scen in scenarios:
            stem = f"{algo}_{scen}"
            log = logs / stem
            rate = FT_SECONDS_PER_ITERATION.get(algo, SECONDS_PER_ITERATION[algo])
            est = STARTUP_S + args.ft_iterations * rate
            commands = [_train(args, algo, scen, args.ft_iterations, log, gamma, init, args.ft_seed)]
            outputs = _training_outputs(stem, log)
            if args.validate_trials:
                every = PICK_EVERY_BY_ALGO.get(algo, PICK_EVERY)
                # candidates PICK_EVERY, PICK_EVERY + every, ... and the last; one evaluation of slack on top
                # (the earlier ft_iterations // PICK_EVERY + 1 had it too)
                est += STARTUP_S + ((args.ft_iterations - PICK_EVERY) // every + 2) * PICK_EVAL_S
                commands.append(_pick(log, scen, args.validate_trials, args.select_seed, every))
                incumbent = f"checkpoints/{stem}.pt"
                if args.incumbents and (ROOT / incumbent).exists():
                    est += PICK_EVAL_S
                    commands[-1] += ["--incumbent", incumbent]
                outputs.update({f"{stem}.pt": str(log / "policy_best.pt"), f"{stem}_pick.json": str(log / "pick.json")})
            jobs.append(Job(f"ft_{stem}", est, commands, outputs, after=(after,)))

    def mdp(algo: str) -> str:
        """Plan ``<algo>_mdp``; returns the policy its fine-tunings start from (the committed one if skipped)."""
        committed = f"checkpoints/{algo}_mdp.pt"
        if _skipped(args, f"{algo}_mdp") and (ROOT / committed).exists():
            return committed
        log = logs / f"{algo}_mdp"
        jobs.append(Job(f"{algo}_mdp", STARTUP_S + args.mdp_iterations * SECONDS_PER_ITERATION[algo],
                        [_train(args, algo, "mdp", args.mdp_iterations, log, gamma, None)],
                        _training_outputs(f"{algo}_mdp", log), after=("select",)))
        return str(log / "policy_small.pt")

    fine_tune("rpo_full", args.ft_init or best, TABLE_SCENARIOS, "select")
    if gamma == COMMITTED_GAMMA and not args.agent and not _named_by_only(args, "ppo_mdp"):
        fine_tune("ppo", "checkpoints/ppo_mdp.pt", TABLE_SCENARIOS, "select")
    else:
        fine_tune("ppo", mdp("ppo"), TABLE_SCENARIOS, "ppo_mdp")
    for algo in ("rpo", "rpo_critic", "rpo_lstm"):
        fine_tune(algo, mdp(algo), TABLE_SCENARIOS if algo in args.all_rows else ABLATION_SCENARIOS, f"{algo}_mdp")
    bench = logs / "benchmark.json"
    jobs.append(Job("benchmark", STARTUP_S + 90, [[sys.executable, "tools/benchmark.py", "--num_envs",
                                                    "1024,4096,16384,65536", "--out", str(bench)]],
                    {"benchmarks_h100.json": str(bench)}, after=("select",), exclusive=True))
    return jobs


def select(args, state: Path) -> None:
    """Pick the MDP policy with the most successes on the selection trials."""
    res = state / "results"
    cands = [(COMMITTED_MDP, COMMITTED_GAMMA, res / "rpo_full_mdp_base_play.json")]
    for g in args.gammas:
        stem = _gamma_stem(g)
        cands.append((str(res / f"{stem}.pt"), g, res / f"{stem}_play.json"))
    for seed in args.mdp_seeds:
        stem = _seed_stem(seed)
        cands.append((str(res / f"{stem}.pt"), COMMITTED_GAMMA, res / f"{stem}_pick.json"))
    scored = []
    for ckpt, g, result in cands:
        if result.exists():
            info = json.loads(result.read_text())
            succ = (info["successes"][str(info["iteration"])] if "iteration" in info
                    else info["scenarios"]["mdp"]["successes"])
            scored.append((succ, -len(scored), ckpt, g))
    if not scored:  # no variants planned: the committed policy, unevaluated here
        scored.append((None, 0, COMMITTED_MDP, COMMITTED_GAMMA))
    succ, _, ckpt, g = max(scored)
    (state / "select.json").write_text(json.dumps({"checkpoint": ckpt, "gamma": g, "successes": succ,
                                                   "candidates": [s[2:] + (s[0],) for s in scored]}, indent=1))


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=None, help="where this call's results go (the device tool's $OUT)")
    p.add_argument("--state", default="/tmp/uav_queue", help="queue state dir (default /tmp/uav_queue)")
    p.add_argument("--deadline", type=float, default=540.0, help="seconds this call may run (default 540)")
    p.add_argument("--gammas", type=float, nargs="*", default=[],
                   help="MDP gamma variants to train and select from, e.g. 0.995 0.998 (default none: fine-tune the "
                        "committed MDP policy; gamma 0.995 landed 19/500 vs 460/500 for 0.99)")
    p.add_argument("--mdp_seeds", type=int, nargs="*", default=[],
                   help="training seeds of rpo_full MDP variants (the committed recipe, gamma 0.99), each reduced to "
                        "its best checkpoint from iteration 300 on by the selection trials, e.g. 1 2 3 (default none)")
    p.add_argument("--num_envs", type=int, default=4096, help="training envs (default 4096)")
    p.add_argument("--mdp_iterations", type=int, default=500, help="MDP training iterations (default 500)")
    p.add_argument("--ft_iterations", type=int, default=500, help="fine-tuning iterations (default 500)")
    p.add_argument("--select_trials", type=int, default=500, help="trials of the MDP selection (default 500)")
    p.add_argument("--select_seed", type=int, default=11, help="held-out seed of the MDP selection (default 11)")
    p.add_argument("--validate_trials", type=int, default=0,
                   help="after each fine-tuning, pick its best saved checkpoint (iterations 100, 200, ... and the "
                        "last) on this many held-out trials of --select_seed with tools/pick_checkpoint.py; the "
                        "pick becomes the row's checkpoint (default 0: the last iteration)")
    p.add_argument("--incumbents", action="store_true",
                   help="with --validate_trials: the committed checkpoints/<algo>_<scenario>.pt of each row competes "
                        "in its pick on the same trials and stays the row's checkpoint unless the run beats it")
    p.add_argument("--ft_seed", type=int, default=0,
                   help="training seed of the fine-tunings (default 0, the committed runs'); another seed gives new "
                        "candidates for --incumbents")
    p.add_argument("--ft_init", default=None, metavar="CHECKPOINT",
                   help="start the rpo_full fine-tunings from this policy instead of the selected MDP policy (a "
                        "curriculum, e.g. flicker_0.5 from checkpoints/rpo_full_flicker_0.4.pt; default none). Job "
                        "names do not change: give such a queue its own --state")
    p.add_argument("--all_rows", nargs="*", default=[], choices=("rpo", "rpo_critic", "rpo_lstm"),
                   help="ablation algos to fine-tune on all nine POMDP rows of Table 2 instead of the three "
                        "ablation rows, e.g. rpo_critic")
    p.add_argument("--parallel", type=int, default=1,
                   help="jobs run at once on the one GPU (1..8, default 1); above 1, a job that fits the time left "
                        "only at its unshared estimate runs alone")
    p.add_argument("--parallel_slowdown", type=float, default=None,
                   help="factor on each job's estimate (>= 1; default 2.5 when --parallel > 1, else 1; measured on "
                        "an H100: 2.4 at 3 with rpo_full jobs; ppo-family fine-tunings 197 s each at 4 and 292 s "
                        "at 7, against an estimate of 135 s alone). Give it at --parallel 1 when another process "
                        "shares the GPU")
    p.add_argument("--agent", nargs="*", default=[], metavar="KEY=VALUE",
                   help="agent overrides passed to every train.py run (its --agent); with any, ppo_mdp is retrained "
                        "instead of fine-tuning the committed checkpoint, e.g. algorithm.desired_kl=0.005")
    p.add_argument("--skip", nargs="*", default=[], metavar="PATTERN",
                   help="job names (shell patterns) to treat as done, e.g. rows whose results are committed")
    p.add_argument("--only", nargs="*", default=[], metavar="PATTERN",
                   help="run only the jobs matching these shell patterns (and the selection they need); naming "
                        "ppo_mdp retrains it and fine-tunes ppo from the new policy")
    p.add_argument("--list", action="store_true", help="print the plan and exit")
    args = p.parse_args(argv)
    if min(args.deadline, args.ft_iterations, args.mdp_iterations, args.select_trials, args.num_envs) <= 0:
        p.error("--deadline, --num_envs, --mdp_iterations, --ft_iterations and --select_trials must be positive")
    if args.validate_trials < 0:
        p.error(f"--validate_trials must be >= 0 (0: no checkpoint pick), got {args.validate_trials}")
    if args.incumbents and not args.validate_trials:
        p.error("--incumbents needs --validate_trials N (the trials the incumbent and the run compete on)")
    if not 1 <= args.parallel <= 8:
        p.error(f"--parallel must be in [1, 8], got {args.parallel}")
    if args.ft_init is not None and not (ROOT / args.ft_init).is_file():
        p.error(f"--ft_init must name an existing rpo_full checkpoint file, got {args.ft_init!r}")
    if args.parallel_slowdown is None:
        args.parallel_slowdown = 2.5 if args.parallel > 1 else 1.0
    if args.parallel_slowdown < 1.0:
        p.error(f"--parallel_slowdown must be >= 1, got {args.parallel_slowdown}")
    if not args.list and args.out is None:
        p.error("--out is required (unless --list)")
    return args


WARMUP = [sys.executable, "tools/train.py", "--num_envs", "256", "--algo", "ppo", "--max_iterations", "1",
          "--log_dir", "/tmp/uav_queue_warmup"]
"""One iteration that compiles (and caches) the CUDA kernels before parallel jobs share the cache."""


def _run_job(job: Job, stop_at: float, log_dir: Path) -> tuple[bool, str]:
    """Run a job's commands in order until ``stop_at`` (monotonic s); returns (ok, log lines)."""
    lines = []
    for k, cmd in enumerate(job.commands):
        try:
            r = subprocess.run(cmd, cwd=ROOT, timeout=max(stop_at - time.monotonic(), 1.0), capture_output=True,
                               text=True)
        except subprocess.TimeoutExpired:
            return False, f"timeout in {job.name}: {' '.join(cmd)}"
        (log_dir / f"{job.name}.{k}.out").write_text(r.stdout + "\n--- stderr ---\n" + r.stderr)
        keep = [ln for ln in r.stdout.splitlines() if ln.startswith(("[train]", "| mdp", "[play]"))]
        lines += ["  " + ln for ln in keep[-6:]]
        if r.returncode != 0:
            return False, "\n".join(lines + [f"FAILED rc={r.returncode}: {' '.join(cmd)}\n{r.stderr[-3000:]}"])
    return True, "\n".join(lines)


def _named_by_only(args, name: str) -> bool:
    return any(fnmatch.fnmatchcase(name, pat) for pat in args.only)


def _skipped(args, name: str) -> bool:
    """Left out by ``--skip``, or not named by ``--only`` (``select`` always runs: the plan depends on it)."""
    if any(fnmatch.fnmatchcase(name, pat) for pat in args.skip):
        return True
    return bool(args.only) and name != "select" and not _named_by_only(args, name)


class Scheduler:
    """Runs the plan's ready jobs (up to ``--parallel`` at once) until the queue is empty or nothing fits."""

    def __init__(self, args: argparse.Namespace, state: Path) -> None:
        self.args, self.state = args, state
        self.t0 = time.monotonic()
        self.stop_at = self.t0 + args.deadline
        self.fresh = not (state / "warm").exists()
        self.log_lines: list[str] = []
        self.finished: list[str] = []
        """Result files of the jobs finished in this call."""
        self.running: dict[str, tuple[Job, threading.Thread, list]] = {}
        self.failed: set[str] = set()
        self.announced: set[str] = set()
        """Jobs already logged as not fitting the time left."""
        self.stopped = False
        """Set by a failure: no new job starts (a failure is a bug to look at, not to work around)."""

    def log(self, msg: str) -> None:
        line = f"[{time.monotonic() - self.t0:6.1f}s] {msg}"
        print(line, flush=True)
        self.log_lines.append(line)

    def is_done(self, name: str) -> bool:
        return (self.state / "done" / name).exists() or _skipped(self.args, name)

    def warm_up(self) -> None:
        """Compile the CUDA kernels once before parallel jobs would each compile them."""
        if not (self.fresh and self.args.parallel > 1 and WARMUP):
            return
        self.log("warm-up: compiling kernels once")
        ok, text = _run_job(Job("warmup", COMPILE_S, [WARMUP]), min(self.stop_at, time.monotonic() + 2 * COMPILE_S),
                            self.state / "joblogs")
        self.log(f"warm-up {'ok' if ok else 'failed'}" + ("" if ok else f"\n{text}"))
        self.fresh = not ok

    def reap(self) -> None:
        """Collect the jobs that ended: copy their results and mark them done, or record the failure."""
        for name, (job, thread, result) in list(self.running.items()):
            if thread.is_alive():
                continue
            del self.running[name]
            ok, text = result
            if text:
                self.log(text)
            if not ok:
                self.failed.add(name)
                self.stopped = True
                continue
            for res_name, src in job.outputs.items():
                matches = sorted(Path(src).parent.glob(Path(src).name), key=lambda f: f.stat().st_mtime)
                shutil.copy(matches[-1], self.state / "results" / res_name)  # newest: a timed-out try may have left one
                self.finished.append(res_name)
            (self.state / "done" / name).touch()
            (self.state / "warm").touch()
            self.fresh = False
            self.log(f"done {name}")

    def _needed(self, job: Job, alone: bool = False) -> float:
        """The job's expected run time [s] now: scaled for sharing unless it runs alone, plus compiling."""
        scale = 1.0 if job.exclusive or alone else self.args.parallel_slowdown
        return job.est_s * scale + (COMPILE_S if self.fresh else 0.0)

    def _estimate(self, job: Job, alone: bool = False) -> float | None:
        """``_needed``, or None if that does not fit the time left."""
        est = self._needed(job, alone)
        return est if est <= self.stop_at - time.monotonic() else None

    def _ready(self, job: Job) -> bool:
        return all(self.is_done(a) for a in job.after) and not (job.exclusive and self.running)

    def start_ready(self, pending: list[Job]) -> bool:
        """Start what is ready and fits; returns whether anything started (or the selection was made).

        With ``--parallel`` > 1, when nothing of this queue runs and nothing fits at the shared estimate, the
        first ready job that fits at its unshared one (e.g. after a fresh machine's warm-up) starts alone."""
        started = False
        for job in pending:
            if self.stopped or any(j.exclusive for j, _, _ in self.running.values()) \
                    or len(self.running) >= self.args.parallel:
                break
            if not self._ready(job):
                continue
            est = self._estimate(job)
            if est is None:
                if job.name not in self.announced:
                    self.log(f"skip: {job.name} needs ~{self._needed(job):.0f} s, "
                             f"{self.stop_at - time.monotonic():.0f} s left")
                    self.announced.add(job.name)
                continue
            if job.name == "select":
                select(self.args, self.state)
                (self.state / "done" / "select").touch()
                self.log(f"select: {(self.state / 'select.json').read_text()}")
                return True  # the plan changes with the selection
            self._start(job, est)
            started = True
        if not started and not self.running and not self.stopped and self.args.parallel > 1:
            for job in pending:
                est = self._estimate(job, alone=True) if self._ready(job) and job.name != "select" else None
                if est is not None:
                    self.log(f"{job.name} fits only alone: nothing starts beside it")
                    self._start(replace(job, exclusive=True), est)
                    return True
        return started

    def _start(self, job: Job, est: float) -> None:
        self.log(f"start {job.name} (est {est:.0f} s)")
        result: list = []
        thread = threading.Thread(target=lambda j=job, r=result: r.extend(_run_job(j, self.stop_at,
                                                                                  self.state / "joblogs")))
        thread.start()
        self.running[job.name] = (job, thread, result)

    def run(self) -> None:
        self.warm_up()
        while True:
            self.reap()
            pending = [j for j in plan(self.args, self.state) if not self.is_done(j.name)
                       and j.name not in self.running and j.name not in self.failed]
            if not pending and not self.running:
                self.log("queue empty")
                return
            started = self.start_ready(pending)
            if not self.running and not started:
                self.log("stop: nothing else fits or is ready")
                return
            if not started:
                time.sleep(0.5)

    def write_outputs(self, out: Path) -> None:
        """``out/results.tar.gz`` (this call's result files and the selection) and ``out/queue.log``."""
        out.mkdir(parents=True, exist_ok=True)
        if self.finished or (self.state / "select.json").exists():
            with tarfile.open(out / "results.tar.gz", "w:gz") as tar:
                for name in self.finished:
                    tar.add(self.state / "results" / name, arcname=name)
                if (self.state / "select.json").exists():
                    tar.add(self.state / "select.json", arcname="select.json")
        (out / "queue.log").write_text("\n".join(self.log_lines) + "\n")


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    state = Path(args.state)
    for sub in ("done", "results", "joblogs"):
        (state / sub).mkdir(parents=True, exist_ok=True)
    if args.list:
        for job in plan(args, state):
            mark = "done" if (state / "done" / job.name).exists() else "skip" if _skipped(args, job.name) else ""
            print(f"{job.name:36s} {job.est_s:6.0f} s  {mark}")
        return
    scheduler = Scheduler(args, state)
    scheduler.run()
    scheduler.write_outputs(Path(args.out))


if __name__ == "__main__":
    main()
