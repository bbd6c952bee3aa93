"""Agent configs: schema, overrides, and one rsl_rl learning iteration per algorithm on the real landing env."""

from __future__ import annotations

import json

import pytest
import torch

from rsl_rl.models import MLPModel, RNNModel
from rsl_rl.runners import OnPolicyRunner

from rl.configs import ALGOS, DEFAULT_ALGO, agent_cfg, make_agent_cfg
from rl.distributions import BoundedGaussianDistribution
from rl.algorithm import LandingPPO
from rl.rpo import RPO, RPOGaussianDistribution


pytestmark = pytest.mark.usefixtures("single_torch_thread")

EXPECTED = {  # algo: (algorithm class, actor class, critic obs group)
    "ppo": (LandingPPO, MLPModel, "policy"),
    "rpo": (RPO, MLPModel, "policy"),
    "rpo_critic": (RPO, MLPModel, "critic"),
    "rpo_lstm": (RPO, RNNModel, "policy"),
    "rpo_full": (RPO, RNNModel, "critic"),
}


def test_algos_and_default():
    assert ALGOS == tuple(EXPECTED) and DEFAULT_ALGO == "rpo_full"


def test_unknown_algo_lists_valid_names():
    with pytest.raises(ValueError) as err:
        make_agent_cfg("sac")
    assert all(name in str(err.value) for name in ALGOS)


def test_reference_recipe_and_json():
    for algo in ALGOS:
        cfg = make_agent_cfg(algo)
        assert cfg["num_steps_per_env"] == 16 and cfg["max_iterations"] == 500
        assert cfg["algorithm"]["entropy_coef"] == 0.0
        assert cfg["actor"]["distribution_cfg"]["mean_activation"] == "tanh"
        assert cfg["obs_groups"]["actor"] == ["policy"]
        assert json.loads(json.dumps(cfg)) == cfg  # plain JSON types only
        if algo == "ppo":
            assert cfg["algorithm"]["class_name"] == "rl.algorithm:LandingPPO" and "rpo_alpha" not in cfg["algorithm"]
        else:
            assert cfg["algorithm"]["class_name"] == "rl.rpo:RPO" and cfg["algorithm"]["rpo_alpha"] == 0.5


def test_overrides_merge_and_reject_unknown_keys():
    cfg = make_agent_cfg("rpo_full", max_iterations=7, algorithm={"rpo_alpha": 0.2},
                         actor={"distribution_cfg": {"init_std": 1.0}})
    assert cfg["max_iterations"] == 7 and cfg["algorithm"]["rpo_alpha"] == 0.2
    assert cfg["algorithm"]["gamma"] == 0.99  # untouched siblings survive the merge
    assert cfg["actor"]["distribution_cfg"] == {**agent_cfg("rpo_full").to_dict()["actor"]["distribution_cfg"],
                                                "init_std": 1.0}
    assert cfg["actor"]["class_name"] == "RNNModel" and cfg["actor"]["rnn_type"] == "lstm"
    with pytest.raises(ValueError, match="num_steps"):
        make_agent_cfg("rpo", num_step_per_env=8)


@pytest.fixture(scope="module")
def env():
    from tasks import make_env

    return make_env(scenario="mdp", num_envs=8, device="cpu", seed=0, episode_length_s=0.5)


@pytest.mark.parametrize("algo", ALGOS)
def test_each_algo_builds_a_runner_and_learns_one_iteration(env, algo):
    alg_class, actor_class, critic_group = EXPECTED[algo]
    torch.manual_seed(0)
    cfg = make_agent_cfg(algo, num_steps_per_env=4, algorithm={"num_mini_batches": 2})
    runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    alg = runner.alg
    assert type(alg) is alg_class
    assert type(alg.actor) is actor_class and type(alg.critic) is MLPModel
    assert alg.critic.obs_groups == [critic_group] and alg.actor.obs_groups == ["policy"]
    assert alg.actor.obs_dim == 13 and alg.critic.obs_dim == (23 if critic_group == "critic" else 13)
    dist_class = BoundedGaussianDistribution if algo == "ppo" else RPOGaussianDistribution
    assert type(alg.actor.distribution) is dist_class
    before = {k: v.clone() for k, v in alg.actor.state_dict().items()}
    runner.learn(1)
    after = alg.actor.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before), "one update must change the actor"
    assert all(torch.isfinite(v).all() for v in after.values())


def test_ppo_std_floor_holds_and_rpo_keeps_the_shared_one():
    """ppo's action std cannot fall below 0.3 (its exploration-collapse fix); the RPO configs keep 1e-3."""
    for algo, floor in (("ppo", 0.3), ("rpo", 1e-3), ("rpo_full", 1e-3)):
        dist_cfg = dict(make_agent_cfg(algo)["actor"]["distribution_cfg"])
        assert dist_cfg["std_range"] == pytest.approx([floor, 2.0])
        dist_class = BoundedGaussianDistribution if algo == "ppo" else RPOGaussianDistribution
        dist_cfg.pop("class_name")
        dist = dist_class(4, **dist_cfg)
        with torch.no_grad():
            dist.log_std_param.fill_(-20.0)  # an std of 2e-9 before the clamp
        dist.update(torch.zeros(3, 4))
        assert torch.allclose(dist.std, torch.full((3, 4), floor))
