"""Per-rank setup of multi-GPU training (torchrun + rsl_rl's NCCL mode; no GPU needed for these checks)."""

import argparse

import pytest

from tools.train import build_parser, distributed_setup


def _args(*argv):
    return build_parser().parse_args(list(argv))


def test_single_process_defaults():
    args = _args("--seed", "3")
    assert distributed_setup(args, environ={}) == {"rank": 0, "local_rank": 0, "world_size": 1, "is_main": True}
    assert args.seed == 3 and args.device == "auto"


def test_each_rank_gets_its_gpu_and_seed_and_only_rank0_writes():
    out = []
    for rank in range(4):
        args = _args("--distributed", "--seed", "10")
        env = {"WORLD_SIZE": "4", "RANK": str(rank), "LOCAL_RANK": str(rank % 2)}
        d = distributed_setup(args, environ=env)
        out.append((args.device, args.seed, d["is_main"]))
    assert out == [("cuda:0", 10, True), ("cuda:1", 11, False), ("cuda:0", 12, False), ("cuda:1", 13, False)]


@pytest.mark.parametrize("argv,env,match", [
    (("--distributed",), {}, "torchrun"),
    ((), {"WORLD_SIZE": "2", "RANK": "0", "LOCAL_RANK": "0"}, "--distributed is not given"),
    (("--distributed",), {"WORLD_SIZE": "2", "RANK": "2", "LOCAL_RANK": "0"}, "RANK=2"),
    (("--distributed", "--device", "cuda:1"), {"WORLD_SIZE": "2", "RANK": "0", "LOCAL_RANK": "0"}, "conflicts"),
])
def test_bad_distributed_settings_fail_naming_the_option(argv, env, match):
    with pytest.raises(ValueError, match=match):
        distributed_setup(_args(*argv), environ=env)
    assert isinstance(build_parser(), argparse.ArgumentParser)
