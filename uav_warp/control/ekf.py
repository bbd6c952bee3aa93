"""Batched Kalman filter of the deck target relative to the UAV, for the Lee-EKF baseline.

State (per env, world frame, 9): ``x = [r, v_p, v_u]``

* ``r``   (3) deck target minus UAV position [m] (what the observation's ``d`` measures);
* ``v_p`` (3) velocity of the deck target (the platform) [m/s];
* ``v_u`` (3) velocity of the UAV [m/s].

Process model over one control period ``dt`` (constant-velocity platform, UAV driven by the known
acceleration ``a_u`` its controller commanded)::

    r'   = r + dt (v_p - v_u) - dt^2 / 2 a_u
    v_p' = v_p                                  + white acceleration, std sigma_platform
    v_u' = v_u + dt a_u                         + white acceleration, std sigma_uav

Keeping the UAV's own velocity in the state (rather than as an exact input to ``r_dot = v_p - v_u``)
lets the filter carry on through dropped frames — the velocity measurement drops with the relative
position — and filters the proportional noise of the velocity channel too.

Measurements: the observation's ``d`` and ``v`` (already unscaled), ``z = [r, v_u] + noise``, a linear
model (``H`` constant), so the EKF's linearisation is exact and the update is the Kalman update. Noise:
the sensors add ``s |o| n`` per component (proportional, ``n ~ N(0, 1)``), hence
``R = diag((s |h_i| + floor_i)^2)`` with ``|h_i|`` the larger of the predicted and the measured magnitude
(the larger one keeps a bad prediction from over-trusting a small measurement) and small floors that
keep ``R`` positive definite in the noise-free case. The two 3-blocks (position, velocity) are updated
one after the other, each with its own chi-square gate.

Modes: ``naive`` uses every frame as a measurement, the all-zero flicker frames included (the filter
then believes ``d = 0, v = 0``); ``gated`` skips all-zero frames, held samples (a block bit-identical to the
block of the last non-empty frame: with sensor rates below the control rate the sensors sample and hold, and a
held sample carries no news) and frames whose block innovation fails the gate
(``y^T S^-1 y > chi2_3(gate_prob)``), and only predicts. A block rejected for
``relock_after`` consecutive non-empty frames is re-initialised from the measurement, so a diverged
filter cannot lock itself out.

Everything is batched: states (N, 9), covariances (N, 9, 9), no Python loop over envs and no host sync.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .held import HeldSamples

MODES = ("naive", "gated")

# chi-square quantiles with 3 degrees of freedom
_CHI2_3 = {0.99: 11.345, 0.995: 12.838, 0.999: 16.266, 0.9999: 21.108}


@dataclass(frozen=True)
class EkfParams:
    """Noise model and gating of :class:`RelativeDeckEkf` (SI units)."""

    noise_ratio: float = 0.0
    """Proportional measurement noise ratio s assumed in R (the scenario's ``noise_s`` when known)."""
    pos_floor: float = 0.01
    """Noise floor of the relative-position channel [m]."""
    vel_floor: float = 0.02
    """Noise floor of the velocity channel [m/s]."""
    sigma_platform: tuple[float, float, float] = (0.5, 0.5, 0.02)
    """Std of the platform's (unmodelled) acceleration [m/s^2]: the Husky's curves reach ~0.3 m/s^2;
    its deck never moves vertically."""
    sigma_uav: float = 1.5
    """Std of the error of the UAV's commanded acceleration as a model of its real one [m/s^2]
    (motor lag, drag, attitude errors)."""
    init_platform_speed: float = 1.0
    """Prior std of each platform velocity component [m/s] (the Husky drives at most 0.98 m/s)."""
    gate_prob: float = 0.999
    """Chi-square gate probability (3 degrees of freedom per block) in ``gated`` mode."""
    relock_after: int = 25
    """Re-initialise a block after this many consecutive gate rejections of non-empty frames."""

    @property
    def gate(self) -> float:
        if self.gate_prob not in _CHI2_3:
            raise ValueError(f"gate_prob must be one of {sorted(_CHI2_3)} (got {self.gate_prob})")
        return _CHI2_3[self.gate_prob]


def _inv3(S: torch.Tensor) -> torch.Tensor:
    """Inverse of a batch of symmetric positive definite 3x3 matrices (N, 3, 3) by the adjugate."""
    a, b, c = S[:, 0, 0], S[:, 0, 1], S[:, 0, 2]
    d, e, f = S[:, 1, 1], S[:, 1, 2], S[:, 2, 2]
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    D = a * f - c * c
    E = b * c - a * e
    F = a * d - b * b
    det = (a * A + b * B + c * C).clamp_min(1e-30)
    return torch.stack([A, B, C, B, D, E, C, E, F], 1).reshape(-1, 3, 3) / det[:, None, None]


class RelativeDeckEkf:
    """N independent filters (see the module docstring). ``x`` (N, 9), ``P`` (N, 9, 9)."""

    def __init__(self, num_envs: int, dt: float, params: EkfParams | None = None, mode: str = "gated",
                 device: str | torch.device = "cpu"):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES} (got {mode!r})")
        self.n = num_envs
        self.dt = float(dt)
        self.p = params or EkfParams()
        self.mode = mode
        self.device = torch.device(device)
        dev, f32 = self.device, torch.float32
        self._gate = self.p.gate
        I3 = torch.eye(3, device=dev, dtype=f32)
        Z3 = torch.zeros(3, 3, device=dev, dtype=f32)
        dt = self.dt
        self.F = torch.cat([
            torch.cat([I3, dt * I3, -dt * I3], 1),
            torch.cat([Z3, I3, Z3], 1),
            torch.cat([Z3, Z3, I3], 1),
        ], 0)
        self.B = torch.cat([-0.5 * dt * dt * I3, Z3, dt * I3], 0)  # input matrix of a_u, (9, 3)
        sp = torch.tensor(self.p.sigma_platform, device=dev, dtype=f32)
        Gp = torch.cat([0.5 * dt * dt * I3, dt * I3, Z3], 0) * sp  # platform acceleration noise
        Gu = self.B * self.p.sigma_uav  # UAV acceleration-model noise
        self.Q = Gp @ Gp.T + Gu @ Gu.T
        self.x = torch.zeros(num_envs, 9, device=dev, dtype=f32)
        self.P = torch.eye(9, device=dev, dtype=f32).repeat(num_envs, 1, 1)
        self.initialized = torch.zeros(num_envs, dtype=torch.bool, device=dev)
        self.rejects = torch.zeros(num_envs, 2, dtype=torch.int32, device=dev)
        self.accepted = torch.zeros(num_envs, 2, dtype=torch.bool, device=dev)
        """Per block (position, velocity): was the last frame used as a measurement."""
        self.nis = torch.zeros(num_envs, 2, device=dev, dtype=f32)
        """Per block: normalised innovation squared of the last frame."""
        self.held = HeldSamples(num_envs, 6, dev)
        """``[d, v]`` of the last non-empty frame, to recognise held samples (gated)."""

    # -- views ------------------------------------------------------------------------------------------

    @property
    def r(self) -> torch.Tensor:
        return self.x[:, 0:3]

    @property
    def v_platform(self) -> torch.Tensor:
        return self.x[:, 3:6]

    @property
    def v_uav(self) -> torch.Tensor:
        return self.x[:, 6:9]

    @property
    def pos_std(self) -> torch.Tensor:
        """(N, 3) standard deviation of ``r`` [m]."""
        return torch.diagonal(self.P, dim1=1, dim2=2)[:, 0:3].clamp_min(0.0).sqrt()

    # -- lifecycle ----------------------------------------------------------------------------------------

    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Forget the envs where ``mask`` is True (all if None); they re-initialise on their next frame."""
        if mask is None:
            mask = torch.ones(self.n, dtype=torch.bool, device=self.device)
        mask = mask.to(self.device, torch.bool)
        self.initialized &= ~mask
        self.held.reset(mask)
        self.rejects = torch.where(mask[:, None], torch.zeros_like(self.rejects), self.rejects)

    def _noise_std(self, h: torch.Tensor, z: torch.Tensor, floor: float) -> torch.Tensor:
        return self.p.noise_ratio * torch.maximum(h.abs(), z.abs()) + floor

    def _init_from(self, mask: torch.Tensor, d: torch.Tensor, v: torch.Tensor) -> None:
        """Start the filters of ``mask`` at the measurement (platform at rest, std init_platform_speed)."""
        sd = self._noise_std(d, d, self.p.pos_floor)
        sv = self._noise_std(v, v, self.p.vel_floor)
        sp = torch.full_like(d, self.p.init_platform_speed)
        sp[:, 2] = self.p.sigma_platform[2]
        x0 = torch.cat([d, torch.zeros_like(d), v], 1)
        P0 = torch.diag_embed(torch.cat([sd, sp, sv], 1) ** 2)
        self.x = torch.where(mask[:, None], x0, self.x)
        self.P = torch.where(mask[:, None, None], P0, self.P)

    # -- filter -------------------------------------------------------------------------------------------

    def predict(self, a_uav: torch.Tensor) -> None:
        """Propagate one ``dt`` with the UAV's commanded acceleration ``a_uav`` (N, 3) [m/s^2]."""
        self.x = self.x @ self.F.T + a_uav @ self.B.T
        self.P = self.F @ self.P @ self.F.T + self.Q

    def usable(self, empty: torch.Tensor) -> torch.Tensor:
        """(N,) bool: which frames count as measurements — every frame (naive) or the non-empty ones (gated)."""
        return torch.ones_like(empty) if self.mode == "naive" else ~empty

    def update(self, d: torch.Tensor, v: torch.Tensor, empty: torch.Tensor) -> None:
        """Measurement update with the unscaled observation ``d`` (N, 3) [m] and ``v`` (N, 3) [m/s];
        ``empty`` (N,) marks all-zero (flickered) frames."""
        use = self.usable(empty)
        fresh = use & ~self.initialized
        self._init_from(fresh, d, v)
        self.initialized |= fresh
        live = use & self.initialized & ~fresh
        live_p, live_v = live, live
        if self.mode == "gated":  # a held sample is no measurement
            fresh_p, fresh_v = self.held.fresh((d, v), use)
            live_p, live_v = live & fresh_p, live & fresh_v
        acc_p = self._block_update(0, d, self.p.pos_floor, live_p)
        acc_v = self._block_update(6, v, self.p.vel_floor, live_v)
        self.accepted = torch.stack([acc_p | fresh, acc_v | fresh], 1)

    def _block_update(self, i0: int, z: torch.Tensor, floor: float, live: torch.Tensor) -> torch.Tensor:
        """Kalman update of the 3-block ``x[i0:i0+3]`` measured directly by ``z``; returns the accepted mask."""
        b = 0 if i0 == 0 else 1
        h = self.x[:, i0:i0 + 3]
        y = z - h
        R = torch.diag_embed(self._noise_std(h, z, floor) ** 2)
        PHt = self.P[:, :, i0:i0 + 3]  # P H^T, (N, 9, 3)
        S = PHt[:, i0:i0 + 3, :] + R
        S = 0.5 * (S + S.transpose(1, 2))
        S_inv = _inv3(S)  # closed form: elementwise ops, no solver launch, no host sync
        Sy = (S_inv @ y.unsqueeze(2)).squeeze(2)
        nis = (y * Sy).sum(1)
        self.nis[:, b] = nis
        if self.mode == "gated":
            passed = nis <= self._gate
            relock = live & ~passed & (self.rejects[:, b] + 1 >= self.p.relock_after)
            accept = live & passed
            count = self.rejects[:, b]
            count = torch.where(live, torch.zeros_like(count), count)  # a pass (or a re-lock) clears it
            self.rejects[:, b] = torch.where(live & ~passed & ~relock, self.rejects[:, b] + 1, count)
        else:
            relock = torch.zeros_like(live)
            accept = live
        K = PHt @ S_inv  # (N, 9, 3)
        x_new = self.x + (PHt @ Sy.unsqueeze(2)).squeeze(2)
        # P - K H P (= the Joseph form for this optimal gain), symmetrised against float32 round-off
        P_new = self.P - K @ PHt.transpose(1, 2)
        P_new = 0.5 * (P_new + P_new.transpose(1, 2))
        self.x = torch.where(accept[:, None], x_new, self.x)
        self.P = torch.where(accept[:, None, None], P_new, self.P)
        # re-lock: reset this block to the measurement, decorrelated from the rest
        if self.mode == "gated":
            xr = self.x.clone()
            xr[:, i0:i0 + 3] = z
            Pr = self.P.clone()
            Pr[:, i0:i0 + 3, :] = 0.0
            Pr[:, :, i0:i0 + 3] = 0.0
            Pr[:, i0:i0 + 3, i0:i0 + 3] = R
            self.x = torch.where(relock[:, None], xr, self.x)
            self.P = torch.where(relock[:, None, None], Pr, self.P)
            accept = accept | relock
        return accept

    def step(self, d: torch.Tensor, v: torch.Tensor, empty: torch.Tensor, a_uav: torch.Tensor) -> None:
        """Predict with the acceleration applied since the last frame, then update with this frame."""
        self.predict(a_uav)
        self.update(d, v, empty)


__all__ = ["EkfParams", "MODES", "RelativeDeckEkf"]
