"""The SO(3) / quaternion helpers of gyroref, once: the simulator, readers, smoother and filter import them.

Conventions: quaternions are Hamilton, scalar first [w, x, y, z]; ``R_nb`` maps b to n (see :mod:`imu`);
rotation vectors in rad; ``Exp``/``Log`` are the SO(3) exponential and logarithm, ``[v×]`` the skew matrix.

Two flavours of the same maths:

- vectorised numpy over leading axes (for Python code): :func:`skew`, :func:`exp_so3`, :func:`log_so3`,
  :func:`right_jacobian_so3`, :func:`right_jacobian_inv_so3`, :func:`quat_to_dcm`, :func:`dcm_to_quat`,
  :func:`triad`;
- single-rotation numba kernels for compiled inner loops (callable from other ``@numba.njit`` code; scalar
  arithmetic, no temporaries): :func:`quat_dcm_into`, :func:`quat_to_dcm1`, :func:`unit_quat_dcm_into`,
  :func:`quat_mul1`, :func:`quat_exp1`, :func:`quat_step_into`, :func:`log_so3_1`.

``tests/test_rotations.py`` checks both against :class:`scipy.spatial.transform.Rotation` and each other, and the
Jacobians by central differences.
"""

from __future__ import annotations

import numpy as np

from imu._jit import numba


def skew(v: np.ndarray) -> np.ndarray:
    """[v×] for v of shape (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [np.stack([z, -v[..., 2], v[..., 1]], -1),
         np.stack([v[..., 2], z, -v[..., 0]], -1),
         np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix exp([phi×]) for rotation vectors (..., 3) (rad) -> (..., 3, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    th = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = skew(phi)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    return np.eye(3) + a * K + b * (K @ K)


def right_jacobian_so3(phi: np.ndarray) -> np.ndarray:
    """J_r(φ) (..., 3, 3) of rotation vectors (..., 3): Exp(φ + δ) ≈ Exp(φ) Exp(J_r(φ) δ) for small δ;
    J_r = I − (1 − cos θ)/θ² [φ×] + (θ − sin θ)/θ³ [φ×]² (series below θ² = 1e-12)."""
    phi = np.asarray(phi, dtype=np.float64)
    th2 = np.sum(phi * phi, axis=-1)[..., None, None]
    th = np.sqrt(th2)
    small = th2 < 1e-12
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th2))
    c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / np.where(small, 1.0, th2 * th))
    K = skew(phi)
    return np.eye(3) - a * K + c * (K @ K)


def right_jacobian_inv_so3(phi: np.ndarray) -> np.ndarray:
    """J_r(φ)⁻¹ (..., 3, 3): Log(Exp(φ) Exp(δ)) ≈ φ + J_r(φ)⁻¹ δ;
    J_r⁻¹ = I + ½ [φ×] + (1/θ² − (1 + cos θ)/(2 θ sin θ)) [φ×]² (series below θ² = 1e-12; |θ| < π)."""
    phi = np.asarray(phi, dtype=np.float64)
    th2 = np.sum(phi * phi, axis=-1)[..., None, None]
    th = np.sqrt(th2)
    small = th2 < 1e-12
    ths = np.where(small, 1.0, th)
    d = np.where(small, 1.0 / 12.0 + th2 / 720.0,
                 1.0 / np.where(small, 1.0, th2) - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths)))
    K = skew(phi)
    return np.eye(3) + 0.5 * K + d * (K @ K)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) of rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=np.float64)
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.sin(th)
    small = th < 1e-6
    f = np.where(small, 0.5 + th**2 / 12.0, th / (2.0 * np.where(small, 1.0, s)))
    out = f[..., None] * w
    near_pi = th > np.pi - 1e-4
    if np.any(near_pi):
        for idx in zip(*np.nonzero(np.atleast_1d(near_pi)), strict=False):
            Ri = R[idx] if R.ndim > 2 else R
            k = int(np.argmax(np.diag(Ri)))
            col = Ri[:, k] + np.eye(3)[k]
            axis = col / np.linalg.norm(col)
            val = axis * np.pi
            if R.ndim > 2:
                out[idx] = val
            else:
                out = val
    return out


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """R (..., 3, 3) of unit quaternions [w, x, y, z] (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def dcm_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions [w, x, y, z] (..., 4) with w >= 0 of rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R, axis1=-2, axis2=-1)
    m = np.stack([tr, R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]], -1)
    k = np.argmax(m, axis=-1)
    q = np.empty((*R.shape[:-2], 4))
    r00, r11, r22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    cand = [
        np.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1),
        np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + r00 - r11 - r22, R[..., 0, 1] + R[..., 1, 0],
                  R[..., 0, 2] + R[..., 2, 0]], -1),
        np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - r00 + r11 - r22,
                  R[..., 1, 2] + R[..., 2, 1]], -1),
        np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1],
                  1 - r00 - r11 + r22], -1),
    ]
    for i in range(4):
        q = np.where((k == i)[..., None], cand[i], q) if i else np.where((k == 0)[..., None], cand[0], q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def triad(f_b: np.ndarray, m_b: np.ndarray | None = None) -> np.ndarray:
    """Attitude R_nb (ENU) from specific force f_b (at rest +g up) and optionally a magnetic field m_b.

    With no field (or a field parallel to gravity) the heading is zero: the body y axis projected on the
    horizontal points north (METHOD.md eq. 12).
    """
    f_b = np.asarray(f_b, dtype=np.float64)
    up_b = f_b / np.linalg.norm(f_b)
    ref = None
    if m_b is not None:
        mh = np.asarray(m_b, dtype=np.float64) - np.dot(m_b, up_b) * up_b
        if float(np.linalg.norm(mh)) > 1e-6 * max(float(np.linalg.norm(m_b)), 1e-12):
            ref = mh / np.linalg.norm(mh)
    if ref is None:
        y = np.array([0.0, 1.0, 0.0]) - up_b[1] * up_b
        if np.linalg.norm(y) < 1e-6:
            y = np.array([0.0, 0.0, 1.0]) - up_b[2] * up_b
        ref = y / np.linalg.norm(y)
    north_b = ref
    east_b = np.cross(north_b, up_b)
    R_bn = np.column_stack([east_b, north_b, up_b])
    return R_bn.T


# --- single-rotation numba kernels ------------------------------------------------------------------------------

@numba.njit(cache=True)
def quat_dcm_into(R: np.ndarray, w: float, x: float, y: float, z: float) -> None:  # pragma: no cover - numba
    """R (3, 3) ← the DCM R_nb of the unit quaternion (w, x, y, z), in place (no allocation)."""
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@numba.njit(cache=True)
def quat_to_dcm1(q: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """R (3, 3) of one unit quaternion (4,) (:func:`quat_dcm_into` into a new array)."""
    R = np.empty((3, 3))
    quat_dcm_into(R, q[0], q[1], q[2], q[3])
    return R


@numba.njit(cache=True)
def unit_quat_dcm_into(R: np.ndarray, w: float, x: float, y: float, z: float) -> None:  # pragma: no cover - numba
    """R ← the DCM of the normalised quaternion (w, x, y, z)/|q| (:func:`quat_dcm_into` of q / |q|)."""
    nq = np.sqrt(w * w + x * x + y * y + z * z)
    quat_dcm_into(R, w / nq, x / nq, y / nq, z / nq)


@numba.njit(cache=True)
def quat_mul1(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """The Hamilton product a ⊗ b (4,) of two quaternions (4,)."""
    out = np.empty(4)
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return out


@numba.njit(cache=True)
def quat_exp1(phi: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """The unit quaternion (4,) of the rotation vector ``phi`` (3,) rad: [cos(θ/2), sin(θ/2) φ/θ]
    ([1, φ/2] below θ = 1e-12)."""
    th = np.sqrt(phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2)
    out = np.empty(4)
    if th < 1e-12:
        out[0] = 1.0
        out[1:] = 0.5 * phi
    else:
        s = np.sin(0.5 * th) / th
        out[0] = np.cos(0.5 * th)
        out[1:] = s * phi
    return out


@numba.njit(cache=True)
def quat_step_into(a: np.ndarray, p0: float, p1: float, p2: float, out: np.ndarray) -> None:  # pragma: no cover
    """out (4,) ← the normalised a ⊗ Exp((p0, p1, p2)): one attitude step by a body rotation vector (rad),
    the arithmetic of ``quat_mul1(a, quat_exp1(p))`` in scalars (no allocation); ``out`` may be ``a``."""
    th = np.sqrt(p0**2 + p1**2 + p2**2)
    if th < 1e-12:
        e0, e1, e2, e3 = 1.0, 0.5 * p0, 0.5 * p1, 0.5 * p2
    else:
        s = np.sin(0.5 * th) / th
        e0, e1, e2, e3 = np.cos(0.5 * th), s * p0, s * p1, s * p2
    a0, a1, a2, a3 = a[0], a[1], a[2], a[3]
    r0 = a0 * e0 - a1 * e1 - a2 * e2 - a3 * e3
    r1 = a0 * e1 + a1 * e0 + a2 * e3 - a3 * e2
    r2 = a0 * e2 - a1 * e3 + a2 * e0 + a3 * e1
    r3 = a0 * e3 + a1 * e2 - a2 * e1 + a3 * e0
    nrm = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    out[0] = r0 / nrm
    out[1] = r1 / nrm
    out[2] = r2 / nrm
    out[3] = r3 / nrm


@numba.njit(cache=True)
def log_so3_1(R: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """Log(R) (3,) rad of one rotation matrix (3, 3): θ/(2 sin θ) · vee(R − Rᵀ), ½ vee(R − Rᵀ) below θ = 1e-6;
    within sin θ < 1e-6 of π, θ times the axis from R's largest diagonal column (either sign of a π rotation)."""
    c = (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0
    c = min(1.0, max(-1.0, c))
    th = np.arccos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-6:
        return 0.5 * w
    s = np.sin(th)
    if s < 1e-6:
        k = np.argmax(np.array([R[0, 0], R[1, 1], R[2, 2]]))
        col = R[:, k].copy()
        col[k] += 1.0
        return col / np.sqrt(np.sum(col * col)) * th
    return th / (2.0 * s) * w
