"""Shared test setup: CPU device, quiet Warp, repo root on sys.path."""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import warp as wp  # noqa: E402

wp.config.quiet = True
wp.init()
