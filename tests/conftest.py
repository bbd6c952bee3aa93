"""Shared test setup: CPU device, quiet Warp, repo root on sys.path."""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import pytest  # noqa: E402
import torch  # noqa: E402
import warp as wp  # noqa: E402

wp.config.quiet = True
wp.init()


@pytest.fixture(scope="module")
def single_torch_thread():
    """Small nets on a shared 2-core box: one intra-op thread is ~10x faster than two under CPU contention."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
