"""Console output of the tools: quiet by default, everything with ``--verbose``.

Quiet means: no Warp banner or "Module ... load on device" lines (warp 1.19 prints them at ``wp.LOG_INFO``), no
rsl_rl printouts of the observation sets, the two models or missing git repositories, and one line per training
iteration instead of rsl_rl's ~35-line block::

    [train] 120/1000  landed 0.83  safe 0.71  reward 1432.5  std 0.48  65,536 steps/s  ETA 0:06:12

``landed`` and ``safe`` are the landing and safe-landing rates of the episodes that ended in the iteration's rollout
(``-`` when none ended); ``reward`` is rsl_rl's mean return of the last 100 episodes. TensorBoard receives the same
scalars either way.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import math
import statistics
from collections.abc import Iterator

import torch
import warp as wp
from rsl_rl.utils.logger import Logger


def set_warp_verbosity(verbose: bool) -> None:
    """Show Warp's banner and module-load lines only when ``verbose`` (``wp.config.log_level``; warnings and errors
    are shown either way)."""
    wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING


@contextlib.contextmanager
def quiet(enabled: bool = True) -> Iterator[None]:
    """Swallow what is printed to stdout inside the block when ``enabled`` (stderr is untouched)."""
    if not enabled:
        yield
        return
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def _rate(ep_extras: list[dict], key: str) -> float | None:
    values = [float(torch.as_tensor(e[key]).float().mean()) for e in ep_extras if key in e]
    return sum(values) / len(values) if values else None


def progress_line(it: int, total_it: int, landed: float | None, safe: float | None, reward: float | None,
                  std: float, steps_per_s: float, eta_s: float) -> str:
    """The one line a quiet run prints per iteration (see the module docstring)."""
    def rate(x):
        return "-" if x is None else f"{x:.2f}"

    eta = datetime.timedelta(seconds=int(eta_s)) if math.isfinite(eta_s) else "-"
    reward_s = "-" if reward is None else f"{reward:.1f}"
    return (f"[train] {it}/{total_it}  landed {rate(landed)}  safe {rate(safe)}  reward {reward_s}  std {std:.2f}  "
            f"{steps_per_s:,.0f} steps/s  ETA {eta}")


class CompactLogger(Logger):
    """rsl_rl's ``Logger`` (the same TensorBoard / W&B scalars) printing :func:`progress_line` instead of its block,
    and nothing while it stores the code state, unless ``verbose``.

    Its per-step bookkeeping keeps rsl_rl's buffers value for value without reading the device every step: rsl_rl
    looks up the envs whose episode ended (``nonzero``) and copies their returns and lengths to the host at each
    step; here the step's done mask, returns and lengths stay on the device until :meth:`log` moves the rollout's
    in one transfer and fills ``rewbuffer`` / ``lenbuffer`` in the same order.
    """

    def __init__(self, *args, verbose: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.verbose = verbose
        self._ended: list[torch.Tensor] = []  # per step: [3, envs] done mask, returns, lengths of ended episodes

    def process_env_step(self, rewards: torch.Tensor, dones: torch.Tensor, extras: dict,
                         intrinsic_rewards: torch.Tensor | None = None) -> None:
        if self.writer is None or intrinsic_rewards is not None:
            super().process_env_step(rewards, dones, extras, intrinsic_rewards)
            return
        if "episode" in extras:
            self.ep_extras.append(extras["episode"])
        elif "log" in extras:
            self.ep_extras.append(extras["log"])
        self.cur_reward_sum += rewards
        self.cur_episode_length += 1
        done = dones > 0
        self._ended.append(torch.stack([done.float(), self.cur_reward_sum, self.cur_episode_length]))
        self.cur_reward_sum.masked_fill_(done, 0.0)
        self.cur_episode_length.masked_fill_(done, 0.0)

    def _flush_episodes(self) -> None:
        """Move the ended episodes' returns and lengths of the steps since the last call into rsl_rl's buffers."""
        if not self._ended:
            return
        steps = torch.stack(self._ended).cpu()  # the rollout's one transfer
        self._ended = []
        for done, ret, length in steps:
            ids = done.nonzero()[:, 0]
            self.rewbuffer.extend(ret[ids].tolist())
            self.lenbuffer.extend(length[ids].tolist())

    def _store_code_state(self) -> list[str]:
        with quiet(not self.verbose):
            return super()._store_code_state()

    def log(self, it: int, start_it: int, total_it: int, collect_time: float, learn_time: float, loss_dict: dict,
            learning_rate: float, action_std: torch.Tensor, rnd_weight: float | None, print_minimal: bool = False,
            width: int = 80, pad: int = 40) -> None:
        self._flush_episodes()
        if self.verbose or self.writer is None:
            super().log(it, start_it, total_it, collect_time, learn_time, loss_dict, learning_rate, action_std,
                        rnd_weight, print_minimal, width, pad)
            return
        landed = _rate(self.ep_extras, "Landing/success_rate")
        safe = _rate(self.ep_extras, "Landing/safe_landing_rate")
        with quiet():
            super().log(it, start_it, total_it, collect_time, learn_time, loss_dict, learning_rate, action_std,
                        rnd_weight, print_minimal, width, pad)
        steps = self.cfg["num_steps_per_env"] * self.num_envs * self.gpu_world_size
        done = it + 1 - start_it
        eta = self.tot_time / done * (total_it - start_it - done) if done > 0 else float("nan")
        reward = statistics.mean(self.rewbuffer) if self.rewbuffer else None
        print(progress_line(it, total_it, landed, safe, reward, float(action_std.detach().mean()),
                            steps / max(collect_time + learn_time, 1e-9), eta), flush=True)


__all__ = ["CompactLogger", "progress_line", "quiet", "set_warp_verbosity"]
