"""The compiled EKF's steps: the start-up state, the process-noise diagonal and the measurement rows of each update
(numba; the event functions that call them are :mod:`filter.events`; their Jacobians are checked by central
differences in ``tests/test_filter_math.py``).

State layout (:mod:`filter.state`): nominal x = [p 0:3, v 3:6, q 6:10, b_g 10:13, b_a 13:16, s_g 16:19,
s_a 19:22, n_g 22:28] and, with the magnetometer, the reference field, the residual hard iron and the lag after
it; error state dx = [δr 0:3, δv 3:6, ψ 6:9, δb_g 9:12, δb_a 12:15, δs_g 15:18, δs_a 18:21, δn_g 21:27] and the
same extra rows. The constants below name those offsets.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from filter.kernel_adapt import _triad
from filter.kernel_linalg import _dcm2quat, _mm3, _quat2dcm, _tally, _update

# nominal-state offsets
X_P, X_V, X_Q, X_BG, X_BA, X_SG, X_SA, X_MG = 0, 3, 6, 10, 13, 16, 19, 22
# error-state offsets
E_R, E_V, E_PSI, E_BG, E_BA, E_SG, E_SA, E_MG = 0, 3, 6, 9, 12, 15, 18, 21
#: error-state size (with the six gyro misalignment states)
NE = 27


@numba.njit(cache=True, nogil=True)
def _start_state(x, P, init_f, init_nf, init_m, init_nm, init_R, p0diag, rel, il, ih, lag_sigma0, hard_sigma0,
                 C0, C1):  # pragma: no cover - numba
    """The state at start-up (METHOD.md eq. 12): TRIAD of the start-up window's mean specific force and field in
    the first body frame, rotated to the current sample by ``init_R``; P = P0 (and the extra states' priors)."""
    f0 = init_f / init_nf
    m0 = init_m / init_nm if init_nm > 0 else np.zeros(3)
    _triad(f0, m0, init_nm > 0, C0)
    _mm3(C0, init_R, C1)
    q = np.zeros(4)
    _dcm2quat(C1, q)
    nq = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    x[:] = 0.0
    for j in range(4):
        x[X_Q + j] = q[j] / nq
    P[:] = 0.0
    for j in range(NE):
        P[j, j] = p0diag[j]
    if rel:
        P[il, il] = lag_sigma0 ** 2
        for j in range(3):
            P[ih + j, ih + j] = hard_sigma0 ** 2


@numba.njit(cache=True, nogil=True)
def _accel_window_rows(aw_fn, aw_ca, aw_caf, aw_g, aw_gs, aw_sg, aw_sgs, aw_gm, aw_sgm, aw_t, g, sigma, nu, H,
                       R):  # pragma: no cover - numba
    """The window accelerometer update (METHOD.md eqs. 6–8, the window form): the mean specific force in n
    observes −g_n (the walker's mean acceleration over about a stride is small); innovation ``nu``, H on ψ
    (−[f̄×]), δb_a, δs_a and the in-window columns on δb_g, δs_g, δn_g (ψ(t) = ψ_end − (G(T) − G(t)) δb_g − …);
    R = ``sigma``² I."""
    H[:] = 0.0
    R[:] = 0.0
    fbx, fby, fbz = aw_fn[0] / aw_t, aw_fn[1] / aw_t, aw_fn[2] / aw_t
    nu[0] = -fbx
    nu[1] = -fby
    nu[2] = g - fbz
    H[0, E_PSI + 1] = fbz
    H[0, E_PSI + 2] = -fby
    H[1, E_PSI] = -fbz
    H[1, E_PSI + 2] = fbx
    H[2, E_PSI] = fby
    H[2, E_PSI + 1] = -fbx
    for r in range(3):
        for c in range(3):
            H[r, E_BA + c] = aw_ca[r, c] / aw_t
            H[r, E_SA + c] = aw_caf[r, c] / aw_t
        R[r, r] = sigma ** 2
    for r in range(3):
        for c in range(3):
            sk = 0.0
            sks = 0.0
            for m in range(3):
                if r == 0:
                    fx = 0.0 if m == 0 else (-aw_fn[2] if m == 1 else aw_fn[1])
                elif r == 1:
                    fx = aw_fn[2] if m == 0 else (0.0 if m == 1 else -aw_fn[0])
                else:
                    fx = -aw_fn[1] if m == 0 else (aw_fn[0] if m == 1 else 0.0)
                sk += fx * aw_g[m, c]
                sks += fx * aw_gs[m, c]
            H[r, E_BG + c] = (sk - aw_sg[r, c]) / aw_t
            H[r, E_SG + c] = (sks - aw_sgs[r, c]) / aw_t
    for kk in range(6):
        # ([F×] G_m(T))_r − ∫[f_n×]G_m dt, F = aw_fn
        a0, a1, a2 = aw_gm[0, kk], aw_gm[1, kk], aw_gm[2, kk]
        cx0 = aw_fn[1] * a2 - aw_fn[2] * a1
        cx1 = aw_fn[2] * a0 - aw_fn[0] * a2
        cx2 = aw_fn[0] * a1 - aw_fn[1] * a0
        H[0, E_MG + kk] = (cx0 - aw_sgm[0, kk]) / aw_t
        H[1, E_MG + kk] = (cx1 - aw_sgm[1, kk]) / aw_t
        H[2, E_MG + kk] = (cx2 - aw_sgm[2, kk]) / aw_t


@numba.njit(cache=True, nogil=True)
def _pseudo_updates(x, P, pp_anchor, pp_hist, pp_len, cf, nu, H, R, st, counts, flags,
                    nis_sum):  # pragma: no cover - numba
    """Pseudo-position (METHOD.md eq. 5) and pseudo-velocity updates: the position change since the anchor
    observed as zero with σ = PSEUDO_SIGMA_FACTOR × the largest of the last periods' changes (clipped), then
    v_n = 0 with σ ``pseudo_vel_sigma_m_s``. Returns (the history's new length, flags)."""
    npp = pp_hist.shape[0]
    dd = math.sqrt((x[0] - pp_anchor[0]) ** 2 + (x[1] - pp_anchor[1]) ** 2 + (x[2] - pp_anchor[2]) ** 2)
    if pp_len == 0:
        sig = cf.pseudo_sigma_max_m
    else:
        mx = pp_hist[0]
        for j in range(1, pp_len):
            mx = max(mx, pp_hist[j])
        sig = cf.pseudo_sigma_factor * mx
    sig = min(max(sig, cf.pseudo_sigma_min_m), cf.pseudo_sigma_max_m)
    if pp_len < npp:
        pp_hist[pp_len] = dd
        pp_len += 1
    else:
        for j in range(npp - 1):
            pp_hist[j] = pp_hist[j + 1]
        pp_hist[npp - 1] = dd
    _position_rows(x, pp_anchor, sig, nu, H, R)
    rc = _update(x, P, nu, H, R, np.int64(3), math.inf, cf.gate_bias_max, cf.gate_step_sigma, st)
    flags = _tally(rc, counts, flags, np.int64(0), np.int64(1), nis_sum, st)
    if cf.pseudo_vel_sigma_m_s > 0:
        _velocity_rows(x, cf.pseudo_vel_sigma_m_s, nu, H, R)
        rc = _update(x, P, nu, H, R, np.int64(3), math.inf, cf.gate_bias_max, cf.gate_step_sigma, st)
        flags = _tally(rc, counts, flags, np.int64(1), np.int64(1), nis_sum, st)
    return pp_len, flags


@numba.njit(cache=True, nogil=True)
def _position_rows(x, anchor, sig, nu, H, R):  # pragma: no cover - numba
    """Pseudo-position (METHOD.md eq. 5): y = p_n (m) observed as ``anchor``; ν = anchor − p̂, H = −I on δr,
    R = ``sig``² I."""
    H[:] = 0.0
    R[:] = 0.0
    for j in range(3):
        nu[j] = anchor[j] - x[X_P + j]
        H[j, E_R + j] = -1.0
        R[j, j] = sig * sig


@numba.njit(cache=True, nogil=True)
def _velocity_rows(x, sig, nu, H, R):  # pragma: no cover - numba
    """Pseudo-velocity: y = v_n (m/s) observed as 0; ν = −v̂, H = −I on δv, R = ``sig``² I."""
    H[:] = 0.0
    R[:] = 0.0
    for j in range(3):
        nu[j] = -x[X_V + j]
        H[j, E_V + j] = -1.0
        R[j, j] = sig ** 2


@numba.njit(cache=True, nogil=True)
def _zero_rate_update(x, P, zr_sum, zr_n, var, bias_max, nu, H, R, st, counts, flags,
                      nis_sum):  # pragma: no cover - numba
    """Quasi-static zero rate (METHOD.md eq. 11): the mean gyro of ``zr_n`` samples observes b_g with R = ``var``
    I; exempt from the step gate (it observes the bias itself). Returns flags."""
    _zero_rate_rows(x, zr_sum, zr_n, var, nu, H, R)
    rc = _update(x, P, nu, H, R, np.int64(3), math.inf, bias_max, math.inf, st)
    return _tally(rc, counts, flags, np.int64(4), np.int64(8), nis_sum, st)


@numba.njit(cache=True, nogil=True)
def _zero_rate_rows(x, zr_sum, zr_n, var, nu, H, R):  # pragma: no cover - numba
    """Zero rate: y = the raw gyro = b_g (rad/s, b) while ω = 0, observed as the mean ``zr_sum`` / ``zr_n``;
    ν = mean − b̂_g, H = −I on δb_g, R = ``var`` I."""
    for j in range(3):
        nu[j] = zr_sum[j] / zr_n - x[X_BG + j]
    H[:] = 0.0
    R[:] = 0.0
    for j in range(3):
        H[j, E_BG + j] = -1.0
        R[j, j] = var


@numba.njit(cache=True, nogil=True)
def _mag_relative_rows(x, C0, mag_ref, ym, wm, var, msync, il, ih, ne, nu, H, R, Mx, E, L, ug,
                       tmp3):  # pragma: no cover - numba
    """The relative-attitude magnetometer update (METHOD.md eqs. 9–10, stochastic cloning): y = L C̃ᵀ (m_ref − δm) + h,
    L = I + τ̂ [ω̂×]; H on ψ = L C̃ᵀ [m×], on δm = −L C̃ᵀ, on dτ = −(ω̂ × y_pred), on δh = −I; R = (``var`` +
    |ω̂ × m̂_b|² σ_t²) I (the sync term). Returns |ν|²."""
    mx_, my_, mz_ = mag_ref[0], mag_ref[1], mag_ref[2]
    H[:] = 0.0
    R[:] = 0.0
    for r in range(3):
        tmp3[r] = C0[0, r] * mx_ + C0[1, r] * my_ + C0[2, r] * mz_
        # [m x] columns: col0 = (0, mz, -my), col1 = (-mz, 0, mx), col2 = (my, -mx, 0)
        H[r, E_PSI] = C0[1, r] * mz_ - C0[2, r] * my_
        H[r, E_PSI + 1] = -C0[0, r] * mz_ + C0[2, r] * mx_
        H[r, E_PSI + 2] = C0[0, r] * my_ - C0[1, r] * mx_
    # rotation × residual mag/gyro time-sync error: |ω̂ × m̂_b| σ_t per axis
    cx = wm[1] * tmp3[2] - wm[2] * tmp3[1]
    cy = wm[2] * tmp3[0] - wm[0] * tmp3[2]
    cz = wm[0] * tmp3[1] - wm[1] * tmp3[0]
    var += (cx * cx + cy * cy + cz * cz) * msync**2
    lag = x[il + 1]
    L[0, 0] = 1.0
    L[0, 1] = -lag * wm[2]
    L[0, 2] = lag * wm[1]
    L[1, 0] = lag * wm[2]
    L[1, 1] = 1.0
    L[1, 2] = -lag * wm[0]
    L[2, 0] = -lag * wm[1]
    L[2, 1] = lag * wm[0]
    L[2, 2] = 1.0
    for r in range(3):
        for c in range(3):
            Mx[r, c] = L[r, 0] * H[0, E_PSI + c] + L[r, 1] * H[1, E_PSI + c] + L[r, 2] * H[2, E_PSI + c]
            E[r, c] = -(L[r, 0] * C0[c, 0] + L[r, 1] * C0[c, 1] + L[r, 2] * C0[c, 2])
    for r in range(3):
        ug[r] = L[r, 0] * tmp3[0] + L[r, 1] * tmp3[1] + L[r, 2] * tmp3[2]  # y_pred
        nu[r] = ym[r] - ug[r]
        R[r, r] = var
        for c in range(3):
            H[r, E_PSI + c] = Mx[r, c]
            H[r, ne + c] = E[r, c]
    H[0, il] = -(wm[1] * ug[2] - wm[2] * ug[1])
    H[1, il] = -(wm[2] * ug[0] - wm[0] * ug[2])
    H[2, il] = -(wm[0] * ug[1] - wm[1] * ug[0])
    # y = … + h (the residual hard iron does not rotate): y_pred + ĥ, H on δh = −I
    for r in range(3):
        nu[r] -= x[ih + 1 + r]
        H[r, ih + r] = -1.0
    return nu[0] * nu[0] + nu[1] * nu[1] + nu[2] * nu[2]


@numba.njit(cache=True, nogil=True)
def _spread_step(sp, nm, t, tau):  # pragma: no cover - numba
    """Exponentially weighted mean and variance of |m| (``nm`` µT, time constant ``tau`` s) in
    ``sp`` = [time of the last sample (−inf: none yet), time of the first, mean, variance]."""
    if math.isinf(sp[0]):
        sp[2] = nm
        sp[1] = t
    else:
        al = 1.0 - math.exp(-(t - sp[0]) / tau)
        dm = nm - sp[2]
        sp[2] += al * dm
        sp[3] = (1.0 - al) * (sp[3] + al * dm * dm)
    sp[0] = t


@numba.njit(cache=True, nogil=True)
def _capture_sample(x, m, ih, first, C0, csum, mag_sum, tmp3):  # pragma: no cover - numba
    """Add one magnetometer sample (µT, b) to the reference-field capture: Σ C̃ (m − ĥ) in ``mag_sum`` and Σ C̃ in
    ``csum`` (restarted at the ``first`` sample)."""
    _quat2dcm(x[X_Q:X_Q + 4], C0)
    if first:
        csum[:] = 0.0
    for r in range(3):
        tmp3[r] = m[r] - x[ih + 1 + r]
        for c in range(3):
            csum[r, c] += C0[r, c]
    for r in range(3):
        mag_sum[r] += C0[r, 0] * tmp3[0] + C0[r, 1] * tmp3[1] + C0[r, 2] * tmp3[2]


@numba.njit(cache=True, nogil=True)
def _process_noise_diag(cf, nea, il, ih, rel):  # pragma: no cover - numba
    """The diagonal process-noise densities (per second) of the augmented state (random walks;
    the gyro-bias entries are replaced as the drive adapts)."""
    qd = np.zeros(nea)
    if rel:
        qd[il] = cf.mag_lag_drive ** 2
        for j in range(3):
            qd[ih + j] = cf.mag_hard_iron_drive ** 2
    for i in range(6):
        qd[E_MG + i] = cf.gyro_mis_drive ** 2
    for i in range(3):
        qd[E_V + i] = cf.accel_noise ** 2
        qd[E_PSI + i] = cf.gyro_noise ** 2
        qd[E_BG + i] = cf.gyro_bias_drive ** 2
        qd[E_BA + i] = cf.accel_bias_drive ** 2
        qd[E_SG + i] = cf.gyro_scale_drive ** 2
        qd[E_SA + i] = cf.accel_scale_drive ** 2
    return qd
