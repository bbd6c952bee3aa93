"""Where a training iteration's time goes: one rsl_rl ``OnPolicyRunner`` iteration split into its parts.

:func:`profile_training` builds the same runner as ``uav-warp-train`` (:func:`rl.training.make_runner`, no log
writer) and runs ``iterations`` timed learning iterations after ``warmup`` untimed ones. Each iteration is the
body of ``OnPolicyRunner.learn`` with a timer around every part:

* ``env_step``: ``env.step`` (physics, reward, resets, observations) for ``num_steps_per_env`` steps;
* ``inference``: ``alg.act`` — the policy and value forward passes of the rollout;
* ``storage``: ``alg.process_env_step`` and the logger's per-step bookkeeping;
* ``returns``: ``alg.compute_returns`` (GAE);
* ``minibatch``: building the update's mini-batches (for recurrent models rsl_rl's trajectory padding);
* ``optimizer``: ``optimizer.step`` (gradient clipping is inside ``forward_backward``);
* ``forward_backward``: the rest of ``alg.update`` — re-evaluating the mini-batches, the losses, ``backward``;
* ``logging``: ``logger.log``.

With ``graph_update`` (:mod:`rl.graph_update`) each mini-batch step is one graph replay: the whole update is then
``forward_backward``.

On CUDA every timer synchronises the device, which costs a little time of its own; the ``total`` column is the
sum, and ``env_steps_per_s`` is ``num_envs * num_steps_per_env / total``.
"""

from __future__ import annotations

import contextlib
import copy
import io
import statistics
import time
from typing import Any

import torch

import rl.recurrent_batches as rb

PARTS = ("env_step", "inference", "storage", "returns", "minibatch", "forward_backward", "optimizer", "logging")


class _Clock:
    def __init__(self, device: torch.device):
        self.device = device
        self.t = dict.fromkeys(PARTS, 0.0)

    def sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    @contextlib.contextmanager
    def part(self, name: str):
        self.sync()
        t0 = time.perf_counter()
        yield
        self.sync()
        self.t[name] += time.perf_counter() - t0


def _timed_generator(gen, clock: _Clock):
    """Yield the mini-batches of ``gen`` with the time spent producing them on ``clock``'s ``minibatch``."""
    while True:
        with clock.part("minibatch"):
            try:
                batch = next(gen)
            except StopIteration:
                return
        yield batch


def _rollout(runner, obs, clock: _Clock):
    """One rollout of ``runner`` into its storage, returns computed (the first half of ``OnPolicyRunner.learn``'s
    iteration), timed part by part; returns the last observation."""
    alg, env = runner.alg, runner.env
    with torch.inference_mode():
        for _ in range(runner.cfg["num_steps_per_env"]):
            with clock.part("inference"):
                actions = alg.act(obs)
            with clock.part("env_step"):
                obs, rewards, dones, extras = env.step(actions.to(env.device))
            with clock.part("storage"):
                obs, rewards, dones = obs.to(runner.device), rewards.to(runner.device), dones.to(runner.device)
                alg.process_env_step(obs, rewards, dones, extras)
                runner.logger.process_env_step(rewards, dones, extras, None)
        with clock.part("returns"):
            alg.compute_returns(obs)
    return obs


def _iteration(runner, obs, clock: _Clock):
    """One learning iteration of ``runner`` (the body of ``OnPolicyRunner.learn``), timed part by part."""
    alg = runner.alg
    obs = _rollout(runner, obs, clock)
    update_t0 = dict(clock.t)
    clock.sync()
    t0 = time.perf_counter()
    loss_dict = alg.update()
    clock.sync()
    spent = time.perf_counter() - t0
    inner = sum(clock.t[k] - update_t0[k] for k in ("minibatch", "optimizer"))
    clock.t["forward_backward"] += spent - inner
    with clock.part("logging"), contextlib.redirect_stdout(io.StringIO()):
        runner.logger.log(it=runner.current_learning_iteration, start_it=0, total_it=1, collect_time=1.0,
                          learn_time=1.0, loss_dict=loss_dict, learning_rate=alg.learning_rate,
                          action_std=alg.get_policy().output_std, rnd_weight=None)
    runner.current_learning_iteration += 1
    return obs


def _build(algo: str, num_envs: int, device: str, scenario: str, seed: int, iterations: int,
           agent_overrides: dict[str, Any] | None):
    from rl.training import TrainOptions, make_runner, seed_everything

    opts = TrainOptions(num_envs=num_envs, algo=algo, scenario=scenario, max_iterations=iterations, seed=seed,
                        device=device, agent_overrides=dict(agent_overrides or {}))
    seed_everything(seed)
    with contextlib.redirect_stdout(io.StringIO()):  # the runner prints its models
        return make_runner(opts, log_dir=None)


def _flat_params(alg) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in [*alg.actor.parameters(), *alg.critic.parameters()]])


def compare_update_engines(algo: str, num_envs: int, device: str, scenario: str = "mdp", seed: int = 0,
                           agent_overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """One policy update of the same rollout from the same state (after one full iteration, so that Adam has
    moments) by the eager engine and by ``graph_update`` (:mod:`rl.graph_update`; on CUDA its first update warms
    up, captures and replays). RPO's mean shift is off (``rpo_alpha`` 0: its random draws differ between the
    engines) and cuDNN's TF32 too (the eager LSTM would otherwise round its products to 10 bits). Returns the
    largest parameter difference relative to the largest parameter step, and both engines' losses and learning
    rates."""
    from rl.recipes import merge

    over = {**(agent_overrides or {}), "graph_update": False, "graph_act": False}  # the eager engine first
    if algo != "ppo":
        over = merge(over, {"algorithm": {"rpo_alpha": 0.0}})
    tf32 = torch.backends.cudnn.allow_tf32
    torch.backends.cudnn.allow_tf32 = False
    try:
        runner, _, _ = _build(algo, num_envs, device, scenario, seed, 2, over)
        alg, clock = runner.alg, _Clock(torch.device("cpu"))  # no timing
        alg.train_mode()
        obs = _rollout(runner, runner.env.get_observations().to(runner.device), clock)
        alg.update()
        _rollout(runner, obs, clock)
        start = {"actor": copy.deepcopy(alg.actor.state_dict()), "critic": copy.deepcopy(alg.critic.state_dict()),
                 "optimizer": copy.deepcopy(alg.optimizer.state_dict()), "lr": alg.learning_rate}
        p0 = _flat_params(alg).clone()
        out = {}
        for engine in ("eager", "graph"):
            if engine == "graph":  # the same state again; the storage still holds the rollout (clear() rewinds only)
                alg.actor.load_state_dict(start["actor"])
                alg.critic.load_state_dict(start["critic"])
                alg.optimizer.load_state_dict(copy.deepcopy(start["optimizer"]))
                alg.learning_rate = start["lr"]
                alg.enable_graph_update()
            torch.manual_seed(seed)
            losses = alg.update()
            out[engine] = {"params": _flat_params(alg).clone(), "losses": losses, "lr": alg.learning_rate}
    finally:
        torch.backends.cudnn.allow_tf32 = tf32
    step = float((out["eager"]["params"] - p0).abs().max())
    diff = float((out["graph"]["params"] - out["eager"]["params"]).abs().max())
    return {"algo": algo, "num_envs": num_envs, "max_abs_param_step": step, "max_abs_param_diff": diff,
            "relative_diff": diff / step if step > 0 else None,
            **{f"{e}_losses": out[e]["losses"] for e in out}, **{f"{e}_learning_rate": out[e]["lr"] for e in out}}


def profile_training(algo: str, num_envs: int, device: str, iterations: int = 3, warmup: int = 1,
                     scenario: str = "mdp", seed: int = 0, agent_overrides: dict[str, Any] | None = None,
                     label: str = "") -> dict[str, Any]:
    """Median seconds per part of a learning iteration of ``algo`` at ``num_envs`` envs (see the module
    docstring); returns a row with ``<part>_ms``, ``total_ms``, ``env_steps_per_s`` and the share of each part.
    ``agent_overrides`` (``make_agent_cfg`` overrides, e.g. the speed options) are recorded in the row with
    ``label`` (shown in the table)."""
    runner, env, agent_cfg = _build(algo, num_envs, device, scenario, seed, iterations + warmup, agent_overrides)
    dev = torch.device(device)
    clock = _Clock(dev)
    alg = runner.alg
    graph = getattr(alg, "graph", None) is not None  # one graph replay per mini-batch: no parts to time apart
    if not graph:
        for name in ("recurrent_mini_batch_generator", "mini_batch_generator"):
            original = getattr(alg.storage, name)
            setattr(alg.storage, name, lambda *a, _f=original, **k: _timed_generator(_f(*a, **k), clock))
        step = alg.optimizer.step

        def timed_step(*a, **k):
            with clock.part("optimizer"):
                return step(*a, **k)

        alg.optimizer.step = timed_step
    once = rb.recurrent_batches_once
    rb.recurrent_batches_once = lambda *a, **k: _timed_generator(once(*a, **k), clock)
    obs = runner.env.get_observations().to(runner.device)
    alg.train_mode()
    runs = []
    try:
        for i in range(warmup + iterations):
            clock.t = dict.fromkeys(PARTS, 0.0)
            obs = _iteration(runner, obs, clock)
            if i >= warmup:
                runs.append(dict(clock.t))
    finally:
        rb.recurrent_batches_once = once
    med = {k: statistics.median(r[k] for r in runs) for k in PARTS}
    total = sum(med.values())
    steps = num_envs * agent_cfg["num_steps_per_env"]
    row: dict[str, Any] = {"algo": algo, "num_envs": num_envs, "num_steps_per_env": agent_cfg["num_steps_per_env"],
                           "iterations": iterations, "agent_overrides": dict(agent_overrides or {}),
                           "label": label}
    row.update({f"{k}_ms": 1e3 * v for k, v in med.items()})
    row["total_ms"] = 1e3 * total
    row["env_steps_per_s"] = steps / total
    row["share"] = {k: med[k] / total for k in PARTS}
    return row


def markdown(rows: list[dict[str, Any]]) -> str:
    """The profile rows as a Markdown table (ms per iteration, and the share of the iteration)."""
    head = "| algo | envs | " + " | ".join(PARTS) + " | total [ms] | env-steps/s |"
    lines = [head, "|---|---:|" + "---:|" * (len(PARTS) + 2)]
    for r in rows:
        cells = [f"{r[f'{k}_ms']:.0f} ({100 * r['share'][k]:.0f} %)" for k in PARTS]
        name = r["algo"] + (f" ({r['label']})" if r.get("label") else "")
        lines.append(f"| {name} | {r['num_envs']} | " + " | ".join(cells) +
                     f" | {r['total_ms']:.0f} | {r['env_steps_per_s']:.3g} |")
    return "\n".join(lines) + "\n"


__all__ = ["PARTS", "compare_update_engines", "markdown", "profile_training"]
