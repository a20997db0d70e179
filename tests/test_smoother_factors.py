"""Custom factors of the smoother: analytic Jacobians vs central differences of the whitened error on
``values.retract`` (as gtsam's factorTesting.h), and the Bayes-net covariance recursion vs gtsam.Marginals."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import B, H, M, S, X

from smoother.factors import (
    displacement_factor,
    mag_factor,
    mag_scale_error_func,
    numerical_jacobians,
    scale_bias_between_factor,
)
from smoother.graph import gravity_error_func
from smoother.kinematics import scale_to_bias
from smoother.solve import bayes_net_covariances


def _random_pose(rng: np.random.Generator) -> gtsam.Pose3:
    return gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3)), rng.normal(size=3) * 3)


def _analytic(factor: gtsam.NonlinearFactor, values: gtsam.Values) -> list[np.ndarray]:
    A, _ = factor.linearize(values).jacobian()
    dims = [int(values.zeroVectors().at(k).shape[0]) for k in factor.keys()]
    offs = np.cumsum([0, *dims])
    return [A[:, offs[i] : offs[i + 1]] for i in range(len(dims))]


def _check(factor: gtsam.NonlinearFactor, values: gtsam.Values) -> None:
    for Ja, Jn in zip(_analytic(factor, values), numerical_jacobians(factor, values, eps=1e-6)):
        np.testing.assert_allclose(Ja, Jn, atol=1e-6, rtol=1e-5)


def _mag_values(rng: np.random.Generator, with_h: bool) -> tuple[gtsam.Values, list[int]]:
    """A random pose X(0), field M(3) and (with_h) hard iron H(0), with the magnetometer factor's keys."""
    v = gtsam.Values()
    v.insert(X(0), _random_pose(rng))
    v.insert(M(3), rng.normal(size=3) * 30)
    keys = [X(0), M(3)]
    if with_h:
        v.insert(H(0), rng.normal(size=3) * 10)
        keys.append(H(0))
    return v, keys


@pytest.mark.parametrize("with_h", [False, True])
@pytest.mark.parametrize("with_dR", [False, True])
def test_mag_factor_jacobians(with_h: bool, with_dR: bool) -> None:
    rng = np.random.default_rng(1)
    v, keys = _mag_values(rng, with_h)
    dR = gtsam.Rot3.Expmap(rng.normal(size=3) * 0.3).matrix() if with_dR else None
    f = mag_factor(keys, rng.normal(size=3) * 30, gtsam.noiseModel.Isotropic.Sigma(3, 0.7), dR)
    _check(f, v)
    # and the error itself: zero at a consistent reading
    R = v.atPose3(X(0)).rotation().matrix()
    z = (np.eye(3) if dR is None else dR).T @ R.T @ v.atPoint3(M(3)) + (v.atPoint3(H(0)) if with_h else 0.0)
    f0 = mag_factor(keys, z, gtsam.noiseModel.Isotropic.Sigma(3, 0.7), dR)
    assert np.abs(f0.unwhitenedError(v)).max() < 1e-9


@pytest.mark.parametrize("with_h", [False, True])
@pytest.mark.parametrize("n_s", [3, 6])
def test_mag_scale_factor_jacobians(with_h: bool, n_s: int) -> None:
    """The magnetometer factor whose reading rotation follows the keyframe gyro bias and S (keys X, M, (H), B,
    S): analytic vs numerical Jacobians away from the linearisation point (φ ≠ 0), and at b = b0, S = 0 it is
    :func:`mag_factor` exactly."""
    rng = np.random.default_rng(4)
    v, keys = _mag_values(rng, with_h)
    b0 = rng.normal(size=3) * 0.02
    v.insert(B(0), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.1, b0 + rng.normal(size=3) * 0.05))
    v.insert(S(0), rng.normal(size=n_s) * 0.05)
    dR = gtsam.Rot3.Expmap(rng.normal(size=3) * 0.3).matrix()
    Jb, Js = rng.normal(size=(3, 3)) * 0.3, rng.normal(size=(3, n_s)) * 0.5
    noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.7)
    z = rng.normal(size=3) * 30
    f = gtsam.CustomFactor(noise, [*keys, B(0), S(0)], mag_scale_error_func(z, dR, Jb, Js, b0, with_h))
    _check(f, v)
    v0 = gtsam.Values(v)
    v0.update(B(0), gtsam.imuBias.ConstantBias(np.zeros(3), b0))
    v0.update(S(0), np.zeros(n_s))
    np.testing.assert_allclose(f.unwhitenedError(v0), mag_factor(keys, z, noise, dR).unwhitenedError(v0), atol=1e-12)


def test_displacement_factor_jacobians() -> None:
    rng = np.random.default_rng(2)
    v = gtsam.Values()
    v.insert(X(0), _random_pose(rng))
    v.insert(X(5), _random_pose(rng))
    f = displacement_factor(X(0), X(5), gtsam.noiseModel.Isotropic.Sigma(3, 4.0))
    _check(f, v)
    np.testing.assert_allclose(f.unwhitenedError(v), v.atPose3(X(5)).translation() - v.atPose3(X(0)).translation())


def test_gravity_factor_jacobians() -> None:
    rng = np.random.default_rng(3)
    v = gtsam.Values()
    v.insert(X(0), _random_pose(rng))
    v.insert(B(0), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.05))
    f_b = rng.normal(size=3) + np.array([0.0, 0.0, 9.8])
    f = gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(3, 0.2), [X(0), B(0)], gravity_error_func(f_b, 9.80665))
    _check(f, v)


def test_gravity_factor_zero_at_rest() -> None:
    """A device at rest reads f_b = R_nbᵀ [0, 0, g] + b_a: the residual vanishes."""
    rng = np.random.default_rng(4)
    pose = _random_pose(rng)
    ba = np.array([0.1, -0.2, 0.05])
    f_b = pose.rotation().matrix().T @ np.array([0, 0, 9.80665]) + ba
    v = gtsam.Values()
    v.insert(X(0), pose)
    v.insert(B(0), gtsam.imuBias.ConstantBias(ba, np.zeros(3)))
    f = gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(3, 0.2), [X(0), B(0)], gravity_error_func(f_b, 9.80665))
    assert np.abs(f.unwhitenedError(v)).max() < 1e-12


def test_bayes_net_covariances_match_marginals() -> None:
    """The Takahashi recursion on a time-ordered QR Bayes net equals gtsam.Marginals on a chain with a global."""
    rng = np.random.default_rng(6)
    g = gtsam.NonlinearFactorGraph()
    v = gtsam.Values()
    n = 8
    for i in range(n):
        v.insert(X(i), rng.normal(size=3))
        g.add(gtsam.PriorFactorPoint3(X(i), rng.normal(size=3), gtsam.noiseModel.Isotropic.Sigma(3, 1.0 + i)))
        if i:
            g.add(
                gtsam.BetweenFactorPoint3(
                    X(i - 1), X(i), rng.normal(size=3), gtsam.noiseModel.Diagonal.Sigmas([0.1, 0.2, 0.3])
                )
            )
    v.insert(H(0), np.zeros(3))
    for i in range(n):
        g.add(gtsam.BetweenFactorPoint3(X(i), H(0), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 2.0)))
    lin = g.linearize(v)
    bn = lin.eliminateSequential(gtsam.Ordering([X(i) for i in range(n)] + [H(0)]), gtsam.EliminateQR)
    blocks = bayes_net_covariances(bn)
    m = gtsam.Marginals(g, v)
    for key in [X(i) for i in range(n)] + [H(0)]:
        np.testing.assert_allclose(blocks[(int(key), int(key))], m.marginalCovariance(key), atol=1e-10)
    np.testing.assert_allclose(
        blocks[(int(X(0)), int(X(1)))], m.jointMarginalCovariance([X(0), X(1)]).at(X(0), X(1)), atol=1e-10
    )
    # the bulk read-out: the same blocks as one at a time, either key order, zeros for a pair without a clique
    xs = [int(X(i)) for i in range(n)]
    hs = [int(H(0))] * n
    st = blocks.stack(xs, xs, 3, 3)
    assert all(np.array_equal(st[i], blocks[(xs[i], xs[i])]) for i in range(n))
    fwd, rev = blocks.stack(xs, hs, 3, 3), blocks.stack(hs, xs, 3, 3)
    assert all(np.array_equal(fwd[i], blocks[(xs[i], hs[i])]) for i in range(n))
    assert np.array_equal(rev, fwd.transpose(0, 2, 1))
    assert (int(X(0)), int(X(5))) not in blocks
    assert not blocks.stack([int(X(0))], [int(X(5))], 3, 3).any()


def test_scale_bias_between_factor_jacobians() -> None:
    rng = np.random.default_rng(7)
    v = gtsam.Values()
    v.insert(B(0), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.05))
    v.insert(B(1), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.05))
    v.insert(S(0), rng.normal(size=3) * 0.02)
    dA = rng.normal(size=(3, 3))
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.r_[np.full(3, 1e-3), np.full(3, 4e-5)])
    f = scale_bias_between_factor(B(0), B(1), S(0), dA, noise)
    _check(f, v)
    e = f.unwhitenedError(v)
    db = v.atConstantBias(B(1)).vector() - v.atConstantBias(B(0)).vector()
    np.testing.assert_allclose(e, db - np.r_[np.zeros(3), dA @ v.atVector(S(0))], atol=1e-12)


def _rot_chain(w: np.ndarray, dt: float) -> np.ndarray:
    R = np.eye(3)
    for wk in w:
        R = R @ gtsam.Rot3.Expmap(wk * dt).matrix()
    return R


def test_scale_to_bias_matches_the_rotation_to_first_order() -> None:
    """A scale correction δ (rate = g − b − δ⊙g) and the bias b + A δ give the same preintegrated rotation to
    first order (the rotation error left is second order: < 1e-3 of the uncorrected one)."""
    rng = np.random.default_rng(8)
    n, dt = 100, 0.005
    t = np.arange(n) * dt
    g = np.c_[2.0 * np.sin(3 * t + 1), 1.5 * np.cos(5 * t), 3.0 + np.sin(2 * t)] + rng.normal(size=(n, 3)) * 0.1
    b = np.array([0.03, -0.05, 0.02])
    gk = np.vstack([g, g[-1]])  # one extra sample: the keyframe at the interval's end
    dtk = np.r_[np.full(n, dt), 0.0]
    A = scale_to_bias(gk - b, gk, dtk, np.array([0, n]), np.array([True]))[0]
    delta = np.array([2e-4, -3e-4, 1e-4])
    R_scale = _rot_chain(g - b - delta * g, dt)
    R_bias = _rot_chain(g - b - A @ delta, dt)
    R_none = _rot_chain(g - b, dt)
    err_eq = np.linalg.norm(gtsam.Rot3.Logmap(gtsam.Rot3(R_scale.T @ R_bias)))
    err_none = np.linalg.norm(gtsam.Rot3.Logmap(gtsam.Rot3(R_scale.T @ R_none)))
    assert err_none > 1e-4
    assert err_eq < 1e-3 * err_none


@pytest.mark.parametrize("n_s", [6, 9])
def test_scale_bias_between_factor_jacobians_with_misalignment(n_s: int) -> None:
    """The same factor with dA (3, n_s): scale + misalignment parameters."""
    rng = np.random.default_rng(9 + n_s)
    v = gtsam.Values()
    v.insert(B(0), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.05))
    v.insert(B(1), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.05))
    v.insert(S(0), rng.normal(size=n_s) * 0.02)
    dA = rng.normal(size=(3, n_s))
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.r_[np.full(3, 1e-3), np.full(3, 4e-5)])
    f = scale_bias_between_factor(B(0), B(1), S(0), dA, noise)
    _check(f, v)
    e = f.unwhitenedError(v)
    db = v.atConstantBias(B(1)).vector() - v.atConstantBias(B(0)).vector()
    np.testing.assert_allclose(e, db - np.r_[np.zeros(3), dA @ v.atVector(S(0))], atol=1e-12)
    with pytest.raises(ValueError, match="dA must be"):
        scale_bias_between_factor(B(0), B(1), S(0), np.zeros(6), noise)


@pytest.mark.parametrize("n_s", [3, 6, 9])
def test_gyro_matrix_parameters_round_trip_and_jacobian(n_s: int) -> None:
    from smoother.kinematics import gyro_matrix, gyro_matrix_params, rate_jacobian

    rng = np.random.default_rng(20 + n_s)
    p = rng.normal(size=n_s) * 0.01
    D = gyro_matrix(p)
    np.testing.assert_allclose(gyro_matrix_params(D, n_s), p, atol=1e-15)
    if n_s == 6:
        np.testing.assert_allclose(D, D.T)
    g = rng.normal(size=(5, 3))
    G = rate_jacobian(g, n_s)
    np.testing.assert_allclose(np.einsum("nij,j->ni", G, p), g @ D.T, atol=1e-15)


@pytest.mark.parametrize("n_s", [6, 9])
def test_misalignment_to_bias_matches_the_rotation_to_first_order(n_s: int) -> None:
    """A gyro-matrix correction δ (rate = g − b − D(δ) g, off-diagonals included) and the bias b + A δ give the
    same preintegrated rotation to first order (< 1e-3 of the uncorrected rotation error)."""
    from smoother.kinematics import gyro_matrix

    rng = np.random.default_rng(30 + n_s)
    n, dt = 100, 0.005
    t = np.arange(n) * dt
    g = np.c_[2.0 * np.sin(3 * t + 1), 1.5 * np.cos(5 * t), 3.0 + np.sin(2 * t)] + rng.normal(size=(n, 3)) * 0.1
    b = np.array([0.03, -0.05, 0.02])
    gk = np.vstack([g, g[-1]])
    dtk = np.r_[np.full(n, dt), 0.0]
    A = scale_to_bias(gk - b, gk, dtk, np.array([0, n]), np.array([True]), n_params=n_s)[0]
    assert A.shape == (3, n_s)
    delta = np.zeros(n_s)
    delta[3:] = rng.normal(size=n_s - 3) * 3e-4  # misalignment only: the scale part is tested above
    R_mis = _rot_chain(g - b - g @ gyro_matrix(delta).T, dt)
    R_bias = _rot_chain(g - b - A @ delta, dt)
    R_none = _rot_chain(g - b, dt)
    err_eq = np.linalg.norm(gtsam.Rot3.Logmap(gtsam.Rot3(R_mis.T @ R_bias)))
    err_none = np.linalg.norm(gtsam.Rot3.Logmap(gtsam.Rot3(R_mis.T @ R_none)))
    assert err_none > 1e-4
    assert err_eq < 1e-3 * err_none


@pytest.mark.parametrize(("field", "value"), [("gyro_misalignment_prior", 0.0), ("gyro_misalignment_prior", -0.01)])
def test_bad_misalignment_params_name_the_setting(field: str, value: object) -> None:
    from smoother import SmootherParams
    from smoother.errors import SmootherError

    with pytest.raises(SmootherError, match=field):
        SmootherParams(**{field: value})  # type: ignore[arg-type]


@pytest.mark.parametrize("n_s", [3, 6])
def test_scale_coupled_gravity_and_link_jacobians(n_s: int) -> None:
    """The gravity factor with the accelerometer share C of a gyro-matrix correction (keys X, B, S) and the
    bias link with dA (6, n_s) = [C; A] differences: analytic Jacobians vs central differences."""
    from smoother.factors import gravity_scale_error_func

    rng = np.random.default_rng(20 + n_s)
    v = gtsam.Values()
    v.insert(X(0), _random_pose(rng))
    v.insert(B(0), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.05))
    v.insert(B(1), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.05))
    v.insert(S(0), rng.normal(size=n_s) * 0.02)
    C = rng.normal(size=(3, n_s)) * 2.0
    f_b = rng.normal(size=3) + np.array([0.0, 0.0, 9.8])
    fg = gtsam.CustomFactor(
        gtsam.noiseModel.Isotropic.Sigma(3, 0.2), [X(0), B(0), S(0)], gravity_scale_error_func(f_b, 9.80665, C)
    )
    _check(fg, v)
    # e = Rᵀ up − (f − (b_a − C S))
    R = v.atPose3(X(0)).rotation().matrix()
    ba_true = v.atConstantBias(B(0)).accelerometer() - C @ v.atVector(S(0))
    np.testing.assert_allclose(fg.unwhitenedError(v), R.T @ [0, 0, 9.80665] - (f_b - ba_true), atol=1e-12)
    dA6 = rng.normal(size=(6, n_s))
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.r_[np.full(3, 1e-3), np.full(3, 4e-5)])
    fl = scale_bias_between_factor(B(0), B(1), S(0), dA6, noise)
    _check(fl, v)
    db = v.atConstantBias(B(1)).vector() - v.atConstantBias(B(0)).vector()
    np.testing.assert_allclose(fl.unwhitenedError(v), db - dA6 @ v.atVector(S(0)), atol=1e-12)
