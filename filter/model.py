"""The EKF's pure math (readable numpy): INS mechanisation, error dynamics, process noise, measurement models.

Frames and state layout: :mod:`filter.state`. Gravity ``g_n = [0, 0, -g]`` (ENU). Earth rate (15 deg/h) and
transport rate are neglected: far below the noise of consumer gyros over a walk (METHOD.md section 2).

Sensor models (METHOD.md eqs. 1–2, in the simulator's form): ``gyro = (1 + s_g) ⊙ ω_b + b_g + w_g`` and
``accel = (1 + s_a) ⊙ f_b + b_a + w_a``; the mechanisation integrates the corrected measurements
``ω̂ = (gyro − b̂_g) / (1 + ŝ_g)``, ``f̂ = (accel − b̂_a) / (1 + ŝ_a)``. With the optional misalignment states
(nominal state (28,), :mod:`filter.state`) the gyro is ``(A = diag(1 + s_g) + N) ω_b + b_g + w_g`` and
``ω̂ = Â⁻¹ (gyro − b̂_g)``; every ``C_m D_g⁻¹`` below then reads ``C_m Â⁻¹``.

Every measurement model returns ``(y_pred, H)`` with ``y ≈ y_pred + H @ dx`` for the true state
``retract(x, dx)``; the innovation is ``y − y_pred``. Their Jacobians and the transition are checked by central
differences in ``tests/test_filter_math.py``.
"""

from __future__ import annotations

import math

import numpy as np

from filter import state as st
from filter.coeffs import Coefficients
from filter.so3 import dcm2quat as dcm_to_quat
from filter.so3 import exp3 as exp_so3
from filter.so3 import quat2dcm as quat_to_dcm
from filter.so3 import skew3 as skew
from filter.state import BA, BG, DBA, DBG, DR, DSA, DSG, DV, NE, PSI, SA, SG, P, Q, V
from imu.correlation import batch_means_factor


def gravity_n(g: float) -> np.ndarray:
    """Gravity in n (ENU), m/s²: [0, 0, -g]."""
    return np.array([0.0, 0.0, -g])


def gyro_axes(x: np.ndarray) -> np.ndarray:
    """The gyro's axis matrix A (3, 3) of a nominal state: diag(1 + s_g), plus N with misalignment states."""
    A = np.diag(1.0 + x[SG])
    if x.shape[0] != st.NX:
        for k, (r, c) in enumerate(st.MIS_PAIRS):
            A[r, c] = x[st.MG][k]
    return A


def mis_rate_matrix(w: np.ndarray) -> np.ndarray:
    """W(ω) (3, 6) with ``δN ω = W(ω) δn`` (the misalignment parameters' rate sensitivity): column k is
    ``ω[c_k] e_{r_k}`` for ``(r_k, c_k) = MIS_PAIRS[k]``."""
    W = np.zeros((3, 6))
    for k, (r, c) in enumerate(st.MIS_PAIRS):
        W[r, k] = w[c]
    return W


def corrected_rate(x: np.ndarray, gyro_prev: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """ω̂_b (3,) rad/s over a gyro interval: trapezoid of the two raw samples, bias and scale (and, with the
    misalignment states, N) removed."""
    if x.shape[0] == st.NX:
        return (0.5 * (gyro_prev + gyro) - x[BG]) / (1.0 + x[SG])
    return np.linalg.solve(gyro_axes(x), 0.5 * (gyro_prev + gyro) - x[BG])


def gyro_cg(x: np.ndarray, Cm: np.ndarray) -> np.ndarray:
    """C_g = C_m A⁻¹ (3, 3): maps a rate error in the gyro's axes to ψ̇ (``C_m D_g⁻¹`` without misalignment)."""
    if x.shape[0] == st.NX:
        return Cm / (1.0 + x[SG])[None, :]
    return Cm @ np.linalg.inv(gyro_axes(x))


def corrected_force(x: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """f̂_b (3,) m/s²: raw specific force with bias and scale removed."""
    return (accel - x[BA]) / (1.0 + x[SA])


def mechanise(x: np.ndarray, gyro_prev: np.ndarray, gyro: np.ndarray, accel: np.ndarray, dt: float,
              g: float) -> np.ndarray:
    """One INS step over ``dt`` seconds: a new nominal state (22,) / (28,).

    Attitude ``C ← C exp(ω̂ dt)``; velocity with the specific force rotated by the mid-interval attitude;
    trapezoidal position. Biases, scale factors and misalignment are random walks (their mean is constant).
    """
    w = corrected_rate(x, gyro_prev, gyro)
    f = corrected_force(x, accel)
    C0 = quat_to_dcm(x[Q])
    Cm = C0 @ exp_so3(w * (0.5 * dt))
    C1 = C0 @ exp_so3(w * dt)
    a_n = Cm @ f + gravity_n(g)
    out = x.copy()
    out[V] = x[V] + a_n * dt
    out[P] = x[P] + 0.5 * (x[V] + out[V]) * dt
    out[Q] = dcm_to_quat(C1)
    return out


def error_dynamics(x: np.ndarray, gyro_prev: np.ndarray, gyro: np.ndarray, accel: np.ndarray, dt: float
                   ) -> np.ndarray:
    """Continuous-time error dynamics F (21, 21) over one mechanisation step (METHOD.md eq. 4, ENU, no Earth rate).

    Evaluated at the mid-interval attitude ``C_m`` the mechanisation uses:
    ``δṙ = δv``; ``δv̇ = [f_n×] ψ − C_m D_a⁻¹ (δb_a + diag(f̂) δs_a)``; ``ψ̇ = C_m D_g⁻¹ (δb_g + diag(ω̂) δs_g)``;
    ``δḃ = 0`` for each sensor-error state (random walks). ``D = diag(1 + ŝ)``. With the misalignment states (27, 27):
    ``ψ̇ = C_g (δb_g + diag(ω̂) δs_g + W(ω̂) δn_g)``, ``C_g = C_m Â⁻¹`` (:func:`mis_rate_matrix`).
    """
    w = corrected_rate(x, gyro_prev, gyro)
    f = corrected_force(x, accel)
    Cm = quat_to_dcm(x[Q]) @ exp_so3(w * (0.5 * dt))
    Ca = Cm / (1.0 + x[SA])[None, :]
    Cg = gyro_cg(x, Cm)
    ne = st.n_err(x)
    F = np.zeros((ne, ne))
    F[DR, DV] = np.eye(3)
    F[DV, PSI] = skew(Cm @ f)
    F[DV, DBA] = -Ca
    F[DV, DSA] = -Ca * f[None, :]
    F[PSI, DBG] = Cg
    F[PSI, DSG] = Cg * w[None, :]
    if ne == st.NE_MIS:
        F[PSI, st.DMG] = Cg @ mis_rate_matrix(w)
    return F


def process_noise(dt: float, params: Coefficients, ne: int = st.NE_MIS, bias_drive: float | None = None
                  ) -> np.ndarray:
    """Discrete process noise Qd (ne, ne) for a propagation interval of ``dt`` seconds (diagonal);
    ``bias_drive`` (rad/s/√s) replaces ``params.gyro_bias_drive`` when given (the drive adapted to the
    innovations' whiteness, :func:`white_drive`)."""
    q = np.zeros(ne)
    if ne == st.NE_MIS:
        q[st.DMG] = params.gyro_mis_drive**2
    q[DV] = params.accel_noise**2
    q[PSI] = params.gyro_noise**2
    q[DBG] = (params.gyro_bias_drive if bias_drive is None else bias_drive) ** 2
    q[DBA] = params.accel_bias_drive**2
    q[DSG] = params.gyro_scale_drive**2
    q[DSA] = params.accel_scale_drive**2
    return np.diag(q * dt)


def propagate_covariance(Pm: np.ndarray, F_dt: np.ndarray, dt: float, params: Coefficients,
                         bias_drive: float | None = None) -> np.ndarray:
    """P ← Φ P Φᵀ + Qd with Φ = I + Σ F_k dt_k (``F_dt``, accumulated over the decimated steps); new (ne, ne).
    ``bias_drive``: the gyro-bias drive in force (:func:`process_noise`)."""
    ne = Pm.shape[0]
    Phi = np.eye(ne) + F_dt
    out = Phi @ Pm @ Phi.T + process_noise(dt, params, ne, bias_drive)
    return 0.5 * (out + out.T)


def predict(x: np.ndarray, Pm: np.ndarray, gyro_prev: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
            dt: float, g: float, params: Coefficients) -> tuple[np.ndarray, np.ndarray]:
    """One prediction step (mechanisation + covariance over ``dt``): new ``(x, P)``.

    The filter itself propagates P every ``params.cov_every`` steps with the accumulated Σ F dt; this is the
    single-step form (``cov_every=1``).
    """
    F = error_dynamics(x, gyro_prev, gyro, accel, dt)
    return mechanise(x, gyro_prev, gyro, accel, dt, g), propagate_covariance(Pm, F * dt, dt, params)


def initial_covariance(params: Coefficients) -> np.ndarray:
    """P0 (27, 27), diagonal from the initial sigmas (heading: ``heading_sigma0_rad`` on ψ_z)."""
    s = np.zeros(st.NE_MIS)
    s[st.DMG] = params.gyro_mis_sigma0
    s[DR] = params.pos_sigma0_m
    s[DV] = params.vel_sigma0_m_s
    s[PSI] = params.att_sigma0_rad
    s[PSI.start + 2] = params.heading_sigma0_rad
    s[DBG] = params.gyro_bias_sigma0
    s[DBA] = params.accel_bias_sigma0
    s[DSG] = params.gyro_scale_sigma0
    s[DSA] = params.accel_scale_sigma0
    return np.diag(s**2)


# --- measurement models ------------------------------------------------------------------------------------

def h_position(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pseudo-position (eq. 5): y = p_n (m); H = −I on δr."""
    H = np.zeros((3, st.n_err(x)))
    H[:, DR] = -np.eye(3)
    return x[P].copy(), H


def h_velocity(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pseudo-velocity: y = v_n (m/s); H = −I on δv."""
    H = np.zeros((3, st.n_err(x)))
    H[:, DV] = -np.eye(3)
    return x[V].copy(), H



def accel_window_terms(x: np.ndarray, gyro_prev: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
                       dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """One mechanisation step's share of the window accelerometer update: ``(f_n dt (3,), C_a dt (3, 3),
    C_a diag(f̂) dt (3, 3), |ω̂|² dt)`` with ``f_n = C_m f̂`` (m/s², n) at the mid-interval attitude,
    ``C_a = C_m D_a⁻¹`` — the same quantities the error dynamics use (:func:`error_dynamics`) — and the
    corrected rate ω̂ (rad/s; its window mean square gates the update)."""
    w = corrected_rate(x, gyro_prev, gyro)
    f = corrected_force(x, accel)
    Cm = quat_to_dcm(x[Q]) @ exp_so3(w * (0.5 * dt))
    Ca = Cm / (1.0 + x[SA])[None, :]
    return (Cm @ f) * dt, Ca * dt, (Ca * f[None, :]) * dt, float(w @ w) * dt


def accel_window_gyro_terms(x: np.ndarray, gyro_prev: np.ndarray, gyro: np.ndarray, accel: np.ndarray, dt: float,
                            sum_g: np.ndarray, sum_gs: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step's share of the in-window attitude-error terms: ``(C_g dt, C_g diag(ω̂) dt, [f_n×] G_mid dt,
    [f_n×] G_s,mid dt)`` (each (3, 3)) where ``G = sum_g``, ``G_s = sum_gs`` are the running window integrals
    of ``C_g`` and ``C_g diag(ω̂)`` before this step and ``G_mid = G + C_g dt / 2`` (mid-step)."""
    w = corrected_rate(x, gyro_prev, gyro)
    f = corrected_force(x, accel)
    Cm = quat_to_dcm(x[Q]) @ exp_so3(w * (0.5 * dt))
    Cg = gyro_cg(x, Cm)
    Cgs = Cg * w[None, :]
    sf = skew(Cm @ f)
    return Cg * dt, Cgs * dt, sf @ (sum_g + 0.5 * dt * Cg) * dt, sf @ (sum_gs + 0.5 * dt * Cgs) * dt


def accel_window_mis_terms(x: np.ndarray, gyro_prev: np.ndarray, gyro: np.ndarray, accel: np.ndarray, dt: float,
                           sum_gm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The misalignment states' share of the in-window terms (nominal state (28,)): ``(C_g W(ω̂) dt,
    [f_n×] G_m,mid dt)`` (each (3, 6)), ``G_m = sum_gm`` the running window integral of ``C_g W(ω̂)``
    (:func:`mis_rate_matrix`) before this step, ``G_m,mid = G_m + C_g W dt / 2``."""
    w = corrected_rate(x, gyro_prev, gyro)
    f = corrected_force(x, accel)
    Cm = quat_to_dcm(x[Q]) @ exp_so3(w * (0.5 * dt))
    CgW = gyro_cg(x, Cm) @ mis_rate_matrix(w)
    return CgW * dt, skew(Cm @ f) @ (sum_gm + 0.5 * dt * CgW) * dt


def h_accel_window(sum_fn: np.ndarray, sum_ca: np.ndarray, sum_caf: np.ndarray, window_s: float,
                   gyro_terms: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
                   mis_terms: tuple[np.ndarray, np.ndarray] | None = None, ne: int = NE
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Window accelerometer update: the mean specific force in n over a window (sums of
    :func:`accel_window_terms` over ``window_s`` seconds) observes ``−g_n = [0, 0, g]``.

    Walking accelerations alternate and the walker's velocity is bounded, so the true mean acceleration over a
    window of about a stride is small (the measurement noise: ``FilterParams.accel_window_sigma``). The
    "measurement" is the model's ``y = mean(C_nb f)`` (m/s², n) of the truth, ``y_pred = mean(C̃ f̂)``; to first
    order with ψ constant over the window ``y = y_pred + H dx``, H on ψ: ``−[f̄_n×]``, on δb_a: ``mean(C_a)``,
    on δs_a: ``mean(C_a diag(f̂))``. The innovation is ``[0, 0, g] − y_pred``.

    ``gyro_terms`` = the window sums ``(G(T), G_s(T), ∫[f_n×]G dt, ∫[f_n×]G_s dt)`` of
    :func:`accel_window_gyro_terms`: ψ is then not taken constant but ``ψ(t) = ψ_end − (G(T) − G(t)) δb_g −
    (G_s(T) − G_s(t)) δs_g``, which adds H on δb_g: ``([F×] G(T) − ∫[f_n×]G dt) / T`` (F = Σ f_n dt) and
    likewise on δs_g. ``mis_terms`` = ``(G_m(T), ∫[f_n×]G_m dt)`` of :func:`accel_window_mis_terms` adds the
    same form on δn_g (``ne`` = 27, the error-state size).
    """
    fbar = sum_fn / window_s
    H = np.zeros((3, ne))
    H[:, PSI] = -skew(fbar)
    H[:, DBA] = sum_ca / window_s
    H[:, DSA] = sum_caf / window_s
    if gyro_terms is not None:
        G, Gs, SG_, SGs = gyro_terms
        sF = skew(sum_fn)
        H[:, DBG] = (sF @ G - SG_) / window_s
        H[:, DSG] = (sF @ Gs - SGs) / window_s
        if mis_terms is not None:
            Gm, SGm = mis_terms
            H[:, st.DMG] = (sF @ Gm - SGm) / window_s
    return fbar, H


def h_mag(x: np.ndarray, m_ref_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Magnetometer in a QSMF period (eqs. 9–10): y = C_nbᵀ m_ref_n (µT, b); H on ψ: ``C̃ᵀ [m_ref_n×]``."""
    C = quat_to_dcm(x[Q])
    H = np.zeros((3, st.n_err(x)))
    H[:, PSI] = C.T @ skew(m_ref_n)
    return C.T @ m_ref_n, H


def h_mag_relative(x: np.ndarray, m_ref_n: np.ndarray, w_hat: np.ndarray | None = None, lag_s: float = 0.0,
                   hard_iron_uT: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Relative-attitude magnetometer model (``mag_mode='relative'``, stochastic cloning): y = m_b (µT, b).

    The reference ``m_ref_n`` was captured at t0 with the attitude estimate of that time; its error
    ``δm = m_ref_n − m_n`` (µT, n) is a cloned state (:func:`clone_reference`), so ``y = C_nbᵀ (m_ref_n − δm)``
    and to first order ``y = C̃ᵀ m_ref_n + C̃ᵀ [m_ref_n×] ψ − C̃ᵀ δm``. With δm ≈ [m_ref_n×] ψ(t0) this observes
    ``[m_ref_n×] (ψ(t) − ψ(t0))``: the gyro integration error over the interval (two axes: rotation about the
    field is invisible), not the absolute tilt/heading.

    Residual magnetometer lag τ (s; after :func:`imu.detect.estimate_time_offsets`): the sample stamped t saw
    the field at t − τ, ``m_b(t − τ) ≈ (I + τ [ω×]) m_b`` (ṁ_b = −ω × m_b), so with ``L = I + τ̂ [ω̂×]``
    (``w_hat`` rad/s, b, taken as given: its error × τ is second order) ``y_pred = L C̃ᵀ m_ref_n``, H and Hm are
    multiplied by L, and the error dτ = τ̂ − τ has the column ``−(ω̂ × y_pred)`` (= −(ω̂ × C̃ᵀ m_ref_n) + O(τ̂)).
    Residual hard iron h (µT, b; after the one removed in :func:`filter.run.prepare`): it does not rotate,
    ``y = … + h``, so ``y_pred`` gains ``hard_iron_uT`` and the error δh = ĥ − h has the columns −I (not
    returned).
    Returns ``(y_pred (3,), H (3, ne) on dx, Hm (3, 3) on δm, Hl (3,) on dτ)``.
    """
    C = quat_to_dcm(x[Q])
    y, H = h_mag(x, m_ref_n)
    h = np.zeros(3) if hard_iron_uT is None else hard_iron_uT
    if w_hat is None:
        return y + h, H, -C.T, np.zeros(3)
    L = np.eye(3) + lag_s * skew(w_hat)
    y_pred = L @ y
    return y_pred + h, L @ H, -L @ C.T, -np.cross(w_hat, y_pred)


def clone_reference(Pa: np.ndarray, m_ref_n: np.ndarray, capture_var: float,
                    hard_iron: tuple[slice, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Covariance rows of a new reference-field clone: ``δm = [m_ref_n×] ψ(t0) − C̄ δh + ε`` (µT, n).

    ``Pa`` (n, n): the covariance of the (augmented) error state, whose clone rows are zero; ε the mean capture
    noise with variance ``capture_var`` (µT² per axis, independent of the state); ``hard_iron`` = (slice of δh
    in ``Pa``, C̄ (3, 3) the mean capture attitude): the reference was captured as mean(C̃ (m − ĥ)), so a
    residual hard-iron error δh enters it (None: no such state). With J the (3, n) map of δm on the error state
    (``[m×]`` on ψ, ``−C̄`` on δh), returns ``(J Pa (3, n): cov(δm, ·), J Pa Jᵀ + capture_var I (3, 3): cov(δm))``.
    The clone is static afterwards (identity transition, no process noise): its cross-covariance with the
    state follows the state's transition, ``cov(dx, δm) ← Φ cov(dx, δm)``.
    """
    J = np.zeros((3, Pa.shape[0]))
    J[:, PSI] = skew(m_ref_n)
    if hard_iron is not None:
        J[:, hard_iron[0]] = -hard_iron[1]
    rows = J @ Pa
    block = rows @ J.T + capture_var * np.eye(3)
    return rows, 0.5 * (block + block.T)


#: forgetting length (accepted updates) of the running mean |ν|² that scales the period-join tolerance
JOIN_N = 100


def join_field(m_new_n: np.ndarray, m_ref_n: np.ndarray, tol_uT: float, scatter_k: float,
               mean_nu2: float, tol_max_uT: float = math.inf) -> bool:
    """Whether a new QSMF period's captured field ``m_new_n`` (3,) (µT, n, hard iron removed, the filter's attitude)
    is the same field as the held reference ``m_ref_n`` (3,) — a false split of one uniform field
    (``FilterParams.mag_join_periods``): vector and magnitude agree within max(``tol_uT``, ``scatter_k`` ·
    √``mean_nu2``), with ``mean_nu2`` the running mean |ν|² (µT²) of the accepted relative-update innovations (the
    readings' scatter about the reference: the log's own dynamic errors plus the filter's attitude error), capped
    at ``tol_max_uT`` (never below ``tol_uT``)."""
    tol = min(max(tol_uT, scatter_k * math.sqrt(mean_nu2)), max(tol_max_uT, tol_uT))
    d = float(np.linalg.norm(np.asarray(m_new_n) - np.asarray(m_ref_n)))
    dn = abs(float(np.linalg.norm(m_new_n)) - float(np.linalg.norm(m_ref_n)))
    return d < tol and dn < tol


def spread_ok(var_uT2: float, age_s: float, tau_s: float, sd_max_uT: float) -> bool:
    """Whether the log's recent spread of |m| allows a period join (``FilterParams.mag_join_spread_max_uT``):
    ``var_uT2`` is the exponentially weighted variance of |m| (µT², time constant ``tau_s``, every magnetometer
    sample since the first, ``age_s`` ago), corrected for its start-up (÷ (1 − exp(−age/τ)); none at age 0 → no
    join); its square root must be below ``sd_max_uT`` (inf = no test). A field whose magnitude moves by tens of µT
    within seconds (a magnetically disturbed walk) is no uniform field: a split there is more likely a real change
    of field, and one that keeps |m| (a rotation) passes the vector/magnitude test."""
    if math.isinf(sd_max_uT):
        return True
    c = 1.0 - math.exp(-age_s / tau_s)
    if not c > 0.0:
        return False
    return math.sqrt(var_uT2 / c) < sd_max_uT




def h_zero_rate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quasi-static zero rate (eq. 11): y = raw gyro = b_g (rad/s, b) while ω_b = 0; H = −I on δb_g."""
    H = np.zeros((3, st.n_err(x)))
    H[:, DBG] = -np.eye(3)
    return x[BG].copy(), H


def sustained_clipping(t_ns: np.ndarray, saturated: np.ndarray, window_s: float, min_fraction: float
                       ) -> np.ndarray:
    """Clipped accelerometer samples within sustained clipping (N,) bool — causal.

    Sample k counts when it is clipped and at least ``min_fraction`` of the accelerometer samples with time in
    (t_k − ``window_s``, t_k] are clipped (integer-ns window; ``min_fraction`` 0 = every clipped sample). The
    streaming EKF computes the same flag sample by sample (:meth:`filter.GyroCalibrationEKF.step_accel`).
    """
    t = np.asarray(t_ns, np.int64)
    sat = np.asarray(saturated, bool)
    if len(t) == 0:
        return np.zeros(0, bool)
    w_ns = round(window_s * 1e9)
    first = np.searchsorted(t, t - w_ns, side="right")
    csum = np.concatenate([[0], np.cumsum(sat, dtype=np.int64)])
    idx = np.arange(len(t))
    n_all = idx + 1 - first
    n_sat = csum[idx + 1] - csum[first]
    return sat & (n_sat >= min_fraction * n_all)


def innovation_correlation_factor(u: np.ndarray, block: int) -> float:
    """Batch-means factor of a sequence of standardised innovations ``u`` (n, m) in time order (m ≤ 3; each row
    ν / √diag S of one update): mean over the n − block + 1 overlapping blocks of |Σ_block u|², divided by
    block · mean |u|², at least 1 (1 = white innovations; an AR(1) sequence with lag-1 correlation ρ gives
    ≈ (1 + ρ)/(1 − ρ) for a long block). The effective number of independent updates in a block is block /
    factor, so scaling R by it stops time-correlated errors from being averaged down as if they were white.
    1 when ``block`` ≤ 1, the sequence is shorter than the block, or all zero."""
    return batch_means_factor(u, None, block)[0]


def white_shrink_floor(alpha_cm: float, corr: float, shrink_min: float, white_max: float) -> float:
    """The lower bound on the magnetometer's R factor earned over a long window (``FilterParams.mag_shrink_window``).

    ``alpha_cm`` = (Σ νᵀν − Σ tr(H P Hᵀ)) / Σ tr(R0) over the window (covariance matching), ``corr`` its
    innovations' correlation factor (:func:`innovation_correlation_factor`, ≥ 1). The floor is
    a^w with a = clip(alpha_cm · corr, ``shrink_min``, 1) and the whiteness weight w = clip((``white_max`` − corr) /
    (``white_max`` − 1), 0, 1): white innovations (corr 1) earn the whole shrink, correlated ones (corr ≥
    ``white_max``) none (floor 1, i.e. R is only ever inflated); ``white_max`` inf → w = 1."""
    a = min(max(alpha_cm * corr, shrink_min), 1.0)
    if math.isinf(white_max):
        return a
    return float(a ** whiteness_weight(corr, white_max))


def whiteness_weight(corr: float, white_max: float) -> float:
    """w = clip((``white_max`` − corr) / (``white_max`` − 1), 0, 1) of an innovation correlation factor ``corr``
    (≥ 1): 1 for white innovations, 0 at or above ``white_max``; ``white_max`` inf → 1."""
    if math.isinf(white_max):
        return 1.0
    return min(max((white_max - corr) / (white_max - 1.0), 0.0), 1.0)


def white_drive(drive: float, drive_white: float, w: float) -> float:
    """The gyro-bias drive (rad/s/√s) at whiteness weight ``w`` (:func:`whiteness_weight`, 0..1) of the long
    magnetometer window (``FilterParams.gyro_bias_drive_white``): geometric between ``drive`` (w = 0, correlated
    innovations: walking-motion errors the updates do not model) and ``drive_white`` (w = 1, white: the models
    hold), drive · (drive_white / drive)^w; linear when either is 0."""
    if drive <= 0.0 or drive_white <= 0.0:
        return drive if w <= 0.0 else (drive_white if w >= 1.0 else drive * (1.0 - w) + drive_white * w)
    return float(drive * (drive_white / drive) ** w)


def block_nis(u: np.ndarray, block: int, dim: int) -> float:
    """The NIS of block sums of standardised innovations ``u`` (n, 3; rows ν/√diag S, zero-padded to 3) in time
    order: mean over the n − block + 1 overlapping blocks of |Σ_block u|² / (block · ``dim``) (``dim`` the
    update's dimension). 1 for innovations that are white with the covariance S the filter assumes; above 1
    when their low-frequency power exceeds it (errors correlated over the block that the filter averages down
    as if white); 1 when the sequence is shorter than the block. Unlike :func:`innovation_correlation_factor`
    it is normalised by the filter's S, not by the innovations' own scatter, so an R already inflated by the
    adaptation (``mag_nis_window``) counts."""
    u = np.asarray(u, dtype=np.float64)
    if block < 1 or len(u) < block:
        return 1.0
    c = np.cumsum(np.vstack([np.zeros((1, u.shape[1])), u]), axis=0)
    s = c[block:] - c[:-block]
    return float(np.sum(s * s) / (len(s) * block * dim))


def correlation_sigma_factor(k_block: float, w: float) -> float:
    """The factor on the reported gyro-bias σ (``FilterParams.sigma_corr_block``): √(max(k_B, 1)^(1 − w)) with
    ``k_block`` k_B the long magnetometer window's :func:`block_nis` over blocks of ``sigma_corr_block`` updates
    and ``w`` (0..1) its whiteness weight (:func:`whiteness_weight`): 1 for white innovations (w = 1), √k_B for
    correlated ones (w = 0)."""
    return float(math.sqrt(max(k_block, 1.0) ** (1.0 - min(max(w, 0.0), 1.0))))
