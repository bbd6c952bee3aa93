#!/usr/bin/env python
"""Export the quadrotor and Husky USD assets: ``python tools/export_usd.py --help`` (the same program as ``uav-warp-export-usd``, :mod:`rl.cli.export_usd`)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.export_usd import entry  # noqa: E402

if __name__ == "__main__":
    entry()
