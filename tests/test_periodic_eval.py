"""Held-out evaluation during training (``uav-warp-train --eval_every``, :mod:`rl.periodic_eval`)."""

from __future__ import annotations

import json
import os
import shutil
import time

import pytest
import torch

from rl import evaluate as rl_evaluate
from rl import training
from rl.checkpoint import load_checkpoint, read_checkpoint_file
from rl.cli import train
from rl.periodic_eval import EvalCfg, PeriodicEvaluator
from helpers import PAPER_RUN

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EPISODE_S = 6.0
SCENARIOS = ["mdp", "flicker_0.3"]

pytestmark = pytest.mark.usefixtures("single_torch_thread")


def _argv(log_dir, iterations: int = 2, evaluate: bool = True, extra=()) -> list[str]:
    argv = [*PAPER_RUN, "--num_envs", "32", "--algo", "rpo_full", "--max_iterations", str(iterations), "--seed", "0",
            "--device", "cpu", "--episode_length_s", str(EPISODE_S), "--log_dir", str(log_dir),
            "--init_from", os.path.join(ROOT, "checkpoints", "rpo_full_mdp.pt"), *extra]
    if evaluate:
        argv += ["--eval_every", "1", "--eval_trials", "8", "--eval_scenarios", ",".join(SCENARIOS),
                 "--eval_metric", "safe_landings"]
    return argv


@pytest.fixture(scope="module")
def evaluated_run(tmp_path_factory):
    """A landing policy fine-tuned for 2 iterations with an evaluation after each, and the same run without; both
    save a training checkpoint every iteration (so that a test can resume the first)."""
    root = tmp_path_factory.mktemp("periodic_eval")
    save = ["--agent", "save_interval=1"]
    with_eval, _ = training.train(train.parse_args(_argv(root / "with", extra=save)))
    without, _ = training.train(train.parse_args(_argv(root / "without", evaluate=False, extra=save)))
    return with_eval, without


def _replay(path: str) -> dict:
    return rl_evaluate.evaluate(path, SCENARIOS, trials=8, seed=11, device="cpu", log=lambda m: None)["scenarios"]


@pytest.mark.slow
def test_each_evaluation_is_what_play_reports_for_that_iteration(evaluated_run):
    """The last evaluation is play's result for the run's final policy, metric for metric; policy_best.pt is the
    record with the most safe landings (later on ties) and replays to exactly that record."""
    summary, _ = evaluated_run
    ev = summary["evaluation"]
    records = ev["records"]
    assert [r["iteration"] for r in records] == [0, 1]
    assert json.load(open(os.path.join(summary["log_dir"], "evaluations.json"))) == json.loads(json.dumps(ev))
    assert _replay(summary["small_checkpoint"]) == json.loads(json.dumps(records[-1]["per_scenario"]))
    for r in records:
        assert r["successes"] == sum(p["successes"] for p in r["per_scenario"].values())
        assert r["safe_landings"] == sum(p["safe_landings"] for p in r["per_scenario"].values())
        assert r["trials"] == 8 * len(SCENARIOS) and r["env_steps"] == 32 * 16 * (r["iteration"] + 1)
    assert sum(r["successes"] for r in records) > 0  # a landing policy: the check compares real landings
    best = max(reversed(records), key=lambda r: r["safe_landings"])
    assert ev["best_iteration"] == best["iteration"]
    kept = load_checkpoint(os.path.join(summary["log_dir"], "policy_best.pt"))
    assert kept["iter"] == best["iteration"]
    assert _replay(os.path.join(summary["log_dir"], "policy_best.pt")) == json.loads(json.dumps(best["per_scenario"]))
    assert 0.0 < records[0]["train_time_s"] < records[1]["train_time_s"] and ev["eval_time_s"] > 0.0
    assert records[0]["unix_time"] < records[1]["unix_time"] <= time.time()
    first = next((r for r in records if all(p["success_rate"] >= 0.98 for p in r["per_scenario"].values())), None)
    assert ev["first_reached_iteration"] == (None if first is None else first["iteration"])


@pytest.mark.slow
def test_evaluations_change_nothing_in_the_training(evaluated_run):
    """The run with evaluations ends with bit-identical weights and the same training statistics."""
    with_eval, without = evaluated_run
    a = read_checkpoint_file(with_eval["small_checkpoint"])
    b = read_checkpoint_file(without["small_checkpoint"])
    for key in ("actor_state_dict", "critic_state_dict"):
        assert all(torch.equal(a[key][k], b[key][k]) for k in a[key])
    assert with_eval["mean_step_reward_last"] == without["mean_step_reward_last"]
    assert without["evaluation"] is None


@pytest.mark.slow
def test_background_evaluations_record_what_in_process_ones_do(evaluated_run, tmp_path):
    """--eval_background on (a worker process): the same records, the same policy_best.pt, the same training."""
    foreground, _ = evaluated_run
    summary, _ = training.train(train.parse_args(_argv(tmp_path / "bg", extra=["--agent", "save_interval=1",
                                                                                "--eval_background", "on"])))
    ev, ref = summary["evaluation"], foreground["evaluation"]
    assert ev["background"] is True and ref["background"] is False
    times = ("train_time_s", "eval_time_s", "unix_time")
    strip = lambda rs: [{k: v for k, v in r.items() if k not in times} for r in rs]  # noqa: E731
    assert strip(ev["records"]) == strip(json.loads(json.dumps(ref["records"])))
    assert ev["best_iteration"] == ref["best_iteration"] and ev["wait_time_s"] > 0.0 and ev["eval_time_s"] > 0.0
    for run in (summary, foreground):  # the file holds the run's final totals, the last wait included
        saved = json.load(open(os.path.join(run["log_dir"], "evaluations.json")))
        assert {k: saved[k] for k in ("wait_time_s", "eval_time_s", "background")} == \
            {k: run["evaluation"][k] for k in ("wait_time_s", "eval_time_s", "background")}
    for name in ("policy_best.pt", "policy_small.pt"):
        a = read_checkpoint_file(os.path.join(summary["log_dir"], name))
        b = read_checkpoint_file(os.path.join(foreground["log_dir"], name))
        assert a["iter"] == b["iter"]
        for key in ("actor_state_dict", "critic_state_dict"):
            assert all(torch.equal(a[key][k], b[key][k]) for k in a[key])
    assert "background" not in json.load(open(os.path.join(foreground["log_dir"], "params", "evaluation.json")))


def test_a_failed_background_evaluation_raises_with_the_workers_traceback():
    """The worker's loop (run here in-process) reports a failed evaluation with its traceback and stops; the learning
    loop's side raises it naming the iteration."""
    import queue

    from rl.eval_worker import EvalWorker, EvalWorkerError, serve

    jobs, results = queue.Queue(), queue.Queue()
    for job in ((7, {"kind": "memory", "path": "<broken>", "actor_state_dict": {}, "critic_state_dict": {},
                     "agent_cfg": {}, "env_cfg": {}, "iter": 7}), None):
        jobs.put(job)
    serve(jobs, results, EvalCfg(every=1, scenarios=("mdp",), trials=2).to_dict(), "cpu", 0)
    status, iteration, message, _ = results.get_nowait()
    assert (status, iteration) == ("error", 7) and "Traceback" in message and results.empty()
    assert jobs.get_nowait() is None  # it stopped at the error, before the next job

    worker = EvalWorker.__new__(EvalWorker)  # the learning loop's side, without a process
    worker._results, worker.pending = queue.Queue(), [7]
    worker.process = type("Done", (), {"is_alive": lambda self: False, "exitcode": 1})()
    worker._results.put((status, iteration, message, 0.0))
    with pytest.raises(EvalWorkerError, match="iteration 7 failed in the worker process:\n(.|\n)*Traceback"):
        worker.results(wait=True)
    worker._results, worker.pending = queue.Queue(), [8]
    with pytest.raises(EvalWorkerError, match="exited \\(code 1\\) with iterations \\[8\\] not evaluated"):
        worker.results(wait=True)


@pytest.mark.slow
def test_a_resumed_run_keeps_its_earlier_evaluations(evaluated_run, tmp_path):
    first, _ = evaluated_run
    log_dir = tmp_path / "run"
    shutil.copytree(first["log_dir"], log_dir)  # resumed in a copy: the other tests read the original
    resumed, _ = training.train(train.parse_args(
        [*PAPER_RUN, "--resume", str(log_dir), "--max_iterations", "1", "--device", "cpu", "--num_envs", "32",
         "--algo", "rpo_full", "--episode_length_s", str(EPISODE_S), "--eval_every", "1", "--eval_trials", "8",
         "--eval_scenarios", ",".join(SCENARIOS), "--eval_metric", "safe_landings"]))
    its = [r["iteration"] for r in resumed["evaluation"]["records"]]
    assert its == [0, 1, 2]
    assert resumed["evaluation"]["records"][:2] == json.loads(json.dumps(first["evaluation"]["records"]))


@pytest.mark.parametrize("argv, option", [
    (["--eval_every", "-1"], "--eval_every"),
    (["--eval_every", "10", "--eval_start", "-1"], "--eval_start"),
    (["--eval_every", "10", "--eval_trials", "0"], "--eval_trials"),
    (["--eval_every", "10", "--eval_metric", "reward"], "--eval_metric"),
    (["--eval_every", "10", "--eval_target", "1.5"], "--eval_target"),
    (["--eval_every", "10", "--eval_scenarios", "fog"], "--eval_scenarios"),
    (["--eval_seed", "3"], "--eval_seed"),
    (["--eval_scenarios", "mdp"], "--eval_scenarios"),
    (["--eval_every", "10", "--eval_background", "auto"], "--eval_background"),
    (["--eval_every", "0", "--eval_background", "on"], "--eval_background"),
])
def test_bad_evaluation_options_name_the_option(capsys, argv, option):
    with pytest.raises(SystemExit) as exc:
        train.parse_args(PAPER_RUN + argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert option in err.strip().splitlines()[-1]


def test_the_background_default_follows_the_device():
    """None (the default): background on a CUDA device, in-process on the CPU; on/off force it; only a set value is
    stored."""
    cfg = EvalCfg(every=50, scenarios=("mdp",))
    assert cfg.background is None and "background" not in cfg.to_dict()
    assert cfg.in_background("cuda:0") and cfg.in_background(torch.device("cuda", 1))
    assert not cfg.in_background("cpu") and not cfg.in_background(torch.device("cpu"))
    for value in (True, False):
        forced = EvalCfg(every=50, scenarios=("mdp",), background=value)
        assert forced.in_background("cpu") is value and forced.in_background("cuda:0") is value
        assert forced.to_dict()["background"] is value
    a = train.parse_args(PAPER_RUN + ["--eval_every", "10"])
    assert a.evaluation.background is None
    off = train.parse_args(PAPER_RUN + ["--eval_every", "10", "--eval_background", "off"])
    assert off.evaluation.background is False


def test_the_evaluated_iterations_are_the_multiples_from_the_start_and_the_last():
    """--eval_every 100 --eval_start 500 in a 1000-iteration run: 500, 600, ..., 900 (the iterations whose
    model_<it>.pt rsl_rl saves) and 999, the last."""
    ev = PeriodicEvaluator.__new__(PeriodicEvaluator)
    ev.cfg, ev.last_iteration = EvalCfg(every=100, start=500, scenarios=("mdp",)), 999
    assert [it for it in range(1000) if ev.due(it)] == [500, 600, 700, 800, 900, 999]


@pytest.mark.slow
def test_kept_validation_envs_fly_the_trials_of_fresh_ones(monkeypatch):
    """A :class:`rl.evaluate.TrialEnvCache` builds each scenario's env once and restores its initial state for the
    next evaluation: a second evaluation through the cache (its envs flown to the end by the first) reports what an
    evaluation on freshly built envs reports, metric for metric and trial for trial."""
    path = os.path.join(ROOT, "checkpoints", "rpo_full_robust.pt")
    built = []
    make = rl_evaluate.make_env
    monkeypatch.setattr(rl_evaluate, "make_env", lambda **kw: built.append(kw["scenario"]) or make(**kw))
    kwargs = dict(trials=4, seed=11, device="cpu", log=lambda m: None, env_overrides={"episode_length_s": EPISODE_S})
    fresh_rows, cached_rows = {}, {}
    fresh = rl_evaluate.evaluate(path, SCENARIOS, per_trial=fresh_rows, **kwargs)
    cache = rl_evaluate.TrialEnvCache()
    rl_evaluate.evaluate(path, SCENARIOS, env_cache=cache, **kwargs)
    again = rl_evaluate.evaluate(path, SCENARIOS, env_cache=cache, per_trial=cached_rows, **kwargs)
    assert built == SCENARIOS * 2 and len(cache) == len(SCENARIOS)  # fresh: once each; the cache: once each
    dump = lambda r: json.dumps(r, sort_keys=True, default=str)  # noqa: E731
    assert dump(again["scenarios"]) == dump(fresh["scenarios"]) and dump(cached_rows) == dump(fresh_rows)
    assert sum(m["successes"] for m in fresh["scenarios"].values()) > 0  # trials that land, not idle ones
    other = rl_evaluate.evaluate(path, SCENARIOS, env_cache=cache, **{**kwargs, "seed": 12})
    assert len(cache) == 2 * len(SCENARIOS) and dump(other["scenarios"]) != dump(fresh["scenarios"])
