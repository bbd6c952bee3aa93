#!/usr/bin/env python
"""Keep a training run's best saved checkpoint on validation trials: ``python tools/pick_checkpoint.py --help`` (the same program as ``uav-warp-pick``, :mod:`rl.cli.pick_checkpoint`)."""
import os, sys  # noqa: E401 - the checkout's two-line bootstrap, so that the packages import without installing
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rl.cli.pick_checkpoint import entry  # noqa: E402

if __name__ == "__main__":
    entry()
