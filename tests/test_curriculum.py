"""The reward curriculum of one training run (``--curriculum ITER:KEY=VALUE``, ``--curriculum_warmup N``)."""

import json

import numpy as np
import pytest
import torch

from rl import training
from rl.cli import train
from helpers import PAPER_RUN, tiny_train
from rl.checkpoint import read_checkpoint_file

STAGED = ["--task", "soft_landing", "--curriculum", "2:soft_landing.safe_landing_bonus=800", "--curriculum_warmup",
          "1"]
"""A soft-landing run whose bonus rises at iteration 2, with one critic-only update after the switch."""


def _ckpt(tmp, name, it):
    return read_checkpoint_file(tmp / name / f"model_{it}.pt")


def _same(a: dict, b: dict, normalizers: bool = True) -> bool:
    """Equal state dicts (``normalizers=False``: the weights only; the observation normaliser updates in every
    rollout, also while the actor is frozen)."""
    keys = [k for k in a if normalizers or "normalizer" not in k]
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in keys)


@pytest.mark.usefixtures("single_torch_thread")
def test_a_stage_switches_the_reward_after_its_previous_update_and_the_warmup_freezes_the_actor(tmp_path):
    """Stage at iteration 2 with a 1-update critic warm-up, 4 iterations: the env runs with the default bonus
    through iteration 1's rollout and with 800 from iteration 2 on (the checkpoint of iteration 1, written after the
    switch, already holds it, so a resume from it rebuilds the same env); update 2 leaves the actor as it was and
    trains the critic; update 3 trains both. The run's files record the curriculum."""
    summary, runner = tiny_train(tmp_path / "run", 4, "rpo_full", STAGED, save_interval=1)
    bonus = [_ckpt(tmp_path, "run", i)["resume"]["env"]["cfg"]["soft_landing"]["safe_landing_bonus"] for i in range(4)]
    assert bonus == [200.0, 800.0, 800.0, 800.0]
    actors = [_ckpt(tmp_path, "run", i)["actor_state_dict"] for i in range(4)]
    critics = [_ckpt(tmp_path, "run", i)["critic_state_dict"] for i in range(4)]
    assert not _same(actors[0], actors[1], False) and _same(actors[1], actors[2], False)
    assert not _same(actors[2], actors[3], False) and not _same(critics[1], critics[2], False)
    assert summary["curriculum"] == {"stages": [{"iteration": 2, "env": {"soft_landing": {"safe_landing_bonus": 800}}}],
                                     "critic_warmup": 1}
    saved = json.loads((tmp_path / "run" / "params" / "curriculum.json").read_text())
    assert saved == summary["curriculum"]
    small = read_checkpoint_file(tmp_path / "run" / "policy_small.pt")
    assert small["env_cfg"]["soft_landing"]["safe_landing_bonus"] == 800.0


@pytest.mark.usefixtures("single_torch_thread")
def test_a_run_resumed_across_a_stage_ends_bit_identical_to_an_uninterrupted_one(tmp_path):
    """2 iterations, then --resume for 2 more, against 4 in one go, with the stage at iteration 2 (the resumed run
    applies it before loading the env state, then runs the critic-only update): weights and env state match."""
    tiny_train(tmp_path / "full", 4, "rpo_full", STAGED, save_interval=1)
    tiny_train(tmp_path / "part", 2, "rpo_full", STAGED, save_interval=1)
    _, runner = tiny_train(tmp_path / "resumed", 2, "rpo_full", STAGED, save_interval=1,
                           resume=tmp_path / "part" / "model_1.pt")
    assert runner.resumed_exactly
    a, b = _ckpt(tmp_path, "full", 3), _ckpt(tmp_path, "resumed", 3)
    for key in ("actor_state_dict", "critic_state_dict"):
        assert _same(a[key], b[key]), key
    for k, v in a["resume"]["env"]["arrays"].items():
        assert np.array_equal(v, b["resume"]["env"]["arrays"][k], equal_nan=True), k


@pytest.mark.parametrize("argv, message", [
    (["--task", "soft_landing", "--curriculum", "0:soft_landing.safe_landing_bonus=800"], "ITER an int >= 1"),
    (["--task", "soft_landing", "--curriculum", "x:soft_landing.safe_landing_bonus=800"], "ITER an int >= 1"),
    (["--task", "soft_landing", "--curriculum", "500:spawn_radius=2"], "spawn_radius: cannot change during a run"),
    (["--task", "soft_landing", "--curriculum", "500:soft_landing.safe_landing_bonus=-1"], "safe_landing_bonus"),
    (["--task", "soft_landing", "--curriculum", "500:soft_landing.bogus=1"], "bogus"),
    (["--curriculum", "500:soft_landing.safe_landing_bonus=800"], "only --task soft_landing"),
    (["--task", "soft_landing", "--curriculum_warmup", "5"], "--curriculum_warmup needs --curriculum"),
    (["--task", "soft_landing", "--curriculum", "5:soft_landing.rest_bonus=1", "--curriculum_warmup", "-1"],
     "--curriculum_warmup must be >= 0"),
])
def test_bad_curriculum_options_exit_naming_the_option(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        train.parse_args(PAPER_RUN + argv + ["--device", "cpu"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "--curriculum" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("stages, warmup, message", [
    ([(0, {})], 0, "ints >= 1"),
    ([(5, {}), (3, {})], 0, "distinct and increasing"),
    ([(5, {})], -1, "critic_warmup"),
])
def test_a_curriculum_built_in_python_is_validated_before_training(stages, warmup, message):
    """``TrainOptions(curriculum=...)`` without the CLI: a bad stage list raises ``TrainError`` naming
    ``--curriculum`` before any env is built."""
    from rl.curriculum import CurriculumCfg, CurriculumStage

    cfg = CurriculumCfg(stages=[CurriculumStage(iteration=i, env=e) for i, e in stages], critic_warmup=warmup)
    opts = training.TrainOptions(num_envs=4, max_iterations=1, device="cpu", curriculum=cfg)
    with pytest.raises(training.TrainError, match=f"--curriculum: .*{message}"):
        training.train(opts)


def _wind_latency_env():
    from tasks import make_env

    return make_env("robust_dr_wind_0-8_latency_0-80ms", num_envs=64, device="cpu", seed=3)


def test_a_live_range_applies_from_the_next_episode_on():
    """Wind 0-8 m/s and 0-80 ms latency narrowed to 0-2 m/s, 0-30 ms and a 0.95-1.05 mass scale while the env runs:
    the next reset of every env draws within the new ranges (before it: the old draws, up to 8 m/s and 8 steps)."""
    env = _wind_latency_env()
    env.reset()
    before = float(env.world.wind_mean.numpy()[:, :2].__abs__().max())
    env.update_cfg({"wind": {"speed": (0.0, 2.0)}, "sensors": {"latency_ms": (0.0, 30.0)},
                    "dynamics": {"mass_scale": (0.95, 1.05)}})
    assert float(env.world.wind_mean.numpy()[:, :2].__abs__().max()) == before  # nothing redrawn yet
    assert before > 2.0
    env.reset()
    speed = np.linalg.norm(env.world.wind_mean.numpy()[:, :2], axis=1)
    assert speed.max() <= 2.0 + 1e-5 and speed.max() > 0.5
    assert env._obs_delay.numpy().max() <= 3  # 30 ms at the 100 Hz control rate
    from uav_warp.dynamics import DYN_COLUMNS

    mass = env.world.dyn_scale.numpy()[:, list(DYN_COLUMNS).index("mass_scale")]
    assert mass.min() >= 0.95 - 1e-6 and mass.max() <= 1.05 + 1e-6 and mass.std() > 0.0


@pytest.mark.parametrize("overrides, message", [
    ({"sensors": {"latency_ms": (0.0, 120.0)}},
     "sensors.latency_ms: while the env runs its maximum must stay in (0, 80] ms"),
    ({"sensors": {"sensor_rates": False}}, "sensors.sensor_rates cannot change while the env runs"),
    ({"wind": {"speed": (0.0, 0.0), "gust_std": 0.0}}, "wind: randomisation was built on and stays so"),
    ({"dynamics": {"enabled": False}}, "dynamics: randomisation was built on and stays so"),
    ({"spawn_radius": 2.0}, "spawn_radius cannot change while the env runs"),
])
def test_a_live_change_the_built_env_cannot_follow_is_refused_and_changes_nothing(overrides, message):
    env = _wind_latency_env()
    cfg = env.cfg
    with pytest.raises(ValueError) as e:
        env.update_cfg(overrides)
    assert message in str(e.value)
    assert env.cfg is cfg


def test_curriculum_stages_are_checked_against_the_env_before_the_run():
    from rl.curriculum import CurriculumCfg, CurriculumStage, check_stages

    env = _wind_latency_env()
    ok = CurriculumCfg(stages=[CurriculumStage(iteration=10, env={"wind": {"speed": (0.0, 4.0)}}),
                               CurriculumStage(iteration=20, env={"sensors": {"latency_ms": (0.0, 80.0)}})])
    check_stages(env, ok)
    assert env.cfg.wind.speed == (0.0, 8.0)  # checked, not applied
    late = CurriculumStage(iteration=30, env={"sensors": {"latency_ms": (0.0, 99.0)}})
    bad = CurriculumCfg(stages=[*ok.stages, late])
    with pytest.raises(ValueError, match="--curriculum 30: sensors.latency_ms"):
        check_stages(env, bad)
