"""Magnetic field vs gyro rotation: the body-frame model shared by the QSMF detector and the time-offset search.

A field constant in the navigation frame, seen in the body frame through a constant hard-iron offset ``h`` (µT)
and a gyro with bias ``b`` (rad/s), obeys

    d(m − h)/dt = −(ω − b) × (m − h)    =>    dm/dt + ω × m = ω × h − m × b − (b × h)

which is linear in ``x = (h, b, c = b × h)`` (the constraint on ``c`` is relaxed). :func:`fit_field_model`
solves it by iteratively re-weighted least squares (Huber) so the periods where the field changes in ``n`` (the
residual is then the field's own change) do not pull the fit. The gyro is integrated over each magnetometer
central-difference interval so the rotation and the field difference cover the same time. The normal equations
are BLAS products over the stacked (3, 9) rows (the earlier ``einsum`` form agrees to ~1e-14).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imu._jit import numba
from imu.errors import ImuError
from imu.recording import Recording
from imu.rotations import quat_step_into, skew


@dataclass(frozen=True)
class FieldFit:
    """Result of :func:`fit_field_model`.

    ``hard_iron_uT`` (3,) constant offset in b; ``gyro_bias_rad_s`` (3,) the gyro bias the field rotation implies
    (a by-product; good to a few tenths of a deg/s on a walk); ``residual_uT_s`` robust RMS of the residual
    (µT/s); ``n_used`` samples used; ``cond`` condition number of the weighted normal matrix (large: poorly
    excited, e.g. little rotation); ``mag_offset_ns`` the magnetometer time offset the fit was evaluated at.
    """

    hard_iron_uT: np.ndarray
    gyro_bias_rad_s: np.ndarray
    residual_uT_s: float
    n_used: int
    cond: float
    mag_offset_ns: int = 0


#: The ``meta.extra`` key under which a reader records the device's own hard-iron estimate (3,) µT, frame b
#: (e.g. Sensor Logger's uncalibrated-magnetometer bias columns).
DEVICE_HARD_IRON_KEY = "mag_hard_iron_uT"


def device_hard_iron_uT(rec: Recording) -> np.ndarray | None:
    """The device's own hard-iron estimate (3,) µT that the reader recorded (:data:`DEVICE_HARD_IRON_KEY`), or
    None. The three hard-iron sources of gyroref: this one (the OS's calibration), :func:`fit_field_model` (the
    field's rotation over the log: detectors and filter) and :func:`sphere_fit` (the smoother's starting value)."""
    return rec.meta.vector(DEVICE_HARD_IRON_KEY)


def sphere_fit(mag_uT: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares sphere through the magnetometer readings (N, 3) µT: (centre = hard iron (3,), radius,
    conditioning 0..1 = smallest / largest spread of the readings' directions; low = poorly determined)."""
    m = np.asarray(mag_uT, dtype=np.float64)
    if len(m) < 10:
        return np.zeros(3), float("nan"), 0.0
    A = np.column_stack([2.0 * m, np.ones(len(m))])
    y = np.sum(m * m, axis=1)
    sol, *_ = np.linalg.lstsq(A, y, rcond=None)
    h = sol[:3]
    r2 = sol[3] + h @ h
    r = float(np.sqrt(r2)) if r2 > 0 else float("nan")
    d = m - h
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    ev = np.linalg.eigvalsh(np.cov(d.T))
    cond = float(np.sqrt(max(ev[0], 0.0) / max(ev[-1], 1e-12)))
    return h, r, cond


def block_indices(k: int, max_samples: int, block: int = 500) -> np.ndarray | None:
    """Indices of up to ``max_samples`` of ``k`` samples as evenly spaced blocks of ``block`` consecutive ones
    (None: use all). Keeps long logs cheap while every block still sees local rotation."""
    if k <= max_samples:
        return None
    nb = max(1, max_samples // block)
    starts = np.linspace(0, k - block, nb).astype(np.int64)
    return (starts[:, None] + np.arange(block)[None, :]).ravel()


def gyro_angle_integral(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative integral of the gyro (trapezoid) at gyro times: (t_ns (N,), theta (N, 3) rad)."""
    t = rec.gyro.t_ns
    w = np.ascontiguousarray(rec.gyro.values, dtype=np.float64)
    ts = (t - t[0]) * 1e-9
    return t, _angle_cumsum(np.ascontiguousarray(ts, dtype=np.float64), w)


@numba.njit(cache=True)
def _angle_cumsum(ts, w):  # pragma: no cover - numba
    """theta (N, 3): 0, then the running sum of 0.5 (w_k + w_{k-1}) (ts_k − ts_{k-1}) — numpy's
    ``cumsum(vstack([0, 0.5 * (w[1:] + w[:-1]) * diff(ts)]))`` in one pass (the same operations in the same
    order: bit-identical, ``tests/test_detect_time_offset.py``)."""
    n = w.shape[0]
    th = np.empty((n, 3))
    if n == 0:
        return th
    th[0, 0] = 0.0
    th[0, 1] = 0.0
    th[0, 2] = 0.0
    for k in range(1, n):
        dt = ts[k] - ts[k - 1]
        for j in range(3):
            th[k, j] = th[k - 1, j] + 0.5 * (w[k, j] + w[k - 1, j]) * dt
    return th


def _mag_pairs(rec: Recording, mag_offset_ns: int, theta: tuple[np.ndarray, np.ndarray] | None = None,
               max_dt_s: float = 0.2, max_samples: int | None = None, min_pairs: int = 0,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Central differences of the field and the mean gyro over the same interval: (m (K,3), dm/dt, ω).

    ``max_samples``: at most this many of the usable intervals (:func:`block_indices`; only those are
    computed); fewer than ``min_pairs`` usable intervals raise :class:`ImuError`."""
    if rec.mag is None:
        raise ImuError(f"{rec.meta.source or 'recording'}: no magnetometer stream")
    tg, th = theta if theta is not None else gyro_angle_integral(rec)
    tm = rec.mag.t_ns.astype(np.int64) + int(mag_offset_ns)
    m = rec.mag.values
    if len(tm) < 3:
        raise ImuError(f"{rec.mag.source or 'mag'}: fewer than 3 magnetometer samples")
    t_lo, t_hi = tm[:-2], tm[2:]
    dt = (t_hi - t_lo) * 1e-9
    ok = np.flatnonzero((t_lo >= tg[0]) & (t_hi <= tg[-1]) & (dt > 0) & (dt < max_dt_s))
    if ok.size < min_pairs:
        raise ImuError(f"{rec.meta.source or 'recording'}: only {ok.size} usable magnetometer intervals "
                       "overlap the gyro; cannot fit the field model")
    sel = None if max_samples is None else block_indices(ok.size, max_samples)
    if sel is not None:
        ok = ok[sel]
    # every quantity below is elementwise per interval: computing the used ones only changes nothing
    t_lo, t_hi, dt = t_lo[ok], t_hi[ok], dt[ok]
    rel = (tg - tg[0]).astype(np.float64)
    a = np.column_stack([np.interp((t_lo - tg[0]).astype(np.float64), rel, th[:, j]) for j in range(3)])
    b = np.column_stack([np.interp((t_hi - tg[0]).astype(np.float64), rel, th[:, j]) for j in range(3)])
    w = (b - a) / dt[:, None]
    dm = (m[2:][ok] - m[:-2][ok]) / dt[:, None]
    return m[1:-1][ok], dm, w


def _design(m: np.ndarray, w: np.ndarray) -> np.ndarray:
    k = m.shape[0]
    A = np.zeros((k, 3, 9))
    A[:, :, 0:3] = skew(w)
    A[:, :, 3:6] = -skew(m)
    A[:, :, 6:9] = -np.eye(3)
    return A


def _solve_irls(m: np.ndarray, dm: np.ndarray, w: np.ndarray, iters: int = 6,
                ridge: float = 1e-9) -> tuple[np.ndarray, np.ndarray, float]:
    """Huber IRLS of y = A x; returns (x (9,), per-sample residual norm (K,), cond)."""
    k = m.shape[0]
    A = _design(m, w).reshape(3 * k, 9)  # the K (3, 9) blocks stacked: the sums over samples are BLAS products
    y = dm + np.cross(w, m)
    wt = np.ones(k)
    x = np.zeros(9)
    cond = np.inf
    for _ in range(iters):
        sw = np.repeat(np.sqrt(wt), 3)
        Aw = A * sw[:, None]
        yw = y.reshape(3 * k) * sw
        N = Aw.T @ Aw
        rhs = Aw.T @ yw
        scale = np.trace(N) / 9.0
        N = N + ridge * scale * np.eye(9)
        cond = float(np.linalg.cond(N))
        x = np.linalg.solve(N, rhs)
        r = np.linalg.norm(y - (A @ x).reshape(k, 3), axis=1)
        s = 1.4826 * np.median(r) + 1e-12
        c = 1.5 * s
        wt = np.where(r <= c, 1.0, c / np.maximum(r, 1e-300))
    return x, r, cond


def fit_field_model(rec: Recording, mag_offset_ns: int = 0, max_samples: int = 30_000,
                    theta: tuple[np.ndarray, np.ndarray] | None = None) -> FieldFit:
    """Fit hard-iron and gyro bias to the field-rotation model (module docstring) with the magnetometer shifted
    by ``mag_offset_ns`` (added to its timestamps); at most ``max_samples`` magnetometer intervals are used
    (evenly spaced blocks). ``theta``: :func:`gyro_angle_integral` of ``rec`` when the caller has it. Raises
    :class:`ImuError` without a magnetometer."""
    m, dm, w = _mag_pairs(rec, mag_offset_ns, theta, max_samples=max_samples, min_pairs=20)
    x, r, cond = _solve_irls(m, dm, w)
    return FieldFit(hard_iron_uT=x[0:3].copy(), gyro_bias_rad_s=x[3:6].copy(),
                    residual_uT_s=float(1.4826 * np.median(r)), n_used=int(m.shape[0]), cond=cond,
                    mag_offset_ns=int(mag_offset_ns))


# --- attitude by gyro integration -----------------------------------------------------------------------------

@numba.njit(cache=True)
def _integrate_quat(w, dt):  # pragma: no cover - numba
    """q_0k (N, 4) [w,x,y,z]: body attitude at sample k relative to sample 0, gyro w (N,3) rad/s, dt (N-1,) s
    (zero-order hold on the mean of consecutive samples)."""
    n = w.shape[0]
    q = np.empty((n, 4))
    q[0, 0] = 1.0
    q[0, 1] = 0.0
    q[0, 2] = 0.0
    q[0, 3] = 0.0
    for k in range(1, n):
        wx = 0.5 * (w[k, 0] + w[k - 1, 0]) * dt[k - 1]
        wy = 0.5 * (w[k, 1] + w[k - 1, 1]) * dt[k - 1]
        wz = 0.5 * (w[k, 2] + w[k - 1, 2]) * dt[k - 1]
        quat_step_into(q[k - 1], wx, wy, wz, q[k])
    return q


def integrate_gyro(t_ns: np.ndarray, gyro_rad_s: np.ndarray, bias_rad_s: np.ndarray | None = None) -> np.ndarray:
    """Attitude relative to the first sample, q_0k (N, 4) [w,x,y,z], from the gyro minus ``bias_rad_s``."""
    w = np.array(gyro_rad_s, dtype=np.float64, order="C")
    if bias_rad_s is not None:
        w -= np.asarray(bias_rad_s, dtype=np.float64)[None, :]
    dt = np.diff(np.asarray(t_ns, dtype=np.int64)) * 1e-9
    return _integrate_quat(w, np.require(dt, requirements=["C", "W"]))


def interp_quat(t_src: np.ndarray, q: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Normalised linear interpolation of unit quaternions (consecutive, same hemisphere) at ``t_query``
    (held at the ends); ``t_src`` (N,) int64 increasing."""
    t_src = np.asarray(t_src, np.int64)
    tq = np.asarray(t_query, np.int64)
    j = np.clip(np.searchsorted(t_src, tq, side="right"), 1, t_src.size - 1) if t_src.size > 1 else None
    if j is None:
        return np.repeat(q[:1], tq.size, axis=0)
    t0 = t_src[j - 1]
    span = (t_src[j] - t0).astype(np.float64)
    a = np.clip((tq - t0).astype(np.float64) / span, 0.0, 1.0)[:, None]
    qq = q[j - 1] * (1.0 - a) + q[j] * a
    return qq / np.linalg.norm(qq, axis=1, keepdims=True)


@numba.njit(cache=True)
def _rotate(q, v):  # pragma: no cover - numba
    # the numpy path's arithmetic (cross products as numpy computes them), in scalars: bit-identical
    n = q.shape[0]
    out = np.empty((n, 3))
    for k in range(n):
        w, u0, u1, u2 = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
        v0, v1, v2 = v[k, 0], v[k, 1], v[k, 2]
        t0 = 2.0 * (u1 * v2 - u2 * v1)
        t1 = 2.0 * (u2 * v0 - u0 * v2)
        t2 = 2.0 * (u0 * v1 - u1 * v0)
        out[k, 0] = v0 + w * t0 + (u1 * t2 - u2 * t1)
        out[k, 1] = v1 + w * t1 + (u2 * t0 - u0 * t2)
        out[k, 2] = v2 + w * t2 + (u0 * t1 - u1 * t0)
    return out


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q) @ v for quaternions (K, 4) [w,x,y,z] and vectors (K, 3)."""
    q = np.asarray(q)
    v = np.asarray(v)
    if q.ndim == 2 and v.ndim == 2 and q.shape[0] == v.shape[0] and q.shape[1] == 4 and v.shape[1] == 3:
        return _rotate(np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(v, dtype=np.float64))
    qv = q[:, 1:]
    t = 2.0 * np.cross(qv, v)
    return v + q[:, :1] * t + np.cross(qv, t)
