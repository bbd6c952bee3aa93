#!/usr/bin/env python
"""Export the quadrotor and Husky USD assets and a scene that references both over a ground plane.

    python tools/export_usd.py --out assets            # writes quadrotor.usda, husky.usda, scene.usda
    python tools/export_usd.py --out /tmp/x --quadrotor assets/x500.toml
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from uav_warp.params import HuskyParams, QuadrotorParams, default_husky, default_quadrotor  # noqa: E402
from uav_warp.usd import export_assets  # noqa: E402


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--quadrotor", default=None, help="airframe TOML (default assets/x500.toml)")
    ap.add_argument("--husky", default=None, help="platform TOML (default assets/husky.toml)")
    args = ap.parse_args(argv)
    for opt in ("quadrotor", "husky"):
        path = getattr(args, opt)
        if path is not None and not os.path.isfile(path):
            ap.error(f"--{opt}: no such file {path!r}")
    quad = QuadrotorParams.from_file(args.quadrotor) if args.quadrotor else default_quadrotor()
    husky = HuskyParams.from_file(args.husky) if args.husky else default_husky()
    paths = export_assets(args.out, quad, husky)
    for name, p in paths.items():
        print(f"{name}: {p}")
    return paths


if __name__ == "__main__":
    main()
