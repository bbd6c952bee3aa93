"""Faults stay where they happen: a NaN / inf action or a blown-up physics state ends and resets only its own env,
is counted, leaks no non-finite value into observations, rewards or logs, and leaves the other envs of the batch
bit-identical to a run without the fault (both solvers)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tasks import make_env


def _run(n, steps, fault=None, solver="xpbd", seed=0, actions_fn=None):
    """Step ``n`` envs for ``steps`` steps with a fixed action sequence; ``fault(env, k, actions)`` may inject a
    fault at step k. Returns (obs list, reward list, done list, last extras, env)."""
    env = make_env("noise_0.1_rates", num_envs=n, device="cpu", seed=seed, sim={"solver": solver},
                   episode_length_s=5.0)
    gen = torch.Generator().manual_seed(7)
    hover = env.cfg.quadrotor.hover_action
    out = []
    extras = None
    for k in range(steps):
        a = (hover + 0.1 * torch.randn(n, 4, generator=gen)).float()
        if fault is not None:
            a = fault(env, k, a)
        obs, rew, done, extras = env.step(a)
        out.append((obs["policy"].clone(), obs["critic"].clone(), rew.clone(), done.clone()))
    return out, extras, env


def _assert_isolated(clean, faulty, bad: list[int], n: int):
    good = [i for i in range(n) if i not in bad]
    for (p0, c0, r0, d0), (p1, c1, r1, d1) in zip(clean, faulty):
        for t in (p1, c1, r1):
            assert torch.isfinite(t).all()
        assert torch.equal(p0[good], p1[good]) and torch.equal(c0[good], c1[good])
        assert torch.equal(r0[good], r1[good]) and torch.equal(d0[good], d1[good])


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_nonfinite_action_resets_only_its_env_and_is_counted(value):
    n, k_fault = 4, 5

    def fault(env, k, a):
        if k == k_fault:
            a[2, 1] = value
        return a

    clean, _, _ = _run(n, 12)
    faulty, extras, env = _run(n, 12, fault)
    _assert_isolated(clean, faulty, [2], n)
    assert bool(faulty[k_fault][3][2]) and not bool(clean[k_fault][3][2])  # that env's episode ended there
    assert float(extras["log"]["nonfinite_actions"]) == 1.0 and float(extras["log"]["nonfinite_resets"]) == 0.0
    assert all(math.isfinite(float(v)) for v in extras["log"].values())
    assert not torch.isnan(faulty[k_fault + 1][0][2]).any()


def test_actions_of_the_wrong_type_shape_or_device_raise_naming_what_was_expected():
    env = make_env("mdp", num_envs=2, device="cpu")
    with pytest.raises(TypeError, match="float32"):
        env.step(torch.zeros(2, 4, dtype=torch.float64))
    with pytest.raises(TypeError, match="torch.Tensor"):
        env.step(np.zeros((2, 4), dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        env.step(torch.zeros(2, 5))
    with pytest.raises(ValueError, match="device"):
        env.step(torch.zeros(2, 4, device="meta"))


def _place(env, i, pos=None, lin_vel=None, quat=None):
    pose, twist = env.world.drone_state()
    p = pose[i, :3].numpy() if pos is None else np.asarray(pos, dtype=np.float32)
    q = pose[i, 3:].numpy() if quat is None else np.asarray(quat, dtype=np.float32)
    v = twist[i, :3].numpy() if lin_vel is None else np.asarray(lin_vel, dtype=np.float32)
    env.world.set_drone_state([i], p[None], q[None], v[None], twist[i, 3:].numpy()[None])


FAULTS = {
    "nan_state": lambda env, i: _place(env, i, pos=(math.nan, 0.0, 2.0)),
    "huge_velocity": lambda env, i: _place(env, i, lin_vel=(3e4, -2e4, 5e4)),
    "inside_the_deck": lambda env, i: _place(env, i, pos=tuple(env.platform_state()[i, :2].tolist()) + (0.30,)),
}


@pytest.mark.parametrize("solver", ["xpbd", "mujoco"])
@pytest.mark.parametrize("kind", list(FAULTS))
def test_a_blown_up_body_state_is_isolated_and_reset(solver, kind):
    n, k_fault, bad = 3, 4, 1

    def fault(env, k, a):
        if k == k_fault:
            FAULTS[kind](env, bad)
        return a

    clean, _, _ = _run(n, 10, solver=solver)
    faulty, extras, env = _run(n, 10, fault, solver=solver)
    _assert_isolated(clean, faulty, [bad], n)
    if kind == "nan_state":
        assert bool(faulty[k_fault][3][bad]) and float(extras["log"]["nonfinite_resets"]) == 1.0
    if kind == "huge_velocity":  # leaves the range in one step: ended as out of range
        assert bool(faulty[k_fault][3][bad])
    assert all(math.isfinite(float(v)) for v in extras["log"].values())
