"""Closed-form checks of the quadrotor physics: hover, free fall, motor lag, yaw reaction, carried on deck."""

import math

import numpy as np
import pytest

from helpers import drone_pose, drone_twist, hover_action, husky_pose, husky_twist, make_world, run, set_actions
from uav_warp.params import GRAVITY, default_quadrotor
from uav_warp.world import SimCfg

FAR = (20.0, 20.0, 3.0)  # far from the Husky: free flight


def test_hover_holds_altitude():
    q = default_quadrotor()
    w = make_world(2)
    w.set_drone_state([0, 1], FAR)
    assert q.hover_action == pytest.approx(hover_action(q))  # the property train.py seeds the policy mean with
    set_actions(w, hover_action(q))
    z0 = drone_pose(w)[:, 2].copy()
    run(w, 100)  # 1 s
    drift = np.abs(drone_pose(w)[:, 2] - z0)
    assert drift.max() < 0.01, drift
    assert np.abs(drone_pose(w)[:, :2] - np.array(FAR[:2])).max() < 0.01


def test_free_fall_matches_closed_form():
    # env 0: default drag; compare with z0 - (g/k)(t - (1 - exp(-k t))/k), k = c_z / m
    q = default_quadrotor()
    w = make_world(1)
    w.thrust.zero_()
    w.set_drone_state([0], (20.0, 20.0, 10.0))
    set_actions(w, -1.0)
    run(w, 100)
    t, k = 1.0, q.drag_linear[2] / q.mass
    expected = (GRAVITY / k) * (t - (1.0 - math.exp(-k * t)) / k)
    drop = 10.0 - drone_pose(w)[0, 2]
    assert abs(drop - expected) / expected < 0.01, (drop, expected)
    assert abs(-drone_twist(w)[0, 2] - GRAVITY / k * (1 - math.exp(-k * t))) / (GRAVITY * t) < 0.01


def test_free_fall_without_drag_is_parabolic():
    q = default_quadrotor().replace(drag_linear=(0.0, 0.0, 0.0))
    w = make_world(1, quad=q)
    w.thrust.zero_()
    w.set_drone_state([0], (20.0, 20.0, 10.0))
    set_actions(w, -1.0)
    run(w, 100)
    drop = 10.0 - drone_pose(w)[0, 2]
    expected = 0.5 * GRAVITY * 1.0**2
    assert abs(drop - expected) / expected < 0.01, (drop, expected)


def test_motor_lag_step_response():
    q = default_quadrotor()
    sim = SimCfg()
    w = make_world(1, sim=sim)
    w.thrust.zero_()
    w.set_drone_state([0], (20.0, 20.0, 50.0))
    cmd = 0.75 * q.thrust_max
    set_actions(w, 2 * cmd / q.thrust_max - 1.0)
    for n in range(1, 6):
        run(w, 1)
        t = n * sim.dt
        expected = cmd * (1.0 - math.exp(-t / q.tau_up))
        got = w.thrust.numpy()[0]
        assert np.allclose(got, expected, rtol=0.01), (t, got, expected)
    high = w.thrust.numpy()[0, 0]
    set_actions(w, -1.0)  # command 0: falls with tau_down
    for n in range(1, 6):
        run(w, 1)
        expected = high * math.exp(-n * sim.dt / q.tau_down)
        assert np.allclose(w.thrust.numpy()[0], expected, rtol=0.01)


def test_thrust_is_clamped_to_range():
    q = default_quadrotor()
    w = make_world(1)
    w.set_drone_state([0], (20.0, 20.0, 50.0))
    set_actions(w, 5.0)  # beyond [-1, 1]: clipped to full thrust
    run(w, 50)
    assert np.allclose(w.thrust.numpy(), q.thrust_max, rtol=1e-4)
    set_actions(w, -5.0)
    run(w, 100)
    assert (w.thrust.numpy() >= 0).all() and w.thrust.numpy().max() < 1e-3


def test_yaw_reaction_sign_and_magnitude():
    # rotors 1, 3 spin CCW (+1); more thrust on them yaws the airframe clockwise (negative body z rate)
    q = default_quadrotor().replace(drag_angular=0.0)
    w = make_world(1, quad=q)
    dT = 1.0
    thr = np.array([[q.hover_thrust + dT, q.hover_thrust - dT, q.hover_thrust + dT, q.hover_thrust - dT]], np.float32)
    w.thrust.assign(thr)
    set_actions(w, 2 * thr / q.thrust_max - 1.0)
    w.set_drone_state([0], (20.0, 20.0, 5.0))
    run(w, 10)  # 0.1 s
    wz = drone_twist(w)[0, 5]
    expected = -q.moment_ratio * 4 * dT / q.inertia[2] * 0.1
    assert wz < 0
    assert abs(wz - expected) / abs(expected) < 0.02, (wz, expected)
    # the X layout cancels roll/pitch torques for this pattern
    assert np.abs(drone_twist(w)[0, 3:5]).max() < 1e-3


def test_roll_torque_from_rotor_positions():
    # more thrust on the left rotors (2, 3; +y) rolls the airframe towards +x rotation (right side down)
    q = default_quadrotor().replace(drag_angular=0.0)
    w = make_world(1, quad=q)
    dT = 0.2
    thr = np.array([[q.hover_thrust - dT, q.hover_thrust + dT, q.hover_thrust + dT, q.hover_thrust - dT]], np.float32)
    w.thrust.assign(thr)
    set_actions(w, 2 * thr / q.thrust_max - 1.0)
    w.set_drone_state([0], (20.0, 20.0, 5.0))
    run(w, 5)
    wx = drone_twist(w)[0, 3]
    arm_y = q.arm_length / math.sqrt(2)
    expected = 4 * dT * arm_y / q.inertia[0] * 0.05
    assert abs(wx - expected) / expected < 0.03, (wx, expected)


@pytest.mark.parametrize("traj", [3, 4])  # a straight line at 0.98 m/s, a circle of radius 1.5 m
def test_drone_resting_on_moving_deck_is_carried(traj):
    q = default_quadrotor()
    w = make_world(1, traj_ids=[traj])
    hp = husky_pose(w)[0]
    hv = husky_twist(w)[0]
    target_z = w.husky.deck_height + q.gear_height
    w.thrust.zero_()
    set_actions(w, -1.0)
    w.set_drone_state([0], (hp[0], hp[1], target_z + 0.002), hp[3:7], hv[:3])
    run(w, 50)  # settle 0.5 s

    def in_deck_frame():
        d, h = drone_pose(w)[0], husky_pose(w)[0]
        yaw = 2 * math.atan2(h[5], h[6])
        rel = d[:2] - h[:2]
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], d[2]])

    start = in_deck_frame()
    run(w, 200)  # 2 s
    slip = np.linalg.norm(in_deck_frame()[:2] - start[:2])
    assert slip < 0.05, slip
    assert abs(in_deck_frame()[2] - target_z) < 0.01
    # velocity of the deck point under the drone (v + omega x r)
    h, hv = husky_pose(w)[0], husky_twist(w)[0]
    r = drone_pose(w)[0, :3] - h[:3]
    v_deck = hv[:3] + np.cross(hv[3:], r)
    assert np.linalg.norm(drone_twist(w)[0, :2] - v_deck[:2]) < 0.05
    assert np.linalg.norm(drone_twist(w)[0, :2]) > 0.3  # it really moves with the platform


def test_mujoco_solver_hovers_falls_and_carries():
    """The selectable SolverMuJoCo backend: same rotor wrench, same kinematic platform coupling."""
    q = default_quadrotor()
    w = make_world(3, sim=SimCfg(solver="mujoco"), traj_ids=[0, 0, 3])
    hp, hv = husky_pose(w)[2], husky_twist(w)[2]
    target_z = w.husky.deck_height + q.gear_height
    w.set_drone_state([0, 1, 2], [FAR, (20.0, -20.0, 10.0), (hp[0], hp[1], target_z + 0.002)],
                      [(0, 0, 0, 1), (0, 0, 0, 1), hp[3:7]], [(0, 0, 0), (0, 0, 0), hv[:3]])
    thr = w.thrust.numpy()
    thr[1:] = 0.0
    w.thrust.assign(thr)
    set_actions(w, np.array([[hover_action(q)] * 4, [-1.0] * 4, [-1.0] * 4], np.float32))
    run(w, 100)
    pose, twist = drone_pose(w), drone_twist(w)
    assert abs(pose[0, 2] - FAR[2]) < 0.01  # hover
    k = q.drag_linear[2] / q.mass
    expected = (GRAVITY / k) * (1.0 - (1.0 - math.exp(-k)) / k)
    assert abs((10.0 - pose[1, 2]) - expected) / expected < 0.01  # free fall with drag
    h = husky_pose(w)[2]
    assert abs(pose[2, 2] - target_z) < 0.01  # resting on the deck ...
    assert np.linalg.norm(pose[2, :2] - h[:2]) < 0.05  # ... and carried with it
    assert np.linalg.norm(twist[2, :2] - husky_twist(w)[2, :2]) < 0.05
