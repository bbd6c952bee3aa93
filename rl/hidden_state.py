"""Zeroing the recurrent state of the envs whose episode ended, without a host sync.

rsl_rl's ``model.reset(dones)`` assigns through a boolean index (``h[..., dones == 1, :] = 0``), which reads the
number of done envs on the host: one device sync per env step. :func:`zero_done_states` does the same with a masked
fill, so that a rollout (training, a validation, ``uav-warp-play``) queues its steps without waiting for the device.
"""

from __future__ import annotations

import torch


def zero_done_states(model: torch.nn.Module, dones: torch.Tensor | None) -> None:
    """Zero ``model``'s recurrent state (rsl_rl's ``get_hidden_state()``: an LSTM's (h, c) or a GRU's h, each of
    shape (layers, num_envs, hidden)) where ``dones`` (num_envs,) is 1 / True; ``None``: rsl_rl's full reset (no
    state until the next step). A model without a recurrent state, or without one yet, is left as it is."""
    if dones is None:
        model.reset()
        return
    hidden = model.get_hidden_state()
    if hidden is None:
        return
    done = (dones == 1).view(1, -1, 1)
    for h in hidden if isinstance(hidden, tuple) else (hidden,):
        if h is not None:
            h.masked_fill_(done, 0.0)


__all__ = ["zero_done_states"]
