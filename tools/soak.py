#!/usr/bin/env python
"""Soak the landing env under hostile actions and injected faults: ``python tools/soak.py --help`` (the same program as ``uav-warp-soak``, :mod:`rl.cli.soak`)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.soak import entry  # noqa: E402

if __name__ == "__main__":
    entry()
