"""Animated USD stages of rollouts: K envs laid out on a grid (for viewing only), at the policy rate.

Per env ``/World/env_<k>``: ``UAV`` and ``Husky`` Xforms (the asset geometry of
:mod:`uav_warp.usd.assets`) with translate + orient time samples, rotor spin as rotateZ time samples,
the UAV's path as a ``BasisCurves`` prim, a ``touchdown`` marker that becomes visible at the first deck
contact, and the UAV frame coloured by the episode outcome (green landed, red crashed, orange out of
range, grey neither). Time codes are control steps; ``timeCodesPerSecond`` is the policy rate.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from ..params import HuskyParams, QuadrotorParams
from .assets import build_husky, build_quadrotor, new_stage

OUTCOME_COLORS = {
    "landed": (0.1, 0.8, 0.2),
    "crashed": (0.9, 0.1, 0.1),
    "out_of_range": (1.0, 0.55, 0.0),
    "none": (0.55, 0.55, 0.55),
}
ROTOR_SPEED_MAX = 1000.0
"""Rotor speed at full thrust for the spin animation [rad/s] (visual; thrust ~ speed^2)."""


class RolloutRecorder:
    """Record K envs' UAV and Husky poses per control step into a USD stage.

    Args:
        path: ``.usdc`` (binary, default) or ``.usda`` output file.
        quad, husky: parameters the geometry is built from.
        num_envs: K, the number of recorded envs (slots 0..K-1).
        fps: control rate [Hz]; one time code per control step.
        spacing: grid spacing between env origins [m] (viewing only; physics runs co-located).
    """

    def __init__(self, path: str | Path, quad: QuadrotorParams, husky: HuskyParams, num_envs: int,
                 fps: float = 100.0, spacing: float = 12.0):
        path = Path(path)
        if path.suffix not in (".usdc", ".usda", ".usd"):
            raise ValueError(f"--usd path must end in .usdc, .usda or .usd (got {str(path)!r})")
        if num_envs < 1:
            raise ValueError(f"usd_envs must be >= 1 (got {num_envs})")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.unlink(missing_ok=True)
        self.path = path
        self.quad = quad
        self.num_envs = num_envs
        self.fps = fps
        self.stage = new_stage(path)
        self.stage.SetTimeCodesPerSecond(fps)
        self.stage.SetFramesPerSecond(fps)
        world = UsdGeom.Xform.Define(self.stage, "/World")
        self.stage.SetDefaultPrim(world.GetPrim())
        cols = int(math.ceil(math.sqrt(num_envs)))
        self.offsets = np.array([((k % cols) * spacing, (k // cols) * spacing, 0.0) for k in range(num_envs)])
        half = 0.5 * spacing
        ground = UsdGeom.Mesh.Define(self.stage, "/World/ground")
        lo = self.offsets.min(0) - half - 10.0
        hi = self.offsets.max(0) + half + 10.0
        ground.CreatePointsAttr([Gf.Vec3f(lo[0], lo[1], 0), Gf.Vec3f(hi[0], lo[1], 0), Gf.Vec3f(hi[0], hi[1], 0),
                                 Gf.Vec3f(lo[0], hi[1], 0)])
        ground.CreateFaceVertexCountsAttr([4])
        ground.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        ground.CreateDisplayColorAttr([Gf.Vec3f(0.35, 0.37, 0.35)])

        self._uav_ops, self._husky_ops, self._rotor_ops, self._rotor_angle = [], [], [], np.zeros((num_envs, 4))
        self._markers, self._frames = [], []
        for k in range(num_envs):
            root = f"/World/env_{k}"
            env = UsdGeom.Xform.Define(self.stage, root)
            UsdGeom.Xformable(env).AddTranslateOp().Set(Gf.Vec3d(*self.offsets[k]))
            for name, build, ops in (("UAV", lambda s, r: build_quadrotor(s, r, quad), self._uav_ops),
                                     ("Husky", lambda s, r: build_husky(s, r, husky), self._husky_ops)):
                prim = build(self.stage, f"{root}/{name}")
                x = UsdGeom.Xformable(prim)
                ops.append((x.AddTranslateOp(opSuffix="pose"), x.AddOrientOp(opSuffix="pose")))
            self._rotor_ops.append([UsdGeom.Xformable(self.stage.GetPrimAtPath(f"{root}/UAV/rotor{i}"))
                                    .AddRotateZOp(opSuffix="spin") for i in range(1, 5)])
            self._frames.append(UsdGeom.Cube(self.stage.GetPrimAtPath(f"{root}/UAV/frame")))
            marker = UsdGeom.Sphere.Define(self.stage, f"{root}/touchdown")
            marker.CreateRadiusAttr(0.06)
            marker.CreateDisplayColorAttr([Gf.Vec3f(1.0, 0.0, 1.0)])
            marker.CreateVisibilityAttr().Set(UsdGeom.Tokens.invisible, Usd.TimeCode(0))
            self._markers.append(marker)
        self.paths = [[] for _ in range(num_envs)]
        self.touchdown = [None] * num_envs
        self.frames = 0

    def record(self, uav_pose: np.ndarray, husky_pose: np.ndarray, thrust: np.ndarray,
               on_deck: np.ndarray | None = None) -> None:
        """Add one control step: poses (K, 7) position + quaternion xyzw in the env frame, rotor
        thrusts (K, 4) [N], optional on-deck flags (K,) for the touchdown marker."""
        t = Usd.TimeCode(self.frames)
        uav_pose, husky_pose = np.asarray(uav_pose, np.float64), np.asarray(husky_pose, np.float64)
        speed = ROTOR_SPEED_MAX * np.sqrt(np.clip(np.asarray(thrust, np.float64) / self.quad.thrust_max, 0.0, 1.0))
        self._rotor_angle = (self._rotor_angle + np.degrees(speed / self.fps) * np.asarray(self.quad.spin)) % 360.0
        for k in range(self.num_envs):
            for ops, pose in ((self._uav_ops[k], uav_pose[k]), (self._husky_ops[k], husky_pose[k])):
                ops[0].Set(Gf.Vec3d(*pose[:3]), t)
                ops[1].Set(Gf.Quatf(float(pose[6]), float(pose[3]), float(pose[4]), float(pose[5])), t)
            for i in range(4):
                self._rotor_ops[k][i].Set(float(self._rotor_angle[k, i]), t)
            self.paths[k].append(uav_pose[k, :3].copy())
            if on_deck is not None and on_deck[k] and self.touchdown[k] is None:
                self.touchdown[k] = self.frames
                gear = self.quad.gear_height
                UsdGeom.Xformable(self._markers[k]).AddTranslateOp().Set(
                    Gf.Vec3d(float(uav_pose[k, 0]), float(uav_pose[k, 1]), float(uav_pose[k, 2] - gear)))
                self._markers[k].GetVisibilityAttr().Set(UsdGeom.Tokens.inherited, t)
        self.frames += 1

    def close(self, outcomes: list[str] | None = None) -> Path:
        """Write the paths and outcome colours and save. ``outcomes[k]`` in ``OUTCOME_COLORS``."""
        for k in range(self.num_envs):
            pts = np.asarray(self.paths[k]) if self.paths[k] else np.zeros((0, 3))
            curve = UsdGeom.BasisCurves.Define(self.stage, f"/World/env_{k}/path")
            curve.CreateTypeAttr(UsdGeom.Tokens.linear)
            curve.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
            curve.CreateCurveVertexCountsAttr([len(pts)])
            curve.CreateWidthsAttr([0.02])
            curve.SetWidthsInterpolation(UsdGeom.Tokens.constant)
            outcome = (outcomes[k] if outcomes is not None else "none")
            if outcome not in OUTCOME_COLORS:
                raise ValueError(f"outcome must be one of {sorted(OUTCOME_COLORS)} (got {outcome!r})")
            color = Gf.Vec3f(*OUTCOME_COLORS[outcome])
            curve.CreateDisplayColorAttr([color])
            self._frames[k].GetDisplayColorAttr().Set([color])
            self._frames[k].GetPrim().CreateAttribute("uavwarp:outcome", Sdf.ValueTypeNames.String).Set(outcome)
        self.stage.SetStartTimeCode(0)
        self.stage.SetEndTimeCode(max(self.frames - 1, 0))
        self.stage.GetRootLayer().Save()
        return self.path
