"""A training run's validations in a process of their own, beside the learning loop (``EvalCfg.background``).

:class:`EvalWorker` starts one process (``spawn``: it builds its own CUDA context, Warp and validation envs) that
takes policies from a queue, evaluates each with :func:`rl.evaluate.evaluate` exactly as an in-process validation
does (the same trials of the same seed, on kept envs: :class:`rl.evaluate.TrialEnvCache`) and sends the results
back in the order the policies came. It builds those envs as soon as it starts, from the env config the first
validation will have, so that they are ready by then. The learning loop hands over a CPU copy of the weights and
goes on; a validation costs it the copy, not the flight. On a GPU both processes share the card: the validation's small
envs are launch-bound, and so is much of the training, so they overlap.

Errors in the worker come back as :class:`EvalWorkerError` (with the worker's traceback) at the next
:meth:`EvalWorker.results`; a worker that died without one is reported the same way.
"""

from __future__ import annotations

import queue
import signal
import time
import traceback
from typing import Any

import torch

POLL_S = 1.0
"""Seconds between checks that the worker is alive while waiting for a result."""


class EvalWorkerError(RuntimeError):
    """A validation failed in the worker process (its traceback is the message)."""


def cpu_policy(policy: dict[str, Any]) -> dict[str, Any]:
    """``policy`` (a :func:`rl.checkpoint.load_checkpoint`-style dict) with its state dicts copied to the CPU: the
    learning loop goes on changing the weights it came from."""
    out = dict(policy)
    for key in ("actor_state_dict", "critic_state_dict"):
        if out.get(key) is not None:
            out[key] = {k: v.detach().to("cpu", copy=True) for k, v in out[key].items()}
    return out


def _main(jobs, results, eval_cfg: dict[str, Any], device: str, warp_log_level: int,
          env_cfg: dict[str, Any] | None) -> None:
    """The worker process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the learning loop's: it stops this process
    serve(jobs, results, eval_cfg, device, warp_log_level, env_cfg)


def serve(jobs, results, eval_cfg: dict[str, Any], device: str, warp_log_level: int,
          env_cfg: dict[str, Any] | None = None) -> None:
    """Evaluate each ``(iteration, policy)`` of ``jobs`` until ``None`` comes, putting ``(status, iteration,
    result or traceback, seconds)`` on ``results``; stops at the first error. ``env_cfg``: the env config the
    first policy will come with; its validation envs are built before the first job is taken (a policy with another
    config gets envs of its own)."""
    try:
        import warp as wp

        wp.config.log_level = warp_log_level  # as quiet as the learning loop (rl.console.set_warp_verbosity)
        from rl.evaluate import TrialEnvCache, evaluate

        cache = TrialEnvCache()
        if env_cfg is not None:
            cache.prepare(env_cfg, list(eval_cfg["scenarios"]), eval_cfg["trials"], eval_cfg["seed"], device)
    except BaseException:  # noqa: BLE001 - reported to the learning loop, which raises it
        results.put(("error", None, traceback.format_exc(), 0.0))
        return
    while True:
        job = jobs.get()
        if job is None:
            return
        iteration, policy = job
        t0 = time.perf_counter()
        try:
            result = evaluate(policy, list(eval_cfg["scenarios"]), trials=eval_cfg["trials"], seed=eval_cfg["seed"],
                              device=device, log=lambda msg: None, env_cache=cache)
        except BaseException:  # noqa: BLE001
            results.put(("error", iteration, traceback.format_exc(), time.perf_counter() - t0))
            return
        results.put(("ok", iteration, result, time.perf_counter() - t0))


class EvalWorker:
    """One validation process for a run's :class:`rl.periodic_eval_cfg.EvalCfg` on ``device``."""

    def __init__(self, eval_cfg, device: str, env_cfg: dict[str, Any] | None = None) -> None:
        """Start the process; ``env_cfg``: see :func:`serve` (its envs are built while the learning loop runs)."""
        import warp as wp

        ctx = torch.multiprocessing.get_context("spawn")
        self.jobs = ctx.Queue()
        self._results = ctx.Queue()
        self.pending: list[int] = []
        """Iterations submitted whose result has not come back, oldest first."""
        self.process = ctx.Process(target=_main, args=(self.jobs, self._results, eval_cfg.to_dict(), str(device),
                                                             wp.config.log_level, env_cfg),
                                   name="uav-warp-validation", daemon=True)
        self.process.start()

    def submit(self, iteration: int, policy: dict[str, Any]) -> None:
        """Queue ``policy`` as iteration ``iteration``'s (its tensors on the CPU: :func:`cpu_policy`)."""
        self.jobs.put((iteration, policy))
        self.pending.append(iteration)

    def results(self, wait: bool = False) -> list[tuple[int, dict[str, Any], float]]:
        """The ``(iteration, result, seconds)`` that have come back, in submission order; ``wait``: block until
        every pending one has."""
        out = []
        while self.pending:
            try:
                status, iteration, payload, seconds = self._results.get(timeout=POLL_S) if wait else \
                    self._results.get_nowait()
            except queue.Empty:
                if not self.process.is_alive():
                    raise EvalWorkerError(f"the validation process exited (code {self.process.exitcode}) with "
                                          f"iterations {self.pending} not evaluated") from None
                if wait:
                    continue
                break
            if status == "error":
                self.close()
                what = "the validation process failed to start" if iteration is None else \
                    f"validation of iteration {iteration} failed in the worker process"
                raise EvalWorkerError(f"{what}:\n{payload}")
            self.pending.remove(iteration)
            out.append((iteration, payload, seconds))
        return out

    def close(self) -> None:
        """Stop the process (after the job it is on, if any; at most a few seconds)."""
        if self.process.is_alive():
            self.jobs.put(None)
            self.process.join(timeout=10.0)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join(timeout=5.0)


__all__ = ["EvalWorker", "EvalWorkerError", "cpu_policy", "serve"]
