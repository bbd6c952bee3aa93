"""USD assets: regenerated files equal the committed ones; prims, schemas and mass properties."""

import filecmp
from pathlib import Path

import pytest
from pxr import Usd, UsdGeom, UsdPhysics

from uav_warp.params import default_husky, default_quadrotor
from uav_warp.usd import export_assets

ASSETS_DIR = Path(__file__).resolve().parents[1] / "assets"


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("usd")
    return export_assets(out, default_quadrotor(), default_husky())


def test_regenerated_assets_equal_the_committed_ones(exported):
    for name in ("quadrotor.usda", "husky.usda", "scene.usda"):
        assert filecmp.cmp(exported[name.split(".")[0]], ASSETS_DIR / name, shallow=False), name


def test_quadrotor_asset_prims_schemas_and_mass(exported):
    q = default_quadrotor()
    stage = Usd.Stage.Open(str(exported["quadrotor"]))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    root = stage.GetDefaultPrim()
    assert root.HasAPI(UsdPhysics.RigidBodyAPI) and root.HasAPI(UsdPhysics.MassAPI)
    mass = UsdPhysics.MassAPI(root)
    assert mass.GetMassAttr().Get() == pytest.approx(q.mass)
    assert tuple(mass.GetDiagonalInertiaAttr().Get()) == pytest.approx(q.inertia, rel=1e-6)
    assert tuple(mass.GetCenterOfMassAttr().Get()) == (0.0, 0.0, 0.0)
    spins = [stage.GetPrimAtPath(f"/Quadrotor/rotor{i}").GetAttribute("uavwarp:spin").Get() for i in range(1, 5)]
    assert spins == list(q.spin)
    for i, pos in enumerate(q.rotor_positions(), start=1):
        xf = UsdGeom.Xformable(stage.GetPrimAtPath(f"/Quadrotor/rotor{i}")).ComputeLocalToWorldTransform(0)
        assert tuple(xf.ExtractTranslation()) == pytest.approx(pos, abs=1e-6)
    colliders = sorted(p.GetName() for p in stage.Traverse() if p.HasAPI(UsdPhysics.CollisionAPI))
    assert colliders == ["frame", "skid_left", "skid_right"]  # the shapes the simulator collides with
    skid = UsdGeom.Capsule(stage.GetPrimAtPath("/Quadrotor/skid_left"))
    assert skid.GetRadiusAttr().Get() == pytest.approx(q.skid_radius)
    # the lowest gear point is gear_height below the COM
    bbox = UsdGeom.BBoxCache(0, [UsdGeom.Tokens.default_]).ComputeWorldBound(skid.GetPrim()).ComputeAlignedRange()
    assert bbox.GetMin()[2] == pytest.approx(-q.gear_height, abs=1e-6)


def test_husky_asset_is_kinematic_with_deck_at_spec_height(exported):
    h = default_husky()
    stage = Usd.Stage.Open(str(exported["husky"]))
    root = stage.GetDefaultPrim()
    assert UsdPhysics.RigidBodyAPI(root).GetKinematicEnabledAttr().Get() is True
    assert UsdPhysics.MassAPI(root).GetMassAttr().Get() == pytest.approx(h.mass)
    deck = stage.GetPrimAtPath("/Husky/deck")
    assert deck.HasAPI(UsdPhysics.CollisionAPI)
    rng = UsdGeom.BBoxCache(0, [UsdGeom.Tokens.default_]).ComputeWorldBound(deck).ComputeAlignedRange()
    assert rng.GetMax()[2] == pytest.approx(h.deck_height, abs=1e-6)
    assert rng.GetSize()[0] == pytest.approx(h.deck_size[0]) and rng.GetSize()[1] == pytest.approx(h.deck_size[1])
    assert len([p for p in stage.Traverse() if p.GetName().startswith("wheel_")]) == 4


def test_scene_references_both_assets(exported):
    stage = Usd.Stage.Open(str(exported["scene"]))
    uav = stage.GetPrimAtPath("/World/Quadrotor")
    husky = stage.GetPrimAtPath("/World/Husky")
    assert uav.HasAPI(UsdPhysics.RigidBodyAPI) and husky.HasAPI(UsdPhysics.RigidBodyAPI)  # composed
    assert stage.GetPrimAtPath("/World/ground").HasAPI(UsdPhysics.CollisionAPI)
    assert stage.GetPrimAtPath("/World/physicsScene").IsA(UsdPhysics.Scene)


def test_recorded_rollout_matches_the_simulator(tmp_path):
    """play's USD observer: one time sample per control step, prims per env, final pose = simulator state."""
    import torch

    from tasks import make_env
    from rl.evaluate import CONTROLLERS
    from tasks.evaluation import run_trials
    from tasks.evaluation.observers import PlotObserver, UsdObserver

    env = make_env("mdp", num_envs=3, device="cpu", seed=1, episode_length_s=0.3)
    ctrl = CONTROLLERS["lee_ekf:gated"](env, None, "cpu")
    path = tmp_path / "roll.usda"
    poses = []

    class Probe:
        def start(self, env, obs):
            poses.append(env.drone_state()["pose"].clone())

        def step(self, env, obs, alive):
            poses.append(torch.where(alive[:, None], env.drone_state()["pose"], poses[-1]))

        def finish(self, records):
            pass

    plot = tmp_path / "paths.png"
    records = run_trials(env, ctrl, observers=(UsdObserver(str(path), 2), PlotObserver(str(plot), 2, "t"), Probe()))
    assert records["time_out"].sum() == 3
    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == 100.0
    n_frames = len(poses)
    assert stage.GetEndTimeCode() == n_frames - 1
    for k in range(2):
        uav = stage.GetPrimAtPath(f"/World/env_{k}/UAV")
        assert uav.IsValid() and stage.GetPrimAtPath(f"/World/env_{k}/Husky").IsValid()
        assert stage.GetPrimAtPath(f"/World/env_{k}/path").IsA(UsdGeom.BasisCurves)
        op = uav.GetAttribute("xformOp:translate:pose")
        assert len(op.GetTimeSamples()) == n_frames
        final = op.Get(n_frames - 1)
        assert tuple(final) == pytest.approx(tuple(poses[-1][k, :3].tolist()), abs=1e-6)
        frame = UsdGeom.Cube(stage.GetPrimAtPath(f"/World/env_{k}/UAV/frame"))
        assert frame.GetPrim().GetAttribute("uavwarp:outcome").Get() == "none"  # time-out, no landing
        spin = stage.GetPrimAtPath(f"/World/env_{k}/UAV/rotor1").GetAttribute("xformOp:rotateZ:spin")
        assert len(spin.GetTimeSamples()) == n_frames
    assert not stage.GetPrimAtPath("/World/env_2").IsValid()
    assert plot.stat().st_size > 10_000
