"""Second-order jets: a signal with its exact first and second time derivatives, vectorised over time.

The simulator builds every angle and offset as a :class:`Jet`, and rotations/positions as :class:`RotJet` /
:class:`VecJet`, so body rates and specific forces are the *exact* derivatives of one smooth trajectory
(forward-mode differentiation by the product and chain rules; no finite differences anywhere).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Jet:
    """Scalar signal at N times: value ``v``, first derivative ``d`` (per s), second ``dd`` (per s²), each (N,)."""

    v: np.ndarray
    d: np.ndarray
    dd: np.ndarray

    @staticmethod
    def const(c: float, n: int) -> Jet:
        z = np.zeros(n)
        return Jet(np.full(n, float(c)), z, z)

    @staticmethod
    def time(t: np.ndarray) -> Jet:
        """The identity signal t (s)."""
        t = np.asarray(t, dtype=np.float64)
        return Jet(t, np.ones_like(t), np.zeros_like(t))

    def __add__(self, o: Jet | float) -> Jet:
        if isinstance(o, Jet):
            return Jet(self.v + o.v, self.d + o.d, self.dd + o.dd)
        return Jet(self.v + o, self.d, self.dd)

    __radd__ = __add__

    def __neg__(self) -> Jet:
        return Jet(-self.v, -self.d, -self.dd)

    def __sub__(self, o: Jet | float) -> Jet:
        return self + (-o)

    def __rsub__(self, o: float) -> Jet:
        return (-self) + o

    def __mul__(self, o: Jet | float) -> Jet:
        if isinstance(o, Jet):
            return Jet(self.v * o.v, self.d * o.v + self.v * o.d,
                       self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd)
        return Jet(self.v * o, self.d * o, self.dd * o)

    __rmul__ = __mul__

    def sin(self) -> Jet:
        s, c = np.sin(self.v), np.cos(self.v)
        return Jet(s, c * self.d, -s * self.d**2 + c * self.dd)

    def cos(self) -> Jet:
        s, c = np.sin(self.v), np.cos(self.v)
        return Jet(c, -s * self.d, -c * self.d**2 - s * self.dd)


def smoothstep(t: np.ndarray, t0: float | np.ndarray, width: float | np.ndarray) -> Jet:
    """Septic smoothstep (C³): 0 for t <= t0, 1 for t >= t0 + width, exact derivatives; ``t``, ``t0`` in s.

    ``t0`` and ``width`` (> 0) may be arrays broadcasting with ``t`` (one ramp per sample).
    """
    t = np.asarray(t, dtype=np.float64)
    w = np.asarray(width, dtype=np.float64)
    x = np.clip((t - t0) / w, 0.0, 1.0)
    x2, x3 = x * x, x * x * x
    v = x2 * x2 * (35.0 - 84.0 * x + 70.0 * x2 - 20.0 * x3)
    d1 = 140.0 * x3 * (1.0 - x) ** 3 / w
    d2 = 420.0 * x2 * (1.0 - x) ** 2 * (1.0 - 2.0 * x) / w**2
    return Jet(v, d1 + 0.0 * t, d2 + 0.0 * t)


@dataclass(frozen=True, eq=False)
class VecJet:
    """3-vector signal at N times: ``v``, ``d``, ``dd`` each (N, 3)."""

    v: np.ndarray
    d: np.ndarray
    dd: np.ndarray

    @staticmethod
    def zeros(n: int) -> VecJet:
        z = np.zeros((n, 3))
        return VecJet(z, z, z)

    @staticmethod
    def stack(x: Jet, y: Jet, z: Jet) -> VecJet:
        return VecJet(np.column_stack([x.v, y.v, z.v]), np.column_stack([x.d, y.d, z.d]),
                      np.column_stack([x.dd, y.dd, z.dd]))

    def __add__(self, o: VecJet) -> VecJet:
        return VecJet(self.v + o.v, self.d + o.d, self.dd + o.dd)


_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True, eq=False)
class RotJet:
    """Rotation-matrix signal at N times: ``R``, ``dR``, ``ddR`` each (N, 3, 3)."""

    R: np.ndarray
    dR: np.ndarray
    ddR: np.ndarray

    @staticmethod
    def identity(n: int) -> RotJet:
        z = np.zeros((n, 3, 3))
        return RotJet(np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), z, z)

    @staticmethod
    def elementary(axis: str, angle: Jet) -> RotJet:
        """Rotation by ``angle`` (rad) about the body axis 'x', 'y' or 'z'."""
        k = _AXES[axis]
        i, j = (k + 1) % 3, (k + 2) % 3
        n = angle.v.shape[0]
        c, s = np.cos(angle.v), np.sin(angle.v)
        R = np.zeros((n, 3, 3))
        P = np.zeros((n, 3, 3))  # dR/dθ
        R[:, k, k] = 1.0
        R[:, i, i] = c
        R[:, j, j] = c
        R[:, i, j] = -s
        R[:, j, i] = s
        P[:, i, i] = -s
        P[:, j, j] = -s
        P[:, i, j] = -c
        P[:, j, i] = c
        Q = R.copy()  # d²R/dθ² = -(R - axis part)
        Q[:, k, k] = 0.0
        Q = -Q
        a1 = angle.d[:, None, None]
        a2 = angle.dd[:, None, None]
        return RotJet(R, a1 * P, a2 * P + a1**2 * Q)

    def times_const(self, C: np.ndarray) -> RotJet:
        """``self @ C`` for a constant rotation C (3, 3)."""
        return RotJet(self.R @ C, self.dR @ C, self.ddR @ C)

    def rotate(self, axis: str, angle: Jet) -> RotJet:
        """``self @ elementary(axis, angle)`` computed column-wise (the fast path of the kinematic chain)."""
        k = _AXES[axis]
        i, j = (k + 1) % 3, (k + 2) % 3
        c, s = np.cos(angle.v)[:, None], np.sin(angle.v)[:, None]
        a1, a2 = angle.d[:, None], angle.dd[:, None]

        def times_e(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """X·E and X·dE/dθ."""
            XE = X.copy()
            XE[:, :, i] = c * X[:, :, i] + s * X[:, :, j]
            XE[:, :, j] = -s * X[:, :, i] + c * X[:, :, j]
            XP = np.zeros_like(X)
            XP[:, :, i] = XE[:, :, j]
            XP[:, :, j] = -XE[:, :, i]
            return XE, XP

        AE, AP = times_e(self.R)
        dE, dP = times_e(self.dR)
        ddE, _ = times_e(self.ddR)
        AQ = -AE
        AQ[:, :, k] = 0.0
        a1m, a2m = a1[:, :, None], a2[:, :, None]
        return RotJet(AE, dE + a1m * AP, ddE + 2.0 * a1m * dP + a2m * AP + a1m**2 * AQ)

    def __matmul__(self, o: RotJet) -> RotJet:
        return RotJet(self.R @ o.R, self.dR @ o.R + self.R @ o.dR,
                      self.ddR @ o.R + 2.0 * (self.dR @ o.dR) + self.R @ o.ddR)

    def apply(self, x: VecJet) -> VecJet:
        """The vector signal R(t) x(t) with its derivatives."""
        mv = np.einsum
        return VecJet(mv("nij,nj->ni", self.R, x.v),
                      mv("nij,nj->ni", self.dR, x.v) + mv("nij,nj->ni", self.R, x.d),
                      mv("nij,nj->ni", self.ddR, x.v) + 2.0 * mv("nij,nj->ni", self.dR, x.d)
                      + mv("nij,nj->ni", self.R, x.dd))

    def body_rate(self) -> np.ndarray:
        """ω_b (N, 3) rad/s from [ω_b×] = Rᵀ dR/dt (antisymmetric part, exact up to rounding)."""
        W = np.swapaxes(self.R, 1, 2) @ self.dR
        return 0.5 * np.column_stack([W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0], W[:, 1, 0] - W[:, 0, 1]])
