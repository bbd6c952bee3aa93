"""Recurrent mini-batches built once per update instead of once per epoch (the runner key ``recurrent_batches_once``).

rsl_rl's ``RolloutStorage.recurrent_mini_batch_generator`` pads the rollout into trajectories once per update, then
for every mini-batch of every epoch recomputes which steps start a trajectory, counts them (a host sync, since the
count becomes a slice bound) and gathers the saved LSTM states at those steps with a boolean mask over the *whole*
rollout (another sync and a copy of every env's states), before slicing out the mini-batch. The recurrent generator
does not shuffle: every epoch yields the same mini-batches in the same order. :func:`recurrent_batches_once` does
that work once per update: one gather of the trajectory-start states, one host sync for all mini-batch bounds, and
then ``num_epochs`` passes over the same slices. Each pass yields new ``Batch`` objects (the update reassigns
``batch.advantages`` when it normalises per mini-batch) holding the same tensors rsl_rl's generator would yield,
value for value; ``tests/test_speed.py`` checks every tensor of every mini-batch and a training run's weights
against rsl_rl's generator (what it saves per iteration: docs/benchmarks.md).

The padding itself (rsl_rl's ``split_and_pad_trajectories``: one tensor per trajectory from ``torch.split``, then
``pad_sequence``) costs a Python-side op per trajectory, several thousand per update; :func:`pad_trajectories`
gives the same tensors with one scatter per observation group.
"""

from __future__ import annotations

from collections.abc import Generator

import torch
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict


def pad_trajectories(tensor: torch.Tensor | TensorDict, dones: torch.Tensor):
    """rsl_rl's ``split_and_pad_trajectories(tensor, dones)``, value for value, without a tensor per trajectory.

    ``tensor`` [time, envs, ...] (or a TensorDict of such), ``dones`` [time, envs, 1]. Returns the trajectories
    [time, trajectories, ...] (env-major order, each zero-padded to the rollout's length) and their masks
    [time, trajectories]. The trajectory count is the one host sync (it is the output's size).
    """
    steps, envs = dones.shape[0], dones.shape[1]
    d = dones.reshape(steps, envs).bool().clone()
    d[-1] = True  # every env's last step ends a trajectory
    flat = d.transpose(1, 0).reshape(-1)  # env-major, as rsl_rl splits
    ends = flat.nonzero()[:, 0]  # host sync: the number of trajectories
    starts = torch.cat((ends.new_zeros(1), ends[:-1] + 1))
    traj = torch.cumsum(flat.long(), 0) - flat.long()  # the trajectory of every (env, step)
    pos = torch.arange(flat.numel(), device=flat.device) - starts[traj]  # its step within the trajectory
    masks = (ends - starts + 1) > torch.arange(steps, device=flat.device).unsqueeze(1)

    def pad(v: torch.Tensor) -> torch.Tensor:
        out = v.new_zeros(steps, ends.numel(), *v.shape[2:])
        out[pos, traj] = v.transpose(1, 0).flatten(0, 1)
        return out

    if isinstance(tensor, TensorDict):
        return TensorDict({k: pad(v) for k, v in tensor.items()}, batch_size=[steps, ends.numel()],
                          device=tensor.device), masks
    return pad(tensor), masks


def _start_states(saved: tuple[torch.Tensor, ...] | None, starts: torch.Tensor) -> list[torch.Tensor] | None:
    """Per tensor of a saved hidden state ([time, layers, envs, hidden]), its values at the trajectory starts in
    rsl_rl's order (env-major, then time): [trajectories, layers, hidden]."""
    if saved is None:
        return None
    return [h.permute(2, 0, 1, 3)[starts] for h in saved]


def _hidden_batch(states: list[torch.Tensor] | None, first: int, last: int):
    """Trajectories ``first:last`` as rsl_rl's generator returns them: [layers, batch, hidden], a GRU's single
    state unwrapped, an LSTM's pair as a tuple."""
    if states is None:
        return None
    batch = [s[first:last].transpose(1, 0).contiguous() for s in states]
    return batch[0] if len(batch) == 1 else tuple(batch)


def recurrent_batches_once(storage: RolloutStorage, num_mini_batches: int,
                           num_epochs: int = 8) -> Generator[RolloutStorage.Batch, None, None]:
    """The mini-batches of ``storage.recurrent_mini_batch_generator(num_mini_batches, num_epochs)``, the same
    tensors in the same order, with the per-mini-batch preparation done once for all epochs."""
    if storage.training_type != "rl":
        raise ValueError("This function is only available for reinforcement learning training.")
    padded_obs, traj_masks = pad_trajectories(storage.observations, storage.dones)
    size = storage.num_envs // num_mini_batches
    dones = storage.dones.squeeze(-1)
    starts = torch.zeros_like(dones, dtype=torch.bool)  # [time, envs]: a trajectory starts at this step
    starts[1:] = dones[:-1]
    starts[0] = True
    per_batch = starts[:, : size * num_mini_batches].reshape(starts.shape[0], num_mini_batches, size).sum(dim=(0, 2))
    bounds = [0, *torch.cumsum(per_batch, 0).tolist()]  # the one host sync: every mini-batch's trajectory range
    starts_env_major = starts.permute(1, 0)
    states_a = _start_states(storage.saved_hidden_state_a, starts_env_major)
    states_c = _start_states(storage.saved_hidden_state_c, starts_env_major)
    slices = []
    for i in range(num_mini_batches):
        lo, hi, first, last = i * size, (i + 1) * size, bounds[i], bounds[i + 1]
        slices.append(dict(
            observations=padded_obs[:, first:last],
            actions=storage.actions[:, lo:hi],
            values=storage.values[:, lo:hi],
            advantages=storage.advantages[:, lo:hi],
            returns=storage.returns[:, lo:hi],
            old_actions_log_prob=storage.actions_log_prob[:, lo:hi],
            old_distribution_params=tuple(p[:, lo:hi] for p in storage.distribution_params),
            hidden_states=(_hidden_batch(states_a, first, last), _hidden_batch(states_c, first, last)),
            masks=traj_masks[:, first:last],
        ))
    for _ in range(num_epochs):
        for fields in slices:
            yield RolloutStorage.Batch(**fields)


__all__ = ["pad_trajectories", "recurrent_batches_once"]
