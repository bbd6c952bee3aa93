"""Training-speed options of the runner config (:mod:`rl.speed`, rsl_rl's ``torch_compile_mode``)."""

from __future__ import annotations

import pytest
import torch

from helpers import collect_rollout, tiny_runner, tiny_train
from rl.configs import make_agent_cfg

pytestmark = pytest.mark.usefixtures("single_torch_thread")


def _runner(**agent):
    """The 1-iteration ``rpo_full`` runner of :func:`helpers.tiny_runner` with these agent overrides:
    ``(runner, agent_cfg)``."""
    runner, _, cfg = tiny_runner(max_iterations=1, agent_overrides=agent)
    return runner, cfg


def test_fused_optimizer_is_adam_over_the_same_parameters_with_the_same_settings():
    base, _ = _runner()
    fused, cfg = _runner(fused_optimizer=True)
    assert cfg["fused_optimizer"] is True
    a, b = base.alg.optimizer, fused.alg.optimizer
    assert type(b) is torch.optim.Adam and b.defaults["fused"] is True and not a.defaults.get("fused")
    params = [p for g in b.param_groups for p in g["params"]]
    assert {id(p) for p in params} == {id(p) for p in fused.alg.actor.parameters()} | \
        {id(p) for p in fused.alg.critic.parameters()}
    for key in ("lr", "betas", "eps", "weight_decay"):
        assert a.param_groups[0][key] == b.param_groups[0][key]


def test_fused_optimizer_needs_adam():
    with pytest.raises(ValueError, match="fused_optimizer"):
        _runner(fused_optimizer=True, algorithm={"optimizer": "sgd"})


@pytest.mark.parametrize("overrides, text", [
    ({"torch_compile_mode": "reduce-overhead"}, "torch_compile_mode"),
    ({"torch_compile_mode": "fast"}, "torch_compile_mode"),
    ({"fused_optimizer": "yes"}, "fused_optimizer"),
    ({"matmul_tf32": 1}, "matmul_tf32"),
    ({"algorithm": {"use_mixed_precision": "on"}}, "use_mixed_precision"),
])
def test_speed_options_reject_bad_values_naming_them(overrides, text):
    with pytest.raises(ValueError, match=text):
        make_agent_cfg("rpo_full", **overrides)


def test_matmul_tf32_sets_torch_precision_for_the_process():
    before = torch.get_float32_matmul_precision()
    try:
        _runner(matmul_tf32=True)
        assert torch.get_float32_matmul_precision() == "high"
    finally:
        torch.set_float32_matmul_precision(before)


@pytest.mark.parametrize("mixed", [False, True])
def test_mixed_precision_runs_the_update_in_bf16_and_keeps_float32_weights(mixed):
    """rsl_rl's autocast takes the device type from the algorithm's device, so the option acts on the CPU too
    (where it pays on CPUs with AMX or AVX512-BF16; docs/benchmarks.md): the update's LSTM and MLP products run in
    bf16, the rollout's and the stored weights stay float32. On a CPU whose oneDNN cannot run the LSTM in bf16 the
    option is refused when the runner is built, naming it."""
    from rl.speed import cpu_runs_lstm_in_bf16
    from rl.training import TrainError

    torch.manual_seed(0)
    if mixed and not cpu_runs_lstm_in_bf16():
        with pytest.raises(TrainError, match=r"--agent: algorithm.use_mixed_precision=true: this CPU cannot run"):
            _runner(algorithm={"use_mixed_precision": True})
        return
    runner, _ = _runner(algorithm={"use_mixed_precision": mixed})
    seen: dict[str, set] = {"rollout": set(), "update": set()}
    phase = ["rollout"]

    def record(_module, _inputs, output):
        out = output[0] if isinstance(output, tuple) else output
        seen[phase[0]].add(out.dtype)

    lstm = next(m for m in runner.alg.actor.modules() if isinstance(m, torch.nn.LSTM))
    linear = next(m for m in runner.alg.critic.modules() if isinstance(m, torch.nn.Linear))
    for module in (lstm, linear):
        module.register_forward_hook(record)
    update = runner.alg.update

    def tagged_update():
        phase[0] = "update"
        return update()

    runner.alg.update = tagged_update
    collect_rollout(runner)
    losses = runner.alg.update()
    assert seen["rollout"] == {torch.float32}
    assert seen["update"] == ({torch.bfloat16} if mixed else {torch.float32})
    assert all(torch.isfinite(torch.as_tensor(v)) for v in losses.values())
    params = list(runner.alg.actor.parameters()) + list(runner.alg.critic.parameters())
    assert all(p.dtype == torch.float32 and torch.isfinite(p).all() for p in params)


def _fields(batch):
    hs = [h if isinstance(h, tuple) else (h,) for h in batch.hidden_states if h is not None]
    return ([batch.observations[k] for k in sorted(batch.observations.keys())]
            + [batch.actions, batch.values, batch.advantages, batch.returns, batch.old_actions_log_prob, batch.masks]
            + list(batch.old_distribution_params) + [t for h in hs for t in h])


def test_pad_trajectories_equals_rsl_rls_split_and_pad():
    """The scatter padding against rsl_rl's ``split_and_pad_trajectories`` (one tensor per trajectory): equal
    trajectories, shapes and masks for a TensorDict and a plain tensor, with dones at the first and last steps,
    back to back, and an env without any."""
    from rsl_rl.utils import split_and_pad_trajectories
    from tensordict import TensorDict

    from rl.recurrent_batches import pad_trajectories

    g = torch.Generator().manual_seed(3)
    steps, envs = 12, 7
    dones = (torch.rand(steps, envs, 1, generator=g) < 0.2).float()
    dones[0, 0] = dones[1, 0] = dones[2, 0] = 1.0  # one-step trajectories back to back
    dones[-1, 1] = 1.0
    dones[:, 2] = 0.0  # one trajectory over the whole rollout
    td = TensorDict({"policy": torch.randn(steps, envs, 5, generator=g),
                     "critic": torch.randn(steps, envs, 2, 3, generator=g)}, batch_size=[steps, envs])
    (a, ma), (b, mb) = split_and_pad_trajectories(td, dones), pad_trajectories(td, dones)
    assert b.batch_size == a.batch_size and torch.equal(mb, ma)
    assert all(torch.equal(b[k], a[k]) for k in ("policy", "critic"))
    x = torch.randn(steps, envs, 4, generator=g)
    (a, ma), (b, mb) = split_and_pad_trajectories(x, dones), pad_trajectories(x, dones)
    assert b.shape == a.shape and torch.equal(b, a) and torch.equal(mb, ma)


@pytest.mark.parametrize("num_mini_batches", [1, 4])
def test_recurrent_batches_once_yields_rsl_rls_mini_batches_value_for_value(num_mini_batches):
    """The LSTM actor's mini-batches, built once per update (``recurrent_batches_once``, the default), against rsl_rl's
    own generator on the same rollout, which has episodes ending inside it: the same number of batches, and every
    tensor (padded observations, masks, LSTM states at the trajectory starts, actions, returns, ...) equal."""
    from rsl_rl.storage import RolloutStorage

    from rl.recurrent_batches import recurrent_batches_once

    runner, _, cfg = tiny_runner(num_envs=16, max_iterations=1, env_overrides={"episode_length_s": 0.05})
    assert cfg["recurrent_batches_once"] is True and runner.alg.recurrent_batches_once
    collect_rollout(runner)
    storage = runner.alg.storage
    assert 0 < int(storage.dones.sum()) < storage.dones.numel()  # trajectories of several lengths
    ours = list(recurrent_batches_once(storage, num_mini_batches, 3))
    theirs = list(RolloutStorage.recurrent_mini_batch_generator(storage, num_mini_batches, 3))
    assert len(ours) == len(theirs) == 3 * num_mini_batches
    for a, b in zip(ours, theirs):
        fa, fb = _fields(a), _fields(b)
        assert len(fa) == len(fb) and all(x.shape == y.shape and torch.equal(x, y) for x, y in zip(fa, fb))
    assert len({id(b) for b in ours}) == len(ours)  # a new Batch each time: the update may reassign its fields


def test_recurrent_batches_once_trains_the_same_weights_as_rsl_rls_generator(tmp_path):
    """Two iterations of ``rpo_full`` (``uav-warp-train``'s path, seeded) with the once-per-update mini-batches and
    with rsl_rl's generator (``--agent recurrent_batches_once=false``): identical weights."""
    weights = []
    for once in ("true", "false"):
        _, runner = tiny_train(tmp_path / once, 2, "rpo_full", agent=[f"recurrent_batches_once={once}"])
        alg = runner.alg
        assert alg.recurrent_batches_once == (once == "true")
        weights.append({**alg.actor.state_dict(), **{f"critic.{k}": v for k, v in alg.critic.state_dict().items()}})
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


class _StubAlg:
    """What :func:`rl.speed.apply_speed_options` reads of an algorithm, on a pretended device; the graph engines
    record that they were enabled, or refuse as the real ones do for a run they cannot serve."""

    def __init__(self, device: str, refuse: bool = False):
        self.device, self.refuse, self.enabled = device, refuse, []
        self.actor = self.critic = torch.nn.Linear(1, 1)
        self.optimizer = torch.optim.Adam(self.actor.parameters())

    def enable_graph_update(self):
        if self.refuse:
            raise ValueError("graph_update: algorithm.use_mixed_precision is not supported with it")
        self.enabled.append("graph_update")

    def enable_graph_act(self):
        self.enabled.append("graph_act")


@pytest.mark.parametrize("device, cfg, enabled", [
    ("cuda:0", {}, ["graph_update", "graph_act"]),  # the default (None) on CUDA: both on
    ("cpu", {}, []),  # the default on the CPU: rsl_rl's eager update and act
    ("cuda:0", {"graph_update": False}, ["graph_act"]),
    ("cpu", {"graph_update": True, "graph_act": True}, ["graph_update", "graph_act"]),  # forced on the CPU
])
def test_graph_engines_default_to_on_for_cuda_only(device, cfg, enabled):
    from rl.speed import apply_speed_options

    alg = _StubAlg(device)
    apply_speed_options(alg, cfg)
    assert alg.enabled == enabled


def test_graph_update_by_default_stays_eager_where_it_cannot_run_and_forced_it_names_why():
    from rl.speed import apply_speed_options

    alg = _StubAlg("cuda:0", refuse=True)
    apply_speed_options(alg, {})
    assert alg.enabled == ["graph_act"]
    with pytest.raises(ValueError, match="graph_update: algorithm.use_mixed_precision"):
        apply_speed_options(_StubAlg("cuda:0", refuse=True), {"graph_update": True})


def test_graph_options_are_emitted_only_when_set():
    assert "graph_update" not in make_agent_cfg("rpo_full")
    d = make_agent_cfg("rpo_full", graph_update=False, graph_act=True)
    assert d["graph_update"] is False and d["graph_act"] is True
