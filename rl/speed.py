"""Speed options of a training run that rsl_rl does not apply itself (runner-config keys of :mod:`rl.configs`).

* ``fused_optimizer``: the algorithm's Adam rebuilt with ``fused=True`` (one multi-tensor kernel per step instead
  of a loop over the parameter tensors; the same update rule). Applied before the first update, so no optimizer
  state is lost; a resumed run loads its saved state into the fused optimizer as usual.
* ``matmul_tf32``: float32 matrix products on CUDA may use TF32 (``torch.set_float32_matmul_precision("high")``).
  Process-wide, like every torch precision switch.
* ``recurrent_batches_once`` (on by default): the recurrent update's mini-batches built once per update
  (:mod:`rl.recurrent_batches`); the same mini-batches as rsl_rl's generator.

rsl_rl's own ``torch_compile_mode`` and ``algorithm.use_mixed_precision`` are applied by rsl_rl. Which of these
change the learned policy, and by how much they shorten an iteration, is measured in docs/benchmarks.md.
"""

from __future__ import annotations

from typing import Any

import torch


def apply_speed_options(alg, cfg: dict[str, Any]) -> None:
    """Apply ``cfg["fused_optimizer"]``, ``cfg["matmul_tf32"]`` and ``cfg["recurrent_batches_once"]`` to ``alg`` (an
    rsl_rl ``PPO``) and torch."""
    if cfg.get("recurrent_batches_once", True):
        from rl.recurrent_batches import install

        install(alg.storage)
    if cfg.get("matmul_tf32"):
        torch.set_float32_matmul_precision("high")
    if cfg.get("fused_optimizer"):
        old = alg.optimizer
        if not isinstance(old, torch.optim.Adam) or isinstance(old, torch.optim.AdamW):
            raise ValueError(f"fused_optimizer: needs algorithm.optimizer 'adam', got {type(old).__name__}")
        params = [p for group in old.param_groups for p in group["params"]]
        alg.optimizer = torch.optim.Adam(params, lr=old.param_groups[0]["lr"], fused=True)


__all__ = ["apply_speed_options"]
