"""A teacher controller whose per-step calls replay as CUDA graphs (``ImitationCfg.graph_teacher``).

A run that keeps its teacher in the RL loss (the robust recipe: ``lee_ekf:gated``) runs it on every rollout step
(:class:`rl.imitation.TeacherLabelEnv`), and the cloning runs it on every cloning step: ``applied(actions)`` before
the env step, then ``reset(dones)`` and ``act(obs)`` after it. Eagerly each is a few hundred small torch ops,
launch-bound on a GPU. :class:`GraphedTeacher` runs the same calls with every tensor of the controller (and of its
filter, planner, sample-hold detector and Lee controller) at a fixed address: before the first call each tensor
attribute gets a static slot of its own; after each call the attributes the controller rebound are copied into
their slots and pointed back at them, inside the captured graph. On CUDA (:class:`rl.graph_update.Graphs`) the first
two calls of each kind run eagerly on a side stream, the third is captured, later ones replay; on the CPU the same
code runs eagerly and gives the eager teacher's actions bit for bit (tested).

The controller must not sync with the host or branch on tensor values inside these calls (the Lee-EKF controllers
of :mod:`uav_warp.control` do neither), nor write in place into a tensor another attribute aliases (they rebind).
"""

from __future__ import annotations

from typing import Any

import torch

CONTROL_PACKAGE = "uav_warp.control"
"""Objects of this package inside the controller hold its state (their tensor attributes get static slots)."""


def tensor_attributes(controller) -> list[tuple[Any, str]]:
    """(owner, name) of every tensor attribute of ``controller`` and of the :data:`CONTROL_PACKAGE` objects it
    holds, recursively."""
    out, seen, todo = [], set(), [controller]
    while todo:
        obj = todo.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        for name, value in vars(obj).items():
            if torch.is_tensor(value):
                out.append((obj, name))
            elif type(value).__module__.startswith(CONTROL_PACKAGE) and hasattr(value, "__dict__"):
                todo.append(value)
    return out


class GraphedTeacher:
    """``controller`` (a :class:`uav_warp.control.LeeEkfController`) with its ``reset``, ``act`` and ``applied``
    on static buffers (see the module docstring); the same interface, other attributes read through."""

    def __init__(self, controller, num_actions: int = 4) -> None:
        from rl.graph_update import Graphs

        self.ctrl = controller
        self.graphs = Graphs(torch.device(controller.device))
        # one slot per attribute (attributes that share a tensor get one each: the controller rebinds, it does not
        # write through an alias)
        self.slots = [(owner, name, getattr(owner, name).clone()) for owner, name in tensor_attributes(controller)]
        for owner, name, slot in self.slots:
            setattr(owner, name, slot)
        n, dev = controller.num_envs, controller.device
        self._obs = torch.zeros(n, controller.layout.dim, device=dev)
        self._dones = torch.zeros(n, dtype=torch.bool, device=dev)
        self._all = torch.ones(n, dtype=torch.bool, device=dev)
        self._actions_in = torch.zeros(n, num_actions, device=dev)
        self._actions_out = torch.zeros(n, num_actions, device=dev)

    def __getattr__(self, name: str):
        return getattr(self.__dict__["ctrl"], name)

    def bound(self) -> bool:
        """Whether every tensor attribute is its static slot (what a replayed graph reads and writes)."""
        return all(getattr(owner, name) is slot for owner, name, slot in self.slots)

    def _store(self) -> None:
        """Copy the rebound attributes into their slots and point them back. An attribute rebound to another's
        slot (``a = self.b`` before ``b`` is rebound) is read before any slot is written."""
        slot_ids = {id(slot) for _, _, slot in self.slots}
        moved = []
        for owner, name, slot in self.slots:
            value = getattr(owner, name)
            if value is not slot:
                moved.append((owner, name, slot, value.clone() if id(value) in slot_ids else value))
        for owner, name, slot, value in moved:
            slot.copy_(value)
            setattr(owner, name, slot)

    def _reset(self) -> None:
        self.ctrl.reset(self._dones)
        self._store()

    def _act(self) -> None:
        self._actions_out.copy_(self.ctrl.act(self._obs))
        self._store()

    def _applied(self) -> None:
        self.ctrl.applied(self._actions_in)
        self._store()

    def reset(self, dones: torch.Tensor | None = None) -> None:
        """The controller's ``reset``: the envs where ``dones`` is True (all if None)."""
        self._dones.copy_(self._all if dones is None else dones.to(self._dones.device).bool().reshape(-1))
        self.graphs.run("reset", self._reset)

    @torch.no_grad()
    def act(self, policy_obs: torch.Tensor) -> torch.Tensor:
        """The controller's actions (N, 4) in [-1, 1] for the policy observation (N, layout.dim)."""
        self._obs.copy_(policy_obs)
        self.graphs.run("act", self._act)
        return self._actions_out.clone()

    def __call__(self, obs) -> torch.Tensor:
        """``act`` on a TensorDict (the controller's ``obs_group``) or on the tensor."""
        if not isinstance(obs, torch.Tensor):
            obs = obs[self.ctrl.obs_group][:, : self.ctrl.layout.dim]
        return self.act(obs)

    def applied(self, actions: torch.Tensor) -> None:
        """The controller's ``applied``: the actions (N, 4) the rotors really got this step."""
        self._actions_in.copy_(actions)
        self.graphs.run("applied", self._applied)


__all__ = ["CONTROL_PACKAGE", "GraphedTeacher", "tensor_attributes"]
