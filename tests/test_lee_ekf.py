"""The Lee-EKF baseline: allocation, geometric control in the simulator, the deck filter, and landings."""

import math

import numpy as np
import pytest
import torch
import warp as wp

from helpers import drone_pose, drone_twist, hover_action, make_world
from tasks import LandingEnvCfg, make_env, scenario_sensor_cfg
from tasks.observations import policy_layout
from uav_warp.control import EkfParams, LeeController, LeeEkfController, LeeGains, RelativeDeckEkf, allocation_matrix
from uav_warp.control.lee import quat_to_rotmat
from uav_warp.control.planner import APPROACH, DESCEND, LANDED, WAIT, LandingPlanner, PlannerParams, quintic
from uav_warp.obs_layout import ObsLayout
from uav_warp.params import default_quadrotor

torch.set_num_threads(1)


# ---------------------------------------------------------------------------------------------------
# allocation


def test_allocation_round_trip_and_signs():
    q = default_quadrotor()
    A = allocation_matrix(q, dtype=torch.float64)
    T = torch.rand(256, 4, dtype=torch.float64) * q.thrust_max
    w = T @ A.T
    assert torch.allclose(w @ torch.linalg.inv(A).T, T, atol=1e-9)
    assert torch.allclose(w[:, 0], T.sum(1))
    a = q.arm_length / math.sqrt(2)
    # the simulator's conventions (tests/test_physics.py): left rotors (2, 3) up -> +Mx; front (1, 2) up ->
    # -My; CCW rotors (1, 3) up -> -Mz
    dT = 1.0
    assert torch.allclose(A @ torch.tensor([0, dT, dT, 0], dtype=torch.float64),
                          torch.tensor([2 * dT, 2 * a * dT, 0, 0], dtype=torch.float64), atol=1e-12)
    assert torch.allclose(A @ torch.tensor([dT, dT, 0, 0], dtype=torch.float64),
                          torch.tensor([2 * dT, 0, -2 * a * dT, 0], dtype=torch.float64), atol=1e-12)
    assert float((A @ torch.tensor([dT, 0, dT, 0], dtype=torch.float64))[3]) == pytest.approx(-2 * q.moment_ratio)


def test_allocate_is_exact_when_feasible_and_bounded_otherwise():
    q = default_quadrotor()
    lee = LeeController(q)
    T = q.hover_thrust + (torch.rand(64, 4) - 0.5) * 4.0  # well inside [0, T_max]
    w = lee.wrench(T)
    assert torch.allclose(lee.allocate(w[:, 0], w[:, 1:]), T, atol=1e-4)
    # an infeasible roll moment: thrust stays in range, collective kept, moment direction kept
    f = torch.full((2,), 2 * q.weight)
    M = torch.tensor([[50.0, 0.0, 0.0], [10.0, -10.0, 5.0]])
    T = lee.allocate(f, M)
    assert (T >= 0).all() and (T <= q.thrust_max + 1e-5).all()
    w = lee.wrench(T)
    assert torch.allclose(w[:, 0], f, rtol=1e-4)
    assert w[0, 1] > 0 and abs(float(w[0, 2])) < 1e-4
    assert torch.nn.functional.cosine_similarity(w[1:, 1:3], M[1:, 0:2]).item() > 0.999
    a = lee.thrust_to_action(torch.tensor([[0.0, q.thrust_max, q.hover_thrust, 2 * q.thrust_max]]))
    assert torch.allclose(a, torch.tensor([[-1.0, 1.0, hover_action(q), 1.0]]))


def test_gains_follow_the_airframe():
    q = default_quadrotor()
    g = LeeGains.from_params(q, wn_pos=(2.0, 2.0, 2.0), zeta_pos=1.0, wn_att=(10.0, 10.0, 4.0), zeta_att=1.0)
    assert g.kx[0] == pytest.approx(q.mass * 4.0) and g.kv[0] == pytest.approx(2 * q.mass * 2.0)
    assert g.kR[0] == pytest.approx(q.inertia[0] * 100.0) and g.kR[2] == pytest.approx(q.inertia[2] * 16.0)
    heavy = LeeGains.from_params(q.replace(mass=4.0))
    assert heavy.kx[0] == pytest.approx(2 * LeeGains.from_params(q).kx[0])


# ---------------------------------------------------------------------------------------------------
# Lee controller in the simulator (no task terminations)


def _lee_run(world, lee, targets, steps):
    """Fly ``world`` with ``lee`` to fixed world setpoints ``targets`` (N, 3); positions (steps, N, 3)."""
    n = world.num_envs
    tgt = torch.as_tensor(targets, dtype=torch.float32)
    zeros = torch.zeros(n, 3)
    traj = []
    for _ in range(steps):
        pose = torch.from_numpy(drone_pose(world).copy())
        twist = torch.from_numpy(drone_twist(world).copy())
        R = quat_to_rotmat(pose[:, 3:7])
        omega_b = torch.einsum("nji,nj->ni", R, twist[:, 3:6])
        yaw = torch.zeros(n)
        T = lee(pose[:, :3], twist[:, :3], R, omega_b, tgt, zeros, zeros, yaw)
        world.actions.assign(lee.thrust_to_action(T).numpy())
        world.simulate()
        traj.append(pose[:, :3])
    wp.synchronize()
    return torch.stack(traj)


def test_lee_hovers_and_recovers_from_a_disturbed_start():
    q = default_quadrotor()
    w = make_world(2)
    start = np.array([[20.0, 20.0, 3.0], [-20.0, 20.0, 3.0]], np.float32)
    tilt = [math.sin(0.1), 0.0, 0.0, math.cos(0.1)]  # 0.2 rad roll
    w.set_drone_state([0, 1], start, [(0, 0, 0, 1), tilt], [(0, 0, 0), (0.5, -0.5, 0.3)], [(0, 0, 0), (0.3, -0.3, 0.3)])
    traj = _lee_run(w, LeeController(q), start, 300)
    err = (traj - torch.from_numpy(start)).norm(dim=2)
    assert err[:, 0].max() < 0.01, err[:, 0].max()  # exact start: holds the hover
    assert err[:100, 1].max() < 0.5 and err[-50:, 1].max() < 0.03, (err[:100, 1].max(), err[-50:, 1].max())


def test_lee_tracks_a_one_metre_step_with_bounded_overshoot():
    q = default_quadrotor()
    w = make_world(3)
    start = np.array([[20.0, 20.0, 3.0], [-20.0, 20.0, 3.0], [20.0, -20.0, 3.0]], np.float32)
    w.set_drone_state([0, 1, 2], start)
    steps = np.eye(3, dtype=np.float32)  # +1 m in x, y and z
    traj = _lee_run(w, LeeController(q), start + steps, 400)
    rel = traj - torch.from_numpy(start)
    for i in range(3):
        along = rel[:, i, i]
        off = torch.cat([rel[:, i, :i], rel[:, i, i + 1:]], 1).abs().max()
        overshoot = float(along.max()) - 1.0
        assert overshoot < 0.15, (i, overshoot)  # the bound; the linear design (zeta = 0.9) predicts 0.2 %
        assert float(along[200]) > 0.9, (i, float(along[200]))  # 90 % within 2 s (wn = 2 rad/s, zeta = 0.9)
        assert abs(float(along[-1]) - 1.0) < 0.02, (i, float(along[-1]))
        assert off < 0.1, (i, off)


# ---------------------------------------------------------------------------------------------------
# deck filter on synthetic data


def _synthetic(n, steps, dt, seed=0, noise=0.2):
    """A platform at constant velocity and a UAV weaving around it: true r, v_u, a_u and noisy d, v."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(1, steps + 1, dtype=torch.float64) * dt
    vp = torch.tensor([0.8, -0.5, 0.0], dtype=torch.float64)
    target = torch.tensor([0.0, 0.0, 0.5], dtype=torch.float64) + t[:, None] * vp
    w1, w2 = 0.7, 1.3
    uav = torch.stack([-2.0 + 2.0 * torch.sin(w1 * t), 1.5 * torch.cos(w1 * t), 2.0 + 0.3 * torch.sin(w2 * t)], 1)
    v_u = torch.stack([2.0 * w1 * torch.cos(w1 * t), -1.5 * w1 * torch.sin(w1 * t), 0.3 * w2 * torch.cos(w2 * t)], 1)
    tm = t - 0.5 * dt  # mean acceleration over the step ending at t
    a_u = torch.stack([-2.0 * w1 ** 2 * torch.sin(w1 * tm), -1.5 * w1 ** 2 * torch.cos(w1 * tm),
                       -0.3 * w2 ** 2 * torch.sin(w2 * tm)], 1)
    r = target - uav
    shape = (steps, n, 3)
    d = r[:, None] + noise * r[:, None].abs() * torch.randn(shape, generator=g, dtype=torch.float64)
    v = v_u[:, None] + noise * v_u[:, None].abs() * torch.randn(shape, generator=g, dtype=torch.float64)
    f = lambda x: x.float()  # noqa: E731
    return f(r), f(vp), f(v_u), f(a_u), f(d), f(v)


def _run_filter(ekf, d, v, a_u, empty):
    est = []
    for k in range(d.shape[0]):
        ekf.step(d[k], v[k], empty[k], a_u[k].expand_as(d[k]))
        est.append(ekf.x.clone())
    return torch.stack(est)


@pytest.mark.parametrize("mode", ["naive", "gated"])
def test_ekf_converges_on_a_constant_velocity_target(mode):
    n, steps, dt = 64, 400, 0.01
    r, vp, _, a_u, d, v = _synthetic(n, steps, dt)
    ekf = RelativeDeckEkf(n, dt, EkfParams(noise_ratio=0.2), mode=mode)
    est = _run_filter(ekf, d, v, a_u, torch.zeros(steps, n, dtype=torch.bool))
    late = slice(300, 400)
    err_r = (est[late, :, 0:3] - r[late, None]).norm(dim=2)
    err_raw = (d[late] - r[late, None]).norm(dim=2)
    err_vp = (est[-1, :, 3:6] - vp).norm(dim=1)
    assert err_r.pow(2).mean().sqrt() < 0.35 * err_raw.pow(2).mean().sqrt(), (err_r.mean(), err_raw.mean())
    assert err_vp.mean() < 0.1, err_vp.mean()
    assert (ekf.P.diagonal(dim1=1, dim2=2) > 0).all()
    if mode == "gated":  # noise-only frames pass the gate (a few per mille rejected at most)
        assert ekf.accepted.float().mean() > 0.95


def test_ekf_dropped_frames_gated_predicts_naive_is_pulled_to_zero():
    n, steps, dt = 16, 400, 0.01
    r, _, _, a_u, d, v = _synthetic(n, steps, dt, seed=1, noise=0.1)
    empty = torch.zeros(steps, n, dtype=torch.bool)
    drop = slice(300, 360)  # 0.6 s of flicker: the whole observation is zero
    empty[drop] = True
    d, v = d.clone(), v.clone()
    d[drop] = 0.0
    v[drop] = 0.0
    out = {}
    for mode in ("naive", "gated"):
        ekf = RelativeDeckEkf(n, dt, EkfParams(noise_ratio=0.1), mode=mode)
        out[mode] = _run_filter(ekf, d, v, a_u, empty)
    err = {m: (e[:, :, 0:3] - r[:, None]).norm(dim=2) for m, e in out.items()}
    k0, k1 = drop.start - 1, drop.stop - 1
    # gated: dead-reckons through 0.6 s (|r| ~ 4 m) and is still locked on afterwards
    assert err["gated"][k1].max() < 0.15 and (err["gated"][k1] - err["gated"][k0]).max() < 0.1, err["gated"][k1]
    assert err["gated"][k1 + 20].max() < 0.15
    # naive: takes the zeros as measurements and believes d = 0
    assert (out["naive"][k1, :, 0:3].norm(dim=1) < 0.1 * r[k1].norm()).all()
    assert err["naive"][k1].min() > 3.0


def test_ekf_gate_rejects_an_outlier():
    n, steps, dt = 8, 200, 0.01
    r, _, _, a_u, d, v = _synthetic(n, steps, dt, seed=2, noise=0.0)  # clean data, as in mdp
    d = d.clone()
    d[150] += torch.tensor([2.0, -2.0, 1.0])
    res = {}
    for mode in ("naive", "gated"):
        ekf = RelativeDeckEkf(n, dt, EkfParams(noise_ratio=0.0), mode=mode)
        res[mode] = _run_filter(ekf, d, v, a_u, torch.zeros(steps, n, dtype=torch.bool))
    jump = {m: (e[150, :, 0:3] - r[150]).norm(dim=1) for m, e in res.items()}
    assert jump["gated"].max() < 0.01 and jump["naive"].min() > 0.1, jump


def test_ekf_gated_skips_held_samples():
    """10 Hz sample-and-hold at a 100 Hz filter: gated takes only the fresh samples as measurements (a held one
    carries no news) and tracks better than naive, which re-counts each held sample ten times."""
    n, steps, dt = 16, 400, 0.01
    r, _, _, a_u, d, v = _synthetic(n, steps, dt, seed=3, noise=0.1)
    hold = (torch.arange(steps) // 10) * 10
    d, v = d[hold], v[hold]
    est, acc = {}, {}
    for mode in ("naive", "gated"):
        ekf = RelativeDeckEkf(n, dt, EkfParams(noise_ratio=0.1), mode=mode)
        rows, accepted = [], []
        for k in range(steps):
            ekf.step(d[k], v[k], torch.zeros(n, dtype=torch.bool), a_u[k].expand_as(d[k]))
            rows.append(ekf.x.clone())
            accepted.append(ekf.accepted.clone())
        est[mode], acc[mode] = torch.stack(rows), torch.stack(accepted)
    fresh = torch.arange(steps) % 10 == 0
    late = slice(200, steps)
    assert acc["gated"][late][fresh[late]].all() and not acc["gated"][late][~fresh[late]].any()
    assert acc["naive"][late].all()
    err = {m: (e[late, :, 0:3] - r[late, None]).norm(dim=2).pow(2).mean().sqrt() for m, e in est.items()}
    assert err["gated"] < 0.85 * err["naive"], err
    ekf.reset(torch.ones(n, dtype=torch.bool))  # after a reset the first frame counts, whatever it repeats
    ekf.step(d[-1], v[-1], torch.zeros(n, dtype=torch.bool), a_u[-1].expand_as(d[-1]))
    assert ekf.accepted.all()


# ---------------------------------------------------------------------------------------------------
# planner on hand-made estimates


def test_quintic_profile_is_smooth():
    s = torch.linspace(0, 1, 101)
    y, dy, ddy = quintic(s)
    assert float(y[0]) == 0.0 and float(y[-1]) == pytest.approx(1.0)
    assert float(dy[0]) == 0.0 and float(dy[-1]) == pytest.approx(0.0, abs=1e-6)
    assert float(ddy[0]) == 0.0 and float(ddy[-1]) == pytest.approx(0.0, abs=1e-5)
    assert (y[1:] >= y[:-1]).all()


def test_planner_phases_hold_abort_and_touchdown():
    dt = 0.01
    pl = LandingPlanner(4, dt)
    p = pl.p
    vp = torch.tensor([[0.5, -0.3, 0.0]]).repeat(4, 1)
    valid = torch.tensor([True, True, True, False])
    r = torch.tensor([[0.0, 0.0, -p.hover_height]]).repeat(4, 1)  # UAV exactly at the hover point
    p_d, v_d, _ = pl.plan(r, vp, vp, valid)
    assert pl.phase.tolist() == [APPROACH] * 3 + [WAIT]
    assert torch.allclose(v_d[:3], vp[:3]) and torch.allclose(p_d[0], torch.tensor([0, 0, p.hover_height]))
    for _ in range(int(p.settle_time / dt) + 2):
        pl.plan(r, vp, vp, valid)
    assert pl.phase.tolist() == [DESCEND] * 3 + [WAIT]
    # env 0 centred (clock runs), env 1 off by 0.25 m (clock pauses), env 2 off by 0.5 m (abort)
    r_off = r.clone()
    r_off[1, 0] = 0.25
    r_off[2, 0] = 0.5
    tau0 = pl.tau.clone()
    for _ in range(100):
        p_d, v_d, a_d = pl.plan(r_off, vp, vp, valid)
    assert pl.phase.tolist() == [DESCEND, DESCEND, APPROACH, WAIT]
    assert float(pl.tau[0] - tau0[0]) == pytest.approx(1.0, abs=1e-3) and float(pl.tau[1]) == float(tau0[1])
    assert p_d[0, 2] < p.hover_height and v_d[0, 2] < vp[0, 2] and int(pl.aborts[2]) == 1
    # env 0 reaches the end of the profile sitting on the deck: touchdown -> LANDED
    for _ in range(int(p.descent_time / dt)):
        pl.plan(torch.zeros(4, 3), vp, vp, valid)
    assert int(pl.phase[0]) == LANDED
    pl.reset(torch.tensor([True, False, False, False]))
    assert pl.phase.tolist()[0] == WAIT and float(pl.tau[0]) == 0.0


def test_join_descent_picks_up_a_uav_under_the_hover_point_at_its_own_height():
    """DAgger labels: a UAV that came down without hovering is told to go on down from where it is (with
    join_descent), not to climb back to the hover point (the baseline's default)."""
    dt = 0.01
    vp = torch.tensor([[0.5, -0.3, 0.0]]).repeat(3, 1)
    valid = torch.ones(3, dtype=torch.bool)
    # env 0: centred 0.5 m above the target; env 1: 0.5 m high but 0.3 m off the axis; env 2: at the hover point
    hover = PlannerParams().hover_height
    r = torch.tensor([[0.0, 0.0, -0.5], [0.3, 0.0, -0.5], [0.0, 0.0, -hover]])
    base = LandingPlanner(3, dt)
    p_d, _, _ = base.plan(r, vp, vp, valid)
    assert base.phase.tolist() == [APPROACH] * 3 and float(p_d[0, 2]) == pytest.approx(hover)  # back up

    pl = LandingPlanner(3, dt, PlannerParams(join_descent=True))
    p_d, v_d, _ = pl.plan(r, vp, vp, valid)
    assert pl.phase.tolist() == [DESCEND, APPROACH, APPROACH]  # only the centred, low UAV joins
    assert float(p_d[0, 2]) == pytest.approx(0.5, abs=1e-4)  # the profile at its own height
    assert float(v_d[0, 2]) < float(vp[0, 2])  # and going down, relative to the deck
    z = torch.linspace(-0.2, 1.4, 33)
    z_back = pl.profile(pl.clock_at_height(z))[0]
    inside = (z > -pl.p.touchdown_depth) & (z < hover)
    assert torch.allclose(z_back[inside], z[inside], atol=1e-4)
    assert torch.allclose(z_back[~inside], z[~inside].clamp(-pl.p.touchdown_depth, hover), atol=1e-4)



def test_join_speed_gives_the_joined_uav_a_slow_profile_of_its_own():
    """With join_speed the joined descent starts at rest at the UAV's height and passes the deck at join_speed;
    flown exactly, that is slower than the full profile joined at the same height (0.37 m/s from any height), and a
    reset gives the env back the full profile."""
    dt, speed = 0.01, 0.3
    vp = torch.zeros(2, 3)
    valid = torch.ones(2, dtype=torch.bool)
    planners = [LandingPlanner(2, dt, PlannerParams(join_descent=True, join_speed=s, touchdown_steps=10 ** 6))
                for s in (speed, 0.0)]  # no touchdown: the profile runs through the deck height
    deck_speed = []
    for pl in planners:
        pos = torch.tensor([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5]])
        vz, crossing = [], None
        for _ in range(800):
            p_d, v_d, _ = pl.plan(-pos, vp, vp, valid)
            vz.append(float(v_d[0, 2]))
            if crossing is None and float(p_d[0, 2]) <= 0.0:
                crossing = -float(v_d[0, 2])
            pos = p_d.clone()  # the UAV on the profile
        deck_speed.append(crossing)
        if pl.p.join_speed > 0:
            assert vz[0] == pytest.approx(0.0, abs=1e-6)  # at rest where it joins
            assert deck_speed[-1] == pytest.approx(speed, abs=0.01)  # at the deck at join_speed (one frame late)
    assert deck_speed[1] > 0.35
    pl = planners[0]
    pl.reset(torch.tensor([True, False]))
    assert float(pl.z_start[0]) == pytest.approx(pl.p.hover_height) and float(pl.t_descent[0]) == pytest.approx(3.5)
    assert float(pl.z_start[1]) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="join_speed"):
        PlannerParams(join_speed=-1.0)


def test_join_speed_gain_labels_the_descent_by_height_alone():
    """With join_speed_gain the descent label is a function of the state: the UAV's own height, falling at
    min(join_speed + gain * h, join_max_speed); a UAV that fell faster than that is told to slow down, never to climb;
    off-centre above the commit height the descent holds (0 m/s); flown exactly it reaches the deck at join_speed."""
    dt, v0, k = 0.01, 0.2, 0.5
    pp = PlannerParams(join_descent=True, join_speed=v0, join_speed_gain=k, touchdown_steps=10 ** 6)
    assert pp.speed_by_height and not PlannerParams().speed_by_height
    valid = torch.ones(4, dtype=torch.bool)
    vp = torch.zeros(4, 3)
    pl = LandingPlanner(4, dt, pp)
    # envs 0 and 1 joined high and flew the law; envs 2 and 3 join now at the heights 0 and 1 reach
    pos = torch.tensor([[0.0, 0.0, 0.9], [0.0, 0.0, 0.6], [0.0, 0.0, 0.9], [0.0, 0.0, 0.6]])
    pl.plan(-pos, vp, vp, valid)
    for _ in range(60):
        p_d, v_d, _ = pl.plan(-pos, vp, vp, valid)
        pos[:2] = pos[:2] + v_d[:2] * dt
        pos[2:] = pos[:2]  # envs 2 and 3 sit where 0 and 1 are, reset so they have no history
        pl.reset(torch.tensor([False, False, True, True]))
        pl.plan(-pos, vp, vp, valid)  # they join (a history of one step)
    p_d, v_d, a_d = pl.plan(-pos, vp, vp, valid)
    assert pl.phase.tolist() == [DESCEND] * 4
    assert torch.equal(v_d[:2], v_d[2:]) and torch.equal(p_d[:2], p_d[2:])  # the same state, the same label
    h = pos[:, 2]
    assert torch.allclose(p_d[:, 2], h) and torch.allclose(-v_d[:, 2], (v0 + k * h).clamp(max=pp.join_max_speed))
    assert torch.equal(a_d, torch.zeros_like(a_d))
    # falling fast, far below where any profile would be: still down, at the speed of its height
    fast = torch.tensor([[0.0, 0.0, 0.05]] * 4)
    _, v_d, _ = pl.plan(-fast, vp, torch.tensor([[0.0, 0.0, -1.5]] * 4), valid)
    assert torch.allclose(v_d[:, 2], torch.full((4,), -(v0 + k * 0.05)))
    # off-centre above the commit height: hold; below it, committed
    off = torch.tensor([[0.2, 0.0, 0.5], [0.2, 0.0, 0.1], [0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])
    _, v_d, _ = pl.plan(-off, vp, vp, valid)
    assert float(v_d[0, 2]) == 0.0 and float(v_d[1, 2]) == pytest.approx(-(v0 + k * 0.1))
    assert float(v_d[3, 2]) == pytest.approx(-pp.join_max_speed)  # capped
    # flown exactly from the join, it reaches the deck at join_speed
    pl = LandingPlanner(1, dt, pp)
    z = torch.tensor([[0.0, 0.0, 0.8]])
    for _ in range(1000):
        _, v_d, _ = pl.plan(-z, vp[:1], vp[:1], valid[:1])
        if float(z[0, 2]) <= 0.0:
            break
        z = z + v_d * dt
    assert float(z[0, 2]) <= 0.0 and -float(v_d[0, 2]) == pytest.approx(v0, abs=1e-6)
    # touchdown: not while still falling through the touchdown band, only once stopped on the deck
    pl = LandingPlanner(1, dt, PlannerParams(join_descent=True, join_speed=v0, join_speed_gain=k))
    falling = torch.tensor([[0.0, 0.0, -v0]])
    for zi in torch.linspace(0.03, 0.0, 10):
        pl.plan(-torch.tensor([[0.0, 0.0, float(zi)]]), vp[:1], falling, valid[:1])
    assert pl.phase.tolist() == [DESCEND]
    for _ in range(pl.p.touchdown_steps):
        pl.plan(-torch.tensor([[0.0, 0.0, 0.0]]), vp[:1], vp[:1], valid[:1])
    assert pl.phase.tolist() == [LANDED]
    with pytest.raises(ValueError, match="join_speed_gain must be in"):
        PlannerParams(join_descent=True, join_speed=0.2, join_speed_gain=-1.0)
    with pytest.raises(ValueError, match="needs join_descent=True and join_speed > 0"):
        PlannerParams(join_descent=True, join_speed_gain=0.5)
    with pytest.raises(ValueError, match="join_max_speed"):
        PlannerParams(join_max_speed=0.0)


def test_join_radius_labels_an_off_centre_hover_with_a_descent():
    """A UAV hovering 0.25 m off the deck axis under the hover point: with the default radii (0.15 m) the label
    neither joins the descent nor, once descending, lets it run (a hold above the commit height); with
    join_radius=0.3 it joins and falls at the speed of its height, centring on the way (p_d on the axis); beyond
    the radius it still holds, and beyond abort_radius it climbs back."""
    dt, v0, k = 0.01, 0.1, 0.3
    valid, vp = torch.ones(3, dtype=torch.bool), torch.zeros(3, 3)
    pos = torch.tensor([[0.25, 0.0, 0.8], [0.0, 0.25, 0.8], [0.32, 0.0, 0.8]])
    narrow = LandingPlanner(3, dt, PlannerParams(join_descent=True, join_speed=v0, join_speed_gain=k))
    wide = LandingPlanner(3, dt, PlannerParams(join_descent=True, join_speed=v0, join_speed_gain=k, join_radius=0.3))
    for _ in range(5):
        _, v_n, _ = narrow.plan(-pos, vp, vp, valid)
        p_w, v_w, _ = wide.plan(-pos, vp, vp, valid)
    assert narrow.phase.tolist() == [APPROACH] * 3 and torch.equal(v_n, torch.zeros_like(v_n))
    assert wide.phase.tolist() == [DESCEND, DESCEND, APPROACH]
    assert torch.allclose(-v_w[:2, 2], torch.full((2,), v0 + k * 0.8))
    assert torch.equal(p_w[:2, :2], torch.zeros(2, 2)) and float(v_w[2, 2]) == 0.0
    # joined, then pushed out to 0.32 m (inside abort_radius 0.35): the descent holds; out to 0.4 m: back to the hover
    out = torch.tensor([[0.32, 0.0, 0.7], [0.0, 0.4, 0.7], [0.32, 0.0, 0.8]])
    _, v_w, _ = wide.plan(-out, vp, vp, valid)
    assert float(v_w[0, 2]) == 0.0 and wide.phase.tolist() == [DESCEND, APPROACH, APPROACH]
    assert int(wide.aborts[1]) == 1
    with pytest.raises(ValueError, match=r"join_radius must be in \[0, 0.35\) m"):
        PlannerParams(join_descent=True, join_radius=0.35)
    with pytest.raises(ValueError, match="join_radius > 0 needs join_descent=True"):
        PlannerParams(join_radius=0.2)


# ---------------------------------------------------------------------------------------------------
# the whole controller


def test_controller_interface_and_dropped_frames():
    env_cfg = LandingEnvCfg(num_envs=4, scenario="flicker_0.3", sensors=scenario_sensor_cfg("flicker_0.3"))
    for mode in ("naive", "gated"):
        layout = policy_layout(env_cfg)
        c = LeeEkfController(env_cfg.quadrotor, layout, 4, "cpu", mode=mode, noise_ratio=env_cfg.sensors.noise_s)
        q = env_cfg.quadrotor
        zero = torch.zeros(4, 13)
        a = c.act(zero)  # a dropped first frame: no estimate yet
        assert a.shape == (4, 4) and torch.isfinite(a).all() and (a.abs() <= 1).all()
        if mode == "gated":  # waits level at hover thrust; naive believes it sits on the target
            hover = hover_action(q)
            assert torch.allclose(a, torch.full_like(a, hover), atol=0.05), a
            assert bool(c.waiting.all())
        obs = torch.zeros(4, 13)
        obs[:, layout["target_rel_pos"].slice] = torch.tensor([1.0, -2.0, -1.5]) * env_cfg.obs_scale_pos
        obs[:, layout["quat"].stop - 1] = 1.0  # w
        for _ in range(5):
            a = c(obs)
        assert torch.isfinite(a).all() and bool(c.ekf.initialized.all())
        c.reset(torch.tensor([True, False, False, True]))
        assert c.ekf.initialized.tolist() == [False, True, True, False]
    with pytest.raises(ValueError):
        LeeEkfController(env_cfg.quadrotor, layout, 4, "cpu", mode="bogus")
    with pytest.raises(ValueError, match="dt"):
        LeeEkfController(env_cfg.quadrotor, layout, 4, "cpu", dt=0.5)
    with pytest.raises(ValueError, match="quat"):  # a layout without the terms it reads
        LeeEkfController(env_cfg.quadrotor, ObsLayout.from_specs("x", [("lin_vel", 3, "obs", "m/s", 1.0, "")]), 4)


def test_privileged_controller_flies_on_the_clean_state_of_the_critic_group():
    """``lee_ekf:privileged`` reads the critic group's first 13 columns (the clean, undelayed state, in the policy
    layout) and ignores the corrupted policy group: fed a fully dropped policy observation, it acts as a controller
    given the clean one."""
    from tensordict import TensorDict

    env_cfg = LandingEnvCfg(num_envs=4, scenario="flicker_0.3", sensors=scenario_sensor_cfg("flicker_0.3"))
    layout = policy_layout(env_cfg)
    clean = torch.zeros(4, 13)
    clean[:, layout["target_rel_pos"].slice] = torch.tensor([1.0, -2.0, -1.5]) * env_cfg.obs_scale_pos
    clean[:, layout["quat"].stop - 1] = 1.0
    obs = TensorDict({"policy": torch.zeros(4, 13), "critic": torch.cat([clean, torch.randn(4, 10)], 1)},
                     batch_size=[4])
    priv = LeeEkfController(env_cfg.quadrotor, layout, 4, "cpu", noise_ratio=0.0, obs_group="critic")
    ref = LeeEkfController(env_cfg.quadrotor, layout, 4, "cpu", noise_ratio=0.0)
    for _ in range(5):
        a, b = priv(obs), ref(clean)
        assert torch.equal(a, b)
    assert bool(priv.ekf.initialized.all())
    with pytest.raises(ValueError, match="obs_group"):
        LeeEkfController(env_cfg.quadrotor, layout, 4, "cpu", obs_group="teacher")


def test_controller_applied_re_advances_the_motor_model_with_the_given_actions():
    """Where another pilot flew (teacher-student training), ``applied`` replaces the step's command in the internal
    first-order motor model: T' = T0 + (T_cmd - T0) (1 - exp(-dt / tau)), tau_up or tau_down by direction."""
    env_cfg = LandingEnvCfg(num_envs=2)
    q = env_cfg.quadrotor
    c = LeeEkfController(q, policy_layout(env_cfg), 2, "cpu", mode="gated", dt=0.01)
    obs = torch.zeros(2, 13)
    c.act(obs)
    T0 = c._motor_start.clone()
    assert torch.allclose(T0, torch.full_like(T0, q.hover_thrust))
    c.applied(torch.tensor([[-1.0] * 4, [1.0] * 4]))  # motors off / full thrust
    down = T0[0] * math.exp(-0.01 / q.tau_down)
    up = q.thrust_max + (T0[1] - q.thrust_max) * math.exp(-0.01 / q.tau_up)
    assert torch.allclose(c.motor[0], down, rtol=1e-5) and torch.allclose(c.motor[1], up, rtol=1e-5)
    assert torch.allclose(c.wrench_applied[0, 0], 2.0 * (T0[0, 0] + down[0]), rtol=1e-5)  # mean over the step
    c.applied(torch.tensor([[-1.0] * 4, [1.0] * 4]))  # idempotent: always from the step's start
    assert torch.allclose(c.motor[0], down, rtol=1e-5)


def _fly(scenario, mode, n=8, seed=0, max_s=15.0, settle_steps=100):
    """Run the Lee-EKF in ``scenario`` until each env has landed or ended its first episode; then keep
    going ``settle_steps`` to see that the landed UAVs stay. Returns (landed, failed, crashed_after)."""
    env = make_env(scenario, num_envs=n, device="cpu", seed=seed, episode_length_s=max_s)
    ctrl = LeeEkfController(env.cfg.quadrotor, env.obs_layouts["policy"], n, env.device, mode=mode,
                            dt=env.cfg.sim.dt, noise_ratio=env.cfg.sensors.noise_s)
    crit_layout = env.obs_layouts["critic"]
    radius = env.cfg.landing_radius
    obs = env.get_observations()
    ctrl.reset()
    landed = torch.zeros(n, dtype=torch.bool)
    failed = torch.zeros(n, dtype=torch.bool)
    crashed_after = torch.zeros(n, dtype=torch.bool)
    ended_after = torch.zeros(n, dtype=torch.bool)
    extra = 0
    for _ in range(env.max_episode_length + settle_steps):
        obs, _, dones, _ = env.step(ctrl(obs))
        ctrl.reset(dones)
        ep = env.last_episode
        crashed_after |= ep["done"] & ep["crashed"] & landed
        ended_after |= ep["done"] & landed
        landed |= ep["done"] & ep["landed"] & ~failed
        failed |= ep["done"] & ~landed
        crit = obs["critic"]
        on_deck_now = ((crit_layout.get(crit, "on_deck")[:, 0] > 0.5)
                       & (crit_layout.unscale(crit, "target_rel_pos").norm(dim=1) < radius))
        landed |= on_deck_now & ~dones & ~failed  # the env's own landing event: on deck and |d| < radius
        if bool((landed | failed).all()):
            extra += 1
            if extra > settle_steps:
                break
    assert (ctrl.phase[landed & ~ended_after] == LANDED).all()
    return landed, failed, crashed_after


@pytest.mark.parametrize("mode", ["naive", "gated"])
def test_lee_ekf_lands_on_the_moving_deck_mdp(mode):
    landed, failed, crashed_after = _fly("mdp", mode)
    assert int(landed.sum()) >= 7, (landed, failed)
    assert not crashed_after.any()


def test_lee_ekf_gated_lands_under_flicker():
    landed, failed, crashed_after = _fly("flicker_0.3", "gated", seed=3)
    assert int(landed.sum()) >= 6, (landed, failed)
    assert not crashed_after.any()


@pytest.mark.parametrize("scale", [0.7, 1.3])
def test_disturbance_observer_estimates_a_mass_error(scale):
    """The adaptive modes' observer: flying an airframe of ``scale`` times the nominal mass that the controller
    does not know, its vertical estimate settles at ``g (1 - scale)`` (hover: the rotors give the true weight, the
    model predicts ``f / m_nominal - g``); without the observer the estimate stays zero."""
    from rl.evaluate import lee_ekf_controller

    env = make_env(f"mass_{scale}", num_envs=16, device="cpu", seed=3)
    adaptive, plain = lee_ekf_controller(env, "privileged_adaptive"), lee_ekf_controller(env, "privileged")
    obs = env.get_observations()
    for _ in range(250):
        plain(obs)
        obs, _, dones, _ = env.step(adaptive(obs))
        adaptive.reset(dones)
        plain.reset(dones)
    expected = 9.81 * (1.0 - scale)
    assert abs(adaptive.a_dist[:, 2].mean().item() - expected) < 0.1 * abs(expected)
    assert adaptive.a_dist[:, :2].abs().max().item() < 0.2 * abs(expected)  # manoeuvres: inertia error
    assert not plain.a_dist.any() and not plain.alpha_dist.any()
    with pytest.raises(ValueError, match="disturbance_tau"):
        LeeEkfController(env.cfg.quadrotor, policy_layout(env.cfg), 4, "cpu", disturbance_tau=0.0)


@pytest.mark.slow
def test_adaptive_teacher_lands_under_wind_and_mass_error():
    """Wind drag and a mass error are what the plain controller's model lacks (no integral action): on held-out
    trials of ``wind_0-8`` and ``mass_0.7-1.3`` the observer's privileged controller lands (nearly) all."""
    from rl.evaluate import evaluate

    res = evaluate(None, "wind_0-8,mass_0.7-1.3", trials=16, seed=11, controller="lee_ekf:privileged_adaptive",
                   log=lambda m: None)
    for name, m in res["scenarios"].items():
        assert m["safe_landings"] >= 15, (name, m["safe_landings"])


def test_observation_delay_counts_the_steps_behind_the_policy_observation():
    """``LandingEnv.observation_delay``: the drawn delay (30 ms = 3 control steps) once the episode holds that
    many steps, fewer before (the delay ring outputs the episode's oldest vector); zeros without latency."""
    env = make_env("latency_30ms", num_envs=3, device="cpu", seed=0)
    assert env.max_observation_delay == 3
    seen = []
    for _ in range(5):
        env.step(torch.full((3, 4), env.cfg.quadrotor.hover_action))
        seen.append(env.observation_delay().tolist())
    assert seen[-1] == [3, 3, 3] and seen[0][0] < 3
    plain = make_env("mdp", num_envs=2, device="cpu", seed=0)
    assert plain.max_observation_delay == 0 and plain.observation_delay().tolist() == [0, 0]


@pytest.mark.slow
def test_the_delay_aware_teacher_lands_where_the_delay_breaks_the_adaptive_controller():
    """60 ms of observation delay (6 control steps) breaks the adaptive Lee-EKF's loops (it treats a 60 ms old
    state as current); told the delay, ``lee_ekf:adaptive_delay`` predicts across it and lands safely."""
    from rl.evaluate import evaluate

    def safe(controller):
        res = evaluate(None, "latency_60ms", trials=12, seed=11, controller=controller, log=lambda m: None)
        return res["scenarios"]["latency_60ms"]["safe_landings"]

    assert safe("lee_ekf:adaptive_delay") >= 11
    assert safe("lee_ekf:adaptive") <= 6
