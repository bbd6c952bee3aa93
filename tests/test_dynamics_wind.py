"""Dynamics randomisation, wind and gusts, observation latency: closed forms, statistics, exact delays."""

import math

import numpy as np
import pytest
import torch
import warp as wp

from helpers import drone_twist, make_world, reset_all, run, set_actions
from tasks import make_env
from uav_warp.dynamics import DYN_COLUMNS, DynamicsCfg
from uav_warp.params import GRAVITY, default_quadrotor
from uav_warp.rng import env_streams
from uav_warp.wind import WindCfg, make_wind_params, wind_reset_kernel, wind_step_kernel
from uav_warp.world import SimCfg


def test_steady_wind_drift_matches_closed_form():
    """Level hover in a steady wind: horizontal velocity v(t) = w (1 - exp(-c t / m)) (linear drag c, mass m)."""
    c = 2.0
    q = default_quadrotor().replace(drag_linear=(c, c, c))
    w = make_world(4, quad=q, wind=WindCfg(speed=(3.0, 3.0), gust_std=0.0))
    reset_all(w)
    set_actions(w, q.hover_action)
    wind = w.wind_mean.numpy()
    np.testing.assert_allclose(np.linalg.norm(wind, axis=1), 3.0, rtol=1e-5)
    assert np.ptp(np.arctan2(wind[:, 1], wind[:, 0])) > 0.1  # directions differ per env
    np.testing.assert_array_equal(w.air_vel.numpy(), wind)
    t = 0.0
    for steps in (50, 50, 100, 300):
        run(w, steps)
        t += steps * w.cfg.dt
        v = drone_twist(w)[:, :3]
        expected = wind * (1.0 - math.exp(-c * t / q.mass))
        np.testing.assert_allclose(v[:, :2], expected[:, :2], rtol=5e-3, atol=1e-4)
        np.testing.assert_allclose(v[:, 2], 0.0, atol=1e-4)


def test_still_air_by_default():
    w = make_world(2)
    reset_all(w)
    assert not w.wind.enabled and not w.dynamics.enabled
    np.testing.assert_array_equal(w.air_vel.numpy(), 0.0)
    np.testing.assert_array_equal(w.dyn_scale.numpy(), 1.0)


def test_gust_process_statistics():
    """The OU gust: stationary from the first step, mean 0, std sigma (vertical: ratio * sigma), autocorrelation
    exp(-lag / tau)."""
    n, h, tau, sigma = 4096, 0.005, 0.5, 1.5
    cfg = WindCfg(speed=(0.0, 0.0), gust_std=sigma, gust_vertical_ratio=0.5, gust_tau=tau)
    p = make_wind_params(cfg, h)
    rng = env_streams(3, 4, n, "cpu")
    mean, gust, air = (wp.zeros(n, dtype=wp.vec3, device="cpu") for _ in range(3))
    wp.launch(wind_reset_kernel, dim=n, inputs=[p, wp.ones(n, dtype=wp.bool), rng, mean, gust, air], device="cpu")
    lag = int(round(tau / h))
    series = [gust.numpy().copy()]
    for _ in range(2 * lag):
        wp.launch(wind_step_kernel, dim=n, inputs=[p, rng, mean, gust, air], device="cpu")
        series.append(gust.numpy().copy())
    g = np.stack(series)  # (T, N, 3)
    std = np.array([sigma, sigma, 0.5 * sigma])
    for k in (0, lag, 2 * lag):
        assert np.all(np.abs(g[k].mean(0)) < 4 * std / math.sqrt(n))
        np.testing.assert_allclose(g[k].std(0), std, rtol=0.05)
    for k, expected in ((lag, math.exp(-1.0)), (2 * lag, math.exp(-2.0))):
        corr = (g[0] * g[k]).mean(0) / std**2
        np.testing.assert_allclose(corr, expected, atol=0.04)
    np.testing.assert_allclose(air.numpy(), gust.numpy())  # zero mean wind


@pytest.mark.parametrize("solver", ["xpbd", "mujoco"])
def test_mass_scale_reaches_the_model_and_the_hover_thrust(solver):
    """mass_scale 1.3: the model's mass is 1.3 m; the env's own hover command holds altitude, the nominal one sinks
    with a = g (1 / 1.3 - 1) after the motor lag: v(t) = a (t - tau_down (1 - exp(-t / tau_down)))."""
    q = default_quadrotor().replace(drag_linear=(0.0, 0.0, 0.0), drag_angular=0.0)
    w = make_world(2, quad=q, sim=SimCfg(solver=solver), dynamics=DynamicsCfg.fixed(1.3))
    reset_all(w)
    np.testing.assert_allclose(w.model.body_mass.numpy()[w.drone_body.numpy()], 1.3 * q.mass, rtol=1e-6)
    inertia = w.model.body_inertia.numpy()[w.drone_body.numpy()]
    np.testing.assert_allclose(np.diagonal(inertia, axis1=1, axis2=2), 1.3 * np.asarray([q.inertia] * 2), rtol=1e-6)
    np.testing.assert_allclose(w.hover_thrust.numpy(), 1.3 * q.hover_thrust, rtol=1e-6)
    np.testing.assert_allclose(w.thrust.numpy(), 1.3 * q.hover_thrust, rtol=1e-6)
    own = 2.0 * 1.3 * q.hover_thrust / q.thrust_max - 1.0
    set_actions(w, np.array([[own] * 4, [q.hover_action] * 4], np.float32))
    run(w, 50)
    t, tau = 0.5, q.tau_down
    a = GRAVITY * (1.0 / 1.3 - 1.0)
    vz = drone_twist(w)[:, 2]
    assert abs(vz[0]) < 2e-3
    assert vz[1] == pytest.approx(a * (t - tau * (1.0 - math.exp(-t / tau))), rel=0.01)


def test_com_offset_pitches_with_closed_form_rate():
    """A centre of mass 2 cm ahead of the rotor centre under hover thrust: pitch acceleration
    tau_y / I_yy = o_x * 4 T_h / I_yy about body y (no other torque at rest)."""
    q = default_quadrotor().replace(drag_linear=(0.0, 0.0, 0.0), drag_angular=0.0)
    dyn = DynamicsCfg.fixed(1.0)
    dyn.com_offset = (0.02, 0.0, 0.0)
    w = make_world(256, quad=q, dynamics=dyn, seed=1)
    reset_all(w)
    ox = w.com.numpy()[:, 0]
    assert np.ptp(ox) > 0.03 and np.all(np.abs(ox) <= 0.02)
    np.testing.assert_array_equal(w.model.body_com.numpy()[w.drone_body.numpy()], w.com.numpy())
    set_actions(w, q.hover_action)
    run(w, 2)
    t = 2 * w.cfg.dt
    wy = drone_twist(w)[:, 4]
    np.testing.assert_allclose(wy, ox * 4.0 * q.hover_thrust / q.inertia[1] * t, rtol=0.02, atol=1e-4)


def test_randomised_airframes_are_drawn_in_range_per_env_and_reset():
    cfg = DynamicsCfg(enabled=True)
    w = make_world(512, dynamics=cfg, seed=5)
    reset_all(w)
    s = w.dyn_scale.numpy()
    ranges = [cfg.mass_scale, cfg.inertia_scale] + [cfg.thrust_scale] * 4 + [cfg.motor_tau_scale, cfg.drag_scale]
    for i, (name, (lo, hi)) in enumerate(zip(DYN_COLUMNS, ranges)):
        assert lo <= s[:, i].min() and s[:, i].max() <= hi, name
        assert np.ptp(s[:, i]) > 0.8 * (hi - lo), name  # spread over the range
        assert abs(s[:, i].mean() - 0.5 * (lo + hi)) < 0.05 * (hi - lo) + 1e-6, name
    q = w.quad
    np.testing.assert_allclose(w.rotor_thrust_max.numpy(), q.thrust_max * s[:, 2:6], rtol=1e-6)
    np.testing.assert_allclose(w.drag.numpy(), np.asarray(q.drag_linear) * s[:, 7:8], rtol=1e-6)
    lag = w.motor_lag.numpy()
    np.testing.assert_allclose(lag[:, 0], 1.0 - np.exp(-w.cfg.substep_dt / (q.tau_up * s[:, 6])), rtol=1e-5)
    np.testing.assert_allclose(w.model.body_mass.numpy()[w.drone_body.numpy()], q.mass * s[:, 0], rtol=1e-6)
    first = s.copy()
    reset_all(w)
    assert not np.allclose(w.dyn_scale.numpy(), first)  # a new draw every episode
    again = make_world(512, dynamics=cfg, seed=5)
    reset_all(again)
    np.testing.assert_array_equal(again.dyn_scale.numpy(), first)  # reproducible from the seed


def test_dynamics_cfg_rejects_an_airframe_that_cannot_hover():
    with pytest.raises(ValueError, match="thrust-to-weight"):
        DynamicsCfg(enabled=True, mass_scale=(1.0, 3.0)).validate(default_quadrotor())
    with pytest.raises(ValueError, match="DynamicsCfg.mass_scale"):
        DynamicsCfg(mass_scale=(1.2, 0.8)).validate()
    with pytest.raises(ValueError, match="WindCfg.speed"):
        WindCfg(speed=(-1.0, 2.0)).validate()


def _clean_and_policy(env, steps, strict=True):
    pol, cri = [env.get_observations()["policy"].clone()], [env.get_observations()["critic"][:, :13].clone()]
    act = torch.full((env.num_envs, 4), env.cfg.quadrotor.hover_action)
    for _ in range(steps):
        obs, _, dones, _ = env.step(act)
        assert not (strict and dones.any())
        pol.append(obs["policy"].clone())
        cri.append(obs["critic"][:, :13].clone())
    return torch.stack(pol), torch.stack(cri)


def test_latency_delays_the_policy_group_exactly():
    """latency_40ms at 100 Hz: the policy sees the clean vector of 4 steps ago (the episode's first before that)."""
    env = make_env("latency_40ms", num_envs=4, device="cpu", seed=2)
    pol, clean = _clean_and_policy(env, 30)
    k = 4
    torch.testing.assert_close(pol[k:], clean[:-k], rtol=0, atol=0)
    for t in range(k):
        torch.testing.assert_close(pol[t], clean[0], rtol=0, atol=0)
    assert not torch.equal(pol[k + 1:], clean[k + 1:])


def test_latency_composes_with_flicker_and_is_drawn_per_episode():
    env = make_env("flicker_0.3_latency_0-80ms", num_envs=256, device="cpu", seed=4, privileged_critic=True)
    lat = env.get_observations()["critic"][:, env.obs_layouts["critic"]["obs_latency"].start]
    steps = torch.round(lat / env.cfg.sim.dt)
    assert steps.min() == 0 and steps.max() == 8 and len(torch.unique(steps)) == 9
    pol, _ = _clean_and_policy(env, 200, strict=False)
    zeroed = (pol == 0).all(-1).float().mean()
    assert abs(zeroed - 0.3) < 0.02  # the delayed stream still flickers at p


def test_robust_scenario_draws_fault_levels_per_env():
    env = make_env("robust", num_envs=512, device="cpu", seed=0)
    f, s = env._sensor_flicker.numpy(), env._sensor_noise.numpy()
    assert 0.0 <= f.min() and f.max() <= 0.5 and np.ptp(f) > 0.45
    assert 0.0 <= s.min() and s.max() <= 0.25 and np.ptp(s) > 0.22
    pol, _ = _clean_and_policy(env, 100, strict=False)
    per_env = (pol == 0).all(-1).float().mean(0).numpy()
    assert np.corrcoef(per_env, f)[0, 1] > 0.9  # each env flickers at its own drawn rate


def test_privileged_conditions_in_the_critic_only():
    env = make_env("robust_dr_wind_4", num_envs=16, device="cpu", seed=1, privileged_critic=True)
    lay = env.obs_layouts["critic"]
    obs = env.get_observations()
    assert obs["policy"].shape == (16, 13) and obs["critic"].shape == (16, lay.dim) and lay.dim == 23 + 18
    c = obs["critic"]
    torch.testing.assert_close(c[:, lay["airframe_scale"].slice], wp.to_torch(env.world.dyn_scale) - 1.0)
    faults = c[:, lay["sensor_faults"].slice]
    torch.testing.assert_close(faults[:, 0], wp.to_torch(env._sensor_flicker))
    torch.testing.assert_close(faults[:, 1], wp.to_torch(env._sensor_noise))
    torch.testing.assert_close(faults[:, 2:], wp.to_torch(env._sensor_rate) * env.cfg.sim.dt)
    assert 0.1 <= faults[:, 2:].min() and faults[:, 2:].max() <= 1.0  # 10-100 Hz at 100 Hz control
    air = torch.linalg.norm(c[:, lay["air_vel"].slice], dim=1) / env.cfg.obs_scale_vel
    assert (air - 4.0).abs().max() < 5.0  # the mean wind plus a gust of 0.8 m/s std per axis
    plain = make_env("robust_dr_wind_4", num_envs=16, device="cpu", seed=1)
    assert plain.get_observations()["critic"].shape == (16, 23)


def test_randomised_scenarios_step_finite_with_graph_capture_on_cpu():
    env = make_env("robust_dr_wind_0-8_latency_0-40ms", num_envs=32, device="cpu", seed=3,
                   sim={"use_cuda_graph": True}, episode_length_s=0.5, privileged_critic=True)
    act = torch.zeros(32, 4)
    ends = 0
    for _ in range(120):
        obs, rew, dones, _ = env.step(act)
        ends += int(dones.sum())
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(obs["critic"]).all() and torch.isfinite(rew).all()
    assert ends >= 32  # every env reset at least once under the graph, drawing new airframes and winds


def test_unit_mass_scale_is_the_nominal_airframe_bit_for_bit():
    """``mass_1.0`` goes through the randomisation path yet flies exactly as the nominal airframe (``mdp``)."""
    a = make_env("mdp", num_envs=8, device="cpu", seed=3)
    b = make_env("mass_1.0", num_envs=8, device="cpu", seed=3)
    assert b.cfg.dynamics.enabled and not a.cfg.dynamics.enabled
    for name in ("rotor_thrust_max", "motor_lag", "drag", "com", "hover_thrust"):
        np.testing.assert_array_equal(getattr(a.world, name).numpy(), getattr(b.world, name).numpy(), err_msg=name)
    gen = torch.Generator().manual_seed(0)
    for _ in range(60):
        act = torch.rand(8, 4, generator=gen) * 2 - 1
        oa, ra, _, _ = a.step(act)
        ob, rb, _, _ = b.step(act)
        assert torch.equal(oa["policy"], ob["policy"]) and torch.equal(ra, rb)
