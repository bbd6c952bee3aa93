"""Geometric tracking control on SE(3) (Lee, Leok, McClamroch, CDC 2010), batched in torch, and the X
allocation of the resulting wrench to four rotor thrusts.

Conventions: world frame Z-up, body frame FLU, quaternions (x, y, z, w), all tensors (N, ...) on one
device. The paper writes its equations for a Z-down frame; in Z-up form they read

* ``F = -kx e_x - kv e_v + m g e3 + m a_d (+ drag compensation)``, ``e_x = x - x_d``, ``e_v = v - v_d``;
* ``b3d = F / |F|``, ``b2d = b3d x b1c / |b3d x b1c|``, ``b1d = b2d x b3d``, ``R_d = [b1d b2d b3d]``, with
  ``b1c`` the desired heading ``(cos psi_d, sin psi_d, 0)``;
* collective thrust ``f = F . (R e3)``;
* ``e_R = vee(R_d^T R - R^T R_d) / 2``, ``e_W = W - R^T R_d W_d`` (here ``W_d = 0``: the desired
  attitude moves slowly compared with the attitude loop, and differentiating ``R_d`` would amplify
  sensor noise);
* ``M = -kR e_R - kW e_W + W x J W``.

Gains come from the airframe: each loop is a second-order system with a chosen natural frequency and
damping, ``kx = m wn^2``, ``kv = 2 m zeta wn`` (translation) and ``kR = J wn^2``, ``kW = 2 J zeta wn``
(rotation, per body axis), see :class:`LeeGains`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from uav_warp.params import GRAVITY, QuadrotorParams

# ---------------------------------------------------------------------------------------------------
# Small batched rotation helpers


def quat_to_rotmat(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (N, 3, 3) of quaternions (N, 4) in (x, y, z, w) order.

    The quaternion is used as given (callers normalise); a zero quaternion maps to the identity.
    """
    x, y, z, w = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return torch.stack([
        1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
        2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
        2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
    ], -1).reshape(q.shape[:-1] + (3, 3))


def quat_normalize(q: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Unit quaternion (w >= 0); an all-zero input stays zero (no NaN)."""
    n = q.norm(dim=-1, keepdim=True)
    q = q / n.clamp_min(eps)
    return torch.where(q[..., 3:4] < 0, -q, q)


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a * b`` of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], -1)


def vee(m: torch.Tensor) -> torch.Tensor:
    """Vector (N, 3) of skew-symmetric matrices (N, 3, 3)."""
    return torch.stack([m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]], -1)


def _unit(v: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(eps)


# ---------------------------------------------------------------------------------------------------
# Allocation


def allocation_matrix(quad: QuadrotorParams, dtype=torch.float32, device=None) -> torch.Tensor:
    """The (4, 4) matrix ``A`` with ``[f, Mx, My, Mz] = A @ [T1, T2, T3, T4]`` (body FLU frame).

    Rotor i at ``(x_i, y_i)`` with thrust ``T_i`` along body +z gives the torque ``r_i x (0, 0, T_i) =
    (y_i T_i, -x_i T_i, 0)`` and the reaction yaw torque ``-spin_i (k_m / k_f) T_i`` (see
    :mod:`uav_warp.rotors`). The rotor height does not enter: the thrust is parallel to it.
    """
    r = quad.rotor_positions()
    rows = [
        [1.0] * 4,
        [ri[1] for ri in r],
        [-ri[0] for ri in r],
        [-s * quad.moment_ratio for s in quad.spin],
    ]
    return torch.tensor(rows, dtype=dtype, device=device)


# ---------------------------------------------------------------------------------------------------
# Gains


@dataclass(frozen=True)
class LeeGains:
    """Per-axis gains of the geometric controller and the limits of its outputs.

    Translation: ``kx`` [N/m], ``kv`` [N s/m] per world axis; rotation: ``kR`` [N m/rad], ``kW``
    [N m s/rad] per body axis. Build them with :meth:`from_params` rather than by hand.
    """

    kx: tuple[float, float, float]
    kv: tuple[float, float, float]
    kR: tuple[float, float, float]
    kW: tuple[float, float, float]
    max_tilt: float = math.radians(35.0)
    """Largest tilt of the commanded force from the vertical [rad]."""
    min_thrust_ratio: float = 0.25
    """Lowest vertical component of the commanded force, as a fraction of the weight (never let the
    position loop ask for a free fall)."""
    max_pos_err: tuple[float, float] = (1.5, 1.0)
    """Saturation of the position error (horizontal norm, vertical) [m]: far from the setpoint the UAV
    flies at about ``wn max_pos_err / (2 zeta)`` relative to it instead of diving at it."""
    max_vel_err: float = 3.0
    """Saturation of the velocity error norm [m/s]."""
    drag_compensation: bool = True
    """Add the airframe's linear drag at the current velocity to the commanded force."""

    @classmethod
    def from_params(
        cls,
        quad: QuadrotorParams,
        wn_pos: tuple[float, float, float] = (2.0, 2.0, 2.5),
        zeta_pos: float = 0.9,
        wn_att: tuple[float, float, float] = (14.0, 14.0, 5.0),
        zeta_att: float = 0.9,
        **limits,
    ) -> LeeGains:
        """Gains that make each loop a second-order system ``s^2 + 2 zeta wn s + wn^2``.

        Choice of the defaults: the attitude loop (``wn_att`` 14 rad/s roll/pitch) stays a factor ~3
        below the motors' bandwidth (1 / tau_down = 40 rad/s) and ~40 below the 100 Hz control rate; the
        position loop (2 rad/s horizontal, 2.5 vertical) is ~7 times slower than the attitude loop, the
        separation the cascade analysis of the paper relies on. Yaw is slow (5 rad/s) because the
        rotors' reaction torque gives little yaw authority (k_m / k_f = 0.016 m). Damping 0.9: a
        step in position overshoots by well under 5 % in the linearised loop.
        """
        m = quad.mass
        J = quad.inertia
        kx = tuple(m * w * w for w in wn_pos)
        kv = tuple(2.0 * m * zeta_pos * w for w in wn_pos)
        kR = tuple(j * w * w for j, w in zip(J, wn_att))
        # the airframe's own angular drag already damps the rates a little
        kW = tuple(max(2.0 * j * zeta_att * w - quad.drag_angular, 0.0) for j, w in zip(J, wn_att))
        return cls(kx=kx, kv=kv, kR=kR, kW=kW, **limits)


# ---------------------------------------------------------------------------------------------------
# Controller


class LeeController:
    """Batched geometric controller: desired trajectory + state -> rotor thrusts -> actions in [-1, 1]."""

    def __init__(self, quad: QuadrotorParams, gains: LeeGains | None = None, device: str | torch.device = "cpu"):
        self.quad = quad
        self.gains = gains or LeeGains.from_params(quad)
        self.device = torch.device(device)
        t = lambda x: torch.tensor(x, dtype=torch.float32, device=self.device)  # noqa: E731
        g = self.gains
        self.kx, self.kv, self.kR, self.kW = t(g.kx), t(g.kv), t(g.kR), t(g.kW)
        self.J = t(quad.inertia)
        self.drag = t(quad.drag_linear)
        self.mass = quad.mass
        self.e3 = t([0.0, 0.0, 1.0])
        self.A = allocation_matrix(quad, device=self.device)
        self.A_inv = torch.linalg.inv(self.A)
        self.thrust_max = quad.thrust_max

    # -- the two halves of the paper's controller ---------------------------------------------------

    def force(self, pos: torch.Tensor, vel: torch.Tensor, R: torch.Tensor, pos_d: torch.Tensor,
              vel_d: torch.Tensor, acc_d: torch.Tensor) -> torch.Tensor:
        """Desired force (N, 3) in the world frame [N], with error saturation and tilt limit."""
        g = self.gains
        ex = pos - pos_d
        exy = ex[:, :2]
        exy = exy * (g.max_pos_err[0] / exy.norm(dim=1, keepdim=True).clamp_min(1e-9)).clamp(max=1.0)
        ez = ex[:, 2:].clamp(-g.max_pos_err[1], g.max_pos_err[1])
        ex = torch.cat([exy, ez], 1)
        ev = vel - vel_d
        ev = ev * (g.max_vel_err / ev.norm(dim=1, keepdim=True).clamp_min(1e-9)).clamp(max=1.0)
        F = -self.kx * ex - self.kv * ev + self.mass * (acc_d + GRAVITY * self.e3)
        if g.drag_compensation:
            v_b = torch.einsum("nji,nj->ni", R, vel)  # R^T v
            F = F + torch.einsum("nij,nj->ni", R, self.drag * v_b)
        # tilt limit: keep a positive vertical force and bound the horizontal one by tan(max_tilt)
        fz = F[:, 2:].clamp_min(g.min_thrust_ratio * self.mass * GRAVITY)
        fxy = F[:, :2]
        lim = fz * math.tan(g.max_tilt)
        fxy = fxy * (lim / fxy.norm(dim=1, keepdim=True).clamp_min(1e-9)).clamp(max=1.0)
        return torch.cat([fxy, fz], 1)

    def attitude(self, F: torch.Tensor, R: torch.Tensor, omega: torch.Tensor, yaw_d: torch.Tensor):
        """Collective thrust (N,) [N], body moments (N, 3) [N m] and R_d (N, 3, 3) for the desired force
        ``F`` and heading ``yaw_d`` [rad]."""
        b3d = _unit(F)
        b1c = torch.stack([torch.cos(yaw_d), torch.sin(yaw_d), torch.zeros_like(yaw_d)], 1)
        b2d = _unit(torch.cross(b3d, b1c, dim=1))
        b1d = torch.cross(b2d, b3d, dim=1)
        Rd = torch.stack([b1d, b2d, b3d], 2)
        f = (F * R[:, :, 2]).sum(1).clamp_min(0.0)
        eR = 0.5 * vee(Rd.transpose(1, 2) @ R - R.transpose(1, 2) @ Rd)
        eW = omega
        Jw = self.J * omega
        M = -self.kR * eR - self.kW * eW + torch.cross(omega, Jw, dim=1)
        return f, M, Rd

    # -- allocation -----------------------------------------------------------------------------------

    def allocate(self, f: torch.Tensor, M: torch.Tensor) -> torch.Tensor:
        """Rotor thrusts (N, 4) in [0, T_max] for the wrench (f, M).

        Unconstrained solution ``T = A^-1 [f, M]``; when it leaves [0, T_max] the collective thrust is
        kept (clamped to leave some control margin), the roll/pitch part is scaled down first as far as
        needed, then the yaw part within what is left, so that the moment keeps its direction and
        attitude control has priority over yaw.
        """
        tmax = self.thrust_max
        f = f.clamp(0.0, 4.0 * tmax * 0.95)
        zeros = torch.zeros_like(f)
        base = (f / 4.0).unsqueeze(1).expand(-1, 4)
        t_rp = torch.stack([zeros, M[:, 0], M[:, 1], zeros], 1) @ self.A_inv.T
        t_y = torch.stack([zeros, zeros, zeros, M[:, 2]], 1) @ self.A_inv.T
        base = base + self._scale(base, t_rp).unsqueeze(1) * t_rp
        T = base + self._scale(base, t_y).unsqueeze(1) * t_y
        return T.clamp(0.0, tmax)

    def _scale(self, base: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        """Largest s in [0, 1] with base + s delta in [0, T_max] for every rotor (base inside)."""
        room_up = (self.thrust_max - base).clamp_min(0.0)
        room_dn = base.clamp_min(0.0)
        s_up = torch.where(delta > 1e-9, room_up / delta.clamp_min(1e-9), torch.ones_like(delta))
        s_dn = torch.where(delta < -1e-9, room_dn / (-delta).clamp_min(1e-9), torch.ones_like(delta))
        return torch.minimum(s_up, s_dn).amin(1).clamp(0.0, 1.0)

    def wrench(self, T: torch.Tensor) -> torch.Tensor:
        """(N, 4) wrench [f, Mx, My, Mz] of rotor thrusts (N, 4)."""
        return T @ self.A.T

    def thrust_to_action(self, T: torch.Tensor) -> torch.Tensor:
        """Actions in [-1, 1] whose thrust command ``(a + 1) / 2 T_max`` is ``T``."""
        return (2.0 * T / self.thrust_max - 1.0).clamp(-1.0, 1.0)

    # -- all together -----------------------------------------------------------------------------------

    def __call__(self, pos, vel, R, omega, pos_d, vel_d, acc_d, yaw_d):
        """Rotor thrusts (N, 4) [N] tracking ``(pos_d, vel_d, acc_d, yaw_d)`` from the state
        ``(pos, vel, R, omega)`` (world position/velocity, body-to-world rotation, body rates)."""
        F = self.force(pos, vel, R, pos_d, vel_d, acc_d)
        f, M, _ = self.attitude(F, R, omega, yaw_d)
        return self.allocate(f, M)


def yaw_of_rotmat(R: torch.Tensor) -> torch.Tensor:
    """Heading [rad] of the body x axis projected on the horizontal plane."""
    return torch.atan2(R[:, 1, 0], R[:, 0, 0])


__all__ = ["LeeController", "LeeGains", "allocation_matrix", "quat_mul", "quat_normalize", "quat_to_rotmat",
           "vee", "yaw_of_rotmat"]
