"""The smoother's custom factors (``gtsam.CustomFactor``), each with analytic Jacobians that
``tests/test_smoother_factors.py`` checks against central differences of the whitened error.

Key conventions: ``X(i)`` Pose3 (R_nb, p_n), ``V(i)`` velocity (n), ``B(i)`` imuBias.ConstantBias,
``M(k)`` the unknown magnetic field (µT, frame n) of QSMF period k, ``H(0)`` the hard-iron offset (µT, frame b).
Pose3 tangent order is gtsam's: [rotation (3), translation (3)].
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gtsam
import numpy as np

ErrorFunc = Callable[[Any, gtsam.Values, Any], np.ndarray]


def skew3(v: np.ndarray) -> np.ndarray:
    """[v×] (3, 3) of one 3-vector (the hot path of the factor callbacks; imu.rotations.skew is vectorised)."""
    a, b, c = v.tolist()
    return np.array((0.0, -c, b, c, 0.0, -a, -b, a, 0.0)).reshape(3, 3)


def mag_error_func(z_b_uT: np.ndarray, dR_ib: np.ndarray | None = None, with_hard_iron: bool = True) -> ErrorFunc:
    """Error of a magnetometer reading ``z_b_uT`` (3,) in a QSMF period:

    e = ΔRᵀ R_nbᵀ m_n + h_b − z_b   (µT)

    keys: [X(i), M(k)] or [X(i), M(k), H]. ``dR_ib`` (3, 3) = rotation from the keyframe's body frame to the
    reading's body frame at its time (gyro-integrated, held fixed), identity when the reading is at the keyframe.
    """
    z = np.asarray(z_b_uT, dtype=np.float64).copy()
    dRt = np.eye(3) if dR_ib is None else np.asarray(dR_ib, dtype=np.float64).T.copy()
    eye3 = np.eye(3)  # gtsam copies the Jacobians, so constant blocks are shared between calls

    def error(this: Any, values: gtsam.Values, H: Any) -> np.ndarray:
        keys = this.keys()
        R = values.atPose3(keys[0]).rotation().matrix()
        u = R.T @ values.atPoint3(keys[1])
        pred = dRt @ u
        if with_hard_iron:
            pred += values.atPoint3(keys[2])
        if H is not None:
            J = np.zeros((3, 6))
            J[:, :3] = dRt @ skew3(u)
            H[0] = J
            H[1] = dRt @ R.T
            if with_hard_iron:
                H[2] = eye3
        return pred - z

    return error


def mag_scale_error_func(
    z_b_uT: np.ndarray,
    dR_ib: np.ndarray,
    J_b: np.ndarray,
    J_s: np.ndarray,
    b_g0: np.ndarray,
    with_hard_iron: bool = True,
) -> ErrorFunc:
    """:func:`mag_error_func` when the reading's rotation ΔR (keyframe body → reading body, gyro-integrated at
    the keyframe gyro bias ``b_g0`` (3,) rad/s and S = 0) follows the keyframe's gyro bias and the joint gyro-
    matrix correction S to first order: ΔR(b, S) = ΔR Exp(φ), φ = J_b (b_g − b_g0) + J_s S
    (:func:`smoother.preintegrate.reading_rotation_jacobians`; ``J_b`` (3, 3), ``J_s`` (3, n_s)), and

    e = ΔR(b, S)ᵀ R_nbᵀ m_n + h_b − z_b   (µT)

    keys: [X(i), M(k), B(i), S] or [X(i), M(k), H, B(i), S]."""
    z = np.asarray(z_b_uT, dtype=np.float64).copy()
    dRt = np.asarray(dR_ib, dtype=np.float64).T.copy()
    Jb = np.asarray(J_b, dtype=np.float64).copy()
    Js = np.asarray(J_s, dtype=np.float64).copy()
    b0 = np.asarray(b_g0, dtype=np.float64).copy()
    eye3 = np.eye(3)
    o = 1 if with_hard_iron else 0

    def error(this: Any, values: gtsam.Values, H: Any) -> np.ndarray:
        keys = this.keys()
        R = values.atPose3(keys[0]).rotation().matrix()
        bg = values.atConstantBias(keys[2 + o]).gyroscope()
        phi = Jb @ (bg - b0) + Js @ values.atVector(keys[3 + o])
        Rt = gtsam.Rot3.Expmap(-phi).matrix() @ dRt  # ΔR(φ)ᵀ = Exp(−φ) ΔRᵀ
        u = R.T @ values.atPoint3(keys[1])
        v = Rt @ u
        pred = v + values.atPoint3(keys[2]) if with_hard_iron else v
        if H is not None:
            J = np.zeros((3, 6))
            J[:, :3] = Rt @ skew3(u)
            H[0] = J
            H[1] = Rt @ R.T
            if with_hard_iron:
                H[2] = eye3
            Aphi = skew3(v) @ gtsam.Rot3.ExpmapDerivative(phi)  # ∂e/∂φ = [v×] J_r(φ)
            JB = np.zeros((3, 6))
            JB[:, 3:] = Aphi @ Jb
            H[2 + o] = JB
            H[3 + o] = Aphi @ Js
        return pred - z

    return error


def gravity_error_func(f_b: np.ndarray, g: float) -> ErrorFunc:
    """Tightly coupled accelerometer residual (METHOD.md eqs. 6–8), keys [X(i), B(i)]:

    e = R_nbᵀ [0, 0, g] − (f̄_b − b_a)   (m/s²)

    ``f_b`` (3,) stride-mean specific force in the keyframe body frame (gyro-rotated samples of one stride).
    """
    f = np.asarray(f_b, dtype=np.float64).copy()
    up = np.array([0.0, 0.0, g])
    J1 = np.zeros((3, 6))  # constant; gtsam copies the Jacobians
    J1[:, :3] = np.eye(3)

    def error(this: Any, values: gtsam.Values, Hs: Any) -> np.ndarray:
        keys = this.keys()
        R = values.atPose3(keys[0]).rotation().matrix()
        ba = values.atConstantBias(keys[1]).accelerometer()
        u = R.T @ up
        if Hs is not None:
            J0 = np.zeros((3, 6))
            J0[:, :3] = skew3(u)
            Hs[0] = J0
            Hs[1] = J1
        return u - (f - ba)

    return error


def gravity_scale_error_func(f_b: np.ndarray, g: float, C: np.ndarray) -> ErrorFunc:
    """:func:`gravity_error_func` when ``B(i)`` is the effective bias of a joint gyro-matrix estimate ``S``:
    the true accelerometer bias is b_a − C S, so keys [X(i), B(i), S] and

    e = R_nbᵀ [0, 0, g] − (f̄_b − (b_a − C S))   (m/s²)

    with ``C`` (3, n_s) the keyframe's accelerometer share (:func:`smoother.preintegrate.accel_scale_map`)."""
    base = gravity_error_func(f_b, g)
    C = np.asarray(C, dtype=np.float64).copy()
    mC = -C

    def error(this: Any, values: gtsam.Values, H: Any) -> np.ndarray:
        keys = this.keys()
        e = base(this, values, H)
        if H is not None:
            H[2] = mC
        return e - C @ values.atVector(keys[2])

    return error


def displacement_error_func() -> ErrorFunc:
    """Error of a pseudo-position displacement bound: e = p_j − p_i (m, frame n); keys [X(i), X(j)]."""

    def error(this: Any, values: gtsam.Values, H: Any) -> np.ndarray:
        keys = this.keys()
        pi = values.atPose3(keys[0])
        pj = values.atPose3(keys[1])
        if H is not None:
            Ji = np.zeros((3, 6))
            Ji[:, 3:] = -pi.rotation().matrix()
            Jj = np.zeros((3, 6))
            Jj[:, 3:] = pj.rotation().matrix()
            H[0] = Ji
            H[1] = Jj
        return pj.translation() - pi.translation()

    return error


def mag_factor(
    keys: list[int], z_b_uT: np.ndarray, noise: gtsam.noiseModel.Base, dR_ib: np.ndarray | None = None
) -> gtsam.CustomFactor:
    """A :func:`mag_error_func` factor (3 keys = with hard iron)."""
    return gtsam.CustomFactor(noise, keys, mag_error_func(z_b_uT, dR_ib, with_hard_iron=len(keys) == 3))


def displacement_factor(key_i: int, key_j: int, noise: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """A :func:`displacement_error_func` factor."""
    return gtsam.CustomFactor(noise, [key_i, key_j], displacement_error_func())


def numerical_jacobians(factor: Any, values: gtsam.Values, eps: float = 1e-6) -> list[np.ndarray]:
    """Central differences of the whitened error on ``values.retract`` (as gtsam's factorTesting.h), one
    (dim_error, dim_key) matrix per key of ``factor``."""
    zero = values.zeroVectors()
    out = []
    for key in factor.keys():
        dim = int(zero.at(key).shape[0])
        J = np.zeros((factor.dim(), dim))
        for d in range(dim):
            step = np.zeros(dim)
            step[d] = eps
            J[:, d] = (
                factor.whitenedError(_retract_one(values, zero, key, step))
                - factor.whitenedError(_retract_one(values, zero, key, -step))
            ) / (2 * eps)
        out.append(J)
    return out


def _retract_one(values: gtsam.Values, zero: gtsam.VectorValues, key: int, delta: np.ndarray) -> gtsam.Values:
    vv = gtsam.VectorValues()
    for k in values.keys():
        vv.insert(k, delta if k == key else zero.at(k))
    return values.retract(vv)


def scale_bias_between_error_func(dA: np.ndarray) -> ErrorFunc:
    """Bias random-walk link when a gyro scale-factor (and misalignment) correction ``S`` (n_s,) is estimated
    jointly; keys [B(i), B(j), S]:

    e = (b_j − b_i) − [(C_j − C_i) S; (A_j − A_i) S]   ([m/s², rad/s])

    ``B(i)`` is the *effective* bias of interval i (the bias the preintegration sees): true bias + [C_i; A_i] S,
    with A_i (3, n_s) the interval's gyro-matrix-to-gyro-bias map (:func:`smoother.kinematics.scale_to_bias`: the
    same end rotation) and C_i (3, n_s) the accelerometer-bias share that gives the same Δv
    (:func:`smoother.preintegrate.accel_scale_map`); n_s = 3 scale, 6 or 9 with misalignment. ``dA`` is
    (6, n_s) = [C_j − C_i; A_j − A_i], or (3, n_s) = A_j − A_i alone (C = 0). The true bias is then a random walk.
    """
    dA = np.asarray(dA, dtype=np.float64).copy()
    if dA.ndim != 2 or dA.shape[0] not in (3, 6):
        raise ValueError(f"scale_bias_between_error_func: dA must be (3, n_s) or (6, n_s), got shape {dA.shape}")
    if dA.shape[0] == 3:
        dA = np.vstack([np.zeros((3, dA.shape[1])), dA])
    Hs = -dA
    eye = np.eye(6)

    def error(this: Any, values: gtsam.Values, H: Any) -> np.ndarray:
        keys = this.keys()
        bi = values.atConstantBias(keys[0]).vector()
        bj = values.atConstantBias(keys[1]).vector()
        s = values.atVector(keys[2])
        if H is not None:
            H[0] = -eye
            H[1] = eye
            H[2] = Hs
        return bj - bi - dA @ s

    return error


def scale_bias_between_factor(
    key_i: int, key_j: int, key_s: int, dA: np.ndarray, noise: gtsam.noiseModel.Base
) -> gtsam.CustomFactor:
    """A :func:`scale_bias_between_error_func` factor."""
    return gtsam.CustomFactor(noise, [key_i, key_j, key_s], scale_bias_between_error_func(dA))
