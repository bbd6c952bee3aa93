"""Checkpoints: rsl_rl's full ones and our small, self-describing policy files.

Two formats are accepted everywhere (``train --init_from``, ``play --checkpoint``):

- **full**: what ``OnPolicyRunner.save`` writes (``model_<it>.pt``): actor/critic/optimizer state dicts and the
  iteration. It holds no configuration; ours is found in ``<log_dir>/params/agent.json`` (and ``env.json``),
  which training writes next to the checkpoints.
- **small** (``policy_small.pt``, :data:`SMALL_FORMAT`): actor and critic state dicts (observation normalisers
  included), the agent and env config dicts and the iteration; no optimizer state. A few hundred kB.

:func:`load_checkpoint` turns either into the same dict; :func:`build_actor` rebuilds the actor from it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import re
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from rsl_rl.utils import resolve_class, resolve_obs_groups

from rl.console import quiet
from uav_warp.atomic import atomic_path

class CheckpointError(ValueError):
    """A file that is not a readable uav-warp or rsl_rl checkpoint (the message names the file)."""


EXPECTED = "a uav-warp small checkpoint (policy_small.pt) or an rsl_rl checkpoint (model_<iteration>.pt)"

SMALL_FORMAT = "uav-warp/policy-small/1"
"""Value of the ``format`` key of small checkpoints."""


def env_cfg_dict(env) -> dict[str, Any]:
    """The env config as a JSON-able dict (``cfg.to_dict()`` of ``LandingEnvCfg``)."""
    return cfg_dict(env.cfg)


def cfg_dict(cfg) -> dict[str, Any]:
    """An env config (a ``LandingEnvCfg``, another dataclass or a mapping) as a JSON-able dict."""
    if hasattr(cfg, "to_dict"):
        d = cfg.to_dict()
    elif dataclasses.is_dataclass(cfg):
        d = dataclasses.asdict(cfg)
    else:
        d = dict(cfg)
    return json.loads(json.dumps(d, default=str))


def _cpu_state(state_dict: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v.detach().to("cpu").clone() for k, v in state_dict.items()}


def save_small_checkpoint(
    path: str,
    actor: torch.nn.Module,
    critic: torch.nn.Module,
    agent_cfg: dict[str, Any],
    env_cfg: dict[str, Any] | None,
    iteration: int,
    infos: dict[str, Any] | None = None,
) -> str:
    """Write a small checkpoint (CPU tensors, JSON-able configs) and return its path."""
    return save_small_state(path, actor.state_dict(), critic.state_dict(), agent_cfg, env_cfg, iteration, infos)


def small_copy(checkpoint: dict[str, Any], path: str, infos: dict[str, Any] | None = None) -> str:
    """Write a loaded checkpoint (:func:`load_checkpoint`'s dict, full or small) as a small one at ``path``."""
    if checkpoint["agent_cfg"] is None:
        raise ValueError(f"{checkpoint['path']}: no agent config (params/agent.json) to store in a small checkpoint")
    return save_small_state(path, checkpoint["actor_state_dict"], checkpoint["critic_state_dict"],
                        checkpoint["agent_cfg"], checkpoint["env_cfg"], checkpoint["iter"], infos)


def save_small_state(path: str, actor_state: dict[str, torch.Tensor], critic_state: dict[str, torch.Tensor],
                     agent_cfg: dict[str, Any], env_cfg: dict[str, Any] | None, iteration: int,
                     infos: dict[str, Any] | None = None) -> str:
    """:func:`save_small_checkpoint` from the models' state dicts."""
    payload = {
        "format": SMALL_FORMAT,
        "actor_state_dict": _cpu_state(actor_state),
        "critic_state_dict": _cpu_state(critic_state),
        "agent_cfg": json.loads(json.dumps(agent_cfg, default=str)),
        "env_cfg": json.loads(json.dumps(env_cfg, default=str)) if env_cfg is not None else None,
        "iter": int(iteration),
        "infos": infos,
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def _read_json(path: str) -> dict | None:
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    return None


def latest_checkpoint(log_dir: str) -> str:
    """The ``model_<it>.pt`` of the highest iteration in a training log dir (``CheckpointError`` if there is none).
    Checkpoints are written atomically, so every file of that name is complete."""
    import re

    its = [(int(m[1]), f) for f in os.listdir(log_dir) if (m := re.match(r"^model_(\d+)(_interrupted)?\.pt$", f))]
    if not its:
        raise CheckpointError(f"{log_dir}: no model_<iteration>.pt checkpoint in this folder")
    return os.path.join(log_dir, max(its)[1])


RUN_POLICIES = ("policy_best.pt", "policy_small.pt")
"""What a training run folder stands for, in order: its validation pick, else its final policy."""


def policy_path(path: str) -> str:
    """``path`` itself for a file; for a training run's folder its validation pick ``policy_best.pt``, else its
    final ``policy_small.pt``, else its latest ``model_<it>.pt`` (:class:`CheckpointError` if it has none)."""
    if not os.path.isdir(path):
        return path
    for name in RUN_POLICIES:
        if os.path.isfile(os.path.join(path, name)):
            return os.path.join(path, name)
    try:
        return latest_checkpoint(path)
    except CheckpointError:
        raise CheckpointError(f"{path}: a folder without {', '.join(RUN_POLICIES)} or model_<iteration>.pt; "
                              f"expected {EXPECTED} or a training run's folder") from None


def _numpy_array_globals() -> list:
    """What pickling a numpy array references (the exact-resume state of a full checkpoint holds the env's buffers
    and numpy's random state as arrays): the array and dtype types and numpy's array reconstructor. Loading them
    builds arrays and nothing else."""
    core = getattr(np, "_core", None) or np.core
    return [np.ndarray, np.dtype, core.multiarray._reconstruct, type(np.dtype(np.uint32)), type(np.dtype(np.float32)),
            type(np.dtype(np.int32)), type(np.dtype(np.uint8)), type(np.dtype(np.bool_)), type(np.dtype(np.int64)),
            type(np.dtype(np.float64))]


def safe_torch_load(path: str, map_location: str | torch.device = "cpu") -> Any:
    """``torch.load(path, weights_only=True)``: tensors, numpy arrays and plain data (dicts, lists, numbers,
    strings) only. A file whose pickle would call anything else (run code) is refused before it runs:
    :class:`CheckpointError` naming the file and the refused global. Every checkpoint the project reads (``play
    --checkpoint``, ``export --checkpoint``, ``train --init_from`` / ``--resume``, ``pick --incumbent``,
    :func:`rl.evaluate.evaluate`) goes through here."""
    try:
        with torch.serialization.safe_globals(_numpy_array_globals()):
            return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        found = re.search(r"GLOBAL (\S+)", str(e))
        what = f"it references {found.group(1).rstrip(',.')}" if found else "it holds objects other than tensors"
        raise CheckpointError(f"{path}: refused: {what}, which loading would call; a checkpoint may hold tensors, "
                              "numpy arrays and plain data only (torch.load weights_only=True)") from None


def require_agent_cfg(ckpt: dict[str, Any]) -> dict[str, Any]:
    """``ckpt`` (a :func:`load_checkpoint` dict) if it can rebuild its actor on its own; a full checkpoint moved away
    from its run's ``params/agent.json`` raises :class:`CheckpointError`, as an unreadable file does."""
    if ckpt["agent_cfg"] is None:
        raise CheckpointError(f"{ckpt['path']}: a full checkpoint without params/agent.json next to it, so its actor "
                              "cannot be rebuilt; give the run's policy_small.pt or keep the file in its run folder")
    return ckpt


def check_policy_checkpoint(path: str) -> dict[str, Any]:
    """:func:`load_checkpoint` of a file (or run folder) checked by :func:`require_agent_cfg`."""
    return require_agent_cfg(load_checkpoint(path))


def read_checkpoint_file(path: str, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """:func:`safe_torch_load` of a checkpoint file; :class:`CheckpointError` (one line naming the file) if it is
    missing, unreadable, truncated, refused or not a dict."""
    if not os.path.isfile(path):
        raise CheckpointError(f"{path}: no such checkpoint file; expected {EXPECTED}")
    try:
        raw = safe_torch_load(path, map_location=map_location)
    except CheckpointError:
        raise
    except Exception as e:  # noqa: BLE001 - torch raises many types for a corrupt file
        reason = " ".join(str(e).split())[:120] or type(e).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(e).__name__}: {reason}); "
                              f"expected {EXPECTED}") from None
    if not isinstance(raw, dict):
        raise CheckpointError(f"{path}: holds a {type(raw).__name__}, not a checkpoint dict; expected {EXPECTED}")
    return raw


def load_checkpoint(path: str, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a full or small checkpoint into one dict.

    ``path`` may be a training run's folder: its pick (:func:`policy_path`). Returns keys ``kind``
    (``"small"``/``"full"``), ``actor_state_dict``, ``critic_state_dict``, ``agent_cfg`` and ``env_cfg`` (``None``
    if unknown), ``iter``, ``path`` (the file read), and ``raw`` (the loaded object).
    """
    path = policy_path(path)
    raw = read_checkpoint_file(path, map_location)
    if "actor_state_dict" not in raw:
        raise CheckpointError(f"{path}: not a policy checkpoint (no 'actor_state_dict'); expected {EXPECTED}")
    if raw.get("format") == SMALL_FORMAT:
        kind, agent_cfg, env_cfg = "small", raw["agent_cfg"], raw.get("env_cfg")
    else:
        params_dir = os.path.join(os.path.dirname(os.path.abspath(path)), "params")
        kind = "full"
        agent_cfg = _read_json(os.path.join(params_dir, "agent.json"))
        env_cfg = _read_json(os.path.join(params_dir, "env.json"))
    return {
        "kind": kind,
        "path": path,
        "actor_state_dict": raw["actor_state_dict"],
        "critic_state_dict": raw.get("critic_state_dict"),
        "agent_cfg": agent_cfg,
        "env_cfg": env_cfg,
        "iter": int(raw.get("iter", 0)),
        "raw": raw,
    }


def build_actor(
    agent_cfg: dict[str, Any],
    obs: TensorDict,
    num_actions: int,
    device: str | torch.device,
    state_dict: dict[str, torch.Tensor] | None = None,
) -> torch.nn.Module:
    """Build the actor model described by ``agent_cfg`` for ``obs`` and optionally load ``state_dict`` (strict).

    The model is returned in eval mode. ``model(obs)`` gives the deterministic (mean) action; recurrent models
    keep their hidden state between calls (``reset()`` / ``reset(dones)``).
    """
    actor_class, actor_cfg = resolve_class(agent_cfg["actor"])
    with quiet():  # rsl_rl prints the resolved sets each time
        obs_groups = resolve_obs_groups(obs, dict(agent_cfg["obs_groups"]), ["actor", "critic"])
    actor = actor_class(obs, obs_groups, "actor", num_actions, **actor_cfg).to(device)
    if state_dict is not None:
        actor.load_state_dict(state_dict, strict=True)
    actor.eval()
    return actor
