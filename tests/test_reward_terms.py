"""The reward as named terms (their closed forms, their sum, ``Episode_Reward/<term>`` in ``extras["log"]`` and in
TensorBoard) and ``TaskParams`` generated from ``LandingEnvCfg``."""

import dataclasses
import math

import numpy as np
import pytest
import torch
import warp as wp

from helpers import deck_target, hover, tiny_train, two_touchdowns
from tasks import make_env
from tasks import landing_kernels as K
from tasks.landing import LandingEnvCfg
from uav_warp.bodies import FreeBodies
from uav_warp.cfg_struct import Param, bundle, check_mirror, unknown_paths, unmirrored

SOFT_WEIGHTS = {"approach_speed_penalty": 2.0, "speed_envelope_gain": 3.0, "speed_envelope_slope": 0.1,
                "centring_bonus": 0.5, "centring_radius": 0.3}


def _in_order_sum(terms: dict) -> torch.Tensor:
    """The terms summed left to right in float32, in ``REWARD_TERMS`` order."""
    total = None
    for k in K.REWARD_TERMS:
        if k in terms:
            total = terms[k].clone() if total is None else total + terms[k]
    return total


def _quat_rotate_inv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    u = -np.array([x, y, z])
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def test_per_step_terms_are_their_closed_forms_and_sum_to_the_reward():
    """Soft-landing reward with every per-step weight on, after hover steps from the reset draw: ``paper`` is the
    paper's R over the speed envelope's factor, ``approach_speed`` and ``centring`` their formulas of the state; the
    one-time terms are 0 off the deck; the reward is the in-order float32 sum of the terms, bit for bit."""
    env = make_env("mdp", num_envs=16, device="cpu", seed=3, reward="soft_landing", soft_landing=SOFT_WEIGHTS)
    assert env.reward_term_names == K.REWARD_TERMS
    for _ in range(5):
        _, reward, done, _ = env.step(hover(env))
    terms = env.reward_terms
    assert torch.equal(_in_order_sum(terms), reward)
    pose, twist = env.world.drone_state()
    _, h_twist = env.world.platform_state()
    deck = env.platform_state()
    d = (deck_target(env) - pose[:, :3]).double()
    arm = pose[:, :2] - deck[:, :2]
    v_deck = h_twist[:, :3].clone()
    v_deck[:, 0] -= h_twist[:, 5] * arm[:, 1]
    v_deck[:, 1] += h_twist[:, 5] * arm[:, 0]
    v_deck[:, 2] = 0.0
    rel = (twist[:, :3] - v_deck).double().norm(dim=1)
    dd = (d * d).sum(1)
    w = SOFT_WEIGHTS
    paper = []
    for i in range(env.num_envs):
        q = pose[i, 3:7].double().numpy()
        omega_b = _quat_rotate_inv(q, twist[i, 3:6].double().numpy())
        up_z = 1 - 2 * (q[0] ** 2 + q[1] ** 2)
        r_dist = 1 / (1 + dd[i].item())
        paper.append(r_dist + r_dist * (1 + 1 / (1 + omega_b[2] ** 2) + 1 / (1 + (1 - up_z) ** 2)))
    excess = (rel - (0.5 + w["speed_envelope_slope"] * dd.sqrt())).clamp(min=0.0)
    expected = {"paper": torch.tensor(paper, dtype=torch.float64) / (1 + w["speed_envelope_gain"] * excess),
                "approach_speed": -w["approach_speed_penalty"] * rel / (1 + dd),
                "centring": w["centring_bonus"] * torch.exp(-dd / w["centring_radius"] ** 2)}
    assert not done.any() and (excess > 0).any()
    for k, v in expected.items():
        torch.testing.assert_close(terms[k].double(), v, rtol=1e-4, atol=2e-5)
    for k in ("touchdown", "safe_landing_bonus", "rest_bonus"):
        assert torch.all(terms[k] == 0)


def test_one_time_terms_fire_at_touchdown_and_at_the_land_detector():
    """The scripted touchdowns with the land detector ending the episode: ``touchdown`` is -100 * (v_td - 0.5) once,
    at the hard touchdown's first contact; the soft one gets ``safe_landing_bonus`` (200) and ``rest_bonus`` (300)
    at the detector's step and nothing of either before; every step's reward is the terms' in-order sum."""
    env = two_touchdowns(3.0, reward="soft_landing", land_detect={"enabled": True, "end_episode": True},
                         soft_landing={"rest_bonus": 300.0})
    act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
    settle = int(round(env.cfg.land_detect.settle_time / env.cfg.sim.dt)) - 1
    seen = {k: [] for k in K.REWARD_TERMS}
    for _ in range(settle + 1):
        _, reward, _, _ = env.step(act.clone())
        terms = env.reward_terms
        assert torch.equal(_in_order_sum(terms), reward)
        for k in K.REWARD_TERMS:
            seen[k].append(terms[k].clone())
    seen = {k: torch.stack(v) for k, v in seen.items()}
    rec = env.last_episode
    assert rec["done"][0] and rec["safe_landing"][0]
    touch = torch.nonzero(seen["touchdown"][:, 1]).flatten()
    assert len(touch) == 1
    v_td = env._latch_vals.numpy()[1, K.TD_SPEED]  # env 1's first-contact speed (its episode is still on)
    assert v_td > 1.0
    assert seen["touchdown"][touch[0], 1].item() == pytest.approx(-100.0 * (v_td - 0.5), rel=1e-5)
    assert torch.all(seen["touchdown"][:, 0] == 0)
    for k, value in (("safe_landing_bonus", 200.0), ("rest_bonus", 300.0)):
        assert seen[k][settle, 0].item() == pytest.approx(value)
        assert torch.all(seen[k][:settle, 0] == 0)


def test_episode_reward_log_is_the_mean_term_sum_of_the_ended_episodes():
    """``extras["log"]["Episode_Reward/<term>"]``: the term's sum over an episode, averaged over the episodes ended
    on the step, held on steps where none ends; the paper reward logs its one term, the soft-landing reward all."""
    paper = make_env("mdp", num_envs=4, device="cpu", seed=1)
    _, _, _, extras = paper.step(hover(paper))
    assert {k for k in extras["log"] if k.startswith("Episode_Reward/")} == {"Episode_Reward/paper"}
    assert extras["log"]["Episode_Reward/paper"].item() == 0.0  # no episode has ended yet

    env = make_env("mdp", num_envs=16, device="cpu", seed=2, reward="soft_landing", episode_length_s=0.3,
                   soft_landing=SOFT_WEIGHTS)
    sums = torch.zeros(env.num_envs, len(K.REWARD_TERMS), dtype=torch.float64)
    held = None
    checked = 0
    for i in range(80):
        _, _, done, extras = env.step(hover(env) if i % 3 else hover(env) + 0.2)
        sums += torch.stack([env.reward_terms[k] for k in K.REWARD_TERMS], 1).double()
        assert {k for k in extras["log"] if k.startswith("Episode_Reward/")} == {f"Episode_Reward/{k}"
                                                                                 for k in K.REWARD_TERMS}
        logged = torch.tensor([extras["log"][f"Episode_Reward/{k}"].item() for k in K.REWARD_TERMS])
        if done.any():
            torch.testing.assert_close(logged.double(), sums[done].mean(0), rtol=1e-5, atol=1e-4)
            held = logged
            checked += 1
        elif held is not None:
            assert torch.equal(logged, held)
        sums[done] = 0.0
    assert checked >= 2


def test_tensorboard_shows_the_per_term_rewards(tmp_path):
    """A tiny training run writes ``Episode_Reward/paper`` to TensorBoard (rsl_rl logs "/"-keys verbatim)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tiny_train(tmp_path, iterations=2, num_envs=8, episode_length_s=0.2)
    events = EventAccumulator(str(tmp_path))
    events.Reload()
    values = events.Scalars("Episode_Reward/paper")
    assert len(values) == 2 and all(math.isfinite(v.value) and v.value > 0 for v in values)


def test_task_params_mirror_every_config_field():
    """Every ``LandingEnvCfg`` field reaches ``TaskParams`` or is declared to go elsewhere; a field added to the config
    without either, or a row naming a field the config lacks, is reported by name; the struct's values are the
    config's."""
    K.check_task_params(LandingEnvCfg)
    assert [f for f in K.TaskParams.vars] == [p.name for p in K.TASK_PARAMS]
    assert unmirrored(LandingEnvCfg, K.TASK_PARAMS, K.ELSEWHERE) == []

    @dataclasses.dataclass
    class Extended(LandingEnvCfg):
        touchdown_grace: float = 0.1

    assert unmirrored(Extended, K.TASK_PARAMS, K.ELSEWHERE) == ["touchdown_grace"]
    with pytest.raises(RuntimeError, match="touchdown_grace"):
        check_mirror("TaskParams", Extended, K.TASK_PARAMS, K.ELSEWHERE)
    bad = (*K.TASK_PARAMS, Param("grace", float, "soft_landing.grace"))
    assert unknown_paths(LandingEnvCfg, bad, K.ELSEWHERE) == ["soft_landing.grace"]

    cfg = make_env("mdp", num_envs=2, device="cpu", reward="soft_landing", soft_landing={"rest_bonus": 123.0},
                   land_detect={"enabled": True}).cfg
    p = K.make_task_params(cfg)
    assert p.rest_bonus == 123.0 and p.reward_mode == K.REWARDS.index("soft_landing") and p.land_detect == 1
    assert p.max_episode_length == 2000 and p.reward_safe_speed == pytest.approx(cfg.safe_touchdown_speed)
    assert p.spawn_z_min == pytest.approx(cfg.spawn_height[0]) and p.hover_action == pytest.approx(
        cfg.quadrotor.hover_action)


def test_a_struct_bundle_names_the_fields_it_lacks_or_does_not_have():
    idx = wp.zeros(3, dtype=wp.int32, device="cpu")
    b = bundle(FreeBodies, body=idx, q_start=idx, qd_start=idx)
    assert b.body.shape == (3,)
    with pytest.raises(TypeError, match=r"FreeBodies: missing fields \['qd_start'\]"):
        bundle(FreeBodies, body=idx, q_start=idx)
    with pytest.raises(TypeError, match=r"unknown fields \['bodies'\]"):
        bundle(FreeBodies, bodies=idx, body=idx, q_start=idx, qd_start=idx)
