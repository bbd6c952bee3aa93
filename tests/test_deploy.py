"""Deployment: the contract states every shape and the env the policy expects; docs/deploy.md's onnxruntime script
flies the env from contract.json alone; rl.policy.load_policy steps a policy as the evaluator does."""

import json
import os
import subprocess
import sys

import pytest
import torch

from rl.cli import export_policy
from rl.evaluate import PolicyController
from rl.policy import load_policy

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ROBUST = os.path.join(ROOT, "checkpoints", "rpo_full_robust.pt")


@pytest.fixture(scope="module")
def deploy(tmp_path_factory):
    d = tmp_path_factory.mktemp("deploy")
    export_policy.main(["--checkpoint", ROBUST, "--out", str(d / "deploy")])
    return d


def test_the_contract_states_every_shape_and_the_training_env(deploy):
    c = json.load(open(deploy / "deploy" / "contract.json"))
    assert c["shapes"]["obs"] == ["batch", 13] and c["shapes"]["actions"] == ["batch", 4]
    assert c["recurrent_state"]["shape"] == [1, "batch", 128] == c["shapes"]["h_in"] == c["shapes"]["c_out"]
    assert c["recurrent_state"]["outputs"] == ["h_out", "c_out"]
    env = c["env"]
    assert env["land_detect"]["enabled"] is True and env["make_env_overrides"]["land_detect"]["enabled"] is True
    assert env["obs_frame"] == "heading" and env["episode_length_s"] == 20.0


@pytest.mark.slow
def test_the_docs_example_flies_the_env_from_the_contract_alone(deploy):
    text = open(os.path.join(ROOT, "docs", "deploy.md")).read()
    start = text.index("```python\n") + len("```python\n")
    script = text[start:text.index("```", start)]
    (deploy / "fly.py").write_text(script)
    done = subprocess.run([sys.executable, "fly.py"], cwd=deploy, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    landed = int(done.stdout.strip().splitlines()[-1].split()[1])
    assert landed >= 14, done.stdout[-500:]  # the committed robust policy lands 100 of 100 test MDP trials


@pytest.mark.slow
def test_load_policy_acts_as_the_evaluator_step_by_step():
    policy = load_policy(ROBUST)
    env = policy.make_env("flicker_0.3", num_envs=4, seed=1)
    assert env.cfg.land_detect.enabled and env.cfg.obs_frame == "heading"
    reference = PolicyController(policy.checkpoint, env, "cpu")
    reference.reset()
    obs = env.get_observations()
    for step in range(60):
        a = policy.act(obs)
        assert a.shape == (4, 4) and torch.equal(a, reference(obs)), step
        assert float(a.abs().max()) <= 1.0
        obs, _, dones, _ = env.step(a)
        policy.reset(dones)
        reference.reset(dones)
    # the policy group alone, as an (N, 13) tensor, gives the same actions as the TensorDict
    fresh, again = load_policy(ROBUST), load_policy(ROBUST)
    assert torch.equal(fresh.act(obs["policy"]), again.act(obs))
    with pytest.raises(ValueError, match=r"obs must have shape \(N, 13\)"):
        fresh.act(obs["policy"][0])
