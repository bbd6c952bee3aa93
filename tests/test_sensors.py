"""Sensor corruption statistics: flicker rate, noise ratio, sample-and-hold, clean critic, sync mode."""

import numpy as np
import pytest
import torch

from helpers import hover
from tasks import make_env, scenario_sensor_cfg
from uav_warp.sensors import SensorCfg


def rollout(env, steps):
    pol, cri = [], []
    a = hover(env)
    for _ in range(steps):
        obs, *_ = env.step(a)
        pol.append(obs["policy"])
        cri.append(obs["critic"])
    return torch.stack(pol), torch.stack(cri)


def clean_from_state(env):
    """The 13-vector computed independently from the simulator state (torch, world/body frames), for an env
    with ``obs_frame="world"`` (tests/test_task.py relates the heading frame to it)."""
    st = env.drone_state()
    pose, twist = st["pose"], st["twist"]
    deck = env.platform_state()
    h = env.cfg.husky.deck_height + env.cfg.quadrotor.gear_height
    d = torch.stack([deck[:, 0], deck[:, 1], torch.full_like(deck[:, 0], h)], 1) - pose[:, :3]
    q = pose[:, 3:7] * torch.where(pose[:, 6:7] < 0, -1.0, 1.0)
    u, w = -q[:, :3], q[:, 3:4]  # inverse rotation
    v = twist[:, 3:6]
    omega_b = v + 2 * torch.cross(u, torch.cross(u, v, dim=1) + w * v, dim=1)
    c = env.cfg
    return torch.cat([d * c.obs_scale_pos, twist[:, :3] * c.obs_scale_vel, omega_b * c.obs_scale_ang_vel, q], 1)


def test_scenario_names():
    assert scenario_sensor_cfg("mdp") == SensorCfg()
    assert scenario_sensor_cfg("flicker_0.3").flicker_p == 0.3
    assert scenario_sensor_cfg("noise_0.25").noise_s == 0.25
    c = scenario_sensor_cfg("flicker_0.1_noise_0.2")
    assert (c.flicker_p, c.noise_s) == (0.1, 0.2)
    r = scenario_sensor_cfg("flicker_0.3_noise_0.1_rates_sync_ramp500")
    assert (r.flicker_p, r.noise_s, r.sensor_rates, r.flicker_sync, r.noise_ramp_steps) == (0.3, 0.1, True, True, 500)
    assert scenario_sensor_cfg("mdp_rates") == SensorCfg(sensor_rates=True)
    for bad in ("flicker", "noise_-1", "flicker_1.0", "mdp2", "flicker_0.3noise_0.1x", "flicker_0.3_fast", "_rates"):
        with pytest.raises(ValueError, match="valid forms"):
            scenario_sensor_cfg(bad)


def test_flicker_fraction_matches_p_and_critic_stays_clean():
    env = make_env("flicker_0.3", num_envs=64, device="cpu", seed=0, obs_frame="world")
    pol, cri = rollout(env, 100)
    zeroed = (pol == 0).all(-1).float()  # (T, N)
    assert abs(zeroed.mean().item() - 0.3) < 0.02
    # independent per env: on a typical step, some envs flicker and others don't
    frac = zeroed.mean(1)
    assert ((frac > 0) & (frac < 1)).float().mean() > 0.9
    # unflickered frames are the clean state; the critic's first 13 entries are always clean
    keep = zeroed[-1] == 0
    assert torch.allclose(pol[-1][keep], cri[-1][keep, :13])
    assert torch.allclose(cri[-1][:, :13], clean_from_state(env), atol=1e-5)
    # time since the last valid observation (critic column 22) counts flickered steps
    tsv = cri[:, :, 22]
    assert torch.all(tsv[zeroed == 0] == 0)
    assert torch.all(tsv[zeroed == 1] >= env.cfg.sim.dt - 1e-6)


def test_synchronised_flicker_zeroes_all_envs_together():
    env = make_env("flicker_0.4", num_envs=32, device="cpu", seed=0,
                   sensors=SensorCfg(flicker_p=0.4, flicker_sync=True))
    pol, _ = rollout(env, 150)
    zeroed = (pol == 0).all(-1).float()
    frac = zeroed.mean(1)
    assert torch.all((frac == 0) | (frac == 1))
    assert abs(frac.mean().item() - 0.4) < 0.1  # 150 shared draws


def test_noise_ratio_matches_s():
    env = make_env("noise_0.2", num_envs=64, device="cpu", seed=0)
    pol, cri = rollout(env, 40)
    clean = cri[..., :13]
    big = clean.abs() > 0.05
    rel = ((pol - clean) / clean.abs())[big]
    assert abs(rel.std().item() - 0.2) < 0.01
    assert abs(rel.mean().item()) < 0.01


def test_noise_ramp_scales_the_ratio_over_steps():
    env = make_env("noise_0.2", num_envs=64, device="cpu", seed=0,
                   sensors=SensorCfg(noise_s=0.2, noise_ramp_steps=100))
    pol, cri = rollout(env, 100)
    clean = cri[..., :13]

    def ratio(t0, t1):
        c, p = clean[t0:t1], pol[t0:t1]
        big = c.abs() > 0.05
        return ((p - c) / c.abs())[big].std().item()

    # at step k the ratio is 0.2 * k / 100 (the step counter counts from env creation)
    assert ratio(0, 10) < 0.03
    assert ratio(45, 55) == pytest.approx(0.1, abs=0.015)


def test_sample_and_hold_holds_for_the_drawn_period():
    env = make_env("mdp", num_envs=16, device="cpu", seed=0, episode_length_s=30.0,
                   sensors=SensorCfg(sensor_rates=True))
    rates = env._sensor_rate.numpy().copy()  # per env, per group [Hz], drawn at reset
    assert rates.min() >= 10.0 and rates.max() <= 60.0 and rates.std() > 5.0
    steps = 200
    pol, cri = rollout(env, steps)
    alive = env.episode_length_buf.numpy() == steps  # envs that kept their episode (and rates)
    assert alive.sum() >= 8
    groups = ((0, 3), (3, 6), (6, 9), (9, 13))
    for g, (a, b) in enumerate(groups):
        x = pol[:, :, a:b].numpy()
        changes = (np.abs(np.diff(x, axis=0)) > 0).any(-1).sum(0)  # new samples after the first step
        expected = rates[:, g] * env.cfg.sim.dt * (steps - 1)
        assert np.all(np.abs(changes - expected)[alive] <= 1.5), (g, changes, expected)
        # a held value is an exact copy of the clean value at its sampling step
        last_change = np.argmax(np.flip(np.abs(np.diff(x, axis=0)) > 0, 0).any(-1), axis=0)
        t_sample = steps - 1 - last_change
        for e in np.flatnonzero(alive)[:4]:
            assert np.allclose(x[-1, e], cri[t_sample[e], e, a:b].numpy())


def test_same_seed_same_corruption():
    a = make_env("flicker_0.1_noise_0.25", num_envs=8, device="cpu", seed=7)
    b = make_env("flicker_0.1_noise_0.25", num_envs=8, device="cpu", seed=7)
    c = make_env("flicker_0.1_noise_0.25", num_envs=8, device="cpu", seed=8)
    pa, _ = rollout(a, 10)
    pb, _ = rollout(b, 10)
    pc, _ = rollout(c, 10)
    assert torch.equal(pa, pb) and not torch.equal(pa, pc)
