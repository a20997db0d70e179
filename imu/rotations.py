"""Small SO(3) helpers shared by the smoother and the filter (vectorised over leading axes).

Quaternions are Hamilton, scalar first [w, x, y, z]; ``R_nb`` maps b to n (see :mod:`imu`).
"""

from __future__ import annotations

import numpy as np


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
