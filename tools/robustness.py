#!/usr/bin/env python
"""Success and safe landings versus wind, mass error and latency: ``python tools/robustness.py --help`` (the same program as ``uav-warp-robustness``, :mod:`rl.cli.robustness`)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.robustness import entry  # noqa: E402

if __name__ == "__main__":
    entry()
