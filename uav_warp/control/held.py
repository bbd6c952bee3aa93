"""Held-sample detection for the gated Lee-EKF: which blocks of an observation frame are fresh samples.

When a sensor runs slower than the control loop it samples and holds (:mod:`uav_warp.sensors`): between two
samples the observation repeats its last value bit for bit, and such a held sample carries no news. The gated
filter and attitude model use only fresh samples; a block counts as fresh when it differs from the same block of
the last usable (non-empty) frame. After a reset the remembered frame is NaN, so the first frame is always fresh.
"""

from __future__ import annotations

import torch


class HeldSamples:
    """The last usable frame of ``width`` observation values per env (N, width), NaN where forgotten."""

    def __init__(self, num_envs: int, width: int, device: str | torch.device = "cpu"):
        self.last = torch.full((num_envs, width), float("nan"), dtype=torch.float32, device=device)

    def reset(self, mask: torch.Tensor) -> None:
        """Forget the envs where ``mask`` (N,) is True: their next frame counts as fresh."""
        self.last = torch.where(mask[:, None], torch.full_like(self.last, float("nan")), self.last)

    def fresh(self, blocks: tuple[torch.Tensor, ...], use: torch.Tensor) -> list[torch.Tensor]:
        """Per block (N, k_i) of this frame, in the order of the remembered columns: (N,) True where it is a fresh
        sample and ``use`` (N,) marks the frame usable; then remember this frame where ``use``."""
        out, i = [], 0
        for b in blocks:
            k = b.shape[1]
            out.append(use & (b != self.last[:, i:i + k]).any(1))
            i += k
        self.last = torch.where(use[:, None], torch.cat(blocks, 1), self.last)
        return out


__all__ = ["HeldSamples"]
