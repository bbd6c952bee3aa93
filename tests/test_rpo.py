"""RPO unit tests on a tiny fake VecEnv (no simulator): where the mean shift acts and where it must not."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch.distributions import Normal

from rsl_rl.env import VecEnv
from rsl_rl.models import MLPModel
from rsl_rl.runners import OnPolicyRunner

from helpers import collect_rollout
from rl.configs import make_agent_cfg
from rl.distributions import BoundedGaussianDistribution
from rl.rpo import RPO, RPOGaussianDistribution


pytestmark = pytest.mark.usefixtures("single_torch_thread")


class FakeLandingEnv(VecEnv):
    """13-dim "policy" / 23-dim "critic" observations; reward for matching a target action; fixed-length episodes."""

    def __init__(self, num_envs: int = 16, episode_length: int = 10, seed: int = 0) -> None:
        self.num_envs = num_envs
        self.num_actions = 4
        self.max_episode_length = episode_length
        self.device = "cpu"
        self.cfg = {"fake": True}
        self._gen = torch.Generator().manual_seed(seed)
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.int32)
        self.state = torch.randn(num_envs, 23, generator=self._gen)

    def get_observations(self) -> TensorDict:
        return TensorDict({"policy": self.state[:, :13].clone(), "critic": self.state.clone()},
                          batch_size=[self.num_envs])

    def step(self, actions: torch.Tensor):
        target = torch.tanh(self.state[:, :4])
        rewards = -((actions.clamp(-1, 1) - target) ** 2).sum(-1)
        self.episode_length_buf += 1
        dones = self.episode_length_buf >= self.max_episode_length
        self.state = 0.9 * self.state + 0.3 * torch.randn(self.num_envs, 23, generator=self._gen)
        self.episode_length_buf[dones] = 0
        return self.get_observations(), rewards, dones, {"time_outs": dones.clone(), "log": {}}


def _runner(algo: str = "rpo", alpha: float = 0.5, num_envs: int = 16, steps: int = 8, **alg) -> OnPolicyRunner:
    torch.manual_seed(0)
    cfg = make_agent_cfg(algo, num_steps_per_env=steps, algorithm={"rpo_alpha": alpha, **alg},
                         actor={"hidden_dims": [32, 32]}, critic={"hidden_dims": [32, 32]})
    if algo == "ppo":
        cfg["algorithm"].pop("rpo_alpha")
    return OnPolicyRunner(FakeLandingEnv(num_envs), cfg, log_dir=None, device="cpu")


def _instrument(alg):
    """Record, per update mini-batch: shifted log-prob, unshifted log-prob, the batch, and the KL."""
    dist = alg.actor.distribution
    calls = {"log_prob": [], "batches": [], "kl": []}

    def log_prob(outputs):
        lp = RPOGaussianDistribution.log_prob(dist, outputs) if isinstance(dist, RPOGaussianDistribution) \
            else type(dist).log_prob(dist, outputs)
        unshifted = dist._distribution.log_prob(outputs).sum(-1)
        calls["log_prob"].append((getattr(dist, "perturb_enabled", False), lp.detach(), unshifted.detach()))
        return lp

    dist.log_prob = log_prob
    for name in ("mini_batch_generator", "recurrent_mini_batch_generator"):
        original = getattr(alg.storage, name)

        def gen(*a, _original=original, **k):
            for batch in _original(*a, **k):
                calls["batches"].append(batch)
                yield batch

        setattr(alg.storage, name, gen)
    get_kl = alg.actor.get_kl_divergence

    def kl(old, new):
        out = get_kl(old, new)
        calls["kl"].append(out.mean().item())
        return out

    alg.actor.get_kl_divergence = kl
    return calls


def test_rollout_log_probs_are_unshifted_gaussian():
    runner = _runner(alpha=0.5)
    alg, obs = runner.alg, runner.env.get_observations()
    assert isinstance(alg, RPO) and alg.actor.distribution.rpo_alpha == 0.5
    with torch.inference_mode():
        actions = alg.act(obs)
        stored_lp = alg.transition.actions_log_prob.clone()
        stored_mean, stored_std = alg.transition.distribution_params
        mean = alg.actor(obs)  # deterministic output = tanh(head)
        expected = Normal(mean, alg.actor.output_std).log_prob(actions).sum(-1)
    assert not alg.actor.distribution.perturb_enabled
    torch.testing.assert_close(stored_lp, expected)
    torch.testing.assert_close(stored_mean, mean)


@pytest.mark.parametrize("algo", ["rpo", "rpo_lstm"])
def test_shift_active_only_inside_update(algo):
    runner = _runner(algo, alpha=0.5, num_mini_batches=2, num_learning_epochs=1)
    alg = runner.alg
    collect_rollout(runner)
    calls = _instrument(alg)
    alg.update()
    enabled, shifted, unshifted = calls["log_prob"][0]
    old = calls["batches"][0].old_actions_log_prob.squeeze(-1)  # (batch,) or (time, envs) for the LSTM
    assert enabled, "perturbation must be on inside update()"
    # First mini-batch: parameters are still those of the rollout, so the unshifted ratio is exactly 1 ...
    torch.testing.assert_close(unshifted, old, atol=1e-5, rtol=0)
    # ... while the RPO ratio is not.
    ratio = torch.exp(shifted - old)
    assert (ratio - 1).abs().max() > 0.05
    # The KL used by the adaptive schedule sees the unshifted params: ~0 on the first mini-batch.
    assert abs(calls["kl"][0]) < 1e-6
    # And the flag is off again afterwards (rollouts sample the unshifted Gaussian).
    assert not alg.actor.distribution.perturb_enabled and alg.actor.distribution._perturbed is None


def test_kl_and_lr_schedule_unaffected_by_alpha():
    kls, lrs = {}, {}
    for alpha in (0.0, 0.5):
        runner = _runner(alpha=alpha, num_mini_batches=2, num_learning_epochs=1)
        collect_rollout(runner)
        calls = _instrument(runner.alg)
        runner.alg.update()
        kls[alpha], lrs[alpha] = calls["kl"][0], runner.alg.learning_rate
    assert kls[0.0] == pytest.approx(kls[0.5], abs=1e-9)
    # A perturbed-mean KL would be ~ 4 * alpha^2 / (6 sigma^2) = 0.67 >> 2 * desired_kl and cut the lr.
    assert lrs[0.5] >= lrs[0.0]


@torch.no_grad()
def test_distribution_shift_is_uniform_and_params_unshifted():
    dist = RPOGaussianDistribution(4, init_std=0.5, std_type="log")
    dist.rpo_alpha = 0.3
    head = torch.randn(20000, 4)
    dist.update(head)
    mean, std = dist.params
    with dist.perturbation():
        dist.update(head)
        shift = dist._perturbed.mean - dist.mean
        torch.testing.assert_close(dist.params[0], mean)
        torch.testing.assert_close(dist.params[1], std)
        assert float(dist.kl_divergence((mean, std), dist.params).abs().max()) == 0.0
        a = torch.zeros(20000, 4)
        assert not torch.allclose(dist.log_prob(a), Normal(mean, std).log_prob(a).sum(-1))
    assert shift.abs().max() <= 0.3 and shift.abs().max() > 0.29
    assert abs(float(shift.mean())) < 0.01
    assert float(shift.var()) == pytest.approx(0.3**2 / 3, rel=0.05)
    dist.update(head)  # outside the context: plain Gaussian again
    torch.testing.assert_close(dist.log_prob(torch.zeros(20000, 4)), Normal(mean, std).log_prob(a).sum(-1))


def test_alpha_zero_is_ppo():
    dist = RPOGaussianDistribution(4)
    head, a = torch.randn(64, 4), torch.randn(64, 4)
    with dist.perturbation():
        dist.update(head)
        torch.testing.assert_close(dist.log_prob(a), Normal(torch.tanh(head), 1.0).log_prob(a).sum(-1))


def test_tanh_bounded_mean_and_export():
    runner = _runner(alpha=0.5)
    actor, obs = runner.alg.actor, runner.env.get_observations()
    with torch.no_grad():
        actor.mlp[-1].bias.fill_(50.0)
        out = actor(obs)
        assert out.abs().max() <= 1.0
        torch.testing.assert_close(out, torch.tanh(actor.mlp(actor.get_latent(obs))))
        jit = torch.jit.script(actor.as_jit())
        torch.testing.assert_close(jit(obs["policy"]), out)


def test_checkpoint_loads_into_plain_rsl_rl_models():
    runner = _runner(alpha=0.5)
    sd = runner.alg.save()
    obs = runner.env.get_observations()
    for dist_class in ("GaussianDistribution", BoundedGaussianDistribution):
        plain = MLPModel(obs, runner.cfg["obs_groups"], "actor", 4, hidden_dims=[32, 32], obs_normalization=True,
                         distribution_cfg={"class_name": dist_class, "std_type": "log"})
        assert set(plain.state_dict()) == set(sd["actor_state_dict"])
        plain.load_state_dict(sd["actor_state_dict"], strict=True)
    torch.testing.assert_close(plain(obs), runner.alg.actor(obs))  # bounded variant: identical actions


def test_rpo_requires_rpo_distribution():
    cfg = make_agent_cfg("ppo", actor={"hidden_dims": [8]}, critic={"hidden_dims": [8]})
    cfg["algorithm"].update(class_name="rl.rpo:RPO", rpo_alpha=0.5)
    with pytest.raises(TypeError, match="RPOGaussianDistribution"):
        OnPolicyRunner(FakeLandingEnv(4), cfg, log_dir=None, device="cpu")


def test_runner_learns_on_fake_env():
    runner = _runner("rpo", alpha=0.5, num_envs=64, steps=16)
    env = runner.env

    def mean_reward() -> float:
        with torch.inference_mode():
            obs = env.get_observations()
            return float(env.step(runner.alg.actor(obs))[1].mean())

    before = sum(mean_reward() for _ in range(20)) / 20
    runner.learn(40)
    after = sum(mean_reward() for _ in range(20)) / 20
    assert after > before + 0.3, (before, after)


@pytest.mark.parametrize("algo", ["ppo", "rpo_full"])
def test_initial_mean_is_uniform_across_rotors(algo):
    torch.manual_seed(0)
    cfg = make_agent_cfg(algo, actor={"distribution_cfg": {"init_mean": -1 / 3}})
    runner = OnPolicyRunner(FakeLandingEnv(64), cfg, log_dir=None, device="cpu")
    with torch.no_grad():
        out = runner.alg.actor(runner.env.get_observations())
    assert (out + 1 / 3).abs().max() < 0.05  # small last-layer gain: ~init_mean for every env and rotor
