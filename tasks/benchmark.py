#!/usr/bin/env python
"""Simulator throughput: env-steps/s of the full landing env step vs the number of envs.

For each env count it times, in the same process and on the same device:

* ``env_step``: ``LandingEnv.step`` with random actions (physics substeps + events + reward + resets +
  observations + sensor corruption + the torch-side clones rsl_rl needs), no policy;
* ``physics``: the physics substeps alone (``World.simulate``; captured as a CUDA graph on CUDA);
* ``collide``: the Newton collision pipeline alone, once per substep;
* ``raw_kernel``: the reference ceiling — one fused Warp kernel per substep that integrates the same
  quadrotor rigid bodies (rotor model + gravity + drag + explicit integration, no contact, no platform),
  graph-captured the same way.

Each figure is the median of ``--repeats`` timed runs of ``--steps`` control steps after warm-up.

With more than one scenario (``--scenarios mdp,robust_dr_wind_0-8_latency_0-80ms``), ``env_step`` is also timed
for each further scenario, alternating the timed runs with the first scenario's env so that both see the same
machine state; the row gets ``scenario_step_ms`` and each one's ratio to the first (``scenario_vs_first``).

Run it with ``uav-warp-benchmark`` / ``python tools/benchmark.py`` (:mod:`rl.cli.benchmark`).
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import torch
import warp as wp

from uav_warp.rotors import RotorModel, rotor_wrench_body, step_motors

from .scenarios import make_env


@wp.kernel
def raw_quadrotor_kernel(
    m: RotorModel,
    mass: float,
    inv_inertia: wp.vec3,
    inertia: wp.vec3,
    dt: float,
    actions: wp.array2d[float],
    thrust: wp.array2d[float],
    pos: wp.array[wp.vec3],
    rot: wp.array[wp.quat],
    vel: wp.array[wp.vec3],
    omega: wp.array[wp.vec3],
):
    """Reference ceiling: a complete quadrotor rigid-body substep in one kernel (semi-implicit Euler)."""
    e = wp.tid()
    tm = wp.vec4(m.thrust_max, m.thrust_max, m.thrust_max, m.thrust_max)
    f_b, tau_b = rotor_wrench_body(m, step_motors(actions, thrust, e, tm, m.lag_up, m.lag_down), wp.vec3())
    q = rot[e]
    w_b = omega[e]
    v_b = wp.quat_rotate_inv(q, vel[e])
    f_b = f_b - wp.cw_mul(m.drag_linear, v_b)
    tau_b = tau_b - m.drag_angular * w_b - wp.cross(w_b, wp.cw_mul(inertia, w_b))
    a = wp.quat_rotate(q, f_b) / mass + wp.vec3(0.0, 0.0, -9.81)
    v = vel[e] + a * dt
    w_b = w_b + wp.cw_mul(inv_inertia, tau_b) * dt
    vel[e] = v
    omega[e] = w_b
    pos[e] = pos[e] + v * dt
    q = q * wp.quat(w_b[0] * 0.5 * dt, w_b[1] * 0.5 * dt, w_b[2] * 0.5 * dt, 1.0)
    rot[e] = wp.normalize(q)


def sync_device(device: torch.device | str) -> None:
    """Wait for the work queued on ``device`` (a CUDA device; nothing to wait for on the CPU), before a timer reads."""
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _time(fn, steps: int, repeats: int, device) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` runs of ``steps`` calls."""
    out = []
    for _ in range(repeats):
        sync_device(device)
        t = time.perf_counter()
        for _ in range(steps):
            fn()
        sync_device(device)
        out.append((time.perf_counter() - t) / steps)
    return statistics.median(out)


def _graph_or_eager(fn, device: torch.device):
    if device.type != "cuda":
        return fn
    fn()  # load modules
    with wp.ScopedCapture() as cap:
        fn()
    graph = cap.graph
    return lambda: wp.capture_launch(graph)


def _stepper(scenario: str, num_envs: int, device: torch.device, overrides: dict | None = None):
    """``LandingEnv.step`` of a fresh env of ``scenario`` (with ``LandingEnvCfg`` ``overrides``) with a fixed cycle
    of 16 random action batches."""
    env = make_env(scenario, num_envs=num_envs, device=str(device), seed=0, **(overrides or {}))
    gen = torch.Generator(device=device).manual_seed(0)
    actions = [torch.rand(num_envs, 4, device=device, generator=gen) * 2 - 1 for _ in range(16)]
    k = [0]

    def env_step():
        env.step(actions[k[0] % 16])
        k[0] += 1

    return env, env_step


def bench_one(num_envs: int, device: torch.device, steps: int, warmup: int, repeats: int,
              scenarios: tuple[str, ...] = ("mdp",), compare: tuple[str, dict] | None = None) -> dict:
    """Times one env count. Each scenario after the first, and ``compare`` (a label and ``LandingEnvCfg`` overrides
    of the first scenario), is timed alternately with the first scenario and reported as a ratio to it."""
    env, env_step = _stepper(scenarios[0], num_envs, device)
    for _ in range(warmup):
        env_step()
    t_env = _time(env_step, steps, repeats, device)
    variants = [(s, s, None) for s in scenarios[1:]] + ([(compare[0], scenarios[0], compare[1])] if compare else [])
    extra = {}
    for label, scenario, overrides in variants:
        _, other_step = _stepper(scenario, num_envs, device, overrides)
        for _ in range(warmup):
            other_step()
        base, other = [], []
        for _ in range(repeats):  # alternate: both envs see the same machine state
            base.append(_time(env_step, steps, 1, device))
            other.append(_time(other_step, steps, 1, device))
        extra[label] = (statistics.median(other), statistics.median(base))

    w = env.world
    physics = _graph_or_eager(w.simulate, device)
    for _ in range(warmup):
        physics()
    t_phys = _time(physics, steps, repeats, device)

    def collide():
        for _ in range(w.cfg.substeps):
            w.pipeline.collide(w.state_0, w.contacts)

    collide_fn = _graph_or_eager(collide, device)
    t_coll = _time(collide_fn, steps, repeats, device)

    # raw single-kernel reference on the same airframe and substeps
    wd = w.device
    q = env.cfg.quadrotor
    pos = wp.full(num_envs, wp.vec3(0.0, 0.0, 100.0), dtype=wp.vec3, device=wd)
    rot = wp.full(num_envs, wp.quat_identity(), dtype=wp.quat, device=wd)
    vel = wp.zeros(num_envs, dtype=wp.vec3, device=wd)
    omg = wp.zeros(num_envs, dtype=wp.vec3, device=wd)
    thrust = wp.full((num_envs, 4), q.hover_thrust, dtype=float, device=wd)
    inertia = wp.vec3(*q.inertia)
    inv_inertia = wp.vec3(*(1.0 / i for i in q.inertia))

    def raw():
        for _ in range(w.cfg.substeps):
            wp.launch(raw_quadrotor_kernel, dim=num_envs, device=wd,
                      inputs=[w.rotor_model, q.mass, inv_inertia, inertia, w.cfg.substep_dt, w.actions, thrust,
                              pos, rot, vel, omg])

    raw_fn = _graph_or_eager(raw, device)
    for _ in range(warmup):
        raw_fn()
    t_raw = _time(raw_fn, steps, repeats, device)

    res = {
        "num_envs": num_envs,
        "scenario": scenarios[0],
        "substeps": w.cfg.substeps,
        "solver": w.cfg.solver,
        "env_step_ms": t_env * 1e3,
        "physics_ms": t_phys * 1e3,
        "collide_ms": t_coll * 1e3,
        "raw_kernel_ms": t_raw * 1e3,
        "env_steps_per_s": num_envs / t_env,
        "physics_steps_per_s": num_envs / t_phys,
        "raw_kernel_steps_per_s": num_envs / t_raw,
        "env_vs_raw": t_env / t_raw,
    }
    if extra:
        res["scenario_step_ms"] = {k: v[0] * 1e3 for k, v in extra.items()}
        res["scenario_vs_first"] = {k: v[0] / v[1] for k, v in extra.items()}
    return res


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux) and, where the CPU has them, the bf16 matrix units that
    ``algorithm.use_mixed_precision`` uses on the CPU (``amx_bf16``, ``avx512_bf16``)."""
    name, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name":
                    name = value.strip()
                elif key.strip() == "flags":
                    flags = set(value.split())
                    break
    except OSError:
        pass
    units = [u for u in ("amx_bf16", "avx512_bf16") if u in flags]
    return name + (f"; {', '.join(units)}" if units else "")


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"CPU ({cpu_model()}, {os.cpu_count()} cores)"


def run_benchmark(counts: list[int], device: torch.device, steps: int = 200, warmup: int = 20, repeats: int = 3,
                  log=print, scenarios: tuple[str, ...] = ("mdp",), compare: tuple[str, dict] | None = None) -> dict:
    """:func:`bench_one` for each env count; returns the result dict (device, versions, rows)."""
    wp.config.quiet = True
    rows = []
    for n in counts:
        rows.append(bench_one(n, device, steps, warmup, repeats, tuple(scenarios), compare))
        r = rows[-1]
        log(f"{n:>7} envs: env {r['env_steps_per_s'] / 1e6:8.3f} M/s ({r['env_step_ms']:.3f} ms)  "
            f"physics {r['physics_ms']:.3f} ms  collide {r['collide_ms']:.3f} ms  raw {r['raw_kernel_ms']:.4f} ms")
        for k, ratio in r.get("scenario_vs_first", {}).items():
            log(f"{'':>7}       {k}: {r['scenario_step_ms'][k]:.3f} ms = {ratio:.3f} x {scenarios[0]}")
    return {"device": device_name(device), "torch": torch.__version__, "warp": wp.__version__, "steps": steps,
            "repeats": repeats, "scenarios": list(scenarios), "compare": compare[0] if compare else None,
            "results": rows}


def markdown(result: dict) -> str:
    """The result rows as a Markdown table."""
    lines = ["| envs | env step [ms] | env-steps/s | physics [ms] | collide [ms] | raw kernel [ms] | raw steps/s "
             "| env/raw |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in result["results"]:
        lines.append(f"| {r['num_envs']} | {r['env_step_ms']:.3f} | {r['env_steps_per_s']:.3g} | {r['physics_ms']:.3f} "
                     f"| {r['collide_ms']:.3f} | {r['raw_kernel_ms']:.4f} | {r['raw_kernel_steps_per_s']:.3g} | "
                     f"{r['env_vs_raw']:.0f}x |")
    extra = [k for k in result.get("scenarios", [])[1:]]
    if extra:
        lines += ["", f"| envs | scenario | env step [ms] | vs {result['scenarios'][0]} |", "|---:|---|---:|---:|"]
        for r in result["results"]:
            for k in extra:
                lines.append(f"| {r['num_envs']} | `{k}` | {r['scenario_step_ms'][k]:.3f} | "
                             f"{r['scenario_vs_first'][k]:.3f} |")
    return "\n".join(lines)
