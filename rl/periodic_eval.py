"""Held-out evaluation during training: the current policy on validation trials every N iterations.

With ``uav-warp-train --eval_every N`` the actor is evaluated after the update of every iteration that is a
multiple of N (from ``--eval_start`` on; the iterations whose ``model_<it>.pt`` rsl_rl saves when N is a multiple
of its ``save_interval``) and of the last one, on held-out trials of a *validation* seed (default 11; the
published tables use test seeds 1 and 2), exactly as ``uav-warp-play`` evaluates a checkpoint of that iteration
(:func:`rl.evaluate.evaluate` on a copy of the weights: deterministic mean action, the run's env configuration,
``trials`` envs per scenario, every trial's first episode). Nothing of the training changes: the copy has its own
recurrent state, the evaluation envs are separate, and torch's random state is restored afterwards, so a run with
evaluations takes the same training steps as one without. The validation envs are built at the first evaluation
and restored to their initial state for every later one (:class:`rl.evaluate.TrialEnvCache`): every evaluation flies
the same trials, without building them again.

With ``EvalCfg.background`` (by default on a CUDA device; ``--eval_background on|off``) the evaluations run in a
process of their own (:class:`rl.eval_worker.EvalWorker`): the learning loop hands over a CPU copy of the weights
and goes on, each result is recorded (and ``policy_best.pt`` written from the copy) when it comes back, and the
run's last iteration waits for all of them. The records are the same as in-process evaluations give; only the times
differ.

Per evaluation the run records (``evaluations.json`` in the log dir, the summary's ``evaluation`` entry, and
TensorBoard ``Eval/<scenario>/success_rate``, ``Eval/<scenario>/safe_landing_rate``, ``Eval/successes``,
``Eval/safe_landings``):

* ``iteration``, ``env_steps`` (training env steps so far);
* ``train_time_s``: wall time since the start of this process's learning loop (after any behaviour cloning)
  *without* the time the loop spent on evaluations — the time a run without them would have taken to get there
  (rsl_rl's console "learning time" of an evaluated iteration includes an in-process evaluation);
* ``eval_time_s``: the evaluation's own wall time (in the worker, for a background one);
* ``unix_time``: the wall clock (seconds since the epoch) when the evaluation and any ``policy_best.pt`` it
  wrote were done — the time from a command's start to its pick is this minus the command's start;
* per scenario every metric ``uav-warp-play`` reports (``play.json``: landings, safe landings, failure modes,
  touchdown speed, ...), and the paper's landings (``successes``) and ``safe_landings`` summed.

The evaluation with the highest count of ``metric`` summed over the scenarios (the later one on ties, as
:func:`rl.selection.pick`) is kept as the small checkpoint ``policy_best.pt``; ``first_reached`` is the first
evaluation where every scenario's success rate is at least ``target``.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

import torch

from rl.algorithm import UpdateCallback, require_extension_points
from rl.periodic_eval_cfg import EvalCfg  # noqa: F401 - re-exported
from rl.selection import pick
from uav_warp.atomic import write_json

EVALUATIONS_FILE = "evaluations.json"


class PeriodicEvaluator(UpdateCallback):
    """Evaluates ``runner``'s actor after the updates of the iterations :meth:`due` selects (see the module).

    ``start_iteration``: the iteration the coming first update belongs to (0, or the one after a resumed
    checkpoint); ``last_iteration``: the run's final iteration (always evaluated). ``log_dir`` None: nothing is
    written (no ``policy_best.pt``, no file), the records are kept in :attr:`records` only.
    """

    def __init__(self, runner, env, cfg: EvalCfg, start_iteration: int, last_iteration: int,
                 log_dir: str | None, log=print) -> None:
        cfg.validate()
        self.runner, self.env, self.cfg = runner, env, cfg
        self.next_iteration = start_iteration
        self.last_iteration = last_iteration
        self.log_dir = log_dir
        self.log = log
        self.records: list[dict[str, Any]] = self._previous_records(start_iteration)
        self.eval_time_s = 0.0
        self.t_start = time.perf_counter()
        from rl.evaluate import TrialEnvCache

        self.env_cache = TrialEnvCache()
        """The validation envs, built at the first evaluation and restored to their initial state for each later one."""
        self.worker = None
        """The process the evaluations run in with ``cfg.background`` (:class:`rl.eval_worker.EvalWorker`)."""
        self.wait_time_s = 0.0
        """Time the learning loop spent on evaluations: all of it in-process; handing the weights over and waiting
        for the last results in the background."""
        self._submitted: dict[int, dict[str, Any]] = {}  # background: iteration -> what its record needs

    # -- hooking into the run --------------------------------------------------------------------

    def attach(self) -> None:
        """Add this evaluator to the algorithm's update callbacks (the due evaluations follow their iteration's
        update); starts the clock of ``train_time_s``."""
        require_extension_points(self.runner.alg, "--eval_every")
        self.runner.alg.callbacks.append(self)
        self.start_worker()  # if not started yet: it starts up while the first iterations run
        self.t_start = time.perf_counter()

    def start_worker(self, env_cfg: dict[str, Any] | None = None) -> None:
        """With ``cfg.background`` on this run's device, start the worker process (once; nothing otherwise).
        ``env_cfg``: the env config the first evaluation will have (:meth:`first_due`;
        :func:`rl.curriculum.env_cfg_after_update`), from which the worker builds its validation envs at once, so
        that they are ready when the first policy comes (e.g. while a teacher is cloned before the learning loop)."""
        if self.cfg.in_background(self.runner.device) and self.worker is None:
            from rl.eval_worker import EvalWorker

            self.worker = EvalWorker(self.cfg, self.runner.device, env_cfg)

    def on_update_end(self, alg, losses: dict[str, float]) -> None:
        it = self.next_iteration
        self.next_iteration += 1
        if self.worker is None:
            if self.due(it):
                self.evaluate(it)
            return
        t0 = time.perf_counter()
        if self.due(it):
            self.submit(it)
        self._collect(wait=it == self.last_iteration)  # the run's last iteration waits for every result
        self.wait_time_s += time.perf_counter() - t0

    def finish(self, wait: bool = True) -> None:
        """End the run's evaluations: in the background, record the results (``wait``: all submitted; else those
        already back, as an interrupted run does) and stop the worker. Idempotent."""
        if self.worker is not None:
            try:
                t0 = time.perf_counter()
                self._collect(wait=wait)
                self.wait_time_s += time.perf_counter() - t0
                self._write()  # the last wait came after the last record was written
            finally:
                self.worker.close()
                self.worker = None

    def first_due(self) -> int:
        """The first iteration from :attr:`next_iteration` on that :meth:`due` selects."""
        every = self.cfg.every
        first = max(self.next_iteration, self.cfg.start)
        return min(-(-first // every) * every, self.last_iteration)

    def due(self, iteration: int) -> bool:
        if iteration == self.last_iteration:
            return True
        return iteration >= self.cfg.start and iteration % self.cfg.every == 0

    # -- one evaluation --------------------------------------------------------------------------

    def _policy(self, iteration: int) -> dict[str, Any]:
        """The current actor as iteration ``iteration``'s policy, in the form :func:`rl.evaluate.evaluate` takes
        (its state dicts are the live parameters: evaluate copies them, a background submission copies them)."""
        from rl.checkpoint import env_cfg_dict

        alg = self.runner.alg
        return {"kind": "memory", "path": f"<training iteration {iteration}>",
                "actor_state_dict": alg._raw_actor.state_dict(),
                "critic_state_dict": alg._raw_critic.state_dict(),
                "agent_cfg": self.runner.cfg, "env_cfg": env_cfg_dict(self.env), "iter": iteration}

    def _train_time(self, now: float) -> float:
        return now - self.t_start - self.wait_time_s

    def _env_steps(self) -> int:
        return getattr(self.runner.env, "_steps", 0) * self.env.num_envs

    def evaluate(self, iteration: int) -> dict[str, Any]:
        """Evaluate the current actor as iteration ``iteration``'s policy in this process; record, log and keep
        the best."""
        from rl.evaluate import evaluate

        t0 = time.perf_counter()
        train_time = self._train_time(t0)
        policy = self._policy(iteration)
        device = torch.device(self.runner.device)
        with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []):
            result = evaluate(policy, list(self.cfg.scenarios), trials=self.cfg.trials, seed=self.cfg.seed,
                              device=str(device), log=lambda msg: None, env_cache=self.env_cache)
        record = self._record(iteration, result, train_time, self._env_steps(), policy)
        seconds = time.perf_counter() - t0
        self.wait_time_s += seconds  # before the record is written: evaluations.json holds it
        self._done(record, seconds)
        return record

    def submit(self, iteration: int) -> None:
        """Hand the current actor to the background worker as iteration ``iteration``'s policy."""
        from rl.eval_worker import cpu_policy

        policy = cpu_policy(self._policy(iteration))
        self.worker.submit(iteration, policy)
        self._submitted[iteration] = {"train_time_s": self._train_time(time.perf_counter()),
                                      "env_steps": self._env_steps(), "policy": policy}

    def _collect(self, wait: bool) -> None:
        """Record the background results that are back (``wait``: all that were submitted)."""
        for iteration, result, seconds in self.worker.results(wait=wait):
            sub = self._submitted.pop(iteration)
            record = self._record(iteration, result, sub["train_time_s"], sub["env_steps"], sub["policy"])
            self._done(record, seconds)

    def _done(self, record: dict[str, Any], seconds: float) -> None:
        """Stamp ``record`` with its evaluation's ``seconds`` and the wall clock, count them, and log it."""
        record["eval_time_s"] = seconds
        record["unix_time"] = time.time()
        self.eval_time_s += seconds
        self._log(record, self.best is record)

    def _record(self, iteration: int, result: dict[str, Any], train_time: float, env_steps: int,
                policy: dict[str, Any]) -> dict[str, Any]:
        """Append the record of ``result`` (:func:`rl.evaluate.evaluate`'s) and keep ``policy`` as
        ``policy_best.pt`` if it is the best so far."""
        per = result["scenarios"]  # per scenario: uav-warp-play's metrics (play.json)
        record = {"iteration": iteration, "env_steps": env_steps, "train_time_s": train_time,
                  "successes": sum(int(p["successes"]) for p in per.values()),
                  "safe_landings": sum(int(p["safe_landings"]) for p in per.values()),
                  "trials": self.cfg.trials * len(per), "per_scenario": per}
        self.records.append(record)
        if self.log_dir is not None and self.best is record:
            from rl.checkpoint import save_small_state

            save_small_state(os.path.join(self.log_dir, "policy_best.pt"), policy["actor_state_dict"],
                             policy["critic_state_dict"], self.runner.cfg, policy["env_cfg"], iteration,
                             infos={"eval": {**self.cfg.to_dict(), "record": record}})
        return record

    @property
    def best(self) -> dict[str, Any] | None:
        """The record with the most ``metric`` (the later one on ties); None before the first evaluation."""
        if not self.records:
            return None
        by_iteration = {r["iteration"]: r for r in self.records}
        return by_iteration[pick({it: r[self.cfg.metric] for it, r in by_iteration.items()})]

    @property
    def first_reached(self) -> dict[str, Any] | None:
        """The first record whose every scenario reached ``target`` success rate; None if none did."""
        for r in self.records:
            if all(p["success_rate"] >= self.cfg.target for p in r["per_scenario"].values()):
                return r
        return None

    def summary(self) -> dict[str, Any]:
        """What the run's summary and ``evaluations.json`` hold."""
        best, first = self.best, self.first_reached
        return {**self.cfg.to_dict(), "records": self.records,
                "best_iteration": None if best is None else best["iteration"],
                "first_reached_iteration": None if first is None else first["iteration"],
                "first_reached_train_time_s": None if first is None else first["train_time_s"],
                "eval_time_s": self.eval_time_s, "background": self.cfg.in_background(self.runner.device),
                "wait_time_s": self.wait_time_s}

    # -- output ----------------------------------------------------------------------------------

    def _log(self, record: dict[str, Any], is_best: bool) -> None:
        it, n = record["iteration"], record["trials"]
        writer = self.runner.logger.writer
        if writer is not None:
            for s, p in record["per_scenario"].items():
                writer.add_scalar(f"Eval/{s}/success_rate", p["success_rate"], it)
                writer.add_scalar(f"Eval/{s}/safe_landing_rate", p["safe_landing_rate"], it)
            writer.add_scalar("Eval/successes", record["successes"], it)
            writer.add_scalar("Eval/safe_landings", record["safe_landings"], it)
        self._write()
        rows = ", ".join(f"{s} {p['successes']}/{p['safe_landings']}" for s, p in record["per_scenario"].items())
        self.log(f"[eval] iteration {it}: landed {record['successes']}/{n}, safe {record['safe_landings']}/{n} "
                 f"({rows}; seed {self.cfg.seed}) after {record['train_time_s']:.1f} s of training"
                 + ("; kept as policy_best.pt" if is_best and self.log_dir is not None else ""))

    def _write(self) -> None:
        """Write :meth:`summary` as ``evaluations.json`` in the log dir (none: nothing)."""
        if self.log_dir is not None and self.records:
            write_json(os.path.join(self.log_dir, EVALUATIONS_FILE), self.summary(), indent=1)

    def _previous_records(self, start_iteration: int) -> list[dict[str, Any]]:
        """A resumed run's earlier records (same log dir and settings), so that best and first stay run-wide."""
        path = os.path.join(self.log_dir, EVALUATIONS_FILE) if self.log_dir else None
        if start_iteration == 0 or path is None or not os.path.exists(path):
            return []
        with open(path) as f:
            old = json.load(f)
        same = all(old.get(k) == v for k, v in self.cfg.to_dict().items() if k not in ("every", "background"))
        return [r for r in old.get("records", []) if r["iteration"] < start_iteration] if same else []


__all__ = ["EVALUATIONS_FILE", "EvalCfg", "PeriodicEvaluator"]
