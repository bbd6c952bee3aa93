#!/usr/bin/env python
"""Assemble the results tables and training-curve figures: ``python tools/tables.py --help`` (the same program as ``uav-warp-tables``, :mod:`rl.cli.tables`)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.tables import entry  # noqa: E402

if __name__ == "__main__":
    entry()
