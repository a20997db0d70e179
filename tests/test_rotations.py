"""imu.rotations: the numpy and numba SO(3)/quaternion helpers against scipy's Rotation, each other, and the
Jacobians by central differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imu.rotations import (
    dcm_to_quat,
    exp_so3,
    log_so3,
    log_so3_1,
    quat_dcm_into,
    quat_exp1,
    quat_mul1,
    quat_step_into,
    quat_to_dcm,
    quat_to_dcm1,
    right_jacobian_inv_so3,
    right_jacobian_so3,
    skew,
    unit_quat_dcm_into,
)


def _rotvecs(seed: int) -> np.ndarray:
    """Rotation vectors of every size the kernels branch on: tiny (series), ordinary, up to 3 rad."""
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.r_[1e-13, 1e-9, 1e-7, 1e-4, rng.uniform(0.01, 3.0, 36)]
    return axes * angles[:, None]


def _quats(seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(40, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_skew_is_the_cross_product() -> None:
    rng = np.random.default_rng(1)
    v, u = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", skew(v), u), np.cross(v, u), rtol=0, atol=1e-15)


def test_exp_log_match_scipy() -> None:
    phi = _rotvecs(2)
    np.testing.assert_allclose(exp_so3(phi), Rotation.from_rotvec(phi).as_matrix(), rtol=0, atol=1e-14)
    R = Rotation.from_rotvec(phi).as_matrix()
    np.testing.assert_allclose(log_so3(R), phi, rtol=0, atol=1e-12)
    for Ri, p in zip(R, phi):
        np.testing.assert_allclose(log_so3_1(Ri), p, rtol=0, atol=1e-12)


def test_log_near_pi_returns_a_rotation_of_angle_pi() -> None:
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R = Rotation.from_rotvec(axis * (np.pi - 1e-9)).as_matrix()
    for w in (log_so3(R), log_so3_1(R)):
        assert np.linalg.norm(w) == pytest.approx(np.pi, abs=1e-6)
        np.testing.assert_allclose(abs(w @ axis), np.pi, atol=1e-6)  # the axis, either sign
        np.testing.assert_allclose(Rotation.from_rotvec(w).as_matrix(), R, atol=1e-6)


def test_quaternion_dcm_conversions_match_scipy() -> None:
    q = _quats(3)
    want = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(quat_to_dcm(q), want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(quat_to_dcm(3.0 * q), want, rtol=0, atol=1e-15)  # normalises
    R = np.empty((3, 3))
    for qi, Ri in zip(q, want):
        np.testing.assert_allclose(quat_to_dcm1(qi), Ri, rtol=0, atol=1e-15)
        quat_dcm_into(R, *qi)
        np.testing.assert_allclose(R, Ri, rtol=0, atol=1e-15)
        unit_quat_dcm_into(R, *(2.5 * qi))
        np.testing.assert_allclose(R, Ri, rtol=0, atol=1e-15)
    canon = np.where(q[:, :1] < 0, -q, q)  # w >= 0
    np.testing.assert_allclose(dcm_to_quat(want), canon, rtol=0, atol=1e-14)


def test_quaternion_product_exp_and_step_match_scipy() -> None:
    q, r, phi = _quats(4), _quats(5), _rotvecs(6)
    for a, b, p in zip(q, r, phi):
        ab = quat_mul1(a, b)
        want = (Rotation.from_quat(a, scalar_first=True) * Rotation.from_quat(b, scalar_first=True)).as_matrix()
        np.testing.assert_allclose(quat_to_dcm(ab), want, rtol=0, atol=1e-14)
        e = quat_exp1(p)
        np.testing.assert_allclose(quat_to_dcm(e), Rotation.from_rotvec(p).as_matrix(), rtol=0, atol=1e-14)
        out = np.empty(4)
        quat_step_into(a, p[0], p[1], p[2], out)
        step = quat_mul1(a, e)
        np.testing.assert_allclose(out, step / np.linalg.norm(step), rtol=0, atol=1e-15)
        assert np.linalg.norm(out) == pytest.approx(1.0, abs=1e-15)


def _central(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """d f / d x (3, 3) by central differences."""
    cols = []
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.column_stack(cols)


def test_right_jacobian_and_its_inverse_by_central_differences() -> None:
    for phi in _rotvecs(7)[1:]:  # 1e-13: below the differences' step
        R = exp_so3(phi)
        Jr = right_jacobian_so3(phi)
        # Exp(φ + δ) = Exp(φ) Exp(J_r δ): J_r = d Log(Exp(φ)ᵀ Exp(φ + δ)) / dδ at δ = 0
        num = _central(lambda x, R=R: log_so3(R.T @ exp_so3(x)), phi)
        np.testing.assert_allclose(Jr, num, rtol=0, atol=1e-8)
        if np.linalg.norm(phi) < 2.9:  # J_r⁻¹ grows without bound towards π
            Jinv = right_jacobian_inv_so3(phi)
            num_inv = _central(lambda d, R=R: log_so3(R @ exp_so3(d)), np.zeros(3))
            np.testing.assert_allclose(Jinv, num_inv, rtol=0, atol=1e-7)
            np.testing.assert_allclose(Jinv @ Jr, np.eye(3), rtol=0, atol=1e-12)
    # vectorised over leading axes as the other helpers
    phi = _rotvecs(8)
    np.testing.assert_allclose(right_jacobian_so3(phi)[5], right_jacobian_so3(phi[5]), rtol=0, atol=0)
