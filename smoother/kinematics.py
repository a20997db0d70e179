"""Sample-rate kinematics the graph is built from: gyro attitude integration, stride cadence, windowed means
rotated into a keyframe's body frame and the complementary-filter initial attitude (the hard-iron sphere fit
is :func:`imu.detect.field.sphere_fit`).

Quaternions are Hamilton [w, x, y, z], q_nb maps b to n (ENU); see :mod:`imu`.
"""

from __future__ import annotations

import numpy as np

from imu._jit import numba
from imu.detect.field import rotate as _imu_rotate
from imu.detect.field import sphere_fit  # noqa: F401 - re-exported: the smoother pipeline imports it from here
from imu.rotations import log_so3_1, quat_exp1, quat_mul1, quat_step_into, quat_to_dcm, quat_to_dcm1


@numba.njit(cache=True)
def _integrate(omega: np.ndarray, dt: np.ndarray, q0: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    # the arithmetic of quat_mul1(q, quat_exp1(ω dt)) and the normalisation, in scalars (no per-sample allocation)
    n = omega.shape[0]
    q = np.empty((n, 4))
    q[0] = q0
    for k in range(n - 1):
        quat_step_into(q[k], omega[k, 0] * dt[k], omega[k, 1] * dt[k], omega[k, 2] * dt[k], q[k + 1])
    return q


def integrate_gyro(omega_b: np.ndarray, dt_s: np.ndarray, q0: np.ndarray | None = None) -> np.ndarray:
    """Attitude q_nb (N, 4) from body rates ``omega_b`` (N, 3) rad/s held over ``dt_s`` (N,) s (the last dt is
    unused); starts at ``q0`` (identity by default)."""
    q0 = np.array([1.0, 0.0, 0.0, 0.0]) if q0 is None else np.asarray(q0, dtype=np.float64)
    return _integrate(np.ascontiguousarray(omega_b, dtype=np.float64), np.ascontiguousarray(dt_s, dtype=np.float64), q0)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q) v for q (N, 4) and v (N, 3) -> (N, 3): :func:`imu.detect.field.rotate` (compiled, no (N,3,3)
    temporaries; other shapes broadcast as numpy does)."""
    return _imu_rotate(np.asarray(q, dtype=np.float64), np.asarray(v, dtype=np.float64))


def rotate_inv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)ᵀ v for q (N, 4), v (N, 3)."""
    qc = q.copy()
    qc[:, 1:] *= -1.0
    return rotate(qc, v)


def windowed_means(
    t_s: np.ndarray, values: np.ndarray, centres_s: np.ndarray, width_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean of ``values`` (N, k) over [c − w/2, c + w/2) for each centre (M,) via prefix sums.

    Returns (means (M, k), i0 (M,), i1 (M,)); rows with no sample are NaN.
    """
    cs = np.vstack([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0)])
    i0 = np.searchsorted(t_s, centres_s - 0.5 * width_s)
    i1 = np.searchsorted(t_s, centres_s + 0.5 * width_s)
    n = (i1 - i0).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = (cs[i1] - cs[i0]) / n[:, None]
    means[n == 0] = np.nan
    return means, i0, i1


def stride_period(
    t_s: np.ndarray, accel_m_s2: np.ndarray, lo_s: float = 0.7, hi_s: float = 1.6, default_s: float = 1.0
) -> tuple[float, float]:
    """Dominant stride period (s) of the specific-force norm (autocorrelation peak in [lo, hi]) and its
    normalised autocorrelation (0..1; low = no periodic gait). Falls back to ``default_s`` below 0.2."""
    if len(t_s) < 10:
        return default_s, 0.0
    dt = float(np.median(np.diff(t_s)))
    rate = 1.0 / dt
    step = max(1, round(rate / 50.0))  # ~50 Hz is plenty for cadence
    a = np.linalg.norm(accel_m_s2[::step], axis=1)
    a = a - a.mean()
    n = len(a)
    if n < int(2 * hi_s * rate / step) or not np.any(a):
        return default_s, 0.0
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(a, nfft)
    ac = np.fft.irfft(f * np.conj(f), nfft)[:n]
    ac = ac / ac[0] / (1.0 - np.arange(n) / n)  # unbiased, normalised
    lags = np.arange(n) * dt * step
    sel = (lags >= lo_s) & (lags <= hi_s)
    if not sel.any():
        return default_s, 0.0
    idx = np.flatnonzero(sel)
    best = float(ac[idx].max())
    # the shortest local maximum close to the best one: a stride, not a multiple of it
    loc = [j for j in idx if 0 < j < n - 1 and ac[j] >= ac[j - 1] and ac[j] >= ac[j + 1] and ac[j] >= 0.9 * best]
    k = int(loc[0]) if loc else int(idx[np.argmax(ac[idx])])
    peak = float(ac[k])
    if peak < 0.2:
        return default_s, peak
    return float(lags[k]), peak


@numba.njit(cache=True)
def _triad(f: np.ndarray, m: np.ndarray, use_mag: bool) -> np.ndarray:  # pragma: no cover - numba
    up = f / np.sqrt(np.sum(f * f))
    if use_mag:
        mh = m - np.sum(m * up) * up
        nm = np.sqrt(np.sum(mh * mh))
    else:
        nm = 0.0
    if nm < 1e-9:
        mh = np.array([0.0, 1.0, 0.0]) - up[1] * up
        nm = np.sqrt(np.sum(mh * mh))
        if nm < 1e-9:
            mh = np.array([0.0, 0.0, 1.0]) - up[2] * up
            nm = np.sqrt(np.sum(mh * mh))
    north = mh / nm
    east = np.cross(north, up)
    R_nb = np.empty((3, 3))
    R_nb[0] = east
    R_nb[1] = north
    R_nb[2] = up
    return R_nb


#: R (3, 3) of a unit quaternion (4,), compiled (the name tests/test_smoother_kernels.py imports).
_quat_to_dcm1 = quat_to_dcm1


@numba.njit(cache=True)
def _complementary(
    omega: np.ndarray, dt: np.ndarray, f: np.ndarray, m: np.ndarray, has_mag: np.ndarray, tau: float, every: int
) -> np.ndarray:  # pragma: no cover - numba
    n = omega.shape[0]
    q = np.empty((n, 4))
    # start: TRIAD of the first second's mean
    k0 = min(n, every * 10)
    f0 = np.zeros(3)
    m0 = np.zeros(3)
    nm = 0
    for k in range(k0):
        f0 += f[k]
        if has_mag[k]:
            m0 += m[k]
            nm += 1
    R0 = _triad(f0, m0, nm > 0)
    # dcm -> quat
    tr = R0[0, 0] + R0[1, 1] + R0[2, 2]
    qc = np.empty(4)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        qc[0] = 0.25 * s
        qc[1] = (R0[2, 1] - R0[1, 2]) / s
        qc[2] = (R0[0, 2] - R0[2, 0]) / s
        qc[3] = (R0[1, 0] - R0[0, 1]) / s
    else:
        phi = log_so3_1(R0)
        qc = quat_exp1(phi)
    qc = qc / np.sqrt(np.sum(qc * qc))
    fa = np.zeros(3)
    ma = np.zeros(3)
    na = 0
    nma = 0
    tacc = 0.0
    for k in range(n):
        q[k] = qc
        fa += f[k]
        na += 1
        if has_mag[k]:
            ma += m[k]
            nma += 1
        tacc += dt[k]
        if na >= every:
            R = quat_to_dcm1(qc)
            Rt = _triad(fa / na, ma / max(nma, 1), nma > 0)
            if nma == 0:
                # tilt only: keep the current heading by building TRIAD with the current north axis
                # (nma == 0 is True here; a runtime bool, not the literal True, which numba would compile as a
                # second specialisation of _triad)
                Rt = _triad(fa / na, R[1], nma == 0)
            E = Rt @ R.T  # rotation from current to target, in n
            phi = log_so3_1(E) * min(1.0, tacc / tau)
            dq = quat_exp1(phi)
            qc = quat_mul1(dq, qc)
            fa[:] = 0.0
            ma[:] = 0.0
            na = 0
            nma = 0
            tacc = 0.0
        # qc <- normalised quat_mul1(qc, quat_exp1(omega[k] dt[k])), the same arithmetic in scalars (no allocation)
        quat_step_into(qc, omega[k, 0] * dt[k], omega[k, 1] * dt[k], omega[k, 2] * dt[k], qc)
    return q


def complementary_attitude(
    omega_b: np.ndarray,
    dt_s: np.ndarray,
    f_b: np.ndarray,
    m_b: np.ndarray | None,
    tau_s: float = 2.0,
    update_hz: float = 20.0,
) -> np.ndarray:
    """Initial attitude q_nb (N, 4): gyro integration blended towards TRIAD(accel, mag) with time constant
    ``tau_s`` (REAL-DATA-NOTES pitfall 3). ``m_b`` (N, 3) µT hard-iron corrected, NaN rows = no reading;
    without a field the heading is the gyro's (starting at 0)."""
    n = len(omega_b)
    rate = 1.0 / max(float(np.median(dt_s)), 1e-6)
    every = max(1, round(rate / update_hz))
    if m_b is None:
        m = np.zeros((n, 3))
        has = np.zeros(n, dtype=np.bool_)
    else:
        has = np.isfinite(m_b).all(axis=1)
        m = np.where(has[:, None], m_b, 0.0)
    return _complementary(
        np.ascontiguousarray(omega_b, dtype=np.float64),
        np.ascontiguousarray(dt_s),
        np.ascontiguousarray(f_b, dtype=np.float64),
        np.ascontiguousarray(m),
        has,
        float(tau_s),
        every,
    )


def dcm(q: np.ndarray) -> np.ndarray:
    """R_nb (..., 3, 3) of q_nb (..., 4)."""
    return quat_to_dcm(q)


#: Parameterisations of the gyro-matrix correction D (measured = (I + D) ω + b about the current matrix):
#: name -> number of parameters. 'off': the per-axis scale only; 'symmetric': + the symmetric off-diagonal
#: part (non-orthogonal sensing axes); 'full': + all six off-diagonals (the antisymmetric part is a rotation
#: of the gyro frame that the attitude absorbs, see :class:`smoother.SmootherParams`).
GYRO_MATRIX_PARAMS: dict[str, int] = {"off": 3, "symmetric": 6, "full": 9}
_OFF = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))  # row-major off-diagonals (the 'full' order)
_SYM = ((0, 1), (0, 2), (1, 2))


def gyro_matrix(params: np.ndarray) -> np.ndarray:
    """D (3, 3) from its parameters (n_s,): [s_x, s_y, s_z] on the diagonal, then (n_s = 6) the symmetric
    off-diagonals [d_xy, d_xz, d_yz] or (n_s = 9) the row-major off-diagonals [d_xy, d_xz, d_yx, d_yz, d_zx,
    d_zy] (dimensionless)."""
    p = np.asarray(params, dtype=np.float64)
    D = np.diag(p[:3])
    if len(p) == 6:
        for v, (i, j) in zip(p[3:].tolist(), _SYM):
            D[i, j] = D[j, i] = v
    elif len(p) == 9:
        for v, (i, j) in zip(p[3:].tolist(), _OFF):
            D[i, j] = v
    elif len(p) != 3:
        raise ValueError(f"gyro_matrix: 3, 6 or 9 parameters, got {len(p)}")
    return D


def gyro_matrix_params(D: np.ndarray, n_params: int) -> np.ndarray:
    """The parameters (n_params,) of :func:`gyro_matrix` nearest to ``D`` (3, 3): its diagonal, and the mean of
    each symmetric off-diagonal pair (6) or every off-diagonal (9)."""
    D = np.asarray(D, dtype=np.float64)
    out = [D[0, 0], D[1, 1], D[2, 2]]
    if n_params == 6:
        out += [0.5 * (D[i, j] + D[j, i]) for i, j in _SYM]
    elif n_params == 9:
        out += [D[i, j] for i, j in _OFF]
    return np.array(out)


def rate_jacobian(g_b: np.ndarray, n_params: int) -> np.ndarray:
    """∂(D g)/∂params (N, 3, n_params) of the rates ``g_b`` (N, 3) for :func:`gyro_matrix`'s parameters."""
    g = np.asarray(g_b, dtype=np.float64)
    n = len(g)
    G = np.zeros((n, 3, n_params))
    for a in range(3):
        G[:, a, a] = g[:, a]
    if n_params == 6:
        for c, (i, j) in enumerate(_SYM):
            G[:, i, 3 + c] = g[:, j]
            G[:, j, 3 + c] = g[:, i]
    elif n_params == 9:
        for c, (i, j) in enumerate(_OFF):
            G[:, i, 3 + c] = g[:, j]
    return G


def measured_bias_map(A: np.ndarray, bias: np.ndarray, n_params: int) -> np.ndarray:
    """The map T (K, 3, n_params) from a gyro-matrix correction δ to the error of the bias in the measured gyro's
    units, b = M0 (I + D(δ)) b', whose sigma the reference reports: δb ≈ M0 (δB − (A − G(b')) δ), with A the
    scale-to-bias map (K, 3, n_params) (:func:`scale_to_bias`), b' the keyframe biases (K, 3) rad/s in the
    corrected units and G(b') = ∂(D(δ) b')/∂δ (:func:`rate_jacobian`). A carries the measured rate g = ω + b',
    so A − G(b') carries the true rate only: at rest a gyro-matrix error does not move the measured bias."""
    return np.asarray(A, dtype=np.float64) - rate_jacobian(bias, n_params)


def scale_to_bias(
    w_b: np.ndarray,
    g_b: np.ndarray,
    dt_s: np.ndarray,
    kf: np.ndarray,
    ok: np.ndarray,
    n_params: int = 3,
    q_nb: np.ndarray | None = None,
) -> np.ndarray:
    """Per keyframe interval, the map A (K, 3, n_params) from a gyro-matrix correction δ (n_params,) (the
    parameters of :func:`gyro_matrix`; 3 = per-axis scale only) to the constant bias with the same first-order
    effect on the preintegrated rotation.

    Model: rate = g − b − D(δ) g per sample (``g_b`` (N, 3) the gyro corrected by the current matrix, rad/s;
    ``w_b`` (N, 3) the bias-corrected rate). With the right-perturbation Jacobian ∂ΔR_ij/∂ω_k = ΔR_{k+1,j}ᵀ
    J_r(ω_k dt) dt, d(ΔR)/db = −Σ_k ΔR_{k+1,j}ᵀ J_r dt and d(ΔR)/dδ = −Σ_k ΔR_{k+1,j}ᵀ J_r G_k dt with
    G_k = ∂(D g_k)/∂δ (:func:`rate_jacobian`; diag(g_k) for the scale), so A = (Σ_k R_{k+1} J_r dt)⁻¹
    Σ_k R_{k+1} J_r G_k dt (the common R_jᵀ cancels). ``kf`` (K,) keyframe sample indices; ``ok`` (K−1,)
    intervals with an IMU factor; A = 0 elsewhere (and for the last keyframe). ``q_nb`` (N, 4): the attitude
    integrated from ``w_b`` if the caller has it (:func:`integrate_gyro`). Compiled:
    :func:`smoother.preintegrate.scale_to_bias_sums`.
    """
    from smoother.preintegrate import scale_to_bias_sums

    q = integrate_gyro(w_b, dt_s) if q_nb is None else q_nb
    src, row, col = np.nonzero(rate_jacobian(np.eye(3), n_params))  # G_k[row, col] = g_k[src]
    return scale_to_bias_sums(q, w_b, g_b, dt_s, kf, ok, (row, col, src), n_params)
