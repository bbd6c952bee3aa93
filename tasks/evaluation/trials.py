"""Seeded evaluation trials: run a batched controller until every env has finished its first episode."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import torch

RECORD_KEYS = ("landed", "crashed", "out_of_range", "time_out", "stayed_on_deck", "safe_landing",
               "touchdown_speed", "touchdown_tilt", "touchdown_error", "time_to_land", "final_distance")
"""Fields of ``env.last_episode`` recorded per trial."""


class Controller(Protocol):
    """What :func:`run_trials` drives: a batched, possibly stateful, deterministic controller."""

    def reset(self, dones: torch.Tensor | None = None) -> None:
        """Reset internal state of all envs (``None``) or of the envs where ``dones`` is True."""

    def __call__(self, obs) -> torch.Tensor:
        """Actions (num_envs, num_actions) for the observation TensorDict."""


class TrialObserver(Protocol):
    """Watches the trials of :func:`run_trials` (USD recording, plots)."""

    def start(self, env, obs) -> None:
        """Called once with the initial observation."""

    def step(self, env, obs, alive: torch.Tensor) -> None:
        """After every step; ``alive`` (num_envs,) marks envs still in their first episode."""

    def finish(self, records: dict[str, torch.Tensor]) -> None:
        """Once all trials ended, with :func:`run_trials`' records."""


CHECK_EVERY_CUDA = 25
"""Env steps between :func:`run_trials`' checks whether every trial has ended, on a CUDA device (each check reads a
count on the host; in between the steps queue without waiting for the device). On the CPU it checks every step."""


@torch.inference_mode()
def run_trials(env, controller: Controller, max_steps: int | None = None,
               observers: tuple[TrialObserver, ...] = (),
               progress: Callable[[int, int], None] | None = None,
               check_every: int | None = None) -> dict[str, torch.Tensor]:
    """Run until every env has finished its first episode; return the per-env records of that episode.

    Returns a dict of (num_envs,) float tensors (NaN where a quantity is undefined) for :data:`RECORD_KEYS`,
    plus ``finished`` (1 where the first episode ended within ``max_steps``), the start conditions
    ``start_distance_xy`` and ``start_height`` (the UAV relative to the deck target: horizontal distance and
    height above it [m]) and ``episode_s`` (length of the first episode [s]).

    The records are taken on the device at every step; every ``check_every`` steps (default: every step on the CPU
    or with observers, :data:`CHECK_EVERY_CUDA` on CUDA) and at the last one the count of ended trials is read on the
    host, the loop stops once it is ``num_envs``, and ``progress(done, total)`` is called if it grew. The records do
    not depend on ``check_every``: the steps after the last trial's end change none of them.
    """
    n = env.num_envs
    device = env.device
    max_steps = int(max_steps if max_steps is not None else int(env.max_episode_length) + 2)
    if check_every is None:
        check_every = 1 if observers or torch.device(device).type != "cuda" else CHECK_EVERY_CUDA
    if isinstance(check_every, bool) or not isinstance(check_every, int) or check_every < 1:
        raise ValueError(f"check_every must be an int >= 1 (got {check_every!r})")
    out = {k: torch.full((n,), float("nan"), device=device) for k in RECORD_KEYS}
    recorded = torch.zeros(n, dtype=torch.bool, device=device)
    obs = env.get_observations()
    d0 = env.obs_layouts["critic"].unscale(obs["critic"].to(device), "target_rel_pos")  # [m], inertial z up
    out["start_distance_xy"] = d0[:, :2].norm(dim=1)
    out["start_height"] = -d0[:, 2]
    out["episode_s"] = torch.full((n,), float("nan"), device=device)
    controller.reset()
    for o in observers:
        o.start(env, obs)
    reported = 0
    for step in range(max_steps):
        actions = controller(obs)
        obs, _, dones, _ = env.step(actions.to(device))
        controller.reset(dones)
        ep = env.last_episode
        new = ep["done"].bool() & ~recorded
        for o in observers:
            o.step(env, obs, ~(recorded | new))
        for k in RECORD_KEYS:  # where, not a boolean index: no host sync
            if k in ep:
                out[k] = torch.where(new, ep[k].float(), out[k])
        out["episode_s"] = torch.where(new, (step + 1) * env.cfg.sim.dt, out["episode_s"])
        recorded |= new
        if (step + 1) % check_every == 0 or step == max_steps - 1:
            done = int(recorded.sum())
            if progress is not None and done > reported:
                progress(done, n)
            reported = done
            if done == n:
                break
    out["finished"] = recorded.float()
    for o in observers:
        o.finish(out)
    return out
