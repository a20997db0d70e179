"""Compiled speed-only kernels against the numpy / Python arithmetic they replace (session 4c).

The rotation and quaternion kernels must be bit-identical to the numpy formulas (the smoother's and the QSMF
detector's results are compared bit for bit before/after); the 3 × 3 products that replaced BLAS calls agree
to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest


def _numpy_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    u = q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + q[:, :1] * t + np.cross(u, t)


@pytest.mark.parametrize("module", ["smoother.kinematics", "imu.detect.field"])
def test_rotate_kernel_matches_numpy(module: str) -> None:
    """The compiled rotation against numpy's, to rounding: 1e-12 absolute on vectors of |v| up to ~150 (a few
    ulps; the compiled order of operations may differ by numba/LLVM version)."""
    import importlib

    rotate = importlib.import_module(module).rotate
    rng = np.random.default_rng(11)
    q = rng.normal(size=(5000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = rng.normal(size=(5000, 3)) * 30.0
    np.testing.assert_allclose(rotate(q, v), _numpy_rotate(q, v), rtol=0, atol=1e-12)
    # non-contiguous inputs take the same path
    np.testing.assert_allclose(rotate(q[::2], v[::2]), _numpy_rotate(q[::2], v[::2]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("module", ["smoother.kinematics", "imu.detect.field"])
def test_rotate_broadcasts_one_vector(module: str) -> None:
    import importlib

    rotate = importlib.import_module(module).rotate
    rng = np.random.default_rng(12)
    q = rng.normal(size=(7, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = np.array([20.0, 0.0, -40.0])
    np.testing.assert_allclose(rotate(q, v), _numpy_rotate(q, v), rtol=0, atol=1e-12)  # |v| = 45: a few ulps


def test_complementary_attitude_matches_a_python_step() -> None:
    """Without any accelerometer pull (τ huge) the complementary filter is gyro integration from its TRIAD
    start: compare with the quaternion product written out in numpy."""
    from smoother.kinematics import complementary_attitude

    rng = np.random.default_rng(13)
    n = 400
    w = rng.normal(size=(n, 3)) * 0.7
    dt = np.full(n, 0.005)
    f = np.tile([0.0, 0.0, 9.81], (n, 1))
    q = complementary_attitude(w, dt, f, None, tau_s=1e12, update_hz=1e-6)
    ref = np.empty_like(q)
    ref[0] = q[0]
    for k in range(n - 1):
        p = w[k] * dt[k]
        th = np.sqrt(p[0] ** 2 + p[1] ** 2 + p[2] ** 2)
        e = np.r_[np.cos(0.5 * th), np.sin(0.5 * th) / th * p]
        a = ref[k]
        r = np.array(
            [
                a[0] * e[0] - a[1] * e[1] - a[2] * e[2] - a[3] * e[3],
                a[0] * e[1] + a[1] * e[0] + a[2] * e[3] - a[3] * e[2],
                a[0] * e[2] - a[1] * e[3] + a[2] * e[0] + a[3] * e[1],
                a[0] * e[3] + a[1] * e[2] - a[2] * e[1] + a[3] * e[0],
            ]
        )
        ref[k + 1] = r / np.sqrt(np.sum(r * r))
    np.testing.assert_allclose(q, ref, rtol=0, atol=1e-14)


@pytest.mark.parametrize("theta", [[0.3, -1.2, 0.7], [1e-8, 2e-8, -1e-8], [2.0, 0.1, -0.4]])
def test_jr_mul_and_mm3_match_the_matrix_forms(theta: list[float]) -> None:
    from smoother.preintegrate import _jr, _jr_mul, _mm3

    rng = np.random.default_rng(14)
    v = rng.normal(size=3)
    np.testing.assert_allclose(_jr_mul(*theta, v), _jr(*theta) @ v, rtol=0, atol=1e-15)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    out = np.empty((3, 3))
    _mm3(A, B, out)
    np.testing.assert_allclose(out, A @ B, rtol=0, atol=1e-14)


def test_norm_drift_splits_match_the_python_loop() -> None:
    from imu.detect.qsmf import _norm_drift_splits

    rng = np.random.default_rng(15)
    n = 3000
    sm = np.cumsum(rng.normal(size=n)) * 0.3 + 45.0
    good = rng.uniform(size=n) > 0.2
    w, tol = 25, 1.5
    ref = []
    ssum, cnt = 0.0, 0
    for i in range(n):
        if not good[i]:
            continue
        if cnt >= w and abs(sm[i] - ssum / cnt) > tol:
            ref.append(i)
            ssum, cnt = 0.0, 0
        ssum += sm[i]
        cnt += 1
    got = _norm_drift_splits(good, sm, w, tol).tolist()
    assert len(ref) > 5  # the walk drifts: the test sees splits
    assert got == ref


def test_bias_readout_in_bulk_matches_per_key() -> None:
    import gtsam
    from gtsam.symbol_shorthand import B, X

    from smoother.prepare import biases as _biases

    rng = np.random.default_rng(16)
    v = gtsam.Values()
    b = rng.normal(size=(30, 6))
    for i in range(30):
        v.insert(B(i), gtsam.imuBias.ConstantBias(b[i, :3], b[i, 3:]))
        v.insert(X(i), gtsam.Pose3())
    assert np.array_equal(_biases(v, 30), b)
    assert np.array_equal(_biases(v, 12), b[:12])


@pytest.mark.parametrize("scale", [0.0, 3e-9, 4e-7, 1e-3, 0.3, 2.0])
def test_jr_exp_matches_jr_and_step(scale: float) -> None:
    """The accelerometer share's fused J_r / Exp (one sin, one cos) against the two kernels it replaced, across
    both small-angle branches (|φ|² < 1e-16, < 1e-12) and large angles: to 1e-14 absolute (entries of order 1;
    a few ulps)."""
    from smoother.preintegrate import _jr_exp_into, _jr_into, _step

    rng = np.random.default_rng(21)
    for phi in rng.normal(size=(50, 3)) * scale:
        J0, E0 = np.empty((3, 3)), np.eye(3)
        _jr_into(J0, *phi)
        _step(E0, *phi)
        J1, E1 = np.empty((3, 3)), np.empty((3, 3))
        _jr_exp_into(J1, E1, *phi)
        np.testing.assert_allclose(J1, J0, rtol=0, atol=1e-14)
        np.testing.assert_allclose(E1, E0, rtol=0, atol=1e-14)


def test_unit_quat_dcm_matches_the_normalised_quaternion_dcm() -> None:
    """The rate sums' allocation-free DCM of q / |q| against ``_quat_to_dcm1(q / sqrt(q @ q))`` (compiled, as the
    kernel computed it before): to 1e-15 absolute (DCM entries are at most 1; a few ulps — the two forms round
    differently on some numba/LLVM versions, e.g. numba 0.68.1 / llvmlite 0.50 / numpy 2.4.6)."""
    import numba

    from smoother.kinematics import _quat_to_dcm1
    from smoother.preintegrate import _unit_quat_dcm_into

    @numba.njit
    def old(q: np.ndarray) -> np.ndarray:
        return _quat_to_dcm1(q / np.sqrt(q @ q))

    rng = np.random.default_rng(22)
    R = np.empty((3, 3))
    for q in rng.normal(size=(2000, 4)) * rng.uniform(0.5, 2.0, size=(2000, 1)):
        _unit_quat_dcm_into(R, *q)
        np.testing.assert_allclose(R, old(np.ascontiguousarray(q)), rtol=0, atol=1e-15)
