"""``LandingPPO``: rsl_rl's PPO with named extension points and an update that can run as CUDA graphs.

rsl_rl 5.5's ``PPO.update`` is one closed loop. This subclass owns the same loop (the same operations in the same
order: on the CPU its parameters after an update are bit-identical to rsl_rl's, ``tests/test_algorithm.py``) and
opens it in three named places:

- :attr:`LandingPPO.callbacks`: :class:`UpdateCallback` objects called before and after every update (the run's
  update counter, the critic warm-ups, the imitation weight schedule, the reward curriculum and the periodic
  validation of :mod:`rl.training` hang here);
- :attr:`LandingPPO.loss_terms`: named :class:`LossTerm` objects whose ``coef * term`` joins every mini-batch's loss,
  each reported under its name in the update's losses (rsl_rl logs ``Loss/<name>``);
- :attr:`LandingPPO.critic_only`: set by a callback at an update's start (it is cleared before them), that update
  trains only the critic and holds the learning rate (with a frozen actor the adaptive schedule would read a zero KL
  and raise the rate to its cap).

With ``graph_update`` (the runner key of :mod:`rl.configs`) the update runs on the fixed-shape mini-batch steps of
:class:`rl.graph_update.GraphUpdate`: the learning rate and the loss sums stay on the device and, on a CUDA device,
each mini-batch step is one CUDA-graph replay. With ``graph_act`` the rollout's policy step is one replay too
(:class:`rl.graph_act.GraphAct`).

:class:`rl.rpo.RPO` is this class plus RPO's mean perturbation; the ``ppo`` configuration uses it as it is.
"""

from __future__ import annotations

import abc

import torch
import torch.nn as nn
from rsl_rl.algorithms import PPO

from rl.hidden_state import zero_done_states


class UpdateCallback:
    """Extension point of :meth:`LandingPPO.update`; both methods default to doing nothing."""

    def on_update_start(self, alg: LandingPPO) -> None:
        """Called before the update (after the rollout of the same iteration)."""

    def on_update_end(self, alg: LandingPPO, losses: dict[str, float]) -> None:
        """Called after the update with its losses (entries may be added; rsl_rl logs each as ``Loss/<key>``)."""


class LossTerm(abc.ABC):
    """A named term of the policy-update loss: ``coef * term(alg, batch)`` is added to every mini-batch's loss.

    ``term`` runs after the update's own forward pass of the mini-batch, so it may read the actor's current
    distribution (``alg.actor.output_mean``). ``batch`` is rsl_rl's ``RolloutStorage.Batch``; where its ``masks``
    are set and the actor is recurrent, its observations are padded trajectories (:meth:`samples` gives the
    per-sample layout of the actor's outputs).
    """

    name: str = "term"
    coef: float = 1.0
    obs_groups: tuple[str, ...] = ()
    """Observation groups the term reads beyond the models' own (the graph update keeps them in its buffers)."""

    @abc.abstractmethod
    def __call__(self, alg: LandingPPO, batch) -> torch.Tensor:
        """The term's value on ``batch`` (a scalar tensor with gradients)."""

    @staticmethod
    def samples(alg: LandingPPO, batch, tensor: torch.Tensor) -> torch.Tensor:
        """``tensor`` (an observation group of ``batch``) in the layout of the actor's outputs."""
        if batch.masks is not None and getattr(alg.actor, "is_recurrent", False):
            from rsl_rl.utils import unpad_trajectories

            return unpad_trajectories(tensor, batch.masks)
        return tensor


def require_extension_points(alg, what: str) -> None:
    """``ValueError`` unless ``alg`` has :class:`LandingPPO`'s callbacks and loss terms (``what`` needs them)."""
    if not isinstance(alg, LandingPPO):
        raise ValueError(f"{what} needs algorithm.class_name 'rl.algorithm:LandingPPO' or 'rl.rpo:RPO' (got "
                         f"{type(alg).__module__}.{type(alg).__name__})")


class LandingPPO(PPO):
    """PPO with update callbacks, named loss terms, a critic-only mode and an optional CUDA-graph update.

    Takes every :class:`rsl_rl.algorithms.PPO` argument. :meth:`enable_graph_update` (the runner key
    ``graph_update``, applied by :mod:`rl.speed`) switches the update to :class:`rl.graph_update.GraphUpdate`.
    """

    def __init__(self, actor, critic, storage, **kwargs) -> None:
        super().__init__(actor, critic, storage, **kwargs)
        self.callbacks: list[UpdateCallback] = []
        self.loss_terms: list[LossTerm] = []
        self.critic_only = False
        self.graph = None
        self.graph_act = None
        self.recurrent_batches_once = False
        """Build a recurrent update's mini-batches once per update (:mod:`rl.recurrent_batches`; the runner key of the
        same name sets it): the same mini-batches as rsl_rl's generator."""

    def enable_graph_update(self) -> None:
        """Run the following updates on :class:`rl.graph_update.GraphUpdate`; ``ValueError`` naming what it cannot
        run (mixed precision, RND, symmetry, several GPUs, an optimizer other than Adam)."""
        from rl.graph_update import GraphUpdate

        self.graph = GraphUpdate(self)

    def enable_graph_act(self) -> None:
        """Run the rollout's policy steps on :class:`rl.graph_act.GraphAct` (one CUDA-graph replay per step on
        CUDA); ``ValueError`` naming what it cannot run (a recurrent critic, a GRU actor)."""
        from rl.graph_act import GraphAct

        self.graph_act = GraphAct(self)

    # -- the rollout ------------------------------------------------------------------------------------------

    def act(self, obs) -> torch.Tensor:
        """rsl_rl's ``PPO.act`` (sample actions, store the transition), or :class:`rl.graph_act.GraphAct`'s."""
        if self.graph_act is not None:
            return self.graph_act.act(obs)
        return super().act(obs)

    def process_env_step(self, obs, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """rsl_rl's ``PPO.process_env_step`` whose recurrent states of the done envs are zeroed by a masked fill
        (:func:`rl.hidden_state.zero_done_states`: rsl_rl's boolean-index assignment syncs with the device)."""
        if self.rnd is not None:
            super().process_env_step(obs, rewards, dones, extras)
            return
        self.transition.rewards = rewards.clone()
        self.transition.dones = dones
        if "time_outs" in extras:  # bootstrapping on time outs
            self.transition.rewards += self.gamma * torch.squeeze(
                self.transition.values * extras["time_outs"].unsqueeze(1).to(self.device), 1)
        self.storage.add_transition(self.transition)
        self.transition.clear()
        for model in (self.actor, self.critic):
            zero_done_states(model, dones)

    # -- the update ---------------------------------------------------------------------------------------

    def update(self) -> dict[str, float]:
        """One policy update: the callbacks' starts, the update (critic only while :attr:`critic_only`), the
        callbacks' ends."""
        self.critic_only = False
        for cb in self.callbacks:
            cb.on_update_start(self)
        losses = self._critic_only_update() if self.critic_only else self._update()
        for cb in self.callbacks:
            cb.on_update_end(self, losses)
        return losses

    def _critic_only_update(self) -> dict[str, float]:
        lr, schedule = self.learning_rate, self.schedule
        self._raw_actor.requires_grad_(False)
        self.schedule = "fixed"
        try:
            return self._update()
        finally:
            self._raw_actor.requires_grad_(True)
            self.schedule = schedule
            self.set_learning_rate(lr)

    def set_learning_rate(self, lr: float) -> None:
        """Set the optimizer's learning rate (every parameter group) and :attr:`learning_rate`."""
        self.learning_rate = lr
        if self.graph is not None:
            self.graph.set_learning_rate(lr)
            return
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def _update(self) -> dict[str, float]:
        if self.rnd is not None or self.symmetry is not None:
            if self.loss_terms or self.graph is not None:
                raise ValueError("loss terms and graph_update do not combine with rsl_rl's RND or symmetry extensions")
            return PPO.update(self)
        if self.graph is not None:
            return self.graph.update()
        return self._eager_update()

    def _eager_update(self) -> dict[str, float]:
        """rsl_rl 5.5.1's ``PPO.update`` (without RND and symmetry), plus :attr:`loss_terms`."""
        sums = {"value": 0.0, "surrogate": 0.0, "entropy": 0.0, **{t.name: 0.0 for t in self.loss_terms}}
        if self.actor.is_recurrent or self.critic.is_recurrent:
            if self.recurrent_batches_once:
                from rl.recurrent_batches import recurrent_batches_once

                generator = recurrent_batches_once(self.storage, self.num_mini_batches, self.num_learning_epochs)
            else:
                generator = self.storage.recurrent_mini_batch_generator(self.num_mini_batches,
                                                                        self.num_learning_epochs)
        else:
            generator = self.storage.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs)
        for batch in generator:
            if self.normalize_advantage_per_mini_batch:
                with torch.no_grad():
                    batch.advantages = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
            with torch.amp.autocast(device_type=torch.device(self.device).type, enabled=self.use_mixed_precision,
                                    dtype=torch.bfloat16):
                self.actor(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[0],
                           stochastic_output=True)
                actions_log_prob = self.actor.get_output_log_prob(batch.actions)
                values = self.critic(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[1])
                distribution_params = self.actor.output_distribution_params
                entropy = self.actor.output_entropy
                if self.desired_kl is not None and self.schedule == "adaptive":
                    with torch.inference_mode():
                        kl_mean = torch.mean(self.actor.get_kl_divergence(batch.old_distribution_params,
                                                                          distribution_params))
                        self._adapt_learning_rate(kl_mean)
                surrogate_loss, value_loss = self._ppo_losses(actions_log_prob, values, batch)
                loss = surrogate_loss + self.value_loss_coef * value_loss - self.entropy_coef * entropy.mean()
                terms = {t.name: t(self, batch) for t in self.loss_terms}
                for t in self.loss_terms:
                    loss = loss + t.coef * terms[t.name]
            self.optimizer.zero_grad()
            loss.backward()
            if self.is_multi_gpu:
                self.reduce_parameters()
            nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
            nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
            self.optimizer.step()
            sums["value"] += value_loss.item()
            sums["surrogate"] += surrogate_loss.item()
            sums["entropy"] += entropy.mean().item()
            for name, v in terms.items():
                sums[name] += v.item()
        self.update_normalizers()
        num_updates = self.num_learning_epochs * self.num_mini_batches
        self.storage.clear()
        return {k: v / num_updates for k, v in sums.items()}

    def _adapt_learning_rate(self, kl_mean: torch.Tensor) -> None:
        """rsl_rl's adaptive schedule on one mini-batch's mean KL (host side; all ranks take rank 0's rate)."""
        if self.is_multi_gpu:
            torch.distributed.all_reduce(kl_mean, op=torch.distributed.ReduceOp.SUM)
            kl_mean /= self.gpu_world_size
        if self.gpu_global_rank == 0:
            if kl_mean > self.desired_kl * 2.0:
                self.learning_rate = max(1e-5, self.learning_rate / 1.5)
            elif kl_mean < self.desired_kl / 2.0 and kl_mean > 0.0:
                self.learning_rate = min(1e-2, self.learning_rate * 1.5)
        if self.is_multi_gpu:
            lr_tensor = torch.tensor(self.learning_rate, device=self.device)
            torch.distributed.broadcast(lr_tensor, src=0)
            self.learning_rate = lr_tensor.item()
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate

    def _ppo_losses(self, actions_log_prob, values, batch) -> tuple[torch.Tensor, torch.Tensor]:
        """PPO's clipped surrogate and (clipped) value losses of a mini-batch, as rsl_rl computes them."""
        ratio = torch.exp(actions_log_prob - torch.squeeze(batch.old_actions_log_prob))
        surrogate = -torch.squeeze(batch.advantages) * ratio
        surrogate_clipped = -torch.squeeze(batch.advantages) * torch.clamp(ratio, 1.0 - self.clip_param,
                                                                           1.0 + self.clip_param)
        surrogate_loss = torch.max(surrogate, surrogate_clipped).mean()
        if self.use_clipped_value_loss:
            value_clipped = batch.values + (values - batch.values).clamp(-self.clip_param, self.clip_param)
            value_losses = (values - batch.returns).pow(2)
            value_losses_clipped = (value_clipped - batch.returns).pow(2)
            value_loss = torch.max(value_losses, value_losses_clipped).mean()
        else:
            value_loss = (batch.returns - values).pow(2).mean()
        return surrogate_loss, value_loss

    def update_normalizers(self) -> None:
        """Update the models' observation normalisers with the whole rollout (after the mini-batches, as rsl_rl)."""
        obs = self.storage.observations.flatten(0, 1)
        self.actor.update_normalization(obs)
        self.critic.update_normalization(obs)

    # -- checkpoints --------------------------------------------------------------------------------------

    def save(self) -> dict:
        """rsl_rl's saved dict; the optimizer's groups as a plain (eager) Adam's, whichever engine ran."""
        saved = super().save()
        if self.graph is not None:
            saved["optimizer_state_dict"] = self.graph.portable_optimizer_state(saved["optimizer_state_dict"])
        return saved


__all__ = ["LandingPPO", "LossTerm", "UpdateCallback", "require_extension_points"]
