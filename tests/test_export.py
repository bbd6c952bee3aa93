"""Policy export: ONNX and TorchScript of the deterministic actor match the torch policy over a recorded episode
(recurrent state carried explicitly), the contract describes the observation layout, and an ONNX policy flies
the env."""

from __future__ import annotations

import json
import os

import numpy as np
import onnxruntime as ort
import pytest
import torch

from rl.checkpoint import build_actor, load_checkpoint
from rl.cli import export_policy as cli
from tasks import make_env

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _export(tmp_path_factory, name):
    out = tmp_path_factory.mktemp(f"export_{name}")
    cli.main(["--checkpoint", os.path.join(ROOT, "checkpoints", f"{name}.pt"), "--out", str(out)])
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    return _export(tmp_path_factory, "rpo_full_flicker_0.3")


@pytest.fixture(scope="module")
def exported_allweather(tmp_path_factory):
    return _export(tmp_path_factory, "rpo_full_allweather")


def _record(steps=200, seed=4, name="rpo_full_flicker_0.3", scenario="flicker_0.3"):
    """Observations of one env over ``steps`` steps flown by the torch policy of ``checkpoints/<name>.pt`` on
    ``scenario``, and its actions."""
    from rl.evaluate import stored_env_overrides

    ckpt = load_checkpoint(os.path.join(ROOT, "checkpoints", f"{name}.pt"))
    overrides = stored_env_overrides(ckpt["env_cfg"], {"episode_length_s": 1.0}, lambda _: None)
    env = make_env(scenario, num_envs=1, device="cpu", seed=seed, trajectory_set="heldout", heldout_seed=seed,
                   **overrides)  # episodes end inside the window: the state is reset on done
    actor = build_actor(ckpt["agent_cfg"], env.get_observations(), 4, "cpu", ckpt["actor_state_dict"])
    obs = env.get_observations()
    actor.reset()
    rows, actions, dones = [], [], []
    with torch.inference_mode():
        for _ in range(steps):
            a = actor(obs)
            rows.append(obs["policy"].clone())
            actions.append(a.clone())
            obs, _, done, _ = env.step(a)
            actor.reset(done)
            dones.append(bool(done[0]))
    return torch.cat(rows), torch.cat(actions), dones


@pytest.mark.parametrize("name, scenario, folder", [
    ("rpo_full_flicker_0.3", "flicker_0.3", "exported"),
    ("rpo_full_allweather", "robust_dr_wind_0-8_latency_0-80ms", "exported_allweather"),
])
def test_onnx_and_torchscript_match_the_torch_policy_over_200_recurrent_steps(name, scenario, folder, request):
    exported = request.getfixturevalue(folder)
    obs, ref, dones = _record(name=name, scenario=scenario)
    contract = json.loads((exported / "contract.json").read_text())
    shape = [1 if d == "batch" else d for d in contract["recurrent_state"]["shape"]]  # one env at a time
    sess = ort.InferenceSession(str(exported / "policy.onnx"))
    jit = torch.jit.load(str(exported / "policy.pt"))
    h = c = np.zeros(shape, dtype=np.float32)
    th = tc = torch.zeros(shape)
    got_onnx, got_jit = [], []
    for k in range(len(obs)):
        a, h, c = sess.run(["actions", "h_out", "c_out"], {"obs": obs[k:k + 1].numpy(), "h_in": h, "c_in": c})
        with torch.no_grad():
            aj, th, tc = jit(obs[k:k + 1], th, tc)
        got_onnx.append(a)
        got_jit.append(aj)
        if dones[k]:  # the contract: zero state at every new attempt
            h = c = np.zeros(shape, dtype=np.float32)
            th = tc = torch.zeros(shape)
    assert any(dones), "the recorded window should cross an episode boundary"
    np.testing.assert_allclose(np.concatenate(got_onnx), ref.numpy(), atol=1e-5, rtol=0)
    np.testing.assert_allclose(torch.cat(got_jit).numpy(), ref.numpy(), atol=1e-5, rtol=0)


def test_the_contract_names_the_layout_rate_and_thrust_map(exported):
    c = json.loads((exported / "contract.json").read_text())
    names = [t["name"] for t in c["observation"]["terms"]]
    assert names == ["target_rel_pos", "lin_vel", "ang_vel", "quat"] and c["observation"]["dim"] == 13
    scales = {t["name"]: t["scale"] for t in c["observation"]["terms"]}
    assert scales["target_rel_pos"] == pytest.approx(0.2) and scales["ang_vel"] == pytest.approx(1 / np.pi)
    assert c["inputs"] == ["obs", "h_in", "c_in"] and c["outputs"] == ["actions", "h_out", "c_out"]
    assert c["control_rate_hz"] == pytest.approx(100.0) and c["action"]["thrust_max_N"] == pytest.approx(14.7)
    assert c["observation"]["quaternion_order"].startswith("x, y, z, w") and c["observation"]["obs_frame"] == "heading"
    assert c["recurrent_state"]["shape"] == [1, "batch", 128] and len(c["checkpoint"]["sha256"]) == 64
    assert c["landing_detection"] is None  # the paper's task has no land detector
    env = c["training_envelope"]  # fine-tuned on flicker 0.3: that fault alone, nothing else randomised
    assert env["scenario"] == "flicker_0.3" and env["flicker_probability"] == [0.3, 0.3]
    assert env["noise_ratio"] == [0.0, 0.0] and env["latency_ms"] == [0.0, 0.0] and env["sensor_rates_hz"] is None
    assert env["wind"] is None and env["airframe_randomisation"] is None


def test_the_training_envelope_states_every_randomised_range():
    from rl.export import training_envelope
    from tasks.scenarios import make_env_cfg

    env = training_envelope(make_env_cfg(scenario="robust_dr_wind_0-8_latency_0-80ms", num_envs=1, seed=0))
    assert env["flicker_probability"] == [0.0, 0.5] and env["noise_ratio"] == [0.0, 0.25]
    assert env["sensor_rates_hz"] == [10.0, 100.0] and env["latency_ms"] == [0.0, 80.0]
    assert env["wind"]["mean_speed_mps"] == [0.0, 8.0] and env["wind"]["gust_std_mps"] == pytest.approx(1.6)
    frame = env["airframe_randomisation"]
    assert frame["mass_scale"] == [0.8, 1.2] and frame["motor_time_constant_scale"] == [0.75, 1.5]
    assert json.loads(json.dumps(env)) == env  # plain JSON


def test_the_envelope_of_a_recipe_states_the_ranges_it_widened():
    """The allweather recipe widens ``dr``'s mass range to 0.7-1.3 (a recipe override, not the scenario's): the
    envelope is read from the checkpoint's stored config, not rebuilt from the scenario name alone."""
    from rl.export import _training_cfg, training_env_overrides, training_envelope
    from rl.recipes import get_recipe, resolve_env_cfg

    ckpt = {"env_cfg": resolve_env_cfg(get_recipe("allweather").train_options()).to_dict()}
    env = training_envelope(_training_cfg(ckpt, training_env_overrides(ckpt)))
    assert env["airframe_randomisation"]["mass_scale"] == [0.7, 1.3]
    assert env["latency_ms"] == [0.0, 80.0] and env["wind"]["mean_speed_mps"] == [0.0, 8.0]
    assert env["flicker_probability"] == [0.0, 0.5] and env["sensor_rates_hz"] == [10.0, 100.0]


def test_the_allweather_contract_states_its_envelope_and_land_detector(exported_allweather):
    """The committed allweather policy's contract: every range it was trained on (the recipe's widened mass too),
    the land detector and the frame it expects."""
    c = json.loads((exported_allweather / "contract.json").read_text())
    env = c["training_envelope"]
    assert env["scenario"] == "robust_dr_wind_0-8_latency_0-80ms"
    assert env["flicker_probability"] == [0.0, 0.5] and env["noise_ratio"] == [0.0, 0.25]
    assert env["sensor_rates_hz"] == [10.0, 100.0] and env["latency_ms"] == [0.0, 80.0]
    assert env["wind"]["mean_speed_mps"] == [0.0, 8.0] and env["airframe_randomisation"]["mass_scale"] == [0.7, 1.3]
    assert c["landing_detection"] is not None and c["observation"]["obs_frame"] == "heading"
    assert c["control_rate_hz"] == pytest.approx(100.0)


def test_the_contract_states_the_land_detector_a_policy_was_trained_with(tmp_path):
    from types import SimpleNamespace

    from rl.export import contract
    from tasks import LandingEnvCfg
    from tasks.landing import LandDetectCfg

    cfg = LandingEnvCfg(land_detect=LandDetectCfg(enabled=True, end_episode=True, settle_time=1.5))
    ckpt = tmp_path / "p.pt"
    ckpt.write_bytes(b"x")
    module = SimpleNamespace(is_recurrent=False, input_names=["obs"], output_names=["actions"])
    c = contract({"path": str(ckpt), "agent_cfg": {"algo": "rpo"}, "env_cfg": {}, "iter": 1}, cfg, module)
    ld = c["landing_detection"]
    assert ld["settle_time_s"] == 1.5 and ld["settle_speed_mps"] == 0.25 and ld["episode_ends_at_disarm"] is True


@pytest.mark.slow
def test_an_onnx_policy_flies_the_env_batched(exported):
    """A batch of 8 envs driven by the ONNX model alone (numpy in, numpy out) lands like the torch policy does."""
    sess = ort.InferenceSession(str(exported / "policy.onnx"))
    env = make_env("flicker_0.3", num_envs=8, device="cpu", seed=1, trajectory_set="heldout", heldout_seed=1,
                   episode_length_s=6.0)
    h = c = np.zeros((1, 8, 128), dtype=np.float32)
    obs = env.get_observations()["policy"].numpy()
    landed = np.zeros(8, dtype=bool)
    ended = np.zeros(8, dtype=bool)
    for _ in range(env.max_episode_length):
        a, h, c = sess.run(None, {"obs": obs, "h_in": h, "c_in": c})
        o, _, done, _ = env.step(torch.from_numpy(a))
        ep = env.last_episode
        landed |= (ep["done"] & ep["landed"]).numpy() & ~ended
        ended |= done.numpy()
        h[:, done.numpy()] = 0.0
        c[:, done.numpy()] = 0.0
        obs = o["policy"].numpy()
    assert ended.all() and landed.sum() >= 6, landed
