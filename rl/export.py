"""Export a trained policy for deployment: ONNX and TorchScript of the deterministic actor, plus its contract.

``export_policy(checkpoint, out_dir)`` writes

- ``policy.onnx``: rsl_rl's ONNX module of the actor (``actor.as_onnx()``: observation normaliser folded in,
  deterministic tanh-bounded mean). Recurrent actors take and return their state explicitly:
  ``(obs, h_in, c_in) -> (actions, h_out, c_out)``; MLP actors ``obs -> actions``. The batch dimension is free.
- ``policy.pt``: the same module as TorchScript (traced), with the same inputs and outputs.
- ``contract.json``: what a flight stack must feed and how to read the output — the shape of every input and output
  (``"batch"`` for the free dimension), observation names, order, units, frames and scales (the task's ``policy``
  layout), the quaternion order, the observation frame and how to compute it on a vehicle, the control rate, the
  action-to-thrust map and rotor geometry, the recurrent state (shape, initial value, reset rule), the land
  detector the policy was trained with, and the ``make_env`` options that rebuild its training env
  (docs/deploy.md flies the env from this file alone).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import warnings
from typing import Any

import torch

from rl.checkpoint import build_actor, check_policy_checkpoint
from rl.evaluate import stored_env_overrides
from tasks import LandingEnvCfg
from tasks.observations import policy_layout
from uav_warp.atomic import atomic_path, write_json
from uav_warp.config import apply_overrides

CONTRACT_FORMAT = "uav-warp/policy-contract/1"

HEADING_FRAME = (
    "Inertial, z up: the world frame (ENU; convert NED by x<->y, z -> -z) rotated about z by the UAV's yaw at the "
    "start of the landing attempt, held fixed until the next attempt. With psi0 that yaw: v_obs = Rz(-psi0) v_world, "
    "d_obs = Rz(-psi0) (p_target - p_uav), q_obs = q_z(-psi0) * q_world_body (x, y, z, w), sign flipped so that "
    "w >= 0. At the start of an attempt the observed yaw is 0.")
WORLD_FRAME = "The simulation's world frame (inertial, z up, ENU); no rotation."


def training_env_overrides(checkpoint: dict) -> dict[str, Any]:
    """The env overrides that rebuild the checkpoint's training env (defaults for fields an older file lacks), as
    the evaluator rebuilds it (:func:`rl.evaluate.stored_env_overrides`)."""
    return stored_env_overrides(checkpoint.get("env_cfg"), log=lambda msg: None)


def _training_cfg(checkpoint: dict, overrides: dict[str, Any]) -> LandingEnvCfg:
    """The checkpoint's training env config: its scenario (the sensor faults, wind, airframe draws) under its
    overrides, and the sensor, wind and airframe settings it stored (a recipe can widen a scenario's range, e.g. the
    allweather recipe's mass 0.7-1.3 on ``dr``)."""
    from tasks.scenarios import make_env_cfg

    stored = checkpoint.get("env_cfg") or {}
    cfg = make_env_cfg(scenario=stored.get("scenario") or "mdp", num_envs=1, seed=0, **overrides)
    trained = {k: stored[k] for k in ("sensors", "wind", "dynamics") if isinstance(stored.get(k), dict)}
    return apply_overrides(cfg, trained) if trained else cfg


def training_envelope(cfg: LandingEnvCfg) -> dict[str, Any]:
    """The conditions a policy trained in ``cfg`` met, each drawn per env at every episode start: sensor faults, rates
    and latency, wind, and the airframe's randomisation (``None`` where that part was off). Ranges are ``[lo, hi]``."""
    s, w, d = cfg.sensors, cfg.wind, cfg.dynamics
    flicker = list(s.flicker_p_range) if s.flicker_p_range is not None else [s.flicker_p, s.flicker_p]
    noise = list(s.noise_s_range) if s.noise_s_range is not None else [s.noise_s, s.noise_s]
    wind = None
    if max(w.speed) > 0.0 or w.gust_std > 0.0:
        wind = {"mean_speed_mps": list(w.speed), "gust_std_mps": w.gust_std,
                "gust_vertical_ratio": w.gust_vertical_ratio, "gust_tau_s": w.gust_tau,
                "direction": "uniform in the horizontal plane, drawn per episode"}
    airframe = None
    if d.enabled:
        airframe = {"mass_scale": list(d.mass_scale), "inertia_scale": list(d.inertia_scale),
                    "rotor_thrust_scale": list(d.thrust_scale), "motor_time_constant_scale": list(d.motor_tau_scale),
                    "drag_scale": list(d.drag_scale), "com_offset_max_m": list(d.com_offset)}
    return {
        "scenario": cfg.scenario,
        "flicker_probability": flicker, "flicker_sync": s.flicker_sync,
        "noise_ratio": noise, "noise_ramp_steps": s.noise_ramp_steps,
        "sensor_rates_hz": list(s.rate_range) if s.sensor_rates else None,
        "latency_ms": list(s.latency_ms),
        "wind": wind,
        "airframe_randomisation": airframe,
        "note": "what the policy was trained under; conditions outside these ranges were not trained for "
                "(docs/results.md measures some of them)",
    }


def contract(checkpoint: dict, cfg: LandingEnvCfg, module, env_overrides: dict[str, Any] | None = None
             ) -> dict[str, Any]:
    """The deployment contract (see the module docstring) of a loaded checkpoint; ``env_overrides``: the
    ``make_env`` options that rebuild its training env (default: from the checkpoint)."""
    layout = policy_layout(cfg)
    q = cfg.quadrotor
    recurrent = bool(getattr(module, "is_recurrent", False))
    state = None
    shapes: dict[str, list] = {module.input_names[0]: ["batch", layout.dim], module.output_names[0]: ["batch", 4]}
    if recurrent:
        shape = [module.num_layers, "batch", module.hidden_size]
        state = {"names": module.input_names[1:], "outputs": module.output_names[1:], "shape": shape,
                 "dtype": "float32", "initial": "zeros",
                 "reset": "set to zeros at the start of every landing attempt (the policy was trained so); carry "
                          "each output into the next step's input of the same position"}
        shapes.update({n: shape for n in module.input_names[1:] + module.output_names[1:]})
    overrides = training_env_overrides(checkpoint) if env_overrides is None else env_overrides
    land = cfg.land_detect
    landing_detection = None
    if land.enabled:
        landing_detection = {
            "settle_time_s": land.settle_time, "settle_speed_mps": land.settle_speed,
            "rule": "the flight stack disarms (zero thrust) once the UAV has been on the deck, slower than "
                    "settle_speed relative to it, for settle_time without a break; the policy was trained with "
                    "this cut-off and does not hold the UAV down itself",
            "episode_ends_at_disarm": land.end_episode,
        }
    return {
        "format": CONTRACT_FORMAT,
        "checkpoint": {"path": checkpoint["path"], "sha256": _sha256(checkpoint["path"]),
                       "algo": checkpoint["agent_cfg"].get("algo"), "scenario": (checkpoint.get("env_cfg") or {}).get(
                           "scenario"), "iteration": checkpoint["iter"]},
        "inputs": module.input_names,
        "outputs": module.output_names,
        "shapes": shapes,
        "observation": {
            "dim": layout.dim,
            "terms": [{"name": t.name, "slice": [t.start, t.stop], "frame": t.frame, "unit": t.unit,
                       "scale": t.scale, "description": t.description} for t in layout.terms],
            "value": "physical value (unit) * scale, in this order, float32",
            "frames": {"obs": HEADING_FRAME if cfg.obs_frame == "heading" else WORLD_FRAME,
                       "body": "UAV body frame FLU (x forward, y left, z up), origin at the centre of mass"},
            "obs_frame": cfg.obs_frame,
            "quaternion_order": "x, y, z, w (w >= 0)",
            "target": "the deck target: where the UAV's body origin sits when it rests at the deck centre "
                      f"(deck top + {q.gear_height} m)",
            "dropped_frame": "a missing measurement is fed as the all-zero 13-vector (the flicker model)",
        },
        "action": {
            "dim": 4, "range": [-1.0, 1.0],
            "thrust": f"T_i = (clip(a_i, -1, 1) + 1) / 2 * T_max with T_max = {q.thrust_max} N (per rotor)",
            "thrust_max_N": q.thrust_max, "hover_action": q.hover_action,
            "rotors": [{"index": i + 1, "position_body_m": list(p), "spin": s}
                       for i, (p, s) in enumerate(zip(q.rotor_positions(), q.spin))],
            "rotor_order": "1 front-right, 2 front-left, 3 rear-left, 4 rear-right (body FLU); spin +1 = "
                           "counter-clockwise seen from above",
            "motor_time_constants_s": {"up": q.tau_up, "down": q.tau_down},
        },
        "control_rate_hz": 1.0 / cfg.sim.dt,
        "env": {
            "make_env_overrides": json.loads(json.dumps(overrides, default=list)),
            "episode_length_s": cfg.episode_length_s,
            "obs_frame": cfg.obs_frame,
            "land_detect": dataclasses.asdict(cfg.land_detect),
            "note": "tasks.make_env(scenario, num_envs, **make_env_overrides) builds the simulator as the policy was "
                    "trained (the scenario sets the sensor faults); the land detector, if enabled, is part of what "
                    "the policy expects",
        },
        "landing_detection": landing_detection,
        "training_envelope": training_envelope(_training_cfg(checkpoint, overrides)),
        "recurrent_state": state,
        "airframe": {"mass_kg": q.mass, "inertia_kg_m2": list(q.inertia), "arm_length_m": q.arm_length},
    }


def _sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def export_module(checkpoint: dict, overrides: dict[str, Any]) -> torch.nn.Module:
    """rsl_rl's ONNX-ready module of the checkpoint's actor (CPU, eval mode); ``overrides`` rebuild its env."""
    from tasks import make_env

    env = make_env("mdp", num_envs=1, device="cpu", **overrides)
    actor = build_actor(checkpoint["agent_cfg"], env.get_observations(), env.num_actions, "cpu",
                        checkpoint["actor_state_dict"])
    module = actor.as_onnx(verbose=False)
    module.to("cpu").eval()
    return module


def export_policy(checkpoint_path: str, out_dir: str) -> dict[str, str]:
    """Write ``policy.onnx``, ``policy.pt`` and ``contract.json`` for a checkpoint into ``out_dir``; returns paths."""
    ckpt = check_policy_checkpoint(checkpoint_path)
    overrides = training_env_overrides(ckpt)
    cfg = apply_overrides(LandingEnvCfg(), overrides)
    module = export_module(ckpt, overrides)
    dummy = module.get_dummy_inputs()
    names_in, names_out = list(module.input_names), list(module.output_names)
    batch = {n: {0: "batch"} for n in names_in[:1] + names_out[:1]}
    batch.update({n: {1: "batch"} for n in names_in[1:] + names_out[1:]})
    paths = {"onnx": os.path.join(out_dir, "policy.onnx"), "torchscript": os.path.join(out_dir, "policy.pt"),
             "contract": os.path.join(out_dir, "contract.json")}
    with atomic_path(paths["onnx"]) as tmp, warnings.catch_warnings():
        # the LSTM's state is an explicit input and output (h0/c0 given), which is what torch's batch-size warning
        # asks for; the tracer's notes on the LSTM's shape checks concern inputs of another size than declared
        warnings.filterwarnings("ignore", message="Exporting a model to ONNX with a batch_size other than 1")
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        torch.onnx.export(module, dummy, tmp, export_params=True, opset_version=18, input_names=names_in,
                          output_names=names_out, dynamic_axes=batch, dynamo=False)
    with atomic_path(paths["torchscript"]) as tmp, torch.no_grad(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        warnings.filterwarnings("ignore", category=DeprecationWarning, message=".*torch.jit")
        torch.jit.save(torch.jit.trace(module, dummy), tmp)
    write_json(paths["contract"], contract(ckpt, cfg, module, overrides))
    return paths


__all__ = ["CONTRACT_FORMAT", "contract", "export_module", "export_policy", "training_env_overrides",
           "training_envelope"]
