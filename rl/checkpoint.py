"""Checkpoints: rsl_rl's full ones and our small, self-describing policy files.

Two formats are accepted everywhere (``tools/train.py --init_from``, ``tools/play.py --checkpoint``):

- **full**: what ``OnPolicyRunner.save`` writes (``model_<it>.pt``): actor/critic/optimizer state dicts and the
  iteration. It holds no configuration; ours is found in ``<log_dir>/params/agent.json`` (and ``env.json``),
  which ``tools/train.py`` writes next to the checkpoints.
- **small** (``policy_small.pt``, :data:`SMALL_FORMAT`): actor and critic state dicts (observation normalisers
  included), the agent and env config dicts and the iteration; no optimizer state. A few hundred kB.

:func:`load_checkpoint` turns either into the same dict; :func:`build_actor` rebuilds the actor from it.
"""

from __future__ import annotations

import json
import os
from typing import Any

import torch
from tensordict import TensorDict

from rsl_rl.utils import resolve_class, resolve_obs_groups

SMALL_FORMAT = "uav-warp/policy-small/1"
"""Value of the ``format`` key of small checkpoints."""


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
    return _write_small(path, actor.state_dict(), critic.state_dict(), agent_cfg, env_cfg, iteration, infos)


def small_copy(checkpoint: dict[str, Any], path: str, infos: dict[str, Any] | None = None) -> str:
    """Write a loaded checkpoint (:func:`load_checkpoint`'s dict, full or small) as a small one at ``path``."""
    if checkpoint["agent_cfg"] is None:
        raise ValueError(f"{checkpoint['path']}: no agent config (params/agent.json) to store in a small checkpoint")
    return _write_small(path, checkpoint["actor_state_dict"], checkpoint["critic_state_dict"],
                        checkpoint["agent_cfg"], checkpoint["env_cfg"], checkpoint["iter"], infos)


def _write_small(path: str, actor_state: dict[str, torch.Tensor], critic_state: dict[str, torch.Tensor],
                 agent_cfg: dict[str, Any], env_cfg: dict[str, Any] | None, iteration: int,
                 infos: dict[str, Any] | None) -> str:
    payload = {
        "format": SMALL_FORMAT,
        "actor_state_dict": _cpu_state(actor_state),
        "critic_state_dict": _cpu_state(critic_state),
        "agent_cfg": json.loads(json.dumps(agent_cfg, default=str)),
        "env_cfg": json.loads(json.dumps(env_cfg, default=str)) if env_cfg is not None else None,
        "iter": int(iteration),
        "infos": infos,
    }
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    torch.save(payload, path)
    return path


def _read_json(path: str) -> dict | None:
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    return None


def load_checkpoint(path: str, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a full or small checkpoint into one dict.

    Returns keys ``kind`` (``"small"``/``"full"``), ``actor_state_dict``, ``critic_state_dict``, ``agent_cfg``
    and ``env_cfg`` (``None`` if unknown), ``iter``, ``path``, and ``raw`` (the loaded object).
    """
    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint not found: {path}")
    raw = torch.load(path, map_location=map_location, weights_only=False)
    if not isinstance(raw, dict) or "actor_state_dict" not in raw:
        raise ValueError(f"{path}: not an rsl_rl or uav-warp checkpoint (no 'actor_state_dict')")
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
    obs_groups = resolve_obs_groups(obs, dict(agent_cfg["obs_groups"]), ["actor", "critic"])
    actor = actor_class(obs, obs_groups, "actor", num_actions, **actor_cfg).to(device)
    if state_dict is not None:
        actor.load_state_dict(state_dict, strict=True)
    actor.eval()
    return actor
