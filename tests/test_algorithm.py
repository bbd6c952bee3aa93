"""The update of :class:`rl.algorithm.LandingPPO` against rsl_rl's ``PPO.update``: the eager loop bit for bit, the
fixed-shape (graph) update within float tolerance, the critic-only mode, loss terms and callbacks."""

from __future__ import annotations

import contextlib

import pytest
import torch
from rsl_rl.algorithms import PPO

from helpers import collect_rollout
from rl.algorithm import LandingPPO, UpdateCallback
from rl.imitation import CriticWarmup, ImitationCfg, add_imitation
from rl.training import TrainOptions, make_runner

pytestmark = pytest.mark.usefixtures("single_torch_thread")


def _runner(algo: str, graph: bool = False, imitation: ImitationCfg | None = None, **agent):
    torch.manual_seed(0)
    if graph:
        agent["graph_update"] = True
    opts = TrainOptions(num_envs=8, algo=algo, max_iterations=1, device="cpu", seed=0, imitation=imitation,
                        agent_overrides={"num_steps_per_env": 16, **agent})
    runner, _, _ = make_runner(opts, log_dir=None)
    torch.manual_seed(1)
    collect_rollout(runner)
    return runner


def _seeded(update):
    """``update()`` from a fixed random state (the update draws RPO's shifts, discarded samples, a permutation)."""
    torch.manual_seed(2)
    return update()


def _params(alg) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in [*alg.actor.parameters(), *alg.critic.parameters()]])


def _rsl_rl_update(alg) -> dict[str, float]:
    """rsl_rl's own ``PPO.update`` on ``alg`` (RPO's perturbation on, as :class:`rl.rpo.RPO` runs it)."""
    ctx = alg.rpo_distribution.perturbation() if hasattr(alg, "rpo_distribution") else contextlib.nullcontext()
    with ctx:
        return PPO.update(alg)


@pytest.mark.parametrize("algo", ["ppo", "rpo", "rpo_full"])
def test_eager_update_is_rsl_rls_update_bit_for_bit(algo):
    ref, ours = _runner(algo), _runner(algo)
    assert torch.equal(_params(ref.alg), _params(ours.alg))
    before = _params(ref.alg).clone()
    expected = _seeded(lambda: _rsl_rl_update(ref.alg))
    got = _seeded(ours.alg.update)
    assert not torch.equal(_params(ref.alg), before)  # the update moved the weights
    assert torch.equal(_params(ours.alg), _params(ref.alg))
    assert got == expected and ours.alg.learning_rate == ref.alg.learning_rate


@pytest.mark.parametrize("algo", ["ppo", "rpo", "rpo_full"])
def test_graph_update_is_rsl_rls_update_within_float_tolerance(algo):
    """The fixed-shape update (eager on the CPU, the code a CUDA graph captures) against rsl_rl's: the same
    parameters, losses and learning rate. The unrolled LSTM differs from rsl_rl's padded trajectories only in the
    order of float operations; a feed-forward actor gives the same bits."""
    ref, ours = _runner(algo), _runner(algo, graph=True)
    assert ours.alg.graph is not None
    before = _params(ref.alg).clone()
    expected = _seeded(lambda: _rsl_rl_update(ref.alg))
    got = _seeded(ours.alg.update)
    moved = (_params(ref.alg) - before).abs().max()
    assert (_params(ours.alg) - _params(ref.alg)).abs().max() < 1e-4 * moved
    assert got.keys() == expected.keys()
    for k in expected:
        assert got[k] == pytest.approx(expected[k], rel=1e-5, abs=1e-6)
    assert ours.alg.learning_rate == pytest.approx(ref.alg.learning_rate, rel=1e-12)


@pytest.mark.parametrize("graph", [False, True])
def test_critic_only_update_freezes_the_actor_and_holds_the_learning_rate(graph):
    runner = _runner("rpo_full", graph=graph)
    alg = runner.alg
    alg.callbacks.append(CriticWarmup(1))
    actor0 = [p.detach().clone() for p in alg.actor.parameters()]
    critic0 = _params(alg).clone()
    lr0 = alg.learning_rate
    alg.update()
    assert all(torch.equal(p, q) for p, q in zip(alg.actor.parameters(), actor0))
    assert not torch.equal(_params(alg), critic0)
    assert alg.learning_rate == lr0 and alg.schedule == "adaptive"
    assert all(p.requires_grad for p in alg.actor.parameters())
    collect_rollout(runner)
    alg.update()  # the warm-up is over: the actor learns
    assert any(not torch.equal(p, q) for p, q in zip(alg.actor.parameters(), actor0))


def test_imitation_term_is_a_named_loss_in_both_engines():
    cfg = ImitationCfg(iterations=0, rl_coef=20.0, critic_warmup=0)
    out = {}
    for graph in (False, True):
        runner = _runner("rpo_full", graph=graph, imitation=cfg)
        add_imitation(runner.alg, cfg)
        out[graph] = runner.alg.update()
    assert out[False]["imitation_coef"] == out[True]["imitation_coef"] == 20.0
    assert out[False]["imitation"] > 0.0
    assert out[True]["imitation"] == pytest.approx(out[False]["imitation"], rel=1e-4)


def test_callbacks_run_around_the_update_in_order():
    runner = _runner("ppo")
    seen = []

    class Probe(UpdateCallback):
        def __init__(self, name):
            self.name = name

        def on_update_start(self, alg):
            seen.append((self.name, "start", alg.storage.step))  # the rollout is still in the storage

        def on_update_end(self, alg, losses):
            seen.append((self.name, "end", sorted(losses)))
            losses[self.name] = 1.0

    runner.alg.callbacks += [Probe("a"), Probe("b")]
    losses = runner.alg.update()
    assert [s[:2] for s in seen] == [("a", "start"), ("b", "start"), ("a", "end"), ("b", "end")]
    assert seen[0][2] == 16 and "a" in seen[3][2] and losses["a"] == losses["b"] == 1.0


def test_graph_update_keeps_the_normaliser_buffers_it_reads():
    runner = _runner("rpo_full", graph=True)
    norm = runner.alg.actor.obs_normalizer
    std, mean = norm._std, norm._mean
    runner.alg.update()
    assert norm._std is std and norm._mean is mean and int(norm.count) > 0
    assert torch.equal(norm._std, torch.sqrt(norm._var))


def test_a_graph_run_checkpoint_resumes_in_an_eager_run():
    graph = _runner("rpo_full", graph=True)
    graph.alg.update()
    saved = graph.alg.save()
    groups = saved["optimizer_state_dict"]["param_groups"]
    assert all(isinstance(g["lr"], float) and not g["capturable"] for g in groups)
    eager = _runner("rpo_full")
    eager.alg.load(saved, None, strict=True)
    assert eager.alg.learning_rate == graph.alg.learning_rate
    assert isinstance(eager.alg.optimizer.param_groups[0]["lr"], float)
    eager.alg.update()
    assert torch.isfinite(_params(eager.alg)).all()


@pytest.mark.parametrize("agent, text", [
    ({"algorithm": {"optimizer": "sgd"}}, "graph_update: needs algorithm.optimizer 'adam'"),
    ({"actor": {"rnn_type": "gru"}}, "graph_update: a recurrent actor must be an LSTM"),
])
def test_graph_update_refuses_what_it_cannot_run(agent, text):
    from rl.training import TrainError

    opts = TrainOptions(num_envs=8, algo="rpo_full", max_iterations=1, device="cpu",
                        agent_overrides={"graph_update": True, **agent})
    with pytest.raises(TrainError, match=text):
        make_runner(opts, log_dir=None)


def test_ppo_config_builds_landing_ppo():
    assert type(_runner("ppo").alg) is LandingPPO


def test_rollout_bookkeeping_is_rsl_rls_without_host_reads():
    """LandingPPO.process_env_step (masked fill of the done envs' LSTM states) and CompactLogger.process_env_step
    (the ended episodes kept on the device until the iteration's log) against rsl_rl's, on a rollout in which
    episodes end: the same storage, hidden states and episode buffers."""
    from rsl_rl.utils.logger import Logger

    runs = {}
    for ours in (False, True):
        torch.manual_seed(0)
        opts = TrainOptions(num_envs=8, algo="rpo_full", max_iterations=1, device="cpu", seed=0,
                            env_overrides={"episode_length_s": 0.05}, agent_overrides={"num_steps_per_env": 16})
        runner, _, _ = make_runner(opts, log_dir=None)
        alg, logger = runner.alg, runner.logger
        if not ours:
            logger = Logger.__new__(Logger)
            logger.__dict__.update({k: v for k, v in runner.logger.__dict__.items() if k != "_ended"})
        logger.writer = object()  # the bookkeeping runs only with a writer
        obs = runner.env.get_observations()
        dones_seen = 0
        with torch.inference_mode():
            for _ in range(16):
                actions = alg.act(obs)
                obs, rewards, dones, extras = runner.env.step(actions)
                dones_seen += int(dones.sum())
                (alg.process_env_step if ours else lambda *a: PPO.process_env_step(alg, *a))(obs, rewards, dones,
                                                                                             extras)
                (logger.process_env_step if ours else lambda *a: Logger.process_env_step(logger, *a))(
                    rewards, dones, extras, None)
        if ours:
            logger._flush_episodes()
        runs[ours] = (alg, logger, dones_seen)
    (a, la, n), (b, lb, _) = runs[False], runs[True]
    assert n > 0
    for name in ("actions", "rewards", "dones", "values", "actions_log_prob"):
        assert torch.equal(getattr(a.storage, name), getattr(b.storage, name)), name
    assert all(torch.equal(x, y) for x, y in zip(a.storage.saved_hidden_state_a, b.storage.saved_hidden_state_a))
    assert all(torch.equal(x, y) for x, y in zip(a.actor.get_hidden_state(), b.actor.get_hidden_state()))
    assert list(la.rewbuffer) == list(lb.rewbuffer) and list(la.lenbuffer) == list(lb.lenbuffer)
    assert len(lb.rewbuffer) > 0
    assert torch.equal(la.cur_reward_sum, lb.cur_reward_sum)


@pytest.mark.parametrize("algo", ["ppo", "rpo_full"])
def test_graph_act_is_rsl_rls_act_within_float_tolerance(algo):
    """A rollout with episodes ending inside it through GraphAct (eager on the CPU, the code a CUDA graph captures)
    and through rsl_rl's PPO.act from the same seeds: the same sampled actions, values, log-probabilities,
    distribution parameters and saved LSTM states (the written-out cell against torch's LSTM: float tolerance)."""
    runs = {}
    for graph in (False, True):
        torch.manual_seed(0)
        opts = TrainOptions(num_envs=8, algo=algo, max_iterations=1, device="cpu", seed=0,
                            env_overrides={"episode_length_s": 0.05},
                            agent_overrides={"num_steps_per_env": 16, **({"graph_act": True} if graph else {})})
        runner, _, _ = make_runner(opts, log_dir=None)
        assert (runner.alg.graph_act is not None) == graph
        torch.manual_seed(1)
        collect_rollout(runner)
        runs[graph] = runner.alg
    a, b = runs[False], runs[True]
    assert int(a.storage.dones.sum()) > 0
    for name in ("actions", "values", "actions_log_prob", "rewards", "dones"):
        torch.testing.assert_close(getattr(b.storage, name), getattr(a.storage, name), rtol=1e-5, atol=1e-5)
    for x, y in zip(a.storage.distribution_params, b.storage.distribution_params):
        torch.testing.assert_close(y, x, rtol=1e-5, atol=1e-5)
    if algo == "rpo_full":
        for x, y in zip(a.storage.saved_hidden_state_a, b.storage.saved_hidden_state_a):
            torch.testing.assert_close(y, x, rtol=1e-5, atol=1e-5)
        assert b.actor.rnn.hidden_state[0] is b.graph_act.state[0]
