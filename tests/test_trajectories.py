"""Trajectory library: 30 training curves in several families, speed bound, tangent heading, held-out set."""

import numpy as np
import pytest
import warp as wp

from helpers import husky_pose, husky_twist, make_world, run
from uav_warp.trajectories import (
    FAMILIES,
    MIN_SPEED,
    PHASE_WINDOW,
    heldout_library,
    make_trajectory_set,
    sample_platform_kernel,
    training_library,
    trajectory_params,
)


def _sample_on_device(lib, n=4000, seed=0, horizon=60.0):
    rng = np.random.default_rng(seed)
    arrays = lib.to_device("cpu")
    ids = rng.integers(0, len(lib), n).astype(np.int32)
    t0 = rng.uniform(0, PHASE_WINDOW, n).astype(np.float32)
    theta = rng.uniform(-np.pi, np.pi, n).astype(np.float32)
    t = rng.uniform(0, horizon, n).astype(np.float32)
    out = wp.zeros((n, 6), dtype=float, device="cpu")
    wp.launch(sample_platform_kernel, dim=n, device="cpu",
              inputs=[arrays, wp.array(ids, dtype=wp.int32),
                      wp.array(t0), wp.array(theta), wp.array(t), out])
    return ids, t0, theta, t, out.numpy()


def test_training_library_has_30_trajectories_in_several_families():
    lib = training_library()
    assert len(lib) == 30
    fams = set(lib.family)
    assert len(fams) >= 6 and fams <= set(FAMILIES)
    # deterministic
    again = make_trajectory_set("train")
    assert all(np.array_equal(trajectory_params(lib, i), trajectory_params(again, i)) for i in range(30))


@pytest.mark.parametrize("kind", ["train", "heldout"])
def test_speed_bound_and_tangent_heading_on_device(kind):
    lib = make_trajectory_set(kind, count=64, seed=3)
    ids, t0, theta, t, out = _sample_on_device(lib)
    speed = np.linalg.norm(out[:, 2:4], axis=1)
    assert speed.max() <= 0.98 + 1e-4
    assert speed.min() >= MIN_SPEED * 0.99
    # heading is tangent to the path: velocity direction == heading
    heading_from_vel = np.arctan2(out[:, 3], out[:, 2])
    err = np.angle(np.exp(1j * (heading_from_vel - out[:, 4])))
    assert np.abs(err).max() < 1e-3
    # platform starts at the env origin
    _, _, _, _, at0 = _sample_on_device(lib, n=64, horizon=1e-9)
    assert np.abs(at0[:, :2]).max() < 1e-4


def test_yaw_rate_is_heading_derivative():
    lib = training_library()
    ids, t0, theta, t, out = _sample_on_device(lib, n=500)
    h = 1e-3
    arrays = lib.to_device("cpu")
    out2 = wp.zeros((500, 6), dtype=float, device="cpu")
    wp.launch(sample_platform_kernel, dim=500, device="cpu",
              inputs=[arrays, wp.array(ids, dtype=wp.int32),
                      wp.array(t0), wp.array(theta), wp.array(t + h), out2])
    fd = np.angle(np.exp(1j * (out2.numpy()[:, 4] - out[:, 4]))) / h
    assert np.abs(fd - out[:, 5]).max() < 0.02


def test_heldout_differs_from_training_and_is_reproducible():
    train = training_library()
    a = heldout_library(50, seed=11)
    b = heldout_library(50, seed=11)
    c = heldout_library(50, seed=12)
    for i in range(50):
        pa = trajectory_params(a, i)
        assert np.array_equal(pa, trajectory_params(b, i))
        assert min(np.abs(pa - trajectory_params(train, j)).max() for j in range(30)) > 1e-6
    assert not np.array_equal(trajectory_params(a, 0), trajectory_params(c, 0))
    with pytest.raises(ValueError, match="trajectory_set"):
        make_trajectory_set("test")


def test_platform_kinematic_body_follows_trajectory_with_matching_velocity():
    w = make_world(1, traj_ids=[20])  # a lane change
    p0 = husky_pose(w)[0, :2].copy()
    run(w, 1)
    p1 = husky_pose(w)[0, :2]
    v = husky_twist(w)[0, :3]
    # one control step later the pose moved by ~ v * dt, and the joint coordinates agree with the body ones
    assert np.linalg.norm((p1 - p0) / w.cfg.dt - v[:2]) < 0.02
    jq = w.state_0.joint_q.numpy()[7:14]
    assert np.allclose(jq, husky_pose(w)[0], atol=1e-6)
    assert abs(husky_pose(w)[0, 2]) < 1e-6  # stays on the ground


@pytest.mark.parametrize("seed", range(6))
def test_heldout_sets_build_for_any_seed(seed):
    # aperiodic curves must respect the speed bound after time scaling (regression: seeds 0 and 2 failed)
    lib = heldout_library(128, seed=seed)
    vmin, vmax = lib.speed_range()
    assert vmax.max() <= 0.98 and vmin.min() >= MIN_SPEED
