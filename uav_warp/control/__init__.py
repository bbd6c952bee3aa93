"""Classical Lee-EKF landing baseline: deck filter (``ekf``), landing planner (``planner``), geometric
SE(3) controller with X allocation (``lee``) and the batched controller that ties them (``controller``)."""

from .controller import LeeEkfController
from .ekf import EkfParams, RelativeDeckEkf
from .lee import LeeController, LeeGains, allocation_matrix
from .planner import LandingPlanner, PlannerParams

__all__ = ["EkfParams", "LandingPlanner", "LeeController", "LeeEkfController", "LeeGains", "PlannerParams",
           "RelativeDeckEkf", "allocation_matrix"]
