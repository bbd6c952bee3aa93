"""USD output: assets of the quadrotor and the Husky, and animated rollout stages."""

from .assets import build_husky, build_quadrotor, export_assets, new_stage

__all__ = ["build_husky", "build_quadrotor", "export_assets", "new_stage"]
