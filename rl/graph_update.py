"""The policy update as fixed-shape mini-batch steps, each one CUDA-graph replay on a CUDA device.

rsl_rl's update is launch-bound: each of its 20 mini-batch steps (forward, losses, backward, clipping, Adam) issues
hundreds of small kernels and reads the KL, the losses and, for a recurrent actor, the trajectory count on the host.
:class:`GraphUpdate` runs the same update with everything a mini-batch step touches at a fixed address and shape:

- the rollout is copied once per update into static buffers (observations of the groups the models and the loss
  terms read, actions, values, returns, advantages, old log-probabilities and distribution parameters, dones and the
  saved recurrent states);
- a mini-batch is a static index tensor: env indices for a recurrent model (rsl_rl's recurrent mini-batches are env
  slices, not shuffled), sample indices of rsl_rl's one permutation per update for a feed-forward one;
- a recurrent model is unrolled over the whole rollout from its saved state at the first step, its state zeroed
  after every step that ended an episode: the same recurrence as rsl_rl's padded trajectories (whose every start
  but the first is a zero state), without a shape that depends on where episodes ended. The LSTM cell is written
  out (PyTorch's gate order i, f, g, o) so that no cuDNN call sits in the graph;
- the learning rate is a device tensor that Adam reads (``capturable``; ``fused`` on CUDA) and rsl_rl's adaptive
  schedule (x1.5 / /1.5 within [1e-5, 1e-2] by the mini-batch's mean KL against ``desired_kl``) runs on the device;
- the loss sums stay on the device and are read once per update, with the learning rate, in one transfer;
- the step's random numbers (RPO's mean shift) are drawn into static buffers before each step, in rsl_rl's order:
  the graph itself draws nothing.

On a CUDA device the first two mini-batch steps run eagerly on a side stream (warm-up), the third is captured as a
CUDA graph and every later step replays it; a critic-only update (:attr:`rl.algorithm.LandingPPO.critic_only`) has a
graph of its own. On the CPU the same steps run eagerly: the equivalence with rsl_rl's update is tested there
(``tests/test_algorithm.py``; the same parameters within float tolerance).
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.modules import EmpiricalNormalization
from tensordict import TensorDict

WARMUP_STEPS = 2
"""Eager mini-batch steps (on a side stream) before a CUDA graph is captured."""


def _normalizers(*models: nn.Module) -> list[EmpiricalNormalization]:
    return [m for model in models for m in model.modules() if isinstance(m, EmpiricalNormalization)]


def _check_lstm(lstm: nn.LSTM) -> None:
    if lstm.bidirectional or lstm.proj_size or not lstm.bias or lstm.batch_first:
        raise ValueError("graph_update: the LSTM must be unidirectional, without projection, with biases, "
                         "time-major")


def _cell(lstm: nn.LSTM, layer: int, pre: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
    """One step of ``lstm``'s layer ``layer`` from its input part ``pre`` = x W_ih^T + b_ih + b_hh."""
    gates = pre + torch.matmul(h, getattr(lstm, f"weight_hh_l{layer}").t())
    i, f, g, o = gates.chunk(4, dim=-1)
    c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
    return torch.sigmoid(o) * torch.tanh(c), c


def _input_part(lstm: nn.LSTM, layer: int, x: torch.Tensor) -> torch.Tensor:
    b = getattr(lstm, f"bias_ih_l{layer}") + getattr(lstm, f"bias_hh_l{layer}")
    return torch.matmul(x, getattr(lstm, f"weight_ih_l{layer}").t()) + b


def lstm_step(lstm: nn.LSTM, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]):
    """One step of ``lstm`` on ``x`` [B, D] from ``state`` ((h, c), each [layers, B, H]): ``(output [B, H],
    (h, c))``, the cell written out in PyTorch's equations and gate order (i, f, g, o)."""
    _check_lstm(lstm)
    hs, cs = [], []
    inp = x
    for layer in range(lstm.num_layers):
        h, c = _cell(lstm, layer, _input_part(lstm, layer, inp), state[0][layer], state[1][layer])
        hs.append(h)
        cs.append(c)
        inp = h
    return inp, (torch.stack(hs), torch.stack(cs))


def lstm_unroll(lstm: nn.LSTM, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor],
                keep: torch.Tensor) -> torch.Tensor:
    """Outputs [T, B, H] of ``lstm`` (an ``nn.LSTM``, any number of layers, unidirectional, no projection) over
    ``x`` [T, B, D] from ``state`` ((h, c), each [layers, B, H]), both multiplied by ``keep[t]`` [B] after step ``t``
    (0 where the step ended an episode). The cell written out in PyTorch's equations and gate order (i, f, g, o)."""
    _check_lstm(lstm)
    h0, c0 = state
    keep = keep.unsqueeze(-1)
    inp = x
    for layer in range(lstm.num_layers):
        pre = _input_part(lstm, layer, inp)  # [T, B, 4H]: the input part of every step at once
        h, c = h0[layer], c0[layer]
        outs = []
        for t in range(x.shape[0]):
            h, c = _cell(lstm, layer, pre[t], h, c)
            outs.append(h)
            h, c = h * keep[t], c * keep[t]
        inp = torch.stack(outs)
    return inp


class Graphs:
    """Runs a step function eagerly (CPU), or on CUDA: ``WARMUP_STEPS`` eager calls on a side stream, then one
    capture as a CUDA graph per ``key``, then replays. Capturing runs nothing: the call that captures replays once."""

    def __init__(self, device: torch.device) -> None:
        self.cuda = device.type == "cuda"
        self.device = device
        self.stream = torch.cuda.Stream(device) if self.cuda else None
        self.graphs: dict[str, torch.cuda.CUDAGraph] = {}
        self.warm: dict[str, int] = {}

    def clear(self) -> None:
        """Drop the graphs (their buffers or parameters were replaced)."""
        self.graphs.clear()
        self.warm.clear()

    def run(self, key: str, step) -> None:
        if not self.cuda:
            step()
            return
        graph = self.graphs.get(key)
        if graph is not None:
            graph.replay()
            return
        current = torch.cuda.current_stream(self.device)
        if self.warm.get(key, 0) < WARMUP_STEPS:
            self.stream.wait_stream(current)
            with torch.cuda.stream(self.stream):
                step()
            current.wait_stream(self.stream)
            self.warm[key] = self.warm.get(key, 0) + 1
            return
        graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(graph, stream=self.stream):
            step()
        self.graphs[key] = graph
        graph.replay()


class _View:
    """A mini-batch in the layout of rsl_rl's ``RolloutStorage.Batch`` (``masks`` None: every tensor is per
    sample), as :class:`rl.algorithm.LossTerm` objects read it."""

    def __init__(self, **fields) -> None:
        self.__dict__.update(fields)
        self.masks = None
        self.hidden_states = (None, None)


class GraphUpdate:
    """The update of ``alg`` (an :class:`rl.algorithm.LandingPPO`) on static buffers (see the module docstring)."""

    def __init__(self, alg) -> None:
        if alg.use_mixed_precision:
            raise ValueError("graph_update: algorithm.use_mixed_precision is not supported with it")
        if alg.rnd is not None or alg.symmetry is not None:
            raise ValueError("graph_update: rsl_rl's RND and symmetry extensions are not supported with it")
        if alg.is_multi_gpu:
            raise ValueError("graph_update: multi-GPU training is not supported with it")
        if not isinstance(alg.optimizer, torch.optim.Adam) or isinstance(alg.optimizer, torch.optim.AdamW):
            raise ValueError(f"graph_update: needs algorithm.optimizer 'adam', got {type(alg.optimizer).__name__}")
        for name, model in (("actor", alg.actor), ("critic", alg.critic)):
            rnn = getattr(getattr(model, "rnn", None), "rnn", None)
            if getattr(model, "is_recurrent", False) and not isinstance(rnn, nn.LSTM):
                raise ValueError(f"graph_update: a recurrent {name} must be an LSTM (got {type(rnn).__name__})")
        self.alg = alg
        self.device = torch.device(alg.device)
        self.cuda = self.device.type == "cuda"
        self.lr = torch.tensor(float(alg.learning_rate), device=self.device,
                               dtype=torch.float32 if self.cuda else torch.float64)
        self._optimizer_bound = None  # the optimizer whose groups read self.lr
        self._buffers: dict[str, torch.Tensor] | None = None
        self._graphs = Graphs(self.device)
        self._sums: torch.Tensor | None = None
        self._coefs: torch.Tensor | None = None
        self._index = None
        self._noise: tuple[torch.Tensor, torch.Tensor] | None = None

    # -- the learning rate and the optimizer ----------------------------------------------------------------

    def set_learning_rate(self, lr: float) -> None:
        self.lr.fill_(lr)
        self._bind_optimizer()

    def _bind_optimizer(self) -> None:
        """Make the optimizer read :attr:`lr` (capturable, fused on CUDA); again after a ``load_state_dict``
        replaced its groups or state (which also drops the captured graphs)."""
        opt = self.alg.optimizer
        if self._optimizer_bound is opt and all(g["lr"] is self.lr for g in opt.param_groups):
            return
        lr = opt.param_groups[0]["lr"]
        self.lr.fill_(float(lr))
        if self.cuda:
            state = opt.state_dict()
            params = [p for g in opt.param_groups for p in g["params"]]
            opt = torch.optim.Adam(params, lr=self.lr, capturable=True, fused=True)
            opt.load_state_dict(state)
            self.alg.optimizer = opt
        for g in opt.param_groups:
            g["lr"] = self.lr
            if self.cuda:
                g.update(capturable=True, fused=True, foreach=False)
        if self.cuda:  # a loaded plain Adam's step counts are host tensors; a capturable one keeps them on the device
            for s in opt.state.values():
                if "step" in s:
                    s["step"] = s["step"].to(device=self.device, dtype=torch.float32)
        self._optimizer_bound = opt
        self._graphs.clear()

    def portable_optimizer_state(self, state: dict) -> dict:
        """``state`` (the optimizer's ``state_dict()``) with the groups of a plain Adam: a float learning rate and
        the default ``foreach`` / ``fused`` / ``capturable``, so that an eager run resumes from it."""
        groups = []
        for g in state["param_groups"]:
            g = dict(g)
            g["lr"] = float(g["lr"])
            g.update(capturable=False, fused=None, foreach=None)
            groups.append(g)
        out = dict(state)
        out["param_groups"] = groups
        if self.cuda:  # a capturable Adam keeps its step counts on the device; a plain one on the CPU
            out["state"] = {k: {n: (v.cpu() if n == "step" else v) for n, v in s.items()}
                            for k, s in state["state"].items()}
        return out

    # -- static buffers -------------------------------------------------------------------------------------

    def _groups(self) -> list[str]:
        alg = self.alg
        groups = list(dict.fromkeys([*alg.actor.obs_groups, *alg.critic.obs_groups]))
        for term in alg.loss_terms:
            groups.extend(g for g in term.obs_groups if g not in groups)
        return groups

    def _fill(self) -> None:
        """Copy the rollout into the static buffers (allocated at the first update)."""
        st = self.alg.storage
        src = {f"obs/{g}": st.observations[g] for g in self._groups()}
        src.update(actions=st.actions, values=st.values, returns=st.returns, advantages=st.advantages,
                   old_log_prob=st.actions_log_prob, old_mu=st.distribution_params[0],
                   old_sigma=st.distribution_params[1], keep=1.0 - st.dones.squeeze(-1).float())
        for name, saved in (("a", st.saved_hidden_state_a), ("c", st.saved_hidden_state_c)):
            if saved is not None:
                for i, h in enumerate(saved):
                    src[f"h{name}{i}"] = h[0]  # [layers, envs, hidden] at the rollout's first step
        if self._buffers is None:
            self._buffers = {k: torch.empty_like(v) for k, v in src.items()}
        for k, v in src.items():
            self._buffers[k].copy_(v)

    def _mini_batches(self) -> list[torch.Tensor]:
        """The index tensor of each mini-batch of one epoch (env indices, or sample indices of one permutation)."""
        alg, st = self.alg, self.alg.storage
        k = alg.num_mini_batches
        if self._recurrent:
            size = st.num_envs // k
            return [torch.arange(i * size, (i + 1) * size, device=self.device) for i in range(k)]
        size = st.num_envs * st.num_transitions_per_env // k
        perm = torch.randperm(k * size, device=self.device)  # rsl_rl: one permutation for all epochs
        return [perm[i * size:(i + 1) * size] for i in range(k)]

    @property
    def _recurrent(self) -> bool:
        return bool(self.alg.actor.is_recurrent or self.alg.critic.is_recurrent)

    # -- one mini-batch step ----------------------------------------------------------------------------------

    def _gather(self, idx: torch.Tensor) -> _View:
        b = self._buffers
        if self._recurrent:  # [T, envs, ...] -> [T, B, ...]
            pick = {k: v.index_select(1, idx) for k, v in b.items() if not k.startswith("h")}
            hidden = {k: v.index_select(1, idx) for k, v in b.items() if k.startswith("h")}
        else:  # [T, envs, ...] -> [T * envs, ...] -> [B, ...]
            pick = {k: v.flatten(0, 1).index_select(0, idx) for k, v in b.items() if not k.startswith("h")}
            hidden = {}
        obs = TensorDict({k[4:]: v for k, v in pick.items() if k.startswith("obs/")},
                         batch_size=pick["actions"].shape[:-1], device=self.device)
        return _View(observations=obs, actions=pick["actions"], values=pick["values"], returns=pick["returns"],
                     advantages=pick["advantages"], old_actions_log_prob=pick["old_log_prob"],
                     old_distribution_params=(pick["old_mu"], pick["old_sigma"]), keep=pick["keep"], hidden=hidden)

    def _forward(self, model, batch: _View, key: str) -> torch.Tensor:
        """``model``'s head output for every sample of ``batch`` (a recurrent model unrolled from its saved
        state), and the model's distribution updated from it where it has one."""
        from rsl_rl.models import MLPModel

        if getattr(model, "is_recurrent", False):
            x = MLPModel.get_latent(model, batch.observations)  # groups and normaliser, not the RNN's own state
            state = (batch.hidden[f"h{key}0"], batch.hidden[f"h{key}1"])
            latent = lstm_unroll(model.rnn.rnn, x, state, batch.keep)
        else:
            latent = model.get_latent(batch.observations)
        return model.mlp(latent)

    def _step(self, idx: torch.Tensor, adaptive: bool) -> None:
        """One mini-batch step on the static buffers; adds its losses into :attr:`_sums`."""
        alg = self.alg
        batch = self._gather(idx)
        if alg.normalize_advantage_per_mini_batch:
            with torch.no_grad():
                batch.advantages = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
        dist = alg.actor.distribution
        dist.update(self._forward(alg.actor, batch, "a"))  # RPO's shift: drawn by _draw, outside the graph
        actions_log_prob = alg.actor.get_output_log_prob(batch.actions)
        values = self._forward(alg.critic, batch, "c")
        entropy = alg.actor.output_entropy
        if adaptive:
            with torch.no_grad():
                kl_mean = torch.mean(alg.actor.get_kl_divergence(batch.old_distribution_params,
                                                                 alg.actor.output_distribution_params))
                lr, d = self.lr, alg.desired_kl
                down = torch.clamp(lr / 1.5, min=1e-5)
                up = torch.clamp(lr * 1.5, max=1e-2)
                self.lr.copy_(torch.where(kl_mean > d * 2.0, down,
                                          torch.where((kl_mean < d / 2.0) & (kl_mean > 0.0), up, lr)))
        surrogate_loss, value_loss = alg._ppo_losses(actions_log_prob, values, batch)
        loss = surrogate_loss + alg.value_loss_coef * value_loss - alg.entropy_coef * entropy.mean()
        terms = [t(alg, batch) for t in alg.loss_terms]
        for i, v in enumerate(terms):
            loss = loss + self._coefs[i] * v
        loss.backward()
        nn.utils.clip_grad_norm_(alg.actor.parameters(), alg.max_grad_norm)
        nn.utils.clip_grad_norm_(alg.critic.parameters(), alg.max_grad_norm)
        alg.optimizer.step()
        with torch.no_grad():
            self._sums += torch.stack([value_loss.detach(), surrogate_loss.detach(), entropy.mean().detach(),
                                       *(v.detach() for v in terms)]).to(self._sums.dtype)

    def _draw(self) -> None:
        """The mini-batch step's random numbers, drawn before it (a graph replays no draw of its own) in rsl_rl's
        order: RPO's mean shift (while the perturbation is on), then the action rsl_rl's forward samples and
        discards, so that on the CPU the random stream is rsl_rl's."""
        dist = self.alg.actor.distribution
        st = self.alg.storage
        n = self._index.numel()
        action = tuple(st.actions.shape[2:])
        shape = (st.num_transitions_per_env, n, *action) if self._recurrent else (n, *action)
        if self._noise is None or self._noise[0].shape != shape:
            self._noise = (torch.empty(shape, device=self.device), torch.empty(shape, device=self.device))
            self._graphs.clear()
        shift, discarded = self._noise
        if getattr(dist, "perturb_enabled", False) and getattr(dist, "rpo_alpha", 0.0) > 0.0:
            shift.uniform_(-dist.rpo_alpha, dist.rpo_alpha)
            dist.shift = shift
        discarded.normal_()

    def _run_step(self, key: str, adaptive: bool) -> None:
        """One mini-batch step: eager (CPU, or CUDA warm-up), captured, or replayed."""
        opt = self.alg.optimizer
        self._draw()

        def step():
            opt.zero_grad(set_to_none=True)  # no kernel: a captured backward allocates the gradients it writes
            self._step(self._index, adaptive)

        self._graphs.run(key, step)

    # -- the update -----------------------------------------------------------------------------------------------

    def update(self) -> dict[str, float]:
        """One update (``num_learning_epochs`` x ``num_mini_batches`` steps); returns the mean losses as rsl_rl's
        ``PPO.update`` does, and sets ``alg.learning_rate``."""
        alg = self.alg
        self._bind_optimizer()
        self.lr.fill_(float(alg.learning_rate))  # a caller may have set the float (critic-only restores it)
        self._fill()
        terms = alg.loss_terms
        if self._sums is None or self._sums.numel() != 3 + len(terms):
            self._sums = torch.zeros(3 + len(terms), device=self.device, dtype=self.lr.dtype)
            self._coefs = torch.zeros(len(terms), device=self.device)
            self._graphs.clear()
        self._sums.zero_()
        if terms:
            self._coefs.copy_(torch.tensor([float(t.coef) for t in terms]))
        adaptive = alg.desired_kl is not None and alg.schedule == "adaptive"
        key = ("adaptive" if adaptive else "fixed") + ("/critic" if alg.critic_only else "")
        batches = self._mini_batches()
        if self._index is None or self._index.numel() != batches[0].numel():
            self._index = torch.empty_like(batches[0])
            self._graphs.clear()
        for _ in range(alg.num_learning_epochs):
            for idx in batches:
                self._index.copy_(idx)
                self._run_step(key, adaptive)
        with torch.no_grad():
            stds = [(n, n._std) for n in _normalizers(alg.actor, alg.critic)]
            alg.update_normalizers()
            for n, std in stds:  # rsl_rl rebinds _std; the graphs read the tensor they were captured with
                if n._std is not std:
                    std.copy_(n._std)
                    n._std = std
        if hasattr(alg.actor.distribution, "shift"):
            alg.actor.distribution.shift = None
        values = torch.cat([self._sums, self.lr.reshape(1)]).tolist()  # the update's one host transfer
        alg.learning_rate = values[-1]
        alg.storage.clear()
        n = alg.num_learning_epochs * alg.num_mini_batches
        names = ["value", "surrogate", "entropy", *(t.name for t in terms)]
        return {k: v / n for k, v in zip(names, values[:-1])}


__all__ = ["GraphUpdate", "WARMUP_STEPS", "lstm_unroll"]
