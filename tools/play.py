#!/usr/bin/env python
"""Evaluate a policy or the Lee-EKF baseline on held-out trials: ``python tools/play.py --help`` (the same program as ``uav-warp-play``, :mod:`rl.cli.play`)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.play import entry  # noqa: E402

if __name__ == "__main__":
    entry()
