#!/usr/bin/env python
"""Time the simulator vs the number of envs: ``python tools/benchmark.py --help`` (the same program as ``uav-warp-benchmark``, :mod:`rl.cli.benchmark`)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.benchmark import entry  # noqa: E402

if __name__ == "__main__":
    entry()
