"""The landing task: observation groups, reward formula, terminations, resets, NaN handling, records."""

import math

import numpy as np
import pytest
import torch
import warp as wp

from helpers import deck_target, drone_pose, hover, two_touchdowns
from tasks import CRITIC_DIM, OBS_DIM, make_env
from tasks.landing_kernels import TILT_PITCH, TILT_UP, YAW_ANGLE, YAW_RATE, landing_reward


def quat_rotate_np(q, v):
    x, y, z, w = q
    u = np.array([x, y, z])
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def reward_np(d, omega_b, q, deck_heading, yaw_term, tilt_term):
    r_dist = 1 / (1 + d @ d)
    x, y, z, w = q
    if yaw_term == "yaw_rate":
        yt = omega_b[2]
    else:
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        yt = math.atan2(math.sin(yaw - deck_heading), math.cos(yaw - deck_heading))
    if tilt_term == "tilt":
        tt = 1 - quat_rotate_np(q, np.array([0.0, 0.0, 1.0]))[2]
    else:
        tt = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return r_dist + r_dist * (1 + 1 / (1 + yt * yt) + 1 / (1 + tt * tt))


@wp.kernel
def _reward_probe(d: wp.array[wp.vec3], w: wp.array[wp.vec3], q: wp.array[wp.quat], hd: wp.array[float],
                  yaw_term: int, tilt_term: int, out: wp.array[float]):
    i = wp.tid()
    out[i] = landing_reward(d[i], w[i], q[i], hd[i], yaw_term, tilt_term)


@pytest.fixture(scope="module")
def env():
    return make_env("mdp", num_envs=8, device="cpu", seed=1)


def test_observation_groups_and_shapes(env):
    obs = env.get_observations()
    assert set(obs.keys()) == {"policy", "critic"}
    assert obs["policy"].shape == (8, OBS_DIM) == (8, 13)
    assert obs["critic"].shape == (8, CRITIC_DIM)
    obs, rew, done, extras = env.step(hover(env))
    assert rew.shape == (8,) and done.shape == (8,) and done.dtype == torch.bool
    assert extras["time_outs"].shape == (8,)
    assert torch.equal(obs["critic"][:, :13], obs["policy"])  # mdp: policy is the clean state
    q = obs["policy"][:, 9:13]
    assert torch.allclose(q.norm(dim=1), torch.ones(8), atol=1e-5) and (q[:, 3] >= 0).all()
    assert {"success_rate", "crash_rate", "out_of_range_rate", "touchdown_speed", "final_distance",
            "nonfinite_resets"} <= set(extras["log"])
    assert env.cfg.quadrotor.mass == pytest.approx(2.0) and env.cfg.quadrotor.thrust_max > 0
    assert env.max_episode_length == 2000


@pytest.mark.parametrize("yaw_term,tilt_term", [("yaw_rate", "tilt"), ("yaw_angle", "pitch"), ("yaw_rate", "pitch")])
def test_reward_formula_at_hand_built_states(yaw_term, tilt_term):
    rng = np.random.default_rng(0)
    n = 64
    d = rng.normal(0, 2, (n, 3)).astype(np.float32)
    w = rng.normal(0, 1, (n, 3)).astype(np.float32)
    q = rng.normal(0, 1, (n, 4)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    hd = rng.uniform(-3, 3, n).astype(np.float32)
    d[0], w[0], q[0] = 0, 0, (0, 0, 0, 1)  # at the target, level, still: the maximum 4
    out = wp.zeros(n, dtype=float)
    wp.launch(_reward_probe, dim=n, inputs=[wp.array(d, dtype=wp.vec3), wp.array(w, dtype=wp.vec3),
              wp.array(q, dtype=wp.quat), wp.array(hd), YAW_RATE if yaw_term == "yaw_rate" else YAW_ANGLE,
              TILT_UP if tilt_term == "tilt" else TILT_PITCH, out])
    got = out.numpy()
    if yaw_term == "yaw_angle":
        hd[0] = 0.0
    expected = [reward_np(d[i], w[i], q[i], hd[i], yaw_term, tilt_term) for i in range(n)]
    if yaw_term == "yaw_rate":
        assert got[0] == pytest.approx(4.0)
    np.testing.assert_allclose(got[1:], expected[1:], rtol=1e-4)


def test_env_reward_is_the_formula_of_its_state(env):
    env.reset()
    _, rew, done, _ = env.step(hover(env))
    st = env.drone_state()
    d = (deck_target(env) - st["pose"][:, :3]).numpy()
    deck = env.platform_state().numpy()
    for i in np.flatnonzero(~done.numpy()):
        q = st["pose"][i, 3:7].numpy()
        x, y, z, w = q
        omega_b = quat_rotate_np(np.array([-x, -y, -z, w]), st["twist"][i, 3:6].numpy())
        assert rew[i].item() == pytest.approx(reward_np(d[i], omega_b, q, deck[i, 4], "yaw_rate", "tilt"), rel=1e-4)


def test_terminations_fire():
    env = make_env("mdp", num_envs=4, device="cpu", seed=2)
    tgt = deck_target(env).numpy()
    # env 0: out of range; env 1: on the ground far from the Husky (crash); env 2, 3: hovering high
    env.world.set_drone_state([0, 1, 2, 3], [tgt[0] + (8.5, 0, 1), tgt[1] + (3, 3, -0.4), tgt[2] + (2, 0, 2),
                                             tgt[3] + (-2, 0, 2)])
    _, _, done, extras = env.step(hover(env))
    rec = env.last_episode
    assert done.tolist() == [True, True, False, False]
    assert rec["out_of_range"][0] and not rec["crashed"][0]
    assert rec["crashed"][1] and not rec["out_of_range"][1]
    assert not extras["time_outs"][:2].any()
    assert env.episode_length_buf[:2].tolist() == [0, 0]  # auto-reset inside step
    # time-out: truncation, reported in time_outs and dones
    env = make_env("mdp", num_envs=2, device="cpu", seed=2, episode_length_s=0.05)
    tgt = deck_target(env).numpy()
    env.world.set_drone_state([0, 1], tgt + (2, 0, 2))
    for k in range(5):
        _, _, done, extras = env.step(hover(env))
    assert done.all() and extras["time_outs"].all() and not env.terminated.any()
    assert env.last_episode["time_out"].all()


def test_nan_in_one_env_resets_only_that_env_and_is_counted():
    envs = [make_env("mdp", num_envs=3, device="cpu", seed=5) for _ in range(2)]
    for e in envs:
        e.step(hover(e))
    bq = wp.to_torch(envs[1].world.state_0.body_q)
    bq[2, 2] = float("nan")  # env 1's drone (body 2)
    outs = [e.step(hover(e)) for e in envs]
    done = outs[1][2]
    assert done.tolist() == [False, True, False]
    assert envs[1].last_episode["nonfinite"][1] and not envs[1].last_episode["crashed"][1]
    assert outs[1][3]["log"]["nonfinite_resets"].item() == 1.0
    assert outs[0][3]["log"]["nonfinite_resets"].item() == 0.0
    assert torch.isfinite(envs[1].drone_state()["pose"]).all()
    assert torch.isfinite(outs[1][0]["policy"]).all() and torch.isfinite(outs[1][1]).all()
    # the other envs are untouched by the NaN
    p0, p1 = envs[0].drone_state()["pose"], envs[1].drone_state()["pose"]
    assert torch.equal(p0[[0, 2]], p1[[0, 2]])


def test_reset_distribution():
    env = make_env("mdp", num_envs=2000, device="cpu", seed=3)
    st = env.drone_state()
    pos, twist = st["pose"][:, :3], st["twist"]
    deck = env.platform_state()
    r = (pos[:, :2] - deck[:, :2]).norm(dim=1)
    assert r.max() <= 5.0 + 1e-4 and r.mean().item() == pytest.approx(5.0 * 2 / 3, rel=0.05)
    assert pos[:, 2].min() >= 1.0 and pos[:, 2].max() <= 4.0
    assert pos[:, 2].mean().item() == pytest.approx(2.5, abs=0.1)
    q = st["pose"][:, 3:7]
    up_z = 1 - 2 * (q[:, 0] ** 2 + q[:, 1] ** 2)
    assert up_z.min() >= math.cos(0.2 * math.sqrt(2)) - 1e-4  # tilt bounded by the roll/pitch range
    assert twist[:, :3].abs().max() <= 0.5 + 1e-5 and twist[:, 3:].abs().max() <= 0.3 + 1e-5
    ids = env.world.traj_id.numpy()
    assert len(np.unique(ids)) == 30  # every training trajectory is used
    assert np.abs(deck[:, :2].numpy()).max() < 1e-4  # the Husky starts at the env origin
    env2 = make_env("mdp", num_envs=2000, device="cpu", seed=3)
    assert torch.equal(env2.drone_state()["pose"], st["pose"])  # same seed, same starts


def test_landing_on_the_deck_is_recorded():
    env = make_env("mdp", num_envs=2, device="cpu", seed=4, episode_length_s=0.6)
    husky, hv = (x.numpy() for x in env.world.platform_state())
    tgt = deck_target(env).numpy()
    # env 0 rests on the deck centre, env 1 hovers 2 m above it
    env.world.set_drone_state([0, 1], [tgt[0] + (0, 0, 0.002), tgt[1] + (0, 0, 2.0)], husky[:, 3:7], hv[:, :3])
    env.world.thrust.zero_()
    act = hover(env)
    act[0] = -1.0
    for _ in range(60):
        _, rew, done, extras = env.step(act)
    assert done.all()
    rec = env.last_episode
    assert rec["landed"].tolist() == [True, False]
    assert rec["stayed_on_deck"].tolist() == [True, False]
    assert rec["touchdown_speed"][0] < 0.1 and torch.isnan(rec["touchdown_speed"][1])
    assert rec["touchdown_error"][0] < 0.05 and rec["time_to_land"][0] < 0.05
    assert extras["log"]["success_rate"].item() == pytest.approx(0.5)


def test_invalid_options_fail_with_clear_errors():
    with pytest.raises(ValueError, match="scenario"):
        make_env("flicker_huge", num_envs=2, device="cpu")
    with pytest.raises(ValueError, match="flicker_p"):
        make_env("flicker_1.5", num_envs=2, device="cpu")
    with pytest.raises(ValueError, match="num_envs"):
        make_env("mdp", num_envs=0, device="cpu")
    with pytest.raises(ValueError, match="yaw_term"):
        make_env("mdp", num_envs=2, device="cpu", yaw_term="roll")
    with pytest.raises(ValueError, match="unknown LandingEnvCfg"):
        make_env("mdp", num_envs=2, device="cpu", bogus=1)
    env = make_env("mdp", num_envs=2, device="cpu")
    with pytest.raises(ValueError, match="actions must have shape"):
        env.step(torch.zeros(3, 4))


def test_graph_captured_step_equals_the_eager_step():
    """The captured step (CUDA graph; Warp also captures on CPU) starts from and follows the same states
    as the eager step for the same seed (regression: the warm-up step used to shift the random streams)."""
    from uav_warp.world import SimCfg

    envs = [make_env("flicker_0.1_noise_0.2", num_envs=4, device="cpu", seed=1, sim=SimCfg(use_cuda_graph=g))
            for g in (False, True)]
    assert envs[0]._graph is None and envs[1]._graph is not None
    gen = torch.Generator().manual_seed(0)
    for _ in range(30):
        a = torch.rand(4, 4, generator=gen) * 0.6 - 0.6
        (o0, r0, d0, _), (o1, r1, d1, _) = (e.step(a) for e in envs)
        assert torch.equal(o0["policy"], o1["policy"]) and torch.equal(r0, r1) and torch.equal(d0, d1)
    assert torch.equal(envs[0].drone_state()["pose"], envs[1].drone_state()["pose"])


def _yaw(q: torch.Tensor) -> torch.Tensor:
    """ZYX yaw of (x, y, z, w) quaternions [rad]."""
    return torch.atan2(2 * (q[:, 3] * q[:, 2] + q[:, 0] * q[:, 1]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))


def test_heading_frame_is_the_world_frame_yawed_to_the_spawn_heading():
    """obs_frame="heading": same physics; d, v, q and the critic's deck velocity are the world-frame values
    rotated by minus the spawn yaw, so every episode starts at observed yaw 0; omega (body) is unchanged."""
    envs = {f: make_env("mdp", num_envs=64, device="cpu", seed=7, obs_frame=f) for f in ("world", "heading")}
    start = {f: e.get_observations()["critic"].clone() for f, e in envs.items()}
    psi = _yaw(start["world"][:, 9:13])  # spawn heading
    assert _yaw(start["heading"][:, 9:13]).abs().max() < 1e-4  # every episode starts at observed heading 0
    for _ in range(30):  # a few steps, so that the UAVs move and yaw
        obs = {f: e.step(hover(e))[0] for f, e in envs.items()}
    w, h = obs["world"]["critic"], obs["heading"]["critic"]
    torch.testing.assert_close(h[:, 6:9], w[:, 6:9])  # body rates
    torch.testing.assert_close(h[:, 15:], w[:, 15:])  # deck yaw rate, thrusts, flags, timer
    pose = [e.world.state_0.body_q.numpy() for e in envs.values()]
    np.testing.assert_array_equal(pose[0], pose[1])  # the frame is an observation choice only
    q_w = w[:, 9:13]
    c, s = torch.cos(psi), torch.sin(psi)
    for k in (0, 3, 13):  # d, v (3-vectors: x, y rotate, z stays) and the deck velocity (x, y)
        torch.testing.assert_close(h[:, k], c * w[:, k] + s * w[:, k + 1], atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(h[:, k + 1], -s * w[:, k] + c * w[:, k + 1], atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(h[:, 2], w[:, 2])
    torch.testing.assert_close(h[:, 5], w[:, 5])
    yaw_err = torch.remainder(_yaw(h[:, 9:13]) - (_yaw(q_w) - psi) + math.pi, 2 * math.pi) - math.pi
    assert yaw_err.abs().max() < 1e-4
    assert (h[:, 12] >= 0).all() and torch.allclose(h[:, 9:13].norm(dim=1), torch.ones(64), atol=1e-5)
    with pytest.raises(ValueError, match="obs_frame must be one of"):
        make_env("mdp", num_envs=2, device="cpu", obs_frame="body")


def test_safe_landing_counts_a_soft_landing_and_not_a_touch_and_go_or_a_hard_one():
    """Three scripted episodes on the moving deck: a soft touchdown that rests (a paper landing and a safe one), a
    touch-and-go that climbs away at full thrust (a paper landing, not safe) and a hard touchdown at 1.5 m/s that
    stays (a paper landing, not safe: too fast)."""
    env = make_env("mdp", num_envs=3, device="cpu", seed=4, episode_length_s=0.8)
    husky, hv = (x.numpy() for x in env.world.platform_state())
    tgt = deck_target(env).numpy()
    start = [tgt[0] + (0, 0, 0.002), tgt[1] + (0, 0, 0.002), tgt[2] + (0, 0, 0.06)]
    vel = hv[:, :3].copy()
    vel[2, 2] -= 1.5
    env.world.set_drone_state([0, 1, 2], start, husky[:, 3:7], vel)
    env.world.thrust.zero_()
    act = torch.full((3, 4), -1.0)
    act[1] = 1.0  # full thrust: off the deck again
    for _ in range(80):
        _, _, done, extras = env.step(act)
    assert done.all()
    rec = env.last_episode
    assert rec["landed"].tolist() == [True, True, True]
    assert rec["safe_landing"].tolist() == [True, False, False]
    assert rec["stayed_on_deck"].tolist() == [True, False, True]
    assert rec["touchdown_speed"][0] < 0.1 and rec["touchdown_speed"][2] > 0.5
    assert rec["touchdown_tilt"][0] < 0.05
    assert extras["log"]["safe_landing_rate"].item() == pytest.approx(1 / 3)
    assert extras["log"]["success_rate"].item() == pytest.approx(1.0)


def test_soft_landing_reward_terms_and_the_motor_cut_off():
    """The same scripted episodes under the paper's reward and under ``soft_landing`` with the land detector: a soft
    touchdown that rests (bonus when the detector fires after 1 s, then its motors are cut though the policy still
    commands thrust) and a hard one at 1.5 m/s (the touchdown penalty, no bonus)."""
    soft = two_touchdowns(2.0, reward="soft_landing", land_detect={"enabled": True})
    paper = two_touchdowns(2.0)
    act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
    diffs, thrust = [], []
    for _ in range(199):
        _, r_soft, done, _ = soft.step(act.clone())
        _, r_paper, _, _ = paper.step(act.clone())
        diffs.append(r_soft - r_paper)
        thrust.append(soft.world.thrust.numpy()[0].sum())
        assert not done.any()
    diffs = torch.stack(diffs)
    settle = int(round(soft.cfg.land_detect.settle_time / soft.cfg.sim.dt)) - 1  # step index the detector fires
    assert diffs[settle, 0].item() == pytest.approx(200.0, abs=1e-3)
    assert torch.all(diffs[:settle, 0] == 0)
    touch = int(torch.nonzero(diffs[:, 1])[0])
    _, _, done, _ = soft.step(act.clone())
    assert done.all()
    rec = soft.last_episode
    assert rec["safe_landing"].tolist() == [True, False]
    assert diffs[touch, 1].item() == pytest.approx(-100.0 * (rec["touchdown_speed"][1].item() - 0.5), rel=1e-4)
    assert torch.count_nonzero(diffs[touch + 1: settle, 1]) == 0
    assert thrust[settle - 5] > 1.0 and thrust[-1] < 1e-3  # -0.6 commands thrust until the cut-off, then nothing
    assert rec["stayed_on_deck"][0]


def test_reward_touchdown_speed_moves_the_rewards_threshold_and_not_the_metrics():
    """``soft_landing.reward_touchdown_speed`` below the soft touchdown's speed: the reward treats that touchdown as
    too fast (penalty from the new threshold, no bonus when the detector fires) while the metric still counts it a
    safe landing; out-of-range values are rejected by name."""
    act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
    probe = two_touchdowns(2.0, reward="soft_landing", land_detect={"enabled": True})
    for _ in range(200):
        probe.step(act.clone())
    v_soft, v_hard = probe.last_episode["touchdown_speed"].tolist()
    assert 0.0 < v_soft < 0.5 < v_hard
    margin = 0.5 * v_soft
    soft = two_touchdowns(2.0, reward="soft_landing", land_detect={"enabled": True},
                           soft_landing={"reward_touchdown_speed": margin})
    paper = two_touchdowns(2.0)
    diffs = []
    for _ in range(200):
        _, r_soft, _, _ = soft.step(act.clone())
        _, r_paper, _, _ = paper.step(act.clone())
        diffs.append(r_soft - r_paper)
    diffs = torch.stack(diffs)
    rec = soft.last_episode
    assert rec["touchdown_speed"].tolist() == pytest.approx([v_soft, v_hard], rel=1e-5)
    assert rec["safe_landing"].tolist() == [True, False]  # the metric keeps safe_touchdown_speed = 0.5
    settle = int(round(soft.cfg.land_detect.settle_time / soft.cfg.sim.dt)) - 1  # env 0's detector fires here
    for e, v in ((0, v_soft), (1, v_hard)):
        until_settled = diffs[: settle + 1, e]  # then env 0's motors are cut and the two envs part
        nonzero = until_settled[until_settled.abs() > 1e-3]
        assert nonzero.numel() == 1  # the touchdown penalty only: no safe-landing bonus for env 0 either
        assert nonzero.item() == pytest.approx(-100.0 * (v - margin), rel=1e-4)
    for bad in (-0.1, 11.0):
        with pytest.raises(ValueError, match="reward_touchdown_speed"):
            make_env("mdp", num_envs=2, device="cpu", soft_landing={"reward_touchdown_speed": bad})


def test_critic_land_state_follows_the_land_detector():
    """``critic_land_state``: the critic's ``land_state`` columns hold the latches the soft-landing reward pays on —
    touched, first touchdown safe so far, landed, settled — and the rest timer / settle_time; the soft touchdown
    stays safe, the hard one is touched and landed but not safe; the policy group is unchanged; a reset clears
    them."""
    env = two_touchdowns(3.0, reward="soft_landing", land_detect={"enabled": True}, critic_land_state=True)
    base = two_touchdowns(3.0, reward="soft_landing", land_detect={"enabled": True})
    cols = env.obs_layouts["critic"]["land_state"].slice
    assert cols.stop == env.obs_layouts["critic"].dim == base.obs_layouts["critic"].dim + 5
    assert env.obs_layouts["policy"].dim == base.obs_layouts["policy"].dim
    assert torch.all(env.get_observations()["critic"][:, cols] == 0)
    act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
    settle = int(round(env.cfg.land_detect.settle_time / env.cfg.sim.dt))
    states = []
    for _ in range(settle + 5):
        obs, _, done, _ = env.step(act.clone())
        obs_base, _, _, _ = base.step(act.clone())
        assert not done.any()
        states.append(obs["critic"][:, cols].clone())
        torch.testing.assert_close(obs["critic"][:, :cols.start], obs_base["critic"])
    first = states[0]
    assert first[0, :3].tolist() == [1.0, 1.0, 1.0] and first[1, 0] == 0.0  # env 1 is still 6 cm above the deck
    assert first[0, 4].item() == pytest.approx(env.cfg.sim.dt / env.cfg.land_detect.settle_time, rel=1e-4)
    assert states[settle - 2][0, 3] == 0.0 and states[settle - 1][0, 3] == 1.0  # settled at the detector's step
    last = states[-1]
    assert last[0, :4].tolist() == [1.0, 1.0, 1.0, 1.0]
    assert last[1, 0] == 1.0 and last[1, 1] == 0.0 and last[1, 2] == 1.0  # touched and landed, too fast to be safe
    env._reset_mask.fill_(True)
    env._reset_and_observe()
    assert torch.all(env.get_observations()["critic"][:, cols] == 0)


def _soft_touchdown_to_the_detector(offset_x: float = 0.0, **soft_landing):
    """The scripted touchdowns (``offset_x`` from the target [m]) under ``soft_landing`` with
    ``land_detect.end_episode``, stepped to the step the detector ends env 0's episode (asserting that it ends there
    and not before): the env, env 0's reward there minus the paper reward's, and that step's extras."""
    env = two_touchdowns(3.0, offset_x, reward="soft_landing", land_detect={"enabled": True, "end_episode": True},
                         soft_landing=soft_landing)
    paper = two_touchdowns(3.0, offset_x)
    act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
    settle = int(round(env.cfg.land_detect.settle_time / env.cfg.sim.dt)) - 1
    for i in range(settle + 1):
        _, r, done, extras = env.step(act.clone())
        _, r_paper, _, _ = paper.step(act.clone())
        assert bool(done[0]) == (i == settle)
    return env, (r - r_paper)[0].item(), extras


def test_land_detector_can_end_the_episode_with_the_rest_bonus():
    """``land_detect.end_episode``: the scripted soft touchdown ends, terminated (not a time-out), at the step the
    detector fires, with the safe-landing bonus plus ``rest_bonus``, and counts as a safe landing that stayed; a
    negative ``rest_bonus`` is rejected by name."""
    env, extra, extras = _soft_touchdown_to_the_detector(rest_bonus=300.0)
    assert not extras["time_outs"][0]
    assert extra == pytest.approx(200.0 + 300.0, abs=1e-3)
    rec = env.last_episode
    assert rec["safe_landing"][0] and rec["stayed_on_deck"][0] and not rec["time_out"][0]
    with pytest.raises(ValueError, match="rest_bonus"):
        make_env("mdp", num_envs=2, device="cpu", soft_landing={"rest_bonus": -1.0})


def test_graded_safe_landing_bonus_falls_with_the_touchdown_speed():
    """``soft_landing.safe_landing_bonus_grade``: the scripted soft touchdown's bonus is ``200 * (1 - grade * v_td /
    0.5)`` at the detector's step, with the rest bonus on top; out-of-range grades are rejected by name."""
    grade = 0.5
    env, extra, _ = _soft_touchdown_to_the_detector(rest_bonus=300.0, safe_landing_bonus_grade=grade)
    assert env.last_episode["safe_landing"][0]
    v_td = env.last_episode["touchdown_speed"][0].item()
    assert 0.0 < v_td < 0.5
    assert extra == pytest.approx(200.0 * (1.0 - grade * v_td / 0.5) + 300.0, abs=1e-3)
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="safe_landing_bonus_grade"):
            make_env("mdp", num_envs=2, device="cpu", soft_landing={"safe_landing_bonus_grade": bad})


def test_error_graded_safe_landing_bonus_falls_with_the_touchdown_error():
    """``soft_landing.safe_landing_bonus_error_grade``: a soft touchdown 12 cm from the target gets
    ``200 * (1 - grade * e_td / 0.2)`` at the detector's step (e_td: the recorded touchdown error), the rest bonus on
    top; the centred one nearly the whole bonus; out-of-range grades are rejected by name."""
    grade = 0.5
    env, extra, _ = _soft_touchdown_to_the_detector(0.12, rest_bonus=300.0, safe_landing_bonus_error_grade=grade)
    rec = env.last_episode
    assert rec["safe_landing"][0]
    e_td = rec["touchdown_error"][0].item()
    assert 0.11 < e_td < 0.13
    assert extra == pytest.approx(200.0 * (1.0 - grade * e_td / 0.2) + 300.0, abs=1e-3)
    env, extra, _ = _soft_touchdown_to_the_detector(0.0, rest_bonus=300.0, safe_landing_bonus_error_grade=grade)
    assert extra > 200.0 * (1.0 - grade * 0.02 / 0.2) + 300.0 - 1e-3
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="safe_landing_bonus_error_grade"):
            make_env("mdp", num_envs=2, device="cpu", soft_landing={"safe_landing_bonus_error_grade": bad})


def test_centring_bonus_pays_each_step_by_the_distance_to_the_target():
    """``soft_landing.centring_bonus``: every step, the soft reward with the term minus the one without is
    ``w * exp(-|d|^2 / r^2)`` with |d| the UAV's distance to the deck target after the step (nearly w for the
    touchdown resting on the target, a quarter of it 12 cm off); bad values are rejected by name."""
    w, r = 2.0, 0.1
    kw = dict(reward="soft_landing", land_detect={"enabled": True})
    act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
    for offset in (0.0, 0.12):
        runs = [two_touchdowns(3.0, offset, soft_landing={"centring_bonus": b, "centring_radius": r}, **kw)
                for b in (0.0, w)]
        for _ in range(60):
            r0, r1 = (env.step(act.clone())[1] for env in runs)
            d = torch.as_tensor(drone_pose(runs[1].world)[:, :3]) - deck_target(runs[1])
            assert torch.allclose(r1 - r0, w * torch.exp(-(d * d).sum(1) / r ** 2), atol=1e-4)
        resting = (r1 - r0)[0].item()  # env 0 has come to rest on the deck
        assert resting == pytest.approx(w * math.exp(-(offset / r) ** 2), rel=0.1, abs=0.02)
    for bad in ({"centring_bonus": -1.0}, {"centring_radius": 0.0}, {"centring_radius": 5.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            make_env("mdp", num_envs=2, device="cpu", soft_landing=bad)


def test_rest_bonus_safe_only_pays_the_rest_bonus_for_safe_landings_only():
    """``soft_landing.rest_bonus_safe_only``: both scripted touchdowns settle and the detector ends both episodes;
    by default each gets ``rest_bonus`` at its end, with the option only the soft one does (the hard one, landed
    at 1.5 m/s, ends with nothing); the metric and every other step's reward are unchanged."""
    kw = dict(reward="soft_landing", land_detect={"enabled": True, "end_episode": True})
    runs = {only: two_touchdowns(3.0, soft_landing={"rest_bonus": 300.0, "rest_bonus_safe_only": only}, **kw)
            for only in (False, True)}
    act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
    rewards, ended = {False: [], True: []}, {}
    for i in range(300):
        for only, env in runs.items():
            _, r, done, _ = env.step(act.clone())
            rewards[only].append(r.clone())
            for e in done.nonzero().flatten().tolist():
                ended.setdefault((only, e), (i, env.last_episode["safe_landing"][e].item(),
                                             env.last_episode["landed"][e].item()))
        if len(ended) == 4:
            break
    assert len(ended) == 4, "both scripted touchdowns should settle and end within 3 s"
    for only in (False, True):
        assert ended[(only, 0)][1:] == (True, True) and ended[(only, 1)][1:] == (False, True)
        assert ended[(only, 0)][0] == ended[(False, 0)][0] and ended[(only, 1)][0] == ended[(False, 1)][0]
    diff = torch.stack(rewards[False]) - torch.stack(rewards[True])
    end_hard = ended[(False, 1)][0]
    assert diff[:, 0].abs().max() < 1e-3  # the safe landing: rest bonus either way
    assert diff[end_hard, 1].item() == pytest.approx(300.0, abs=1e-3)
    assert diff[:end_hard, 1].abs().max() < 1e-3


@pytest.mark.parametrize("graph", [False, True])
def test_reward_weights_changed_while_the_env_runs_apply_from_the_next_step(graph):
    """``LandingEnv.update_cfg`` (the training curriculum's hook) halfway through the scripted soft touchdown: the
    land detector then pays the new ``safe_landing_bonus`` + ``rest_bonus``, eager and graph-captured alike; a field
    that is not a reward weight, or an out-of-range weight, is refused by name and changes nothing."""
    from uav_warp.world import SimCfg

    env = two_touchdowns(3.0, reward="soft_landing", land_detect={"enabled": True, "end_episode": True},
                          sim=SimCfg(use_cuda_graph=graph))
    paper = two_touchdowns(3.0)
    assert (env._graph is not None) == graph
    act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
    settle = int(round(env.cfg.land_detect.settle_time / env.cfg.sim.dt)) - 1
    for i in range(settle + 1):
        if i == settle // 2:
            env.update_cfg({"soft_landing": {"safe_landing_bonus": 800.0, "rest_bonus": 300.0}})
        _, r, done, _ = env.step(act.clone())
        _, r_paper, _, _ = paper.step(act.clone())
    assert done[0] and env.last_episode["safe_landing"][0]
    assert (r - r_paper)[0].item() == pytest.approx(800.0 + 300.0, abs=1e-3)
    assert env.cfg.soft_landing.safe_landing_bonus == 800.0
    assert env.state_dict()["cfg"]["soft_landing"]["rest_bonus"] == 300.0
    with pytest.raises(ValueError, match="spawn_radius cannot change while the env runs"):
        env.update_cfg({"spawn_radius": 2.0})
    with pytest.raises(ValueError, match="safe_landing_bonus must be in"):
        env.update_cfg({"soft_landing": {"safe_landing_bonus": -5.0}})
    assert env.cfg.soft_landing.safe_landing_bonus == 800.0 and env._params.safe_landing_bonus == 800.0


def test_approach_speed_penalty_is_the_deck_relative_speed_weighted_by_r_dist():
    """``soft_landing.approach_speed_penalty`` k: on steps without deck contact the soft-landing reward is the
    paper's minus ``k * |v - v_deck| / (1 + |d|^2)``, with v_deck the velocity of the deck point under the UAV."""
    r_soft, r_paper, rel_speed, d = _soft_and_paper_rewards({"approach_speed_penalty": 2.0})
    expected = -2.0 * rel_speed / (1 + (d * d).sum(1))
    assert (expected < -0.01).all()
    torch.testing.assert_close(r_soft - r_paper, expected, atol=2e-5, rtol=1e-4)


def test_speed_envelope_divides_the_reward_by_the_excess_over_the_envelope():
    """``soft_landing.speed_envelope_gain`` g and ``speed_envelope_slope`` s: off the deck the soft-landing reward is
    the paper's R / (1 + g * max(0, |v - v_deck| - (0.5 + s * |d|))); envs inside the envelope keep R exactly."""
    r_soft, r_paper, rel_speed, d = _soft_and_paper_rewards({"speed_envelope_gain": 3.0,
                                                            "speed_envelope_slope": 0.1})
    excess = (rel_speed - (0.5 + 0.1 * d.norm(dim=1))).clamp(min=0.0)
    assert (excess > 0.05).any() and (excess == 0).any()
    torch.testing.assert_close(r_soft, r_paper / (1 + 3.0 * excess), atol=2e-5, rtol=1e-4)
    assert (r_soft > 0).all()
    with pytest.raises(ValueError, match="speed_envelope_slope"):
        make_env("mdp", num_envs=2, device="cpu", soft_landing={"speed_envelope_slope": -1.0})


def _soft_and_paper_rewards(soft_landing: dict):
    """Rewards of twin envs (soft-landing with ``soft_landing`` terms, and the paper's) after 5 hover steps, with
    the UAV speed relative to the deck point under it [m/s] and d = target - UAV position [m] (world)."""
    kw = dict(num_envs=16, device="cpu", seed=3)
    soft = make_env("mdp", reward="soft_landing", soft_landing=soft_landing, **kw)
    paper = make_env("mdp", **kw)
    for _ in range(5):
        _, r_soft, _, _ = soft.step(hover(soft))
        _, r_paper, _, _ = paper.step(hover(paper))
    pose, twist = soft.world.drone_state()
    _, h_twist = soft.world.platform_state()
    deck_xy = soft.platform_state()[:, :2]
    d = deck_target(soft) - pose[:, :3]
    arm = pose[:, :2] - deck_xy
    v_deck = h_twist[:, :3].clone()
    v_deck[:, 0] -= h_twist[:, 5] * arm[:, 1]
    v_deck[:, 1] += h_twist[:, 5] * arm[:, 0]
    v_deck[:, 2] = 0.0
    return r_soft, r_paper, (twist[:, :3] - v_deck).norm(dim=1), d
