"""Behaviour cloning (rl.imitation): the unroll matches the rollout path, cloning fits the teacher, the critic
warm-up freezes the actor and holds the learning rate, and ``--teacher`` runs end to end."""

from __future__ import annotations

import json
import math

import pytest
import torch

from helpers import PAPER_RUN, tiny_runner
from rl.imitation import CriticWarmup, ImitationCfg, clone_teacher, sequence_means
from rl.training import seed_everything
from rl.checkpoint import read_checkpoint_file


@pytest.mark.parametrize("algo", ["rpo_full", "ppo"])
def test_sequence_means_match_the_rollout_inference(algo):
    """The differentiable unroll gives the actor's own step-by-step means, including the state reset after an
    episode end (rsl_rl zeroes the recurrent state of a done env before its next step)."""
    runner, env, _ = tiny_runner(algo)
    actor = runner.alg._raw_actor
    g = torch.Generator().manual_seed(0)
    obs, seq = env.reset(), []
    for _ in range(10):
        seq.append(obs)
        obs, _, _, _ = env.step(torch.rand(env.num_envs, 4, generator=g) * 0.4 - 0.5)
    dones = torch.zeros(10, env.num_envs, dtype=torch.bool)
    dones[3, :3] = True
    dones[6, 5] = True
    with torch.no_grad():
        actor.reset()
        for t in range(4):  # a non-zero start state
            actor(seq[t])
        hidden = actor.get_hidden_state()
        hidden = None if hidden is None else tuple(h.clone() for h in hidden)
        expected = []
        for t, o in enumerate(seq):
            expected.append(actor(o))
            actor.reset(dones[t])
        got = sequence_means(actor, seq, dones, hidden)
    assert got.shape == (10, env.num_envs, 4)
    assert torch.allclose(got, torch.stack(expected), atol=1e-6)


@pytest.mark.slow
def test_cloning_fits_the_teacher_and_sets_the_std():
    runner, env, _ = tiny_runner(num_envs=16)
    actor = runner.alg._raw_actor
    cfg = ImitationCfg(iterations=8, steps_per_iteration=32, epochs=4, action_std=0.15, critic_warmup=0)
    logs = []
    out = clone_teacher(actor, env, cfg, log=logs.append)
    assert out["env_steps"] == 8 * 32 * 16
    assert out["action_mse_last"] < 0.3 * out["action_mse_first"], out
    assert torch.allclose(actor.distribution._current_std(), torch.full((4,), 0.15))
    assert actor.get_hidden_state() is None  # cleared for RL
    assert int(env.episode_length_buf.max()) == 0  # env reset for RL
    assert logs[0].startswith("[bc] 1/8") and logs[-1].startswith("[bc] 8/8")


def test_critic_warmup_freezes_the_actor_and_holds_the_learning_rate():
    runner, env, _ = tiny_runner()
    alg = runner.alg
    actor0 = {k: v.clone() for k, v in alg._raw_actor.state_dict().items() if "normalizer" not in k}
    critic0 = {k: v.clone() for k, v in alg._raw_critic.state_dict().items() if "normalizer" not in k}
    lr0 = alg.learning_rate
    alg.callbacks.append(CriticWarmup(1))
    runner.learn(num_learning_iterations=1)
    actor1 = alg._raw_actor.state_dict()
    assert all(torch.equal(actor1[k], v) for k, v in actor0.items())
    assert any(not torch.equal(alg._raw_critic.state_dict()[k], v) for k, v in critic0.items())
    assert alg.learning_rate == lr0 and alg.schedule == "adaptive"
    assert all(p.requires_grad for p in alg._raw_actor.parameters())
    runner.learn(num_learning_iterations=1)  # past the warm-up the actor learns
    assert any(not torch.equal(alg._raw_actor.state_dict()[k], v) for k, v in actor0.items())


def test_train_with_a_teacher_records_the_cloning(tmp_path):
    from rl.cli import train

    log = tmp_path / "run"
    code = train.main([*PAPER_RUN, "--num_envs", "8", "--max_iterations", "2", "--device", "cpu", "--log_dir", str(log),
                       "--teacher", "lee_ekf:gated", "--bc", "iterations=2", "steps_per_iteration=16",
                       "critic_warmup=1", "action_std=0.25"])
    assert code == 0
    summary = json.loads((log / "summary.json").read_text())
    im = summary["imitation"]
    assert im["teacher"] == "lee_ekf:gated" and im["iterations"] == 2 and im["env_steps"] == 2 * 16 * 8
    assert summary["env_steps"] == 2 * 16 * 8  # RL's own steps: 2 iterations x 16 steps x 8 envs
    assert json.loads((log / "params" / "imitation.json").read_text())["critic_warmup"] == 1
    ck = read_checkpoint_file(log / "model_0.pt")  # after the warm-up iteration: the cloned actor's std
    std = ck["actor_state_dict"]["distribution.log_std_param"].exp()
    assert torch.allclose(std, torch.full_like(std, 0.25)) and math.isclose(float(std[0]), 0.25, rel_tol=1e-5)


def test_teacher_labels_are_the_teachers_actions_on_the_rollout():
    """TeacherLabelEnv's labels equal a second teacher told the same applied actions, step by step, with resets;
    asking for the observation again does not advance the teacher's filter."""
    from rl.evaluate import CONTROLLERS
    from rl.imitation import TEACHER_GROUP, TeacherLabelEnv

    from tasks import make_env

    env = make_env(num_envs=6, scenario="flicker_0.3", device="cpu", seed=3)
    labelled = TeacherLabelEnv(env, "lee_ekf:gated")
    twin = CONTROLLERS["lee_ekf:gated"](env, None, "cpu")
    obs = labelled.reset()
    twin.reset()
    assert torch.equal(obs[TEACHER_GROUP], twin(obs).float().clamp(-1, 1))
    assert torch.equal(labelled.get_observations()[TEACHER_GROUP], obs[TEACHER_GROUP])  # cached, not re-run
    g = torch.Generator().manual_seed(1)
    ended = 0
    for t in range(120):
        actions = torch.rand(6, 4, generator=g) * 2.4 - 1.2  # some outside [-1, 1]: the teacher is told the clamp
        if t == 40:
            env.episode_length_buf[:2] = env.max_episode_length - 1  # two time-outs next step
        obs, _, dones, _ = labelled.step(actions)
        twin.applied(actions)
        twin.reset(dones.bool())
        ended += int(dones.sum())
        label = obs[TEACHER_GROUP]
        assert label.shape == (6, 4) and bool(((label >= -1) & (label <= 1)).all())
        assert torch.equal(label, twin(obs).float().clamp(-1, 1)), t
    assert ended >= 2


def test_join_descent_reaches_the_teachers_planner_in_cloning_and_labelling():
    """``--bc teacher_join_descent=true`` builds the gated teacher with the planner's join_descent, for the
    labelled RL rollouts as for the cloning; the default keeps the baseline's planner."""
    from rl.cli.common import parse_overrides
    from rl.imitation import TeacherLabelEnv, imitation_cfg, make_teacher

    from tasks import make_env

    cfg = imitation_cfg("lee_ekf:gated", **parse_overrides(["teacher_join_descent=true", "teacher_join_speed=0.4",
                                                            "rl_coef=10"], "--bc", None))
    assert cfg.teacher_join_descent is True and cfg.teacher_join_speed == 0.4
    env = make_env(num_envs=2, scenario="mdp", device="cpu", seed=0)
    for t in (TeacherLabelEnv(env, cfg.teacher, cfg.planner_params()).teacher,
              make_teacher(env, cfg.teacher, cfg.planner_params())):
        assert t.mode == "gated" and t.planner.p.join_descent is True and t.planner.p.join_speed == 0.4
    assert imitation_cfg("lee_ekf:gated").planner_params() is None
    assert make_teacher(env, "lee_ekf:gated").planner.p.join_descent is False
    with pytest.raises(ValueError, match="teacher_join_descent"):
        imitation_cfg("lee_ekf:gated", teacher_join_descent="yes")
    with pytest.raises(ValueError, match="teacher_join_speed"):
        imitation_cfg("lee_ekf:gated", teacher_join_descent=True, teacher_join_speed=9.0)
    with pytest.raises(ValueError, match="needs teacher_join_descent"):
        imitation_cfg("lee_ekf:gated", teacher_join_speed=0.4)
    gain = imitation_cfg("lee_ekf:gated", teacher_join_descent=True, teacher_join_speed=0.2,
                         teacher_join_speed_gain=0.5).planner_params()
    assert gain.speed_by_height and gain.join_speed_gain == 0.5 and gain.join_speed == 0.2
    assert make_teacher(env, "lee_ekf:gated", gain).planner.p.speed_by_height
    with pytest.raises(ValueError, match="teacher_join_speed_gain must be in"):
        imitation_cfg("lee_ekf:gated", teacher_join_descent=True, teacher_join_speed=0.2, teacher_join_speed_gain=20)
    with pytest.raises(ValueError, match="needs teacher_join_speed > 0"):
        imitation_cfg("lee_ekf:gated", teacher_join_descent=True, teacher_join_speed_gain=0.5)
    wide = imitation_cfg("lee_ekf:gated", teacher_join_descent=True, teacher_join_speed=0.1,
                         teacher_join_speed_gain=0.3, teacher_join_radius=0.3).planner_params()
    assert wide.join_radius == 0.3 and gain.join_radius == 0.0
    with pytest.raises(ValueError, match=r"teacher_join_radius must be in \[0, 0.35\) m"):
        imitation_cfg("lee_ekf:gated", teacher_join_descent=True, teacher_join_radius=0.5)
    with pytest.raises(ValueError, match="teacher_join_radius > 0 needs teacher_join_descent"):
        imitation_cfg("lee_ekf:gated", teacher_join_radius=0.2)


def test_rl_coef_schedule():
    from rl.imitation import rl_coef_at

    cfg = ImitationCfg(rl_coef=4.0, rl_coef_decay_iterations=10, critic_warmup=5)
    assert [rl_coef_at(cfg, u) for u in (0, 5, 10, 15, 30)] == [4.0, 4.0, 2.0, 0.0, 0.0]
    assert rl_coef_at(ImitationCfg(rl_coef=3.0), 1000) == 3.0


def _rl_with_imitation(algo, coef, iterations=6):
    """Train ``iterations`` with the imitation term of weight ``coef``; returns (first-mini-batch checks, the
    rollouts' own MSE to the labels per iteration, the update loss dicts)."""
    from rl.algorithm import UpdateCallback
    from rl.imitation import TEACHER_GROUP, ImitationTerm

    seed_everything(0)
    cfg = ImitationCfg(iterations=0, rl_coef=coef, critic_warmup=0)
    runner, env, _ = tiny_runner(algo, 16, imitation=cfg)
    alg = runner.alg
    first_calls, rollout_mse, losses = [], [], []

    class CheckedTerm(ImitationTerm):
        def __call__(self, alg, batch):
            loss = super().__call__(alg, batch)
            if len(first_calls) < len(rollout_mse):  # the first mini-batch of this update
                old_mean = batch.old_distribution_params[0]
                if alg.actor.is_recurrent:
                    labels = alg.storage.observations[TEACHER_GROUP][:, : old_mean.shape[1]]
                else:
                    labels = batch.observations[TEACHER_GROUP]
                first_calls.append((loss.item(), torch.nn.functional.mse_loss(old_mean, labels).item()))
            return loss

    class Recorder(UpdateCallback):
        def on_update_start(self, alg):
            st = alg.storage
            mse = torch.nn.functional.mse_loss(st.distribution_params[0], st.observations[TEACHER_GROUP])
            rollout_mse.append(mse.item())

        def on_update_end(self, alg, out):
            losses.append(out)

    term = CheckedTerm(cfg)
    alg.loss_terms.append(term)
    alg.callbacks += [Recorder(), term]
    runner.learn(num_learning_iterations=iterations)
    return first_calls, rollout_mse, losses


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["rpo_full", "ppo"])
def test_imitation_term_in_the_rl_loss(algo):
    """The term is the MSE between the actor's mean and the teacher's label of the same sample: at the first
    mini-batch (before any step) it equals the MSE of the rollout's own stored means against the stored labels
    (for the LSTM: the first mini-batch's envs, un-padded); a large weight pulls the actor to the teacher, a
    negligible one does not."""
    first_calls, rollout_mse, losses = _rl_with_imitation(algo, 50.0)
    assert losses[0]["imitation_coef"] == 50.0 and "symmetry" not in losses[0]
    for got, ref in first_calls:
        assert math.isclose(got, ref, rel_tol=1e-4), first_calls
    assert losses[0]["imitation"] <= rollout_mse[0] * 1.01  # it falls within the update
    _, control, _ = _rl_with_imitation(algo, 1e-6)
    assert control[0] == rollout_mse[0]  # the same first rollout
    assert rollout_mse[-1] < 0.8 * control[-1], (rollout_mse, control)
