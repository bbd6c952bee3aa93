"""Training-speed options of the runner config (:mod:`rl.speed`, rsl_rl's ``torch_compile_mode``)."""

from __future__ import annotations

import pytest
import torch

from rl.configs import make_agent_cfg
from rl.training import TrainOptions, make_runner

pytestmark = pytest.mark.usefixtures("single_torch_thread")


def _runner(**agent):
    opts = TrainOptions(num_envs=8, algo="rpo_full", max_iterations=1, device="cpu", agent_overrides=agent)
    runner, _, cfg = make_runner(opts, log_dir=None)
    return runner, cfg


def test_fused_optimizer_is_adam_over_the_same_parameters_with_the_same_settings():
    base, _ = _runner()
    fused, cfg = _runner(fused_optimizer=True)
    assert cfg["fused_optimizer"] is True
    a, b = base.alg.optimizer, fused.alg.optimizer
    assert type(b) is torch.optim.Adam and b.defaults["fused"] is True and not a.defaults.get("fused")
    params = [p for g in b.param_groups for p in g["params"]]
    assert {id(p) for p in params} == {id(p) for p in fused.alg.actor.parameters()} | \
        {id(p) for p in fused.alg.critic.parameters()}
    for key in ("lr", "betas", "eps", "weight_decay"):
        assert a.param_groups[0][key] == b.param_groups[0][key]


def test_fused_optimizer_needs_adam():
    with pytest.raises(ValueError, match="fused_optimizer"):
        _runner(fused_optimizer=True, algorithm={"optimizer": "sgd"})


@pytest.mark.parametrize("overrides, text", [
    ({"torch_compile_mode": "reduce-overhead"}, "torch_compile_mode"),
    ({"torch_compile_mode": "fast"}, "torch_compile_mode"),
    ({"fused_optimizer": "yes"}, "fused_optimizer"),
    ({"matmul_tf32": 1}, "matmul_tf32"),
    ({"algorithm": {"use_mixed_precision": "on"}}, "use_mixed_precision"),
])
def test_speed_options_reject_bad_values_naming_them(overrides, text):
    with pytest.raises(ValueError, match=text):
        make_agent_cfg("rpo_full", **overrides)


def test_matmul_tf32_sets_torch_precision_for_the_process():
    before = torch.get_float32_matmul_precision()
    try:
        _runner(matmul_tf32=True)
        assert torch.get_float32_matmul_precision() == "high"
    finally:
        torch.set_float32_matmul_precision(before)
