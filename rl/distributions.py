"""Gaussian action distribution with a bounded (tanh) mean, for rsl_rl models.

rsl_rl 5.5's ``MLPModel``/``RNNModel`` build their head with ``MLP(..., last_activation=None)`` and expose no
option for an output activation, so a bounded mean cannot be configured on the model. The distribution module,
however, owns the mapping from the raw head output to the action distribution (``update``,
``deterministic_output`` and ``as_deterministic_output_module``; rsl_rl's own ``BetaDistribution`` rescales its
output the same way). Putting the ``tanh`` here therefore bounds the mean in all three paths that rsl_rl uses:

- rollouts (``model(obs, stochastic_output=True)`` -> ``update`` -> ``sample``),
- deterministic inference (``model(obs)`` -> ``deterministic_output``), and
- TorchScript / ONNX export (``as_deterministic_output_module`` -> ``nn.Tanh``).

Only the *mean* is squashed; samples are plain Gaussian samples around it (the environment clips actions to
[-1, 1]). This is the "Gaussian mean (tanh-bounded)" of the reference method, not a tanh-squashed Gaussian (SAC), so
log-probabilities need no change-of-variables term and the PPO ratio stays exact.

The module adds no parameters or buffers: its state dict has exactly the keys of rsl_rl's
``GaussianDistribution`` (``std_param`` or ``log_std_param``). A checkpoint loads into a stock rsl_rl model
(``strict=True``); such a model would then output the *unsquashed* mean, so configure it with this class to get
the same actions.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
from torch.distributions import Normal

from rsl_rl.modules.distribution import GaussianDistribution

MEAN_ACTIVATIONS = ("tanh", None)
"""Supported values of ``mean_activation``."""


class BoundedGaussianDistribution(GaussianDistribution):
    """Diagonal Gaussian with state-independent std whose mean is ``tanh(head output)``.

    Args:
        output_dim: Action dimension.
        init_std: Initial standard deviation (scalar space, also for ``std_type="log"``).
        std_range: (min, max) clamp of the standard deviation.
        std_type: ``"scalar"`` or ``"log"`` parameterisation of the learnable std (as in rsl_rl).
        learn_std: Whether the std is learnable.
        mean_activation: ``"tanh"`` (default) bounds the mean to (-1, 1), the action range of the landing task;
            ``None`` gives rsl_rl's plain ``GaussianDistribution`` behaviour.
        init_mean: Initial mean action (all dims): the head's last-layer bias is set to ``atanh(init_mean)``
            (``init_mean`` itself without tanh). 0 keeps the bias at zero.
        init_output_gain: Orthogonal-init gain of the head's last layer. A small gain (0.01, as recommended by
            Andrychowicz et al. 2021, "What matters in on-policy RL") makes the initial mean nearly independent
            of the observation and equal across action dims; ``None`` keeps PyTorch's default init.
    """

    def __init__(
        self,
        output_dim: int,
        init_std: float = 1.0,
        std_range: tuple[float, float] = (1e-6, 1e6),
        std_type: str = "scalar",
        learn_std: bool = True,
        mean_activation: str | None = "tanh",
        init_mean: float = 0.0,
        init_output_gain: float | None = None,
    ) -> None:
        super().__init__(output_dim, init_std=init_std, std_range=std_range, std_type=std_type, learn_std=learn_std)
        if mean_activation not in MEAN_ACTIVATIONS:
            raise ValueError(f"mean_activation must be one of {MEAN_ACTIVATIONS}, got {mean_activation!r}")
        if mean_activation == "tanh" and not -1.0 < init_mean < 1.0:
            raise ValueError(f"init_mean must be in (-1, 1) with a tanh mean, got {init_mean!r}")
        self.mean_activation = mean_activation
        self.init_mean = float(init_mean)
        self.init_output_gain = init_output_gain

    def init_mlp_weights(self, mlp: nn.Module) -> None:
        """Initialise the head's last linear layer (called by rsl_rl's ``MLPModel`` after building the MLP)."""
        last = [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]
        with torch.no_grad():
            if self.init_output_gain is not None:
                nn.init.orthogonal_(last.weight, gain=self.init_output_gain)
            bias = math.atanh(self.init_mean) if self.mean_activation == "tanh" else self.init_mean
            last.bias.fill_(bias)

    def _mean_from_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        return torch.tanh(mlp_output) if self.mean_activation == "tanh" else mlp_output

    def _current_std(self) -> torch.Tensor:
        if self.std_type == "scalar":
            return self.std_param.clamp(self.std_range[0], self.std_range[1])
        return torch.exp(self.log_std_param.clamp(self.log_std_range[0], self.log_std_range[1]))

    def update(self, mlp_output: torch.Tensor) -> None:
        """Build the Gaussian from the raw head output (mean squashed by ``mean_activation``)."""
        self._distribution = Normal(self._mean_from_output(mlp_output), self._current_std())

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        """Return the (bounded) mean."""
        return self._mean_from_output(mlp_output)

    def as_deterministic_output_module(self) -> nn.Module:
        """Export-friendly mean extractor (``nn.Tanh`` or identity)."""
        return nn.Tanh() if self.mean_activation == "tanh" else nn.Identity()
