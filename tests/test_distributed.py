"""Per-rank setup of multi-GPU training (torchrun + rsl_rl's NCCL mode; no GPU needed for these checks)."""

import pytest

from rl.training import TrainError, distributed_setup


def test_single_process_defaults():
    assert distributed_setup(False, "auto", 3, environ={}) == (
        {"rank": 0, "local_rank": 0, "world_size": 1, "is_main": True}, "auto", 3)


def test_each_rank_gets_its_gpu_and_seed_and_only_rank0_writes():
    out = []
    for rank in range(4):
        env = {"WORLD_SIZE": "4", "RANK": str(rank), "LOCAL_RANK": str(rank % 2)}
        d, device, seed = distributed_setup(True, "auto", 10, environ=env)
        out.append((device, seed, d["is_main"]))
    assert out == [("cuda:0", 10, True), ("cuda:1", 11, False), ("cuda:0", 12, False), ("cuda:1", 13, False)]


@pytest.mark.parametrize("distributed,device,env,match", [
    (True, "auto", {}, "torchrun"),
    (False, "auto", {"WORLD_SIZE": "2", "RANK": "0", "LOCAL_RANK": "0"}, "--distributed is not given"),
    (True, "auto", {"WORLD_SIZE": "2", "RANK": "2", "LOCAL_RANK": "0"}, "RANK=2"),
    (True, "cuda:1", {"WORLD_SIZE": "2", "RANK": "0", "LOCAL_RANK": "0"}, "conflicts"),
])
def test_bad_distributed_settings_fail_naming_the_option(distributed, device, env, match):
    with pytest.raises(TrainError, match=match):
        distributed_setup(distributed, device, 0, environ=env)
