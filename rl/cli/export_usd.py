"""``uav-warp-export-usd`` / ``python tools/export_usd.py``: the quadrotor and Husky USD assets and a scene
that references both over a ground plane.

    uav-warp-export-usd --out assets            # writes quadrotor.usda, husky.usda, scene.usda
    uav-warp-export-usd --out /tmp/x --quadrotor my_airframe.toml

Animated rollouts are recorded by ``uav-warp-play --usd stage.usdc``.
"""

from __future__ import annotations

import argparse
import os

from rl.cli.common import CliParser, run
from uav_warp.params import HuskyParams, QuadrotorParams, default_husky, default_quadrotor


def build_parser() -> CliParser:
    ap = CliParser(prog="uav-warp-export-usd", description=__doc__,
                   formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_output("--out", required=True, help="output directory")
    ap.add_argument("--quadrotor", default=None,
                    help="airframe TOML (default: the built-in X500, as in assets/x500.toml)")
    ap.add_argument("--husky", default=None,
                    help="platform TOML (default: the built-in Husky, as in assets/husky.toml)")
    return ap


def main(argv=None) -> dict:
    ap = build_parser()
    args = ap.parse_args(argv)
    for opt in ("quadrotor", "husky"):
        path = getattr(args, opt)
        if path is not None and not os.path.isfile(path):
            ap.error(f"--{opt}: no such file {path!r}")
    try:
        quad = QuadrotorParams.from_file(args.quadrotor) if args.quadrotor else default_quadrotor()
        husky = HuskyParams.from_file(args.husky) if args.husky else default_husky()
    except (ValueError, TypeError, OSError) as e:
        ap.error(f"--quadrotor / --husky: {' '.join(str(e).split())}")
    from uav_warp.usd import export_assets

    paths = export_assets(args.out, quad, husky)
    for name, p in paths.items():
        print(f"{name}: {p}")
    return paths


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
