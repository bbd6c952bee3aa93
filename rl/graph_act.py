"""The rollout's policy step (rsl_rl's ``PPO.act``) as one CUDA-graph replay per env step.

``PPO.act`` runs the actor (normaliser, LSTM, MLP head, Gaussian, a sampled action, its log-probability) and the
critic on every env step: a few hundred small kernels per step, launch-bound at thousands of envs.
:class:`GraphAct` computes the same outputs from static buffers:

- the step's observations are copied into static buffers of the groups the two models read;
- the actor's recurrent state lives in two static tensors (h, c) that ``actor.rnn.hidden_state`` points to; the
  step first copies them into static "before" tensors (what the storage saves for the update), then advances them in
  place with the LSTM cell written out (:func:`rl.graph_update.lstm_step`); the done envs' states are zeroed in
  place after the env step (:meth:`rl.algorithm.LandingPPO.process_env_step`);
- the sampled action is the Gaussian's mean plus its std times a standard-normal draw made before the step (a graph
  replays no random draw of its own; on the CPU the draw is the one rsl_rl's ``sample`` makes);
- actions, values, log-probabilities and the distribution's mean and std are written into static outputs that the
  transition points to (the storage copies them before the next step overwrites them).

Where anything else replaced the actor's state (a reset to None, a resumed checkpoint's state) the static tensors
take its values first. On the CPU the same step runs eagerly: the equivalence with rsl_rl's ``PPO.act`` is tested
there (``tests/test_algorithm.py``).
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from rl.graph_update import Graphs, lstm_step


class GraphAct:
    """``alg.act`` (an :class:`rl.algorithm.LandingPPO`) on static buffers (see the module docstring)."""

    def __init__(self, alg) -> None:
        if getattr(alg.critic, "is_recurrent", False):
            raise ValueError("graph_act: a recurrent critic is not supported")
        if alg.actor.is_recurrent and not isinstance(alg.actor.rnn.rnn, nn.LSTM):
            raise ValueError(f"graph_act: a recurrent actor must be an LSTM (got {type(alg.actor.rnn.rnn).__name__})")
        self.alg = alg
        self.device = torch.device(alg.device)
        self.graphs = Graphs(self.device)
        self.obs: TensorDict | None = None
        self.out: dict[str, torch.Tensor] = {}
        self.state: tuple[torch.Tensor, torch.Tensor] | None = None  # the actor's recurrent state (h, c)
        self.before: tuple[torch.Tensor, torch.Tensor] | None = None  # the state at the step's start
        self.eps: torch.Tensor | None = None  # the step's standard-normal draw

    def _groups(self) -> list[str]:
        return list(dict.fromkeys([*self.alg.actor.obs_groups, *self.alg.critic.obs_groups]))

    def _bind(self, obs: TensorDict) -> None:
        """Copy ``obs`` into the static buffers (allocated at the first step) and make the actor's state the static
        one."""
        groups = self._groups()
        if self.obs is None or self.obs.batch_size[0] != obs.batch_size[0]:
            self.obs = TensorDict({g: torch.empty_like(obs[g]) for g in groups}, batch_size=obs.batch_size,
                                  device=self.device)
            self.state = self.before = None
            self.graphs.clear()
        for g in groups:
            self.obs[g].copy_(obs[g])
        actor = self.alg.actor
        if not actor.is_recurrent:
            return
        current = actor.rnn.hidden_state
        if self.state is None:
            lstm, n = actor.rnn.rnn, obs.batch_size[0]
            shape = (lstm.num_layers, n, lstm.hidden_size)
            self.state = (torch.zeros(shape, device=self.device), torch.zeros(shape, device=self.device))
            self.before = (torch.zeros(shape, device=self.device), torch.zeros(shape, device=self.device))
        if current is None:  # rsl_rl's "no state yet": zeros
            for mine in self.state:
                mine.zero_()
        elif current[0] is not self.state[0] or current[1] is not self.state[1]:
            for mine, theirs in zip(self.state, current):
                mine.copy_(theirs)
        actor.rnn.hidden_state = self.state

    def _step(self) -> None:
        alg, obs, out = self.alg, self.obs, self.out
        actor = alg.actor
        if actor.is_recurrent:
            for b, s in zip(self.before, self.state):
                b.copy_(s)
            x = MLPModel.get_latent(actor, obs)  # groups and normaliser, not the RNN's own state
            latent, (h, c) = lstm_step(actor.rnn.rnn, x, self.state)
            self.state[0].copy_(h)
            self.state[1].copy_(c)
        else:
            latent = actor.get_latent(obs)
        dist = actor.distribution
        dist.update(actor.mlp(latent))
        actions = dist.mean + dist.std * self.eps  # the Gaussian's sample, from the noise drawn before the step
        results = {"actions": actions, "values": alg.critic(obs),
                   "log_prob": actor.get_output_log_prob(actions)}
        results["mu"], results["sigma"] = actor.output_distribution_params
        for k, v in results.items():
            if k not in out:
                out[k] = torch.empty_like(v)
            out[k].copy_(v)

    def act(self, obs: TensorDict) -> torch.Tensor:
        """``PPO.act``: the transition filled from the static outputs; returns the sampled actions (a copy)."""
        alg = self.alg
        self._bind(obs)
        n = obs.batch_size[0]
        if self.eps is None or self.eps.shape[0] != n:
            self.eps = torch.empty(n, alg.actor.distribution.output_dim, device=self.device)
            self.graphs.clear()
        self.eps.normal_()  # what rsl_rl's sample draws; a graph replays no draw of its own
        self.graphs.run("act", self._step)
        t, out = alg.transition, self.out
        t.hidden_states = (self.before, None) if alg.actor.is_recurrent else (None, None)
        t.actions, t.values, t.actions_log_prob = out["actions"], out["values"], out["log_prob"]
        t.distribution_params = (out["mu"], out["sigma"])
        t.observations = obs
        return out["actions"].clone()


__all__ = ["GraphAct"]
