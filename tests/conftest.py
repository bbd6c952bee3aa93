"""Shared test setup: CPU device, quiet Warp."""

import pytest
import torch
import warp as wp

wp.config.quiet = True
wp.init()


@pytest.fixture(scope="module")
def single_torch_thread():
    """Small nets on a shared 2-core box: one intra-op thread is ~10x faster than two under CPU contention."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
