"""Helpers for the simulator tests: quaternion algebra, attitude integration, Allan deviation."""

from __future__ import annotations

from typing import Any

import numpy as np


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternion arrays (..., 4) [w, x, y, z]."""
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)


def rk4_increments(w: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Attitude increments over sample pairs [t_2k, t_2k+2] by classical RK4 on q̇ = ½ q ⊗ [0, ω] (ω from the
    samples at the ends and the midpoint sample; exact for the linear ODE up to O(h⁵)), started at identity.
    Returns (K, 4)."""
    w0, w1, w2 = w[0:-2:2], w[1:-1:2], w[2::2]
    h = (t_s[2::2] - t_s[0:-2:2])[:, None]
    k = len(w0)
    q = np.zeros((k, 4))
    q[:, 0] = 1.0

    def f(qq: np.ndarray, ww: np.ndarray) -> np.ndarray:
        return 0.5 * qmul(qq, np.column_stack([np.zeros(k), ww]))

    k1 = f(q, w0)
    k2 = f(q + h / 2 * k1, w1)
    k3 = f(q + h / 2 * k2, w1)
    k4 = f(q + h * k3, w2)
    dq = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return dq / np.linalg.norm(dq, axis=1, keepdims=True)


def prefix_products(q0: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """[q0, q0⊗dq0, q0⊗dq0⊗dq1, ...] by a Hillis–Steele scan (associative, vectorised)."""
    x = dq.copy()
    d = 1
    while d < len(x):
        x[d:] = qmul(x[:-d], x[d:])
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        d *= 2
    return np.vstack([q0[None], qmul(np.broadcast_to(q0, x.shape), x)])


def angle_between(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions (N, 4)."""
    dot = np.abs(np.sum(qa * qb, axis=1))
    return 2.0 * np.arccos(np.clip(dot, -1.0, 1.0))


def allan_deviation(x: np.ndarray, rate_hz: float, tau_s: float) -> np.ndarray:
    """Overlapping Allan deviation (per column) of a rate signal x (N, k) at averaging time tau."""
    m = round(tau_s * rate_hz)
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)]) / rate_hz  # integrated signal
    d = c[2 * m:] - 2 * c[m:-m] + c[:-2 * m]
    return np.sqrt(np.mean(d**2, axis=0) / (2 * tau_s**2))



def bias_errors(rec: Any, tr: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per output epoch of a filter Track ``tr`` on the simulated ``rec``: time (s), gyro-bias error against the
    simulated truth and the reported σ (deg/s)."""
    from imu.columns import BIAS, SIGMA, T_NS

    tb = tr.table
    t = (tb[T_NS].to_numpy() - rec.t0_ns) * 1e-9
    gb = rec.truth.gyro_bias
    tt = (gb.t_ns - rec.t0_ns) * 1e-9
    truth = np.column_stack([np.interp(t, tt, gb.values[:, j]) for j in range(3)])
    return t, np.degrees(tb[list(BIAS)].to_numpy() - truth), np.degrees(tb[list(SIGMA)].to_numpy())
