"""Speed options of a training run that rsl_rl does not apply itself (runner-config keys of :mod:`rl.configs`).

* ``fused_optimizer``: the algorithm's Adam rebuilt with ``fused=True`` (one multi-tensor kernel per step instead
  of a loop over the parameter tensors; the same update rule). Applied before the first update, so no optimizer
  state is lost; a resumed run loads its saved state into the fused optimizer as usual.
* ``matmul_tf32``: float32 matrix products on CUDA may use TF32 (``torch.set_float32_matmul_precision("high")``).
  Process-wide, like every torch precision switch.
* ``graph_update``: the update on fixed-shape mini-batch steps, each one CUDA-graph replay on CUDA
  (:mod:`rl.graph_update`).
* ``graph_act``: the rollout's policy step as one CUDA-graph replay per env step on CUDA (:mod:`rl.graph_act`).
  Both default to None: on for a CUDA device where the run allows them, off on the CPU (where their eager form is
  slower than rsl_rl's); true or false forces them.
* ``recurrent_batches_once`` (on by default): the recurrent update's mini-batches built once per update
  (:mod:`rl.recurrent_batches`); the same mini-batches as rsl_rl's generator.

rsl_rl's own ``torch_compile_mode`` and ``algorithm.use_mixed_precision`` are applied by rsl_rl; the latter is
refused here, naming it, for a recurrent model on a CPU whose oneDNN cannot run the LSTM in bf16 (one without
AVX512-BF16 or AMX), where it would fail with a oneDNN error at the first update. Which of these
change the learned policy, and by how much they shorten an iteration, is measured in docs/benchmarks.md.
"""

from __future__ import annotations

from typing import Any

import torch


_CPU_BF16_LSTM: bool | None = None


def cpu_runs_lstm_in_bf16() -> bool:
    """Whether this CPU's oneDNN runs an LSTM under bf16 autocast (probed once with a tiny LSTM; CPUs without
    AVX512-BF16 or AMX fail to build the primitive)."""
    global _CPU_BF16_LSTM
    if _CPU_BF16_LSTM is None:
        lstm = torch.nn.LSTM(8, 16)
        try:
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
                lstm(torch.zeros(2, 3, 8))
            _CPU_BF16_LSTM = True
        except RuntimeError:
            _CPU_BF16_LSTM = False
    return _CPU_BF16_LSTM


def apply_speed_options(alg, cfg: dict[str, Any]) -> None:
    """Apply ``cfg["fused_optimizer"]``, ``cfg["matmul_tf32"]``, ``cfg["recurrent_batches_once"]``,
    ``cfg["graph_update"]`` and ``cfg["graph_act"]`` to ``alg`` (an rsl_rl ``PPO``) and torch; ``ValueError`` naming
    ``algorithm.use_mixed_precision`` where this CPU cannot run the recurrent model's update in bf16, or naming a
    graph option forced on for a run it cannot serve."""
    recurrent = any(getattr(m, "is_recurrent", False) for m in (alg.actor, alg.critic))
    if getattr(alg, "use_mixed_precision", False) and torch.device(alg.device).type == "cpu" and recurrent \
            and not cpu_runs_lstm_in_bf16():
        raise ValueError("algorithm.use_mixed_precision=true: this CPU cannot run the LSTM in bf16 (oneDNN needs "
                         "AVX512-BF16 or AMX); leave it false on this machine")
    if cfg.get("recurrent_batches_once", True) and hasattr(alg, "recurrent_batches_once"):
        alg.recurrent_batches_once = True  # rsl_rl's own PPO class keeps its generator
    if cfg.get("matmul_tf32"):
        torch.set_float32_matmul_precision("high")
    cuda = torch.device(alg.device).type == "cuda"
    for key in ("graph_update", "graph_act"):
        value = cfg.get(key)
        if value is False or (value is None and not cuda):
            continue
        enable = getattr(alg, f"enable_{key}", None)
        if enable is None:
            if value is None:
                continue
            raise ValueError(f"{key}: needs the algorithm rl.algorithm:LandingPPO or rl.rpo:RPO, got "
                             f"{type(alg).__name__}")
        try:
            enable()
        except ValueError:
            if value is not None:  # asked for; by default (None) a run it does not fit stays eager
                raise
    if cfg.get("fused_optimizer"):
        old = alg.optimizer
        if not isinstance(old, torch.optim.Adam) or isinstance(old, torch.optim.AdamW):
            raise ValueError(f"fused_optimizer: needs algorithm.optimizer 'adam', got {type(old).__name__}")
        params = [p for group in old.param_groups for p in group["params"]]
        alg.optimizer = torch.optim.Adam(params, lr=old.param_groups[0]["lr"], fused=True)


__all__ = ["apply_speed_options", "cpu_runs_lstm_in_bf16"]
