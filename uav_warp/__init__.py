"""uav-warp: GPU-parallel quadrotor landing on a moving ground vehicle, on Newton and Warp."""

from .params import GRAVITY, HuskyParams, QuadrotorParams, default_husky, default_quadrotor

__version__ = "0.1.0"
__all__ = ["GRAVITY", "HuskyParams", "QuadrotorParams", "default_husky", "default_quadrotor"]
