"""The EKF's pure math: retract/local, transition and measurement Jacobians by central differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from filter import model
from filter.state import NE, NE_MIS, local, make_state, n_err, retract
from filter.update import REJECT_BIAS_MAX, REJECT_NIS, kalman_update
from imu.rotations import dcm_to_quat, exp_so3

G = 9.80665


def random_state(rng: np.random.Generator, mis: bool = False) -> np.ndarray:
    """A random nominal state; with ``mis`` (28,) with gyro misalignment terms of ~1 %."""
    q = dcm_to_quat(exp_so3(rng.normal(size=3)))
    return make_state(q, p_n=rng.normal(size=3), v_n=rng.normal(size=3), bias_g=rng.normal(0, 0.05, 3),
                      bias_a=rng.normal(0, 0.3, 3), scale_g=rng.normal(0, 0.02, 3),
                      scale_a=rng.normal(0, 0.02, 3), mis_g=rng.normal(0, 0.01, 6) if mis else None)


def num_jacobian(fun, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences of fun(retract(x, dx)) over the 21 (27) error coordinates."""
    cols = []
    ne = n_err(x)
    for j in range(ne):
        e = np.zeros(ne)
        e[j] = eps
        cols.append((fun(retract(x, e)) - fun(retract(x, -e))) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize("mis", [False, True])
def test_retract_local_roundtrip(mis: bool) -> None:
    rng = np.random.default_rng(1)
    x = random_state(rng, mis)
    ne = NE_MIS if mis else NE
    assert n_err(x) == ne
    dx = rng.normal(0, 0.1, ne)
    np.testing.assert_allclose(local(x, retract(x, dx)), dx, atol=1e-12)
    np.testing.assert_allclose(local(x, x), np.zeros(ne), atol=1e-14)


@pytest.mark.parametrize(("seed", "mis"), [(0, False), (1, False), (2, False), (0, True), (1, True), (2, True)])
def test_transition_matches_numerical_derivative(seed: int, mis: bool) -> None:
    """Φ = I + F dt against central differences of one mechanisation step (with ``mis``: the 27-state model,
    whose misalignment columns ψ̇ = C_g W(ω̂) δn are checked along with the rest)."""
    rng = np.random.default_rng(seed)
    x = random_state(rng, mis)
    g0, g1 = rng.normal(0, 2.0, 3), rng.normal(0, 2.0, 3)
    acc = rng.normal(0, 5.0, 3) + np.array([0, 0, G])
    dt = 0.005

    def step_err(x_true: np.ndarray) -> np.ndarray:
        # error after one step: estimate and truth integrate the same raw samples
        return local(model.mechanise(x, g0, g1, acc, dt, G),
                     model.mechanise(x_true, g0, g1, acc, dt, G))

    Phi_num = num_jacobian(step_err, x)
    F = model.error_dynamics(x, g0, g1, acc, dt)
    Fdt = F * dt
    ne = n_err(x)
    assert F.shape == (ne, ne)
    # the filter uses Phi = I + F dt; the exact step is expm(F dt) up to O(dt^3) and mechanisation details
    Phi2 = np.eye(ne) + Fdt + 0.5 * Fdt @ Fdt
    np.testing.assert_allclose(Phi2, Phi_num, atol=1e-6)
    if mis:
        # the misalignment columns are really there (2 rad/s × dt is far above the tolerance)
        assert np.abs(Fdt[6:9, 21:27]).max() > 100 * 1e-6
    first = np.eye(ne) + Fdt
    assert np.abs(first - Phi_num).max() < 0.5 * np.abs(Fdt @ Fdt).max() + 1e-6


def test_transition_sensor_errors_are_random_walks() -> None:
    """The sensor-error states (biases, scale factors, misalignment) are random walks: their rows of F are 0."""
    rng = np.random.default_rng(3)
    x = random_state(rng, mis=True)
    F = model.error_dynamics(x, rng.normal(size=3), rng.normal(size=3), np.array([0, 0, G]), 0.005)
    assert np.all(F[9:27, :] == 0)
    assert np.abs(F[6:9, 9:27]).max() > 0.1  # while they drive the attitude error


@pytest.mark.parametrize(("seed", "mis"), [(0, False), (1, False), (2, False), (3, False), (0, True)])
def test_measurement_jacobians(seed: int, mis: bool) -> None:
    rng = np.random.default_rng(seed)
    x = random_state(rng, mis)
    m_ref = rng.normal(0, 30, 3)
    cases = {
        "position": lambda xt: model.h_position(xt)[0],
        "velocity": lambda xt: model.h_velocity(xt)[0],
        "mag": lambda xt: model.h_mag(xt, m_ref)[0],
        "zero_rate": lambda xt: model.h_zero_rate(xt)[0],
    }
    analytic = {
        "position": model.h_position(x)[1],
        "velocity": model.h_velocity(x)[1],
        "mag": model.h_mag(x, m_ref)[1],
        "zero_rate": model.h_zero_rate(x)[1],
    }
    for name, fun in cases.items():
        H_num = num_jacobian(fun, x)
        scale = max(1.0, np.abs(analytic[name]).max())
        np.testing.assert_allclose(analytic[name], H_num, atol=1e-6 * scale, err_msg=name)


def test_kalman_update_information_form() -> None:
    rng = np.random.default_rng(4)
    x = random_state(rng)
    A = rng.normal(size=(NE, NE))
    Pm = A @ A.T / NE + 0.1 * np.eye(NE)
    _, H = model.h_mag(x, np.array([0.0, 20.0, -40.0]))
    R = np.diag([0.5, 0.7, 0.9])
    nu = rng.normal(size=3)
    res = kalman_update(x, Pm, nu, H, R)
    assert res.accepted
    info = np.linalg.inv(Pm) + H.T @ np.linalg.inv(R) @ H
    np.testing.assert_allclose(res.P, np.linalg.inv(info), rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(res.dx, res.P @ H.T @ np.linalg.inv(R) @ nu, rtol=1e-7, atol=1e-10)
    S = H @ Pm @ H.T + R
    assert res.nis == pytest.approx(float(nu @ np.linalg.solve(S, nu)))
    np.testing.assert_allclose(res.x, retract(x, res.dx))
    # inputs are not mutated and a gate rejection returns them unchanged
    rej = kalman_update(x, Pm, nu * 100, H, R, nis_max=1.0)
    assert not rej.accepted and rej.reason == REJECT_NIS and rej.x is x and rej.P is Pm


def test_sanity_gate_rejects_implausible_bias() -> None:
    x = make_state(np.array([1.0, 0, 0, 0]))
    Pm = np.eye(NE) * 0.01
    _, H = model.h_zero_rate(x)
    res = kalman_update(x, Pm, np.array([1.0, 0, 0]), H, np.eye(3) * 1e-4, bias_max=0.2)
    assert not res.accepted and res.reason == REJECT_BIAS_MAX
    ok = kalman_update(x, Pm, np.array([0.05, 0, 0]), H, np.eye(3) * 1e-4, bias_max=0.2)
    assert ok.accepted and ok.x[10] == pytest.approx(0.05, rel=0.02)


@pytest.mark.parametrize("seed", [0, 1])
def test_window_accel_jacobian(seed: int) -> None:
    """The window accelerometer model: the mean of C_k f̂_k over a window whose attitudes C_k = C D_k share one
    psi error (the truth is retract(x, dx) on every sample), differentiated by central differences."""
    rng = np.random.default_rng(10 + seed)
    x = random_state(rng)
    D = [exp_so3(rng.normal(0, 0.5, 3)) for _ in range(6)]
    acc = [rng.normal(0, 3.0, 3) + np.array([0, 0, G]) for _ in range(6)]
    dt = 0.02
    zero = np.zeros(3)

    def sums(xt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        C = model.quat_to_dcm(xt[6:10])
        s_fn, s_ca, s_caf = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3))
        for Dk, ak in zip(D, acc):
            xk = xt.copy()
            xk[6:10] = dcm_to_quat(C @ Dk)
            fn, ca, caf, _ = model.accel_window_terms(xk, zero, zero, ak, dt)
            s_fn, s_ca, s_caf = s_fn + fn, s_ca + ca, s_caf + caf
        return s_fn, s_ca, s_caf

    W = dt * len(D)
    y_pred, H = model.h_accel_window(*sums(x), W)
    H_num = num_jacobian(lambda xt: sums(xt)[0] / W, x)
    # psi, accel bias and accel scale: exact to first order
    cols = np.r_[6:9, 12:15, 18:21]
    np.testing.assert_allclose(H[:, cols], H_num[:, cols], atol=1e-6 * max(1.0, np.abs(H).max()))
    # the gyro bias/scale enter only through the half-step rotation C_m = C exp(w dt / 2): neglected, O(|f| dt)
    assert np.all(H[:, np.r_[9:12, 15:18]] == 0)
    assert np.abs(H_num[:, np.r_[9:12, 15:18]]).max() < 0.5 * dt * (G + 10.0)
    others = np.r_[0:6]
    np.testing.assert_allclose(H_num[:, others], 0.0, atol=1e-8)
    np.testing.assert_allclose(y_pred, sums(x)[0] / W)


@pytest.mark.parametrize("seed", [0, 1])
def test_window_accel_gyro_columns(seed: int) -> None:
    """The window model with the in-window attitude-error dynamics: the window's attitudes are those the gyro
    (with the state's bias and scale) integrates back from the end-of-window attitude, so a gyro-bias or
    gyro-scale error moves them; the H columns from :func:`filter.model.accel_window_gyro_terms` match central
    differences (to the O(dt) of the mid-step sums), and without them the model misses that sensitivity."""
    rng = np.random.default_rng(20 + seed)
    x = random_state(rng)
    n, dt = 100, 0.01
    t = np.arange(n + 1) * dt
    gyro = np.column_stack([3.0 * np.sin(2 * np.pi * t), 1.0 * np.cos(2 * np.pi * t), 0.3 + 0 * t])
    acc = rng.normal(0, 3.0, (n + 1, 3)) + np.array([0, 0, G])

    def sums(xt: np.ndarray) -> tuple[np.ndarray, ...]:
        C = model.quat_to_dcm(xt[6:10])
        Cs = [C]
        for k in range(n, 0, -1):
            w = model.corrected_rate(xt, gyro[k - 1], gyro[k])
            C = C @ exp_so3(w * dt).T
            Cs.append(C)
        Cs = Cs[::-1]  # Cs[k] = attitude at sample k
        s = [np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3))]
        gy = [np.zeros((3, 3)) for _ in range(4)]
        for k in range(1, n + 1):
            xk = xt.copy()
            xk[6:10] = dcm_to_quat(Cs[k - 1])
            fn, ca, caf, _ = model.accel_window_terms(xk, gyro[k - 1], gyro[k], acc[k], dt)
            d = model.accel_window_gyro_terms(xk, gyro[k - 1], gyro[k], acc[k], dt, gy[0], gy[1])
            s = [s[0] + fn, s[1] + ca, s[2] + caf]
            gy = [u + v for u, v in zip(gy, d, strict=True)]
        return s[0], s[1], s[2], gy[0], gy[1], gy[2], gy[3]

    T = n * dt
    sm = sums(x)
    _, H = model.h_accel_window(sm[0], sm[1], sm[2], T, (sm[3], sm[4], sm[5], sm[6]))
    _, H0 = model.h_accel_window(sm[0], sm[1], sm[2], T)
    H_num = num_jacobian(lambda xt: sums(xt)[0] / T, x)
    gcols = np.r_[9:12, 15:18]
    scale = np.abs(H_num[:, gcols]).max()
    assert scale > 1.0  # the window really is sensitive to the gyro bias/scale (m/s² per rad/s)
    assert np.abs(H[:, gcols] - H_num[:, gcols]).max() < 0.03 * scale
    assert np.abs(H0[:, gcols] - H_num[:, gcols]).max() > 0.5 * scale
    cols = np.r_[6:9, 12:15, 18:21]
    np.testing.assert_allclose(H[:, cols], H_num[:, cols], atol=1e-6 * max(1.0, np.abs(H).max()))


@pytest.mark.parametrize("seed", [0, 1])
def test_window_accel_misalignment_columns(seed: int) -> None:
    """The 27-state window model: the window's attitudes are integrated back from the end state with its bias,
    scale and misalignment (ω̂ = Â⁻¹ (gyro − b̂)), so a misalignment error moves them; the δn columns from
    :func:`filter.model.accel_window_mis_terms` match central differences (to the O(dt) of the mid-step sums),
    as do the bias/scale columns, and without them the model misses that sensitivity."""
    rng = np.random.default_rng(30 + seed)
    x = random_state(rng, mis=True)
    n, dt = 100, 0.01
    t = np.arange(n + 1) * dt
    gyro = np.column_stack([3.0 * np.sin(2 * np.pi * t), 2.0 * np.cos(2 * np.pi * t), 0.3 + 1.5 * np.sin(np.pi * t)])
    acc = rng.normal(0, 3.0, (n + 1, 3)) + np.array([0, 0, G])

    def sums(xt: np.ndarray) -> tuple[np.ndarray, ...]:
        C = model.quat_to_dcm(xt[6:10])
        Cs = [C]
        for k in range(n, 0, -1):
            w = model.corrected_rate(xt, gyro[k - 1], gyro[k])
            C = C @ exp_so3(w * dt).T
            Cs.append(C)
        Cs = Cs[::-1]
        s = [np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3))]
        gy = [np.zeros((3, 3)) for _ in range(4)]
        gm = [np.zeros((3, 6)), np.zeros((3, 6))]
        for k in range(1, n + 1):
            xk = xt.copy()
            xk[6:10] = dcm_to_quat(Cs[k - 1])
            fn, ca, caf, _ = model.accel_window_terms(xk, gyro[k - 1], gyro[k], acc[k], dt)
            d = model.accel_window_gyro_terms(xk, gyro[k - 1], gyro[k], acc[k], dt, gy[0], gy[1])
            dm = model.accel_window_mis_terms(xk, gyro[k - 1], gyro[k], acc[k], dt, gm[0])
            s = [s[0] + fn, s[1] + ca, s[2] + caf]
            gy = [u + v for u, v in zip(gy, d, strict=True)]
            gm = [u + v for u, v in zip(gm, dm, strict=True)]
        return s[0], s[1], s[2], gy[0], gy[1], gy[2], gy[3], gm[0], gm[1]

    T = n * dt
    sm = sums(x)
    _, H = model.h_accel_window(sm[0], sm[1], sm[2], T, (sm[3], sm[4], sm[5], sm[6]), (sm[7], sm[8]), ne=NE_MIS)
    _, H0 = model.h_accel_window(sm[0], sm[1], sm[2], T, (sm[3], sm[4], sm[5], sm[6]), ne=NE_MIS)
    H_num = num_jacobian(lambda xt: sums(xt)[0] / T, x)
    assert H.shape == H_num.shape == (3, NE_MIS)
    for cols in (np.r_[21:27], np.r_[9:12, 15:18]):
        scale = np.abs(H_num[:, cols]).max()
        assert scale > 1.0  # the window really is sensitive to them (m/s² per unit)
        assert np.abs(H[:, cols] - H_num[:, cols]).max() < 0.03 * scale
    mcols = np.r_[21:27]
    assert np.abs(H0[:, mcols] - H_num[:, mcols]).max() > 0.5 * np.abs(H_num[:, mcols]).max()
    cols = np.r_[6:9, 12:15, 18:21]
    np.testing.assert_allclose(H[:, cols], H_num[:, cols], atol=1e-6 * max(1.0, np.abs(H).max()))


def test_misaligned_rate_is_removed() -> None:
    """ω̂ = Â⁻¹ (gyro − b̂) recovers the rate of a gyro = (diag(1 + s) + N) ω + b, and W(ω) δn = δN ω."""
    rng = np.random.default_rng(7)
    x = random_state(rng, mis=True)
    A = model.gyro_axes(x)
    w = rng.normal(0, 2.0, 3)
    raw = A @ w + x[10:13]
    np.testing.assert_allclose(model.corrected_rate(x, raw, raw), w, atol=1e-12)
    dn = rng.normal(0, 0.01, 6)
    x2 = x.copy()
    x2[22:28] += dn
    np.testing.assert_allclose(model.mis_rate_matrix(w) @ dn, (model.gyro_axes(x2) - A) @ w, atol=1e-14)


@pytest.mark.parametrize(("seed", "mis", "lag"), [(0, False, 0.0), (1, True, 0.0), (2, True, 0.02)])
def test_relative_mag_jacobian(seed: int, mis: bool, lag: float) -> None:
    """h_mag_relative against central differences of the exact model y = exp([ω×] τ) C_nbᵀ (m_ref − δm) — the
    field seen τ = τ̂ − dτ late by a device turning at ω (2–3 rad/s) — over the augmented error [dx; δm; dτ].
    With τ̂ = 0 the model is exact to first order; with τ̂ = 20 ms its L = I + τ̂[ω×] differs from exp by
    (τ̂ω)²/2, so the tolerance is 1 % there."""
    rng = np.random.default_rng(seed)
    x = random_state(rng, mis)
    m_ref = rng.normal(0, 30, 3)
    w = rng.normal(0, 1.0, 3) + 2.0
    h = rng.normal(0, 3.0, 3)
    y, H, Hm, Hl = model.h_mag_relative(x, m_ref, w, lag, h)

    def truth(xt: np.ndarray, dm: np.ndarray, dtau: float, dh: np.ndarray | None = None) -> np.ndarray:
        return exp_so3(w * (lag - dtau)) @ model.h_mag(xt, m_ref - dm)[0] + h - (0.0 if dh is None else dh)

    tol = 1e-6 if lag == 0 else 1e-2
    np.testing.assert_allclose(y, truth(x, np.zeros(3), 0.0), atol=tol * np.abs(y).max())
    H_num = num_jacobian(lambda xt: truth(xt, np.zeros(3), 0.0), x)
    np.testing.assert_allclose(H, H_num, atol=tol * max(1.0, np.abs(H).max()))
    eps = 1e-6
    Hm_num = np.column_stack([(truth(x, eps * e, 0.0) - truth(x, -eps * e, 0.0)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(Hm, Hm_num, atol=tol * np.abs(Hm).max())
    Hl_num = (truth(x, np.zeros(3), eps) - truth(x, np.zeros(3), -eps)) / (2 * eps)
    assert np.abs(Hl).max() > 10.0  # µT/s: a turning device makes the lag visible
    np.testing.assert_allclose(Hl, Hl_num, atol=max(tol, 0.05 if lag else 0.0) * np.abs(Hl).max())
    # the residual hard iron: δh = ĥ − h enters with −I (what filter.ekf puts in its δh columns)
    Hh_num = np.column_stack([(truth(x, np.zeros(3), 0.0, eps * e) - truth(x, np.zeros(3), 0.0, -eps * e)) / (2 * eps)
                              for e in np.eye(3)])
    np.testing.assert_allclose(Hh_num, -np.eye(3), atol=1e-6)
    # without a rate the lag column vanishes and the model is h_mag's
    y0, H0, _, Hl0 = model.h_mag_relative(x, m_ref)
    np.testing.assert_array_equal(H0, model.h_mag(x, m_ref)[1])
    np.testing.assert_allclose(y0, model.h_mag(x, m_ref)[0])
    np.testing.assert_array_equal(Hl0, 0.0)


@pytest.mark.parametrize(("seed", "mis"), [(0, False), (1, True), (2, True)])
def test_relative_mag_clone_through_propagation(seed: int, mis: bool) -> None:
    """The clone end to end: a reference field captured at t0 with the estimated attitude, the state propagated
    over 0.2 s of fast rotation (2–3 rad/s), the field then predicted in b. Its derivative with respect to the
    error at t0 (central differences; truth and estimate integrate the same raw samples) must equal
    H Φ + Hm [m_ref×] E_ψ — the measurement model composed with the transition (the clone's cross-covariance
    Φ P[:, ψ] [m×]ᵀ) and the clone's own sensitivity to ψ(t0) (:func:`filter.model.clone_reference`)."""
    rng = np.random.default_rng(seed)
    x0 = random_state(rng, mis)
    ne = n_err(x0)
    m_b0 = rng.normal(0, 30, 3)
    n, dt = 40, 0.005
    gyro = rng.normal(0, 0.3, (n + 1, 3)) + rng.normal(0, 2.5, 3)
    acc = rng.normal(0, 3.0, 3) + np.array([0, 0, G])

    def run_to_end(x: np.ndarray) -> np.ndarray:
        for k in range(n):
            x = model.mechanise(x, gyro[k], gyro[k + 1], acc, dt, G)
        return x

    m_ref = model.st.dcm(x0) @ m_b0  # captured at t0 with the estimate
    x1 = run_to_end(x0)
    Phi = np.eye(ne)
    xk = x0
    for k in range(n):
        Phi = (np.eye(ne) + model.error_dynamics(xk, gyro[k], gyro[k + 1], acc, dt) * dt) @ Phi
        xk = model.mechanise(xk, gyro[k], gyro[k + 1], acc, dt, G)

    def predicted(dx0: np.ndarray) -> np.ndarray:
        # the true field: the true attitude at t0 times the (noise-free) captured sample
        xt0 = retract(x0, dx0)
        m_true = model.st.dcm(xt0) @ m_b0
        return model.st.dcm(run_to_end(xt0)).T @ m_true

    eps = 1e-6
    J_num = np.column_stack([(predicted(eps * e) - predicted(-eps * e)) / (2 * eps) for e in np.eye(ne)])
    _, H, Hm, _ = model.h_mag_relative(x1, m_ref)
    E_psi = np.zeros((3, ne))
    E_psi[:, 6:9] = np.eye(3)
    J = H @ Phi + Hm @ (model.skew(m_ref) @ E_psi)
    scale = np.abs(J_num).max()
    # first-order transition over 40 steps: agreement to 1 % of the largest entry; the bias/scale columns (the
    # gyro integration error the relative update observes) are really there
    assert np.abs(J - J_num).max() < 0.01 * scale
    assert np.abs(J_num[:, 9:12]).max() > 0.05 * np.abs(m_b0).max() * n * dt * 0.5
    # cross-covariance form: Paug = [[P, P Eψᵀ [m×]ᵀ], ...] gives J P Jᵀ = [H Hm] Paug [H Hm]ᵀ
    A = rng.normal(size=(ne, ne))
    P0 = A @ A.T / ne + 0.01 * np.eye(ne)
    P1 = Phi @ P0 @ Phi.T
    rows, Pmm = model.clone_reference(P0, m_ref, 0.0)
    Pxm = rows.T
    Paug = np.block([[P1, Phi @ Pxm], [(Phi @ Pxm).T, Pmm]])
    Ha = np.hstack([H, Hm])
    np.testing.assert_allclose(Ha @ Paug @ Ha.T, J @ P0 @ J.T, rtol=1e-9, atol=1e-9 * scale**2)


def test_clone_reference_with_hard_iron() -> None:
    """clone_reference's map J of the reference-field error δm = m̂_ref − m_n on [ψ(t0), δh]: central differences
    of the capture m̂_ref = mean C̃_k (m_k − ĥ) against the truth m_n = C_k (m_k − h) over 5 capture samples at
    different attitudes (J = [m×] on ψ, −C̄ on δh; ψ taken equal over the capture); and J Pa Jᵀ + var I."""
    rng = np.random.default_rng(11)
    x = random_state(rng)
    ne = n_err(x)
    m_n = rng.normal(0, 30, 3)
    h_true = rng.normal(0, 3, 3)
    Cs = [exp_so3(rng.normal(0, 0.2, 3)) @ model.st.dcm(x) for _ in range(5)]  # estimated capture attitudes
    meas = [C.T @ m_n + h_true for C in Cs]  # noise-free samples seen by the true attitudes (= estimates)

    def delta_m(dpsi: np.ndarray, dh: np.ndarray) -> np.ndarray:
        # estimate − truth when the estimates carry the error ψ (C̃ = (I − [ψ×]) C) and ĥ = h + δh
        est = np.mean([exp_so3(-dpsi) @ C @ (m - (h_true + dh)) for C, m in zip(Cs, meas)], axis=0)
        return est - m_n

    eps = 1e-6
    m_ref = delta_m(np.zeros(3), np.zeros(3)) + m_n
    Cbar = np.mean(Cs, axis=0)
    n = ne + 6  # [dx; δm; δh]
    A = rng.normal(size=(n, n))
    Pa = A @ A.T / n
    Pa[ne:ne + 3, :] = 0.0
    Pa[:, ne:ne + 3] = 0.0
    rows, block = model.clone_reference(Pa, m_ref, 0.25, (slice(ne + 3, ne + 6), Cbar))
    J = np.zeros((3, n))
    J[:, 6:9] = np.column_stack([(delta_m(eps * e, np.zeros(3)) - delta_m(-eps * e, np.zeros(3))) / (2 * eps)
                                 for e in np.eye(3)])
    J[:, ne + 3:ne + 6] = np.column_stack([(delta_m(np.zeros(3), eps * e) - delta_m(np.zeros(3), -eps * e))
                                           / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(J[:, 6:9], model.skew(m_ref), atol=1e-6 * np.abs(m_ref).max())
    np.testing.assert_allclose(J[:, ne + 3:ne + 6], -Cbar, atol=1e-6)
    np.testing.assert_allclose(rows, J @ Pa, atol=1e-6 * np.abs(J @ Pa).max())
    np.testing.assert_allclose(block, J @ Pa @ J.T + 0.25 * np.eye(3), rtol=1e-6, atol=1e-6)


def test_innovation_correlation_factor() -> None:
    """The batch-means factor: brute force on a short sequence; ≈ 1 for white innovations; for an AR(1) sequence
    with lag-1 correlation ρ = 0.6 and a block of 50 ≈ the long-block limit (1 + ρ)/(1 − ρ) = 4 less the
    block's edge effect (2ρ(1 − ρ^B)/(B(1 − ρ)²) ≈ 0.15), within 10 %; 1 when the block is 1 or too long."""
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


def test_white_drive() -> None:
    """The gyro-bias drive by the long window's whiteness (``FilterParams.gyro_bias_motion_drive_white``): the whiteness
    weight is 1 for white innovations (c = 1), 0 at or above ``white_max``, linear between (inf → 1); the drive
    goes geometrically from ``drive`` (w = 0) to ``drive_white`` (w = 1), linearly when either is 0."""
    ww = model.whiteness_weight
    assert ww(1.0, 2.0) == 1.0 and ww(2.0, 2.0) == 0.0 and ww(3.5, 2.0) == 0.0
    assert ww(1.25, 2.0) == pytest.approx(0.75) and ww(2.0, 3.0) == pytest.approx(0.5) and ww(9.0, math.inf) == 1.0
    d = model.white_drive
    assert d(1e-4, 5e-5, 0.0) == 1e-4 and d(1e-4, 5e-5, 1.0) == pytest.approx(5e-5)
    assert d(1e-4, 5e-5, 0.5) == pytest.approx(math.sqrt(1e-4 * 5e-5))
    assert d(1e-4, 2e-4, 0.5) == pytest.approx(math.sqrt(2) * 1e-4)  # a larger drive_white raises it
    assert d(1e-4, 0.0, 0.25) == pytest.approx(0.75e-4) and d(1e-4, 0.0, 1.0) == 0.0
    assert d(0.0, 5e-5, 0.5) == pytest.approx(2.5e-5) and d(0.0, 5e-5, 0.0) == 0.0


def test_white_shrink_floor() -> None:
    """The long-window floor of the magnetometer's R factor: the whole covariance-matched shrink (clipped to
    [shrink_min, 1]) for white innovations, none (1) at or above ``white_max``, a^w in between (log-linear in the
    correlation factor), and never above 1 (R is not inflated by the floor)."""
    f = model.white_shrink_floor
    assert f(0.3, 1.0, 0.1, 2.0) == pytest.approx(0.3)
    assert f(0.01, 1.0, 0.1, 2.0) == pytest.approx(0.1)
    assert f(0.2, 2.0, 0.1, 2.0) == 1.0 and f(0.2, 3.5, 0.1, 2.0) == 1.0
    assert f(0.2, 1.5, 0.1, 2.0) == pytest.approx((0.2 * 1.5) ** 0.5)
    assert f(0.2, 1.25, 0.1, 3.0) == pytest.approx(0.25 ** 0.875)
    assert f(3.0, 1.0, 0.1, 2.0) == 1.0 and f(0.9, 1.5, 0.1, 2.0) == 1.0
    assert f(0.2, 5.0, 0.1, math.inf) == 1.0 and f(0.05, 5.0, 0.1, math.inf) == pytest.approx(0.25)
