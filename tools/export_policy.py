#!/usr/bin/env python
"""Export a trained policy for deployment: ``python tools/export_policy.py --help`` (``uav-warp-export-policy``)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.export_policy import entry  # noqa: E402

if __name__ == "__main__":
    entry()
