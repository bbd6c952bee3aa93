"""Robust Policy Optimization (RPO) as an rsl_rl 5.5 algorithm.

RPO (Rahman & Xue, "Robust Policy Optimization in Deep Reinforcement Learning", 2022) is PPO whose update
recomputes the log-probability of every stored action under a Gaussian whose mean is shifted by
``z ~ U(-alpha, alpha)``, drawn independently per sample and action dimension at every update forward pass.
Rollouts sample from the unshifted Gaussian. The shift keeps the policy's effective entropy high without an
entropy bonus.

How it hooks into the PPO update (rsl_rl 5.5.1's ``PPO.update``, as :class:`rl.algorithm.LandingPPO` runs it), per
mini-batch::

    self.actor(obs, ..., stochastic_output=True)      # -> distribution.update(head output); sample discarded
    actions_log_prob = actor.get_output_log_prob(a)   # -> distribution.log_prob(a)      <- shifted here
    distribution_params = actor.output_distribution_params  # -> distribution.params    <- unshifted
    entropy = actor.output_entropy                    # -> distribution.entropy (shift-invariant)
    kl = actor.get_kl_divergence(old_params, distribution_params)  # adaptive lr: sees no shift

So the shift lives only in :meth:`RPOGaussianDistribution.log_prob`, and only while the distribution's
perturbation flag is on; :class:`RPO` turns the flag on for the duration of its update and nowhere else.
``params`` (stored at rollout time and used by the adaptive-lr KL) and ``mean`` stay those of the unshifted
Gaussian: feeding the shifted mean to the KL would add about ``alpha^2 / (6 sigma^2)`` per dimension and
drive the adaptive learning rate to its floor. The entropy of a Gaussian does not depend on its mean.

Usage (see :mod:`rl.configs`)::

    actor={"class_name": "MLPModel", ..., "distribution_cfg": {"class_name": "rl.rpo:RPOGaussianDistribution"}}
    algorithm={"class_name": "rl.rpo:RPO", "rpo_alpha": 0.5, ...PPO kwargs}

Checkpoints: neither class adds parameters or buffers; state dicts are those of ``PPO`` with a
``GaussianDistribution`` actor, and load with ``strict=True`` into stock rsl_rl models.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from torch.distributions import Normal

from rl.algorithm import LandingPPO
from rl.distributions import BoundedGaussianDistribution


class RPOGaussianDistribution(BoundedGaussianDistribution):
    """Bounded-mean Gaussian whose log-probabilities use a randomly shifted mean while perturbation is on.

    With the perturbation off (the default, and always during rollouts and inference) it is exactly
    :class:`~rl.distributions.BoundedGaussianDistribution`. With it on, every :meth:`update` draws a fresh
    ``z ~ U(-rpo_alpha, rpo_alpha)`` of the mean's shape and :meth:`log_prob` evaluates ``N(mean + z, std)``.
    ``params``, ``mean``, ``std``, ``entropy`` and ``kl_divergence`` always describe the unshifted Gaussian.

    ``rpo_alpha`` is set by the :class:`RPO` algorithm from its ``rpo_alpha`` argument (one source of truth);
    it is a plain attribute, not a buffer, so it does not appear in the state dict.
    """

    rpo_alpha: float = 0.0
    """Half-width of the uniform mean shift (action units). Set by :class:`RPO`."""

    def __init__(self, output_dim: int, **kwargs) -> None:
        super().__init__(output_dim, **kwargs)
        self.perturb_enabled = False
        self._perturbed: Normal | None = None
        self.shift: torch.Tensor | None = None
        """A mean shift drawn beforehand (``U(-rpo_alpha, rpo_alpha)``, the mean's shape) that :meth:`update` uses
        instead of drawing one: a CUDA graph replays no random draw of its own (:mod:`rl.graph_update`)."""

    def update(self, mlp_output: torch.Tensor) -> None:
        """Build the unshifted Gaussian and, if perturbation is on, a shifted copy for :meth:`log_prob`."""
        super().update(mlp_output)
        if self.perturb_enabled and self.rpo_alpha > 0.0:
            mean = self._distribution.mean  # type: ignore[union-attr]
            z = self.shift if self.shift is not None else torch.empty_like(mean).uniform_(-self.rpo_alpha,
                                                                                            self.rpo_alpha)
            self._perturbed = Normal(mean + z, self._distribution.stddev)  # type: ignore[union-attr]
        else:
            self._perturbed = None

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-probability summed over action dims; under the shifted Gaussian while perturbation is on."""
        dist = self._perturbed if self._perturbed is not None else self._distribution
        return dist.log_prob(outputs).sum(dim=-1)  # type: ignore[union-attr]

    @contextlib.contextmanager
    def perturbation(self) -> Iterator[None]:
        """Context in which :meth:`update` draws mean shifts (used by :meth:`RPO.update`)."""
        previous = self.perturb_enabled
        self.perturb_enabled = True
        try:
            yield
        finally:
            self.perturb_enabled = previous
            self._perturbed = None


class RPO(LandingPPO):
    """PPO (:class:`rl.algorithm.LandingPPO`) with RPO's mean perturbation during the policy update.

    Takes every :class:`rl.algorithm.LandingPPO` argument plus:

    Args:
        rpo_alpha: Half-width ``alpha`` of the uniform mean shift, in action units (actions live in [-1, 1]).
            0.5 is the RPO paper's default for continuous control and the value of the reference method.
            ``0`` makes RPO identical to PPO.

    The actor must use :class:`RPOGaussianDistribution` (``distribution_cfg={"class_name":
    "rl.rpo:RPOGaussianDistribution", ...}``); any other distribution raises ``TypeError`` at construction.
    """

    def __init__(self, actor, critic, storage, rpo_alpha: float = 0.5, **kwargs) -> None:
        super().__init__(actor, critic, storage, **kwargs)
        if not rpo_alpha >= 0.0:
            raise ValueError(f"rpo_alpha must be >= 0, got {rpo_alpha!r}")
        distribution = getattr(self._raw_actor, "distribution", None)
        if not isinstance(distribution, RPOGaussianDistribution):
            raise TypeError(
                "RPO requires the actor distribution 'rl.rpo:RPOGaussianDistribution' "
                f"(actor.distribution_cfg.class_name), got {type(distribution).__name__}"
            )
        self.rpo_alpha = float(rpo_alpha)
        distribution.rpo_alpha = self.rpo_alpha

    @property
    def rpo_distribution(self) -> RPOGaussianDistribution:
        """The actor's distribution module."""
        return self._raw_actor.distribution  # type: ignore[return-value]

    def _update(self) -> dict[str, float]:
        """The PPO update with the mean perturbation enabled for its log-probabilities (the callbacks around it run
        without)."""
        with self.rpo_distribution.perturbation():
            return super()._update()
