"""USD assets of the quadrotor and the Husky, written from the parameter dataclasses with usd-core.

Stages are Z-up with metersPerUnit = 1 and kilogramsPerUnit = 1. Each asset's default prim is the
rigid body (``UsdPhysics.RigidBodyAPI`` + ``MassAPI`` with the simulator's mass, diagonal inertia and
centre of mass); the shapes the simulator collides with carry ``UsdPhysics.CollisionAPI``, the rest is
visual only. Rotor prims carry ``uavwarp:spin`` (+1 counter-clockwise seen from above, -1 clockwise)
and ``uavwarp:index`` (1..4, see :class:`uav_warp.params.QuadrotorParams`).
"""

from __future__ import annotations

import math
from pathlib import Path

from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from ..params import HuskyParams, QuadrotorParams

CCW_COLOR = (0.85, 0.25, 0.2)
CW_COLOR = (0.2, 0.45, 0.85)
FRAME_COLOR = (0.15, 0.15, 0.17)
HUSKY_COLOR = (0.95, 0.75, 0.1)
DECK_COLOR = (0.25, 0.25, 0.27)
WHEEL_COLOR = (0.08, 0.08, 0.08)


def new_stage(path: str | Path | None = None) -> Usd.Stage:
    """A Z-up, metre, kilogram stage (in memory if ``path`` is None)."""
    stage = Usd.Stage.CreateInMemory() if path is None else Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    return stage


def _xform(prim_or_geom, translate=(0.0, 0.0, 0.0), rotate_xyz=None, scale=None):
    x = UsdGeom.Xformable(prim_or_geom)
    x.AddTranslateOp().Set(Gf.Vec3d(*translate))
    if rotate_xyz is not None:
        x.AddRotateXYZOp().Set(Gf.Vec3f(*rotate_xyz))
    if scale is not None:
        x.AddScaleOp().Set(Gf.Vec3f(*scale))


def _color(geom, rgb) -> None:
    geom.CreateDisplayColorAttr([Gf.Vec3f(*rgb)])


def _box(stage, path, size, center, rgb, collide: bool):
    cube = UsdGeom.Cube.Define(stage, path)
    cube.CreateSizeAttr(1.0)
    _xform(cube, center, scale=size)
    _color(cube, rgb)
    if collide:
        UsdPhysics.CollisionAPI.Apply(cube.GetPrim())
    return cube


def _mass(prim, mass: float, inertia, com=(0.0, 0.0, 0.0)) -> None:
    m = UsdPhysics.MassAPI.Apply(prim)
    m.CreateMassAttr(float(mass))
    m.CreateDiagonalInertiaAttr(Gf.Vec3f(*inertia))
    m.CreateCenterOfMassAttr(Gf.Vec3f(*com))
    m.CreatePrincipalAxesAttr(Gf.Quatf(1.0, 0.0, 0.0, 0.0))


def build_quadrotor(stage: Usd.Stage, root: str, q: QuadrotorParams) -> Usd.Prim:
    """Define the quadrotor under ``root``: frame, arms, rotors, landing gear; physics schemas."""
    body = UsdGeom.Xform.Define(stage, root)
    prim = body.GetPrim()
    UsdPhysics.RigidBodyAPI.Apply(prim)
    _mass(prim, q.mass, q.inertia)
    hx, hy, hz = q.body_half_extents
    _box(stage, f"{root}/frame", (2 * hx, 2 * hy, 2 * hz), (0.0, 0.0, 0.0), FRAME_COLOR, collide=True)
    for i, ((x, y, z), spin) in enumerate(zip(q.rotor_positions(), q.spin), start=1):
        yaw = math.degrees(math.atan2(y, x))
        arm = UsdGeom.Cylinder.Define(stage, f"{root}/arm{i}")
        arm.CreateAxisAttr(UsdGeom.Tokens.x)
        arm.CreateRadiusAttr(0.012)
        arm.CreateHeightAttr(q.arm_length)
        _xform(arm, (0.5 * x, 0.5 * y, 0.0), rotate_xyz=(0.0, 0.0, yaw))
        _color(arm, FRAME_COLOR)
        rotor = UsdGeom.Xform.Define(stage, f"{root}/rotor{i}")
        _xform(rotor, (x, y, z))
        rp = rotor.GetPrim()
        rp.CreateAttribute("uavwarp:spin", Sdf.ValueTypeNames.Int).Set(int(spin))
        rp.CreateAttribute("uavwarp:index", Sdf.ValueTypeNames.Int).Set(i)
        disc = UsdGeom.Cylinder.Define(stage, f"{root}/rotor{i}/disc")
        disc.CreateAxisAttr(UsdGeom.Tokens.z)
        disc.CreateRadiusAttr(0.127)  # 10-inch propeller
        disc.CreateHeightAttr(0.004)
        _color(disc, CCW_COLOR if spin > 0 else CW_COLOR)
        disc.CreateDisplayOpacityAttr([0.6])
        blade = UsdGeom.Cube.Define(stage, f"{root}/rotor{i}/blade")
        blade.CreateSizeAttr(1.0)
        _xform(blade, (0.0, 0.0, 0.004), scale=(0.25, 0.02, 0.004))
        _color(blade, FRAME_COLOR)
    for side, y in (("left", q.skid_offset_y), ("right", -q.skid_offset_y)):
        skid = UsdGeom.Capsule.Define(stage, f"{root}/skid_{side}")
        skid.CreateAxisAttr(UsdGeom.Tokens.x)
        skid.CreateRadiusAttr(q.skid_radius)
        skid.CreateHeightAttr(2 * q.skid_half_length)
        _xform(skid, (0.0, y, -q.gear_height + q.skid_radius))
        _color(skid, FRAME_COLOR)
        UsdPhysics.CollisionAPI.Apply(skid.GetPrim())
        for end, x in (("front", 0.6 * q.skid_half_length), ("rear", -0.6 * q.skid_half_length)):
            strut = UsdGeom.Cylinder.Define(stage, f"{root}/strut_{side}_{end}")
            strut.CreateAxisAttr(UsdGeom.Tokens.z)
            strut.CreateRadiusAttr(0.006)
            length = q.gear_height - hz
            strut.CreateHeightAttr(length)
            _xform(strut, (x, y, -hz - 0.5 * length))
            _color(strut, FRAME_COLOR)
    return prim


def build_husky(stage: Usd.Stage, root: str, h: HuskyParams) -> Usd.Prim:
    """Define the Husky under ``root`` (origin on the ground under the footprint centre): chassis and
    deck (collision), wheels (visual); a kinematic rigid body."""
    body = UsdGeom.Xform.Define(stage, root)
    prim = body.GetPrim()
    rb = UsdPhysics.RigidBodyAPI.Apply(prim)
    rb.CreateKinematicEnabledAttr(True)
    lx, ly, lz = h.base_size
    inertia = (h.mass / 12 * (ly * ly + lz * lz), h.mass / 12 * (lx * lx + lz * lz), h.mass / 12 * (lx * lx + ly * ly))
    _mass(prim, h.mass, inertia)
    _box(stage, f"{root}/chassis", (lx, ly, lz), (0.0, 0.0, h.base_bottom + 0.5 * lz), HUSKY_COLOR, collide=True)
    t = h.deck_thickness
    _box(stage, f"{root}/deck", (h.deck_size[0], h.deck_size[1], t), (0.0, 0.0, h.deck_height - 0.5 * t), DECK_COLOR,
         collide=True)
    wx = 0.5 * lx - h.wheel_radius
    for name, x, y in (("front_left", wx, 0.5 * ly + 0.06), ("front_right", wx, -0.5 * ly - 0.06),
                       ("rear_left", -wx, 0.5 * ly + 0.06), ("rear_right", -wx, -0.5 * ly - 0.06)):
        wheel = UsdGeom.Cylinder.Define(stage, f"{root}/wheel_{name}")
        wheel.CreateAxisAttr(UsdGeom.Tokens.y)
        wheel.CreateRadiusAttr(h.wheel_radius)
        wheel.CreateHeightAttr(0.11)
        _xform(wheel, (x, y, h.wheel_radius))
        _color(wheel, WHEEL_COLOR)
    return prim


def _asset(path: Path, name: str, build) -> Path:
    stage = new_stage(path)
    prim = build(stage, f"/{name}")
    stage.SetDefaultPrim(prim)
    stage.GetRootLayer().Save()
    return path


def export_assets(out_dir: str | Path, quad: QuadrotorParams, husky: HuskyParams) -> dict[str, Path]:
    """Write ``quadrotor.usda``, ``husky.usda`` and ``scene.usda`` (both over a ground plane) to ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for f in ("quadrotor.usda", "husky.usda", "scene.usda"):
        (out / f).unlink(missing_ok=True)
    qpath = _asset(out / "quadrotor.usda", "Quadrotor", lambda s, r: build_quadrotor(s, r, quad))
    hpath = _asset(out / "husky.usda", "Husky", lambda s, r: build_husky(s, r, husky))

    stage = new_stage(out / "scene.usda")
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    scene = UsdPhysics.Scene.Define(stage, "/World/physicsScene")
    scene.CreateGravityDirectionAttr(Gf.Vec3f(0.0, 0.0, -1.0))
    scene.CreateGravityMagnitudeAttr(9.81)
    ground = UsdGeom.Mesh.Define(stage, "/World/ground")
    s = 50.0
    ground.CreatePointsAttr([Gf.Vec3f(-s, -s, 0), Gf.Vec3f(s, -s, 0), Gf.Vec3f(s, s, 0), Gf.Vec3f(-s, s, 0)])
    ground.CreateFaceVertexCountsAttr([4])
    ground.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    ground.CreateExtentAttr([Gf.Vec3f(-s, -s, 0), Gf.Vec3f(s, s, 0)])
    _color(ground, (0.35, 0.37, 0.35))
    UsdPhysics.CollisionAPI.Apply(ground.GetPrim())
    husky_prim = stage.DefinePrim("/World/Husky")
    husky_prim.GetReferences().AddReference("./husky.usda")
    uav = stage.DefinePrim("/World/Quadrotor")
    uav.GetReferences().AddReference("./quadrotor.usda")
    UsdGeom.Xformable(uav).AddTranslateOp().Set(Gf.Vec3d(-2.0, 1.0, 2.0))
    stage.GetRootLayer().Save()
    return {"quadrotor": qpath, "husky": hpath, "scene": out / "scene.usda"}
