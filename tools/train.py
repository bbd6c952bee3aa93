#!/usr/bin/env python
"""Train a landing policy with rsl_rl: ``python tools/train.py --help`` (the same program as ``uav-warp-train``, :mod:`rl.cli.train`)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.train import entry  # noqa: E402

if __name__ == "__main__":
    entry()
