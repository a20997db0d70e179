"""The EKF's math as it runs: the compiled transition blocks and measurement rows (filter.events, filter.kernel_steps,
filter.kernel_adapt, filter.kernel_linalg, called from numpy) against central differences of the compiled
mechanisation and measurement functions, or of the exact models they linearise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from filter import FilterParams, model
from filter.coeffs import coefficients
from filter.events import _corrected_rate, _gyro_step
from filter.kernel_adapt import _clone_reference, _corr_factor, _shrink_floor, _white_drive, _whiteness
from filter.kernel_linalg import _phi_rows, _quat2dcm, _retract, _update
from filter.kernel_steps import (
    _accel_window_rows,
    _capture_sample,
    _mag_relative_rows,
    _position_rows,
    _velocity_rows,
    _zero_rate_rows,
)
from filter.kstate import (
    A_CA,
    A_CAF,
    A_G,
    A_GS,
    A_SG,
    A_SGS,
    F_AW_T,
    IH,
    IL,
    M_CG,
    V_ALAST,
    V_AWFN,
    V_GPREV,
    KState,
    initial_variances,
    new_state,
)
from imu.rotations import dcm_to_quat, exp_so3, log_so3, quat_to_dcm, skew

G = 9.80665
NE = 27
CF = coefficients(FilterParams())


def random_state(rng: np.random.Generator, mis: bool = False) -> np.ndarray:
    """A random nominal state (28,); with ``mis`` gyro misalignment terms of ~1 % (else 0)."""
    x = np.zeros(NE + 1)
    x[0:3] = rng.normal(size=3)
    x[3:6] = rng.normal(size=3)
    x[6:10] = dcm_to_quat(exp_so3(rng.normal(size=3)))
    x[10:13] = rng.normal(0, 0.05, 3)
    x[13:16] = rng.normal(0, 0.3, 3)
    x[16:19] = rng.normal(0, 0.02, 3)
    x[19:22] = rng.normal(0, 0.02, 3)
    if mis:
        x[22:28] = rng.normal(0, 0.01, 6)
    return x


def retract(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """The compiled feedback (filter.kernel_linalg._retract, truth = retract(estimate, error)) on a copy."""
    out = x.copy()
    _retract(out, np.ascontiguousarray(dx, np.float64), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)))
    return out


def local(x: np.ndarray, x_true: np.ndarray) -> np.ndarray:
    """The error (27,) of estimate ``x`` against ``x_true`` (inverse of :func:`retract`): ψ = log(C_true C̃ᵀ)."""
    dx = np.zeros(NE)
    dx[0:6] = x[0:6] - x_true[0:6]
    dx[6:9] = log_so3(quat_to_dcm(x_true[6:10]) @ quat_to_dcm(x[6:10]).T)
    dx[9:] = x[10:] - x_true[10:]
    return dx


def num_jacobian(fun, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences of fun(retract(x, dx)) over the 27 error coordinates."""
    cols = []
    for j in range(NE):
        e = np.zeros(NE)
        e[j] = eps
        cols.append((fun(retract(x, e)) - fun(retract(x, -e))) / (2 * eps))
    return np.column_stack(cols)


def ro(v: np.ndarray) -> np.ndarray:
    """A read-only float64 copy (the type the event functions get a sample as)."""
    a = np.array(v, np.float64)
    a.flags.writeable = False
    return a


def container(x: np.ndarray) -> KState:
    """A fresh state container holding the nominal state ``x`` (28,)."""
    S = new_state(CF, G, 200.0, initial_variances(CF))
    S.x[:NE + 1] = x
    return S


def step(S: KState, g0: np.ndarray, g1: np.ndarray, accel: np.ndarray, dt: float) -> None:
    """One compiled mechanisation step (filter.events._gyro_step) of ``S`` from raw gyro g0 to g1 with ``accel``."""
    S.v[V_GPREV] = g0
    S.v[V_ALAST] = accel
    _gyro_step(S, CF, ro(g1), dt)


def transition(S: KState) -> np.ndarray:
    """Φ (27, 27) = I + Σ F dt from the blocks accumulated in ``S`` (filter.kernel_linalg._phi_rows of I); resets
    them."""
    Phi = np.zeros((NE, NE))
    _phi_rows(np.eye(NE), Phi, S.acc, S.accm, np.ones(NE))
    S.acc[:] = 0.0
    S.accm[:] = 0.0
    return Phi


def mechanise(x: np.ndarray, g0: np.ndarray, g1: np.ndarray, accel: np.ndarray, dt: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """(the nominal state after one step (28,), its Φ (27, 27))."""
    S = container(x)
    step(S, g0, g1, accel, dt)
    return S.x[:NE + 1].copy(), transition(S)


def test_retract_local_roundtrip() -> None:
    rng = np.random.default_rng(1)
    x = random_state(rng, True)
    dx = rng.normal(0, 0.1, NE)
    np.testing.assert_allclose(local(x, retract(x, dx)), dx, atol=1e-12)
    np.testing.assert_allclose(local(x, x), np.zeros(NE), atol=1e-14)


@pytest.mark.parametrize(("seed", "mis"), [(0, False), (1, False), (2, False), (0, True), (1, True), (2, True)])
def test_transition_matches_numerical_derivative(seed: int, mis: bool) -> None:
    """Φ = I + F dt of the compiled step (its accumulated blocks) against central differences of the compiled
    mechanisation (with ``mis``: misalignment terms in the state, whose columns ψ̇ = C_g W(ω̂) δn are checked
    along with the rest)."""
    rng = np.random.default_rng(seed)
    x = random_state(rng, mis)
    g0, g1 = rng.normal(0, 2.0, 3), rng.normal(0, 2.0, 3)
    acc = rng.normal(0, 5.0, 3) + np.array([0, 0, G])
    dt = 0.005
    x1 = mechanise(x, g0, g1, acc, dt)[0]
    # error after one step: estimate and truth integrate the same raw samples
    Phi_num = num_jacobian(lambda xt: local(x1, mechanise(xt, g0, g1, acc, dt)[0]), x)
    Fdt = mechanise(x, g0, g1, acc, dt)[1] - np.eye(NE)
    # the filter uses Phi = I + F dt; the exact step is expm(F dt) up to O(dt^3) and mechanisation details (the
    # third-order terms of the velocity rows on the misalignment columns at 2–4 rad/s: up to 1.14e-6 measured,
    # against second-order terms of 3e-4)
    Phi2 = np.eye(NE) + Fdt + 0.5 * Fdt @ Fdt
    np.testing.assert_allclose(Phi2, Phi_num, atol=1.5e-6)
    # the misalignment columns are really there (2 rad/s × dt is far above the tolerance)
    assert np.abs(Fdt[6:9, 21:27]).max() > 100 * 1e-6
    first = np.eye(NE) + Fdt
    assert np.abs(first - Phi_num).max() < 0.5 * np.abs(Fdt @ Fdt).max() + 1e-6


def test_transition_sensor_errors_are_random_walks() -> None:
    """The sensor-error states (biases, scale factors, misalignment) are random walks: their rows of Φ are I."""
    rng = np.random.default_rng(3)
    x = random_state(rng, mis=True)
    dt = 0.005
    Phi = mechanise(x, rng.normal(size=3), rng.normal(size=3), np.array([0, 0, G]), dt)[1]
    np.testing.assert_array_equal(Phi[9:27, :], np.eye(NE)[9:27, :])
    assert np.abs(Phi[6:9, 9:27]).max() > 0.1 * dt  # while they drive the attitude error


def rows(fn, x: np.ndarray, *args: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ν, H, R) of a compiled measurement-row function at the nominal state ``x``."""
    nu, H, R = np.zeros(3), np.zeros((3, NE)), np.zeros((3, 3))
    fn(x, *args, nu, H, R)
    return nu, H, R


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_measurement_jacobians(seed: int) -> None:
    """Position, velocity and zero rate: H = −∂ν/∂dx (ν = y − h(x̂) with y fixed), by central differences of the
    compiled rows' own ν."""
    rng = np.random.default_rng(seed)
    x = random_state(rng, mis=seed > 1)
    anchor, zr = rng.normal(size=3), rng.normal(0, 0.05, 3) * 20
    cases = {
        "position": (_position_rows, (anchor, 0.3), 0.09),
        "velocity": (_velocity_rows, (1.5,), 2.25),
        "zero_rate": (_zero_rate_rows, (zr, np.int64(20), 1e-6), 1e-6),
    }
    for name, (fn, args, var) in cases.items():
        _, H, R = rows(fn, x, *args)
        H_num = -num_jacobian(lambda xt, fn=fn, args=args: rows(fn, xt, *args)[0], x)
        np.testing.assert_allclose(H, H_num, atol=1e-6 * max(1.0, np.abs(H).max()), err_msg=name)
        assert np.abs(H).max() == 1.0, name
        np.testing.assert_allclose(R, var * np.eye(3), rtol=1e-12, err_msg=name)


def mag_rows(x: np.ndarray, m_ref: np.ndarray, w: np.ndarray, lag: float, h: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """(y_pred (3,), H (3, 34)) of the compiled relative magnetometer rows (filter.kernel_steps._mag_relative_rows)
    at the nominal state ``x`` (28,) with the lag ``lag`` s and residual hard iron ``h`` µT, rate ``w``."""
    xa = np.zeros(IL + 2)
    xa[:NE + 1] = x
    xa[IH + 1:IH + 4] = h
    xa[IL + 1] = lag
    C0 = np.zeros((3, 3))
    _quat2dcm(xa[6:10], C0)
    nu, H, R = np.zeros(3), np.zeros((3, IL + 1)), np.zeros((3, 3))
    s = [np.zeros((3, 3)) for _ in range(3)]
    _mag_relative_rows(xa, C0, np.asarray(m_ref, np.float64), np.zeros(3), np.asarray(w, np.float64), 0.0, 0.0,
                       np.int64(IL), np.int64(IH), np.int64(NE), nu, H, R, s[0], s[1], s[2], np.zeros(3), np.zeros(3))
    return -nu, H  # y = 0: ν = −y_pred


@pytest.mark.parametrize(("seed", "mis", "lag"), [(0, False, 0.0), (1, True, 0.0), (2, True, 0.02)])
def test_relative_mag_jacobian(seed: int, mis: bool, lag: float) -> None:
    """The compiled relative magnetometer rows against central differences of the exact model
    y = exp([ω×] τ) C_nbᵀ (m_ref − δm) + h — the field seen τ = τ̂ − dτ late by a device turning at ω (2–3 rad/s),
    plus the residual hard iron h = ĥ − δh — over the augmented error [dx; δm; δh; dτ]. With τ̂ = 0 the model is
    exact to first order; with τ̂ = 20 ms its L = I + τ̂[ω×] differs from exp by (τ̂ω)²/2, so the tolerance is 1 %
    there."""
    rng = np.random.default_rng(seed)
    x = random_state(rng, mis)
    m_ref = rng.normal(0, 30, 3)
    w = rng.normal(0, 1.0, 3) + 2.0
    h = rng.normal(0, 3.0, 3)
    y, H = mag_rows(x, m_ref, w, lag, h)

    def truth(xt: np.ndarray, dm: np.ndarray, dtau: float, dh: np.ndarray) -> np.ndarray:
        return exp_so3(w * (lag - dtau)) @ quat_to_dcm(xt[6:10]).T @ (m_ref - dm) + h - dh

    z = np.zeros(3)
    tol = 1e-6 if lag == 0 else 1e-2
    np.testing.assert_allclose(y, truth(x, z, 0.0, z), atol=tol * np.abs(y).max())
    H_num = num_jacobian(lambda xt: truth(xt, z, 0.0, z), x)
    np.testing.assert_allclose(H[:, :NE], H_num, atol=tol * max(1.0, np.abs(H).max()))
    eps = 1e-6
    Hm_num = np.column_stack([(truth(x, eps * e, 0.0, z) - truth(x, -eps * e, 0.0, z)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(H[:, NE:NE + 3], Hm_num, atol=tol * np.abs(Hm_num).max())
    Hl_num = (truth(x, z, eps, z) - truth(x, z, -eps, z)) / (2 * eps)
    assert np.abs(H[:, IL]).max() > 10.0  # µT/s: a turning device makes the lag visible
    np.testing.assert_allclose(H[:, IL], Hl_num, atol=max(tol, 0.05 if lag else 0.0) * np.abs(Hl_num).max())
    Hh_num = np.column_stack([(truth(x, z, 0.0, eps * e) - truth(x, z, 0.0, -eps * e)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(Hh_num, -np.eye(3), atol=1e-6)
    np.testing.assert_array_equal(H[:, IH:IH + 3], -np.eye(3))
    # without a rate the lag column vanishes and the ψ columns are C̃ᵀ [m×]
    y0, H0 = mag_rows(x, m_ref, z, lag, z)
    np.testing.assert_array_equal(H0[:, IL], 0.0)
    C = quat_to_dcm(x[6:10])
    np.testing.assert_allclose(H0[:, 6:9], C.T @ skew(m_ref), atol=1e-12 * np.abs(m_ref).max())
    np.testing.assert_allclose(y0, C.T @ m_ref, atol=1e-12 * np.abs(m_ref).max())


def window_rows(S: KState) -> tuple[np.ndarray, np.ndarray]:
    """(y_pred = the window's mean f_n (3,), H (3, 27)) of the compiled window accelerometer rows over the sums
    accumulated in ``S``."""
    nu, H, R = np.zeros(3), np.zeros((3, NE)), np.zeros((3, 3))
    a = S.aw3
    _accel_window_rows(S.v[V_AWFN], a[A_CA], a[A_CAF], a[A_G], a[A_GS], a[A_SG], a[A_SGS], S.awm[0], S.awm[1],
                       S.fs[F_AW_T], G, 0.5, nu, H, R)
    return np.array([0.0, 0.0, G]) - nu, H


@pytest.mark.parametrize("seed", [0, 1])
def test_window_accel_jacobian(seed: int) -> None:
    """The window accelerometer model: the mean of C_k f̂_k over a window whose attitudes C_k = C D_k share one
    ψ error (the truth is retract(x, dx) on every sample), accumulated by the compiled step, differentiated by
    central differences: exact to first order on ψ, the accelerometer bias and scale; nothing on p, v."""
    rng = np.random.default_rng(10 + seed)
    x = random_state(rng)
    D = [exp_so3(rng.normal(0, 0.5, 3)) for _ in range(6)]
    acc = [rng.normal(0, 3.0, 3) + np.array([0, 0, G]) for _ in range(6)]
    dt = 0.02
    zero = np.zeros(3)

    def window(xt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        C = quat_to_dcm(xt[6:10])
        S = container(xt)
        for Dk, ak in zip(D, acc):
            S.x[:NE + 1] = xt
            S.x[6:10] = dcm_to_quat(C @ Dk)
            step(S, zero, zero, ak, dt)
        return window_rows(S)

    y_pred, H = window(x)
    H_num = num_jacobian(lambda xt: window(xt)[0], x)
    cols = np.r_[6:9, 12:15, 18:21]
    np.testing.assert_allclose(H[:, cols], H_num[:, cols], atol=1e-6 * max(1.0, np.abs(H).max()))
    np.testing.assert_allclose(H_num[:, 0:6], 0.0, atol=1e-8)
    np.testing.assert_array_equal(H[:, 0:6], 0.0)
    np.testing.assert_allclose(y_pred @ y_pred, 0.0, atol=1e3 * G**2)  # sanity: a finite mean force


def backward_window(x: np.ndarray, gyro: np.ndarray, acc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The window rows over n steps whose attitudes the gyro (with the state's bias, scale and misalignment)
    integrates back from the end-of-window attitude of ``x``: a gyro-error state moves them."""
    n = len(gyro) - 1
    S = container(x)
    A, Ai, w = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3)
    C = quat_to_dcm(x[6:10])
    Cs = [C]
    for k in range(n, 0, -1):
        _corrected_rate(x, gyro[k - 1], gyro[k], S.mis_r, S.mis_c, A, Ai, np.zeros(3), w)
        C = C @ exp_so3(w * dt).T
        Cs.append(C)
    Cs = Cs[::-1]  # Cs[k] = attitude at sample k
    for k in range(1, n + 1):
        S.x[:NE + 1] = x
        S.x[6:10] = dcm_to_quat(Cs[k - 1])
        step(S, gyro[k - 1], gyro[k], acc[k], dt)
    return window_rows(S)


@pytest.mark.parametrize(("seed", "mis"), [(0, False), (1, False), (0, True), (1, True)])
def test_window_accel_gyro_and_misalignment_columns(seed: int, mis: bool) -> None:
    """The window model's in-window attitude-error dynamics: over a window whose attitudes the gyro integrates
    back from the end state with its bias, scale (and misalignment), the H columns on δb_g, δs_g (and δn_g) from
    the compiled sums match central differences (to the O(dt) of the mid-step sums, 3 % of the largest), and the
    window really is sensitive to them (> 1 m/s² per unit)."""
    rng = np.random.default_rng(20 + seed + 10 * mis)
    x = random_state(rng, mis)
    n, dt = 100, 0.01
    t = np.arange(n + 1) * dt
    gz = 0.3 + (1.5 * np.sin(np.pi * t) if mis else 0 * t)
    gyro = np.column_stack([3.0 * np.sin(2 * np.pi * t), (2.0 if mis else 1.0) * np.cos(2 * np.pi * t), gz])
    acc = rng.normal(0, 3.0, (n + 1, 3)) + np.array([0, 0, G])
    _, H = backward_window(x, gyro, acc, dt)
    H_num = num_jacobian(lambda xt: backward_window(xt, gyro, acc, dt)[0], x)
    for cols in (np.r_[9:12, 15:18], *([np.r_[21:27]] if mis else [])):
        scale = np.abs(H_num[:, cols]).max()
        assert scale > 1.0  # the window really is sensitive to them (m/s² per unit)
        assert np.abs(H[:, cols] - H_num[:, cols]).max() < 0.03 * scale
    cols = np.r_[6:9, 12:15, 18:21]
    np.testing.assert_allclose(H[:, cols], H_num[:, cols], atol=1e-6 * max(1.0, np.abs(H).max()))


def test_misaligned_rate_is_removed() -> None:
    """ω̂ = Â⁻¹ (gyro − b̂) recovers the rate of a gyro = (diag(1 + s) + N) ω + b, and the step's misalignment
    block Σ C_g W(ω̂) dt maps δn to C_g δN ω̂ dt."""
    rng = np.random.default_rng(7)
    x = random_state(rng, mis=True)
    A = np.diag(1.0 + x[16:19])
    A[[0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1]] = x[22:28]
    w = rng.normal(0, 2.0, 3)
    raw = A @ w + x[10:13]
    S = container(x)
    out = np.zeros(3)
    _corrected_rate(x, raw, raw, S.mis_r, S.mis_c, np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3), out)
    np.testing.assert_allclose(out, w, atol=1e-12)
    dn = rng.normal(0, 0.01, 6)
    dN = np.zeros((3, 3))
    dN[[0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1]] = dn
    dt = 0.005
    step(S, raw, raw, np.array([0.0, 0.0, G]), dt)
    np.testing.assert_allclose(S.accm @ dn, S.b33[M_CG] @ dN @ w * dt, atol=1e-15)


def rotate(x: np.ndarray, gyro: np.ndarray, acc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The compiled steps over the gyro samples: (the end state (28,), the product of the steps' Φ (27, 27))."""
    S = container(x)
    Phi = np.eye(NE)
    for k in range(len(gyro) - 1):
        step(S, gyro[k], gyro[k + 1], acc, dt)
        Phi = transition(S) @ Phi
    return S.x[:NE + 1].copy(), Phi


@pytest.mark.parametrize(("seed", "mis"), [(0, False), (1, True), (2, True)])
def test_relative_mag_clone_through_propagation(seed: int, mis: bool) -> None:
    """The clone end to end: a reference field captured at t0 with the estimated attitude, the state propagated by
    the compiled steps over 0.2 s of fast rotation (2–3 rad/s), the field then predicted in b. Its derivative with
    respect to the error at t0 (central differences; truth and estimate integrate the same raw samples) must equal
    H Φ + Hm [m_ref×] E_ψ — the compiled rows composed with the compiled transition and the clone's sensitivity to
    ψ(t0) (filter.kernel_adapt._clone_reference's J), also in the cross-covariance form."""
    rng = np.random.default_rng(seed)
    x0 = random_state(rng, mis)
    m_b0 = rng.normal(0, 30, 3)
    n, dt = 40, 0.005
    gyro = rng.normal(0, 0.3, (n + 1, 3)) + rng.normal(0, 2.5, 3)
    acc = rng.normal(0, 3.0, 3) + np.array([0, 0, G])
    m_ref = quat_to_dcm(x0[6:10]) @ m_b0  # captured at t0 with the estimate
    x1, Phi = rotate(x0, gyro, acc, dt)

    def predicted(dx0: np.ndarray) -> np.ndarray:
        # the true field: the true attitude at t0 times the (noise-free) captured sample
        xt0 = retract(x0, dx0)
        m_true = quat_to_dcm(xt0[6:10]) @ m_b0
        return quat_to_dcm(rotate(xt0, gyro, acc, dt)[0][6:10]).T @ m_true

    eps = 1e-6
    J_num = np.column_stack([(predicted(eps * e) - predicted(-eps * e)) / (2 * eps) for e in np.eye(NE)])
    _, Ha = mag_rows(x1, m_ref, np.zeros(3), 0.0, np.zeros(3))
    H, Hm = Ha[:, :NE], Ha[:, NE:NE + 3]
    E_psi = np.zeros((3, NE))
    E_psi[:, 6:9] = np.eye(3)
    J = H @ Phi + Hm @ (skew(m_ref) @ E_psi)
    scale = np.abs(J_num).max()
    # first-order transition over 40 steps: agreement to 1 % of the largest entry; the bias/scale columns (the
    # gyro integration error the relative update observes) are really there
    assert np.abs(J - J_num).max() < 0.01 * scale
    assert np.abs(J_num[:, 9:12]).max() > 0.05 * np.abs(m_b0).max() * n * dt * 0.5
    # cross-covariance form: the compiled clone rows of P0, propagated (the clone is static), give J P0 Jᵀ
    A = rng.normal(size=(NE, NE))
    P0 = A @ A.T / NE + 0.01 * np.eye(NE)
    Pa = np.zeros((NE + 3, NE + 3))
    Pa[:NE, :NE] = P0
    _clone_reference(Pa, np.int64(NE), m_ref, 0.0, np.zeros((3, 3)), np.int64(-1), np.zeros((3, 3)),
                     np.zeros((3, NE + 3)))
    Phia = np.eye(NE + 3)
    Phia[:NE, :NE] = Phi
    Pa1 = Phia @ Pa @ Phia.T
    np.testing.assert_allclose(Ha[:, :NE + 3] @ Pa1 @ Ha[:, :NE + 3].T, J @ P0 @ J.T, rtol=1e-9, atol=1e-9 * scale**2)


def test_clone_reference_with_hard_iron() -> None:
    """The compiled capture (filter.kernel_steps._capture_sample) and clone (_clone_reference): the map J of the
    reference-field error δm = m̂_ref − m_n on [ψ(t0), δh] by central differences of the capture
    m̂_ref = mean C̃_k (m_k − ĥ) against the truth m_n = C_k (m_k − h) over 5 samples at different attitudes
    (J = [m×] on ψ, −C̄ on δh; ψ taken equal over the capture); and the clone rows J Pa, block J Pa Jᵀ + var I."""
    rng = np.random.default_rng(11)
    x = random_state(rng)
    m_n = rng.normal(0, 30, 3)
    h_true = rng.normal(0, 3, 3)
    Cs = [exp_so3(rng.normal(0, 0.2, 3)) @ quat_to_dcm(x[6:10]) for _ in range(5)]  # estimated capture attitudes
    meas = [C.T @ m_n + h_true for C in Cs]  # noise-free samples seen by the true attitudes (= estimates)

    def capture(dpsi: np.ndarray, dh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # the estimates carry the error ψ (C̃ = (I − [ψ×]) C) and ĥ = h + δh: (m̂_ref, C̄)
        xa = np.zeros(IL + 2)
        xa[:NE + 1] = x
        xa[IH + 1:IH + 4] = h_true + dh
        csum, msum = np.zeros((3, 3)), np.zeros(3)
        for k, (C, m) in enumerate(zip(Cs, meas)):
            xa[6:10] = dcm_to_quat(exp_so3(-dpsi) @ C)
            _capture_sample(xa, ro(m), np.int64(IH), k == 0, np.zeros((3, 3)), csum, msum, np.zeros(3))
        return msum / len(Cs), csum / len(Cs)

    def delta_m(dpsi: np.ndarray, dh: np.ndarray) -> np.ndarray:
        return capture(dpsi, dh)[0] - m_n

    eps = 1e-6
    z = np.zeros(3)
    m_ref, Cbar = capture(z, z)
    n = IH + 3  # [dx; δm; δh]
    J = np.zeros((3, n))
    J[:, 6:9] = np.column_stack([(delta_m(eps * e, z) - delta_m(-eps * e, z)) / (2 * eps) for e in np.eye(3)])
    J[:, IH:IH + 3] = np.column_stack([(delta_m(z, eps * e) - delta_m(z, -eps * e)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(J[:, 6:9], skew(m_ref), atol=1e-6 * np.abs(m_ref).max())
    np.testing.assert_allclose(J[:, IH:IH + 3], -Cbar, atol=1e-6)
    A = rng.normal(size=(n, n))
    Pa = A @ A.T / n
    Pa[NE:NE + 3, :] = 0.0
    Pa[:, NE:NE + 3] = 0.0
    P1 = Pa.copy()
    _clone_reference(P1, np.int64(NE), m_ref, 0.25, np.zeros((3, 3)), np.int64(IH), Cbar, np.zeros((3, n)))
    other = np.r_[0:NE, IH:n]
    JP = J @ Pa
    np.testing.assert_allclose(P1[NE:NE + 3, other], JP[:, other], atol=1e-6 * np.abs(JP).max())
    np.testing.assert_array_equal(P1[other, NE:NE + 3], P1[NE:NE + 3, other].T)
    np.testing.assert_allclose(P1[NE:NE + 3, NE:NE + 3], J @ Pa @ J.T + 0.25 * np.eye(3), rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(P1[other][:, other], Pa[other][:, other])  # the rest untouched


def kalman(x: np.ndarray, P: np.ndarray, nu: np.ndarray, H: np.ndarray, R: np.ndarray, nis_max: float = math.inf,
           bias_max: float = math.inf, step_sigma: float = math.inf) -> tuple[int, np.ndarray, np.ndarray, float]:
    """The compiled update (filter.kernel_linalg._update) on copies: (code, x, P, NIS)."""
    x1, P1, st = x.copy(), P.copy(), np.zeros(6)
    rc = _update(x1, P1, np.asarray(nu, np.float64), np.ascontiguousarray(H), np.asarray(R, np.float64),
                 np.int64(3), nis_max, bias_max, step_sigma, st)
    return int(rc), x1, P1, float(st[0])


def test_kalman_update_information_form() -> None:
    rng = np.random.default_rng(4)
    x = random_state(rng)
    A = rng.normal(size=(NE, NE))
    Pm = A @ A.T / NE + 0.1 * np.eye(NE)
    H = mag_rows(x, np.array([0.0, 20.0, -40.0]), np.zeros(3), 0.0, np.zeros(3))[1][:, :NE]
    R = np.diag([0.5, 0.7, 0.9])
    nu = rng.normal(size=3)
    rc, x1, P1, nis = kalman(x, Pm, nu, H, R)
    assert rc == 0
    info = np.linalg.inv(Pm) + H.T @ np.linalg.inv(R) @ H
    np.testing.assert_allclose(P1, np.linalg.inv(info), rtol=1e-7, atol=1e-10)
    dx = P1 @ H.T @ np.linalg.inv(R) @ nu
    np.testing.assert_allclose(x1, retract(x, dx), rtol=1e-7, atol=1e-10)
    S = H @ Pm @ H.T + R
    assert nis == pytest.approx(float(nu @ np.linalg.solve(S, nu)), rel=1e-12)
    # an NIS rejection leaves the state and covariance unchanged
    rc, x2, P2, _ = kalman(x, Pm, nu * 100, H, R, nis_max=1.0)
    assert rc == 1
    np.testing.assert_array_equal(x2, x)
    np.testing.assert_array_equal(P2, Pm)


def test_sanity_gate_rejects_implausible_bias() -> None:
    x = np.zeros(NE + 1)
    x[6] = 1.0
    Pm = np.eye(NE) * 0.01
    _, H, _ = rows(_zero_rate_rows, x, np.zeros(3), np.int64(1), 1e-4)
    rc, x1, _, _ = kalman(x, Pm, np.array([1.0, 0, 0]), H, np.eye(3) * 1e-4, bias_max=0.2)
    assert rc == 2
    np.testing.assert_array_equal(x1, x)
    rc, x1, _, _ = kalman(x, Pm, np.array([0.05, 0, 0]), H, np.eye(3) * 1e-4, bias_max=0.2)
    assert rc == 0 and x1[10] == pytest.approx(0.05, rel=0.02)
    rc, _, _, _ = kalman(x, Pm, np.array([0.05, 0, 0]), H, np.eye(3) * 1e-4, step_sigma=0.4)  # 0.05 > 0.4 × 0.1
    assert rc == 2


def test_innovation_correlation_factor() -> None:
    """The batch-means factor: brute force on a short sequence; ≈ 1 for white innovations; for an AR(1) sequence
    with lag-1 correlation ρ = 0.6 and a block of 50 ≈ the long-block limit (1 + ρ)/(1 − ρ) = 4 less the
    block's edge effect (2ρ(1 − ρ^B)/(B(1 − ρ)²) ≈ 0.15), within 10 %; 1 when the block is 1 or too long; the
    compiled ring form (filter.kernel_adapt._corr_factor, a wrapped ring) equals the batch one."""
    rng = np.random.default_rng(7)
    u = rng.normal(size=(9, 3))
    blocks = [u[j:j + 4].sum(0) for j in range(6)]
    brute = np.mean([b @ b for b in blocks]) / (4 * np.mean(np.sum(u * u, 1)))
    assert model.innovation_correlation_factor(u, 4) == pytest.approx(max(brute, 1.0), rel=1e-12)
    white = rng.normal(size=(20000, 3))
    assert model.innovation_correlation_factor(white, 10) == pytest.approx(1.0, abs=0.06)
    rho, n = 0.6, 40000
    e = rng.normal(size=(n, 2)) * np.sqrt(1 - rho**2)
    ar = np.zeros((n, 2))
    for k in range(1, n):
        ar[k] = rho * ar[k - 1] + e[k]
    B = 50
    expect = (1 + rho) / (1 - rho) - 2 * rho * (1 - rho**B) / (B * (1 - rho) ** 2)
    assert model.innovation_correlation_factor(ar, B) == pytest.approx(expect, rel=0.1)
    assert model.innovation_correlation_factor(ar[:10], 1) == 1.0
    assert model.innovation_correlation_factor(ar[:10], 11) == 1.0
    # the ring: 30 rows pushed into 12 slots, the last 12 in chronological order from slot 30 % 12
    seq = ar[:30, :]
    ring = np.zeros((3, 12, 6))
    for j in range(30):
        ring[1, j % 12, 3:5] = seq[j]
    got = _corr_factor(ring, np.array([0, 30, 0], np.int64), np.int64(1), np.int64(12), np.int64(4))
    assert got == pytest.approx(model.innovation_correlation_factor(seq[-12:], 4), rel=1e-12)


def test_white_drive() -> None:
    """The gyro-bias drive by the long window's whiteness (compiled: filter.kernel_adapt._whiteness, _white_drive):
    the whiteness weight is 1 for white innovations (c = 1), 0 at or above ``white_max``, linear between (inf → 1);
    the drive goes geometrically from ``drive`` (w = 0) to ``drive_white`` (w = 1), linearly when either is 0."""
    ww = _whiteness
    assert ww(1.0, 2.0) == 1.0 and ww(2.0, 2.0) == 0.0 and ww(3.5, 2.0) == 0.0
    assert ww(1.25, 2.0) == pytest.approx(0.75) and ww(2.0, 3.0) == pytest.approx(0.5) and ww(9.0, math.inf) == 1.0
    d = _white_drive
    assert d(1e-4, 5e-5, 0.0) == 1e-4 and d(1e-4, 5e-5, 1.0) == pytest.approx(5e-5)
    assert d(1e-4, 5e-5, 0.5) == pytest.approx(math.sqrt(1e-4 * 5e-5))
    assert d(1e-4, 2e-4, 0.5) == pytest.approx(math.sqrt(2) * 1e-4)  # a larger drive_white raises it
    assert d(1e-4, 0.0, 0.25) == pytest.approx(0.75e-4) and d(1e-4, 0.0, 1.0) == 0.0
    assert d(0.0, 5e-5, 0.5) == pytest.approx(2.5e-5) and d(0.0, 5e-5, 0.0) == 0.0


def shrink_floor(alpha_cm: float, corr: float, shrink_min: float, white_max: float) -> float:
    """The compiled long-window floor (filter.kernel_adapt._shrink_floor) over sums that give a covariance-matched
    factor ``alpha_cm`` and a correlation factor ``corr`` (10 updates, blocks of 2)."""
    ls = np.zeros(20)
    ls[0], ls[2], ls[3], ls[4] = alpha_cm, 1.0, 1.0, corr * 2 * 9 / 10  # (ls4 / 9) / (2 ls3 / 10) = corr
    return float(_shrink_floor(np.array([0, 0, 10], np.int64), ls, np.int64(10), np.int64(10), np.int64(2),
                               shrink_min, white_max))


def test_white_shrink_floor() -> None:
    """The long-window floor of the magnetometer's R factor: the whole covariance-matched shrink (clipped to
    [shrink_min, 1]) for white innovations, none (1) at or above ``white_max``, a^w in between (log-linear in the
    correlation factor), and never above 1 (R is not inflated by the floor)."""
    f = shrink_floor
    assert f(0.3, 1.0, 0.1, 2.0) == pytest.approx(0.3)
    assert f(0.01, 1.0, 0.1, 2.0) == pytest.approx(0.1)
    assert f(0.2, 2.0, 0.1, 2.0) == pytest.approx(1.0, abs=1e-12) and f(0.2, 3.5, 0.1, 2.0) == 1.0
    assert f(0.2, 1.5, 0.1, 2.0) == pytest.approx((0.2 * 1.5) ** 0.5)
    assert f(0.2, 1.25, 0.1, 3.0) == pytest.approx(0.25 ** 0.875)
    assert f(3.0, 1.0, 0.1, 2.0) == 1.0 and f(0.9, 1.5, 0.1, 2.0) == 1.0
    assert f(0.2, 5.0, 0.1, math.inf) == 1.0 and f(0.05, 5.0, 0.1, math.inf) == pytest.approx(0.25)
