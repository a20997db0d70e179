"""The fast path: the event loop of :mod:`filter.ekf` compiled with numba. The loop (:func:`_kernel`) runs the
mechanisation and the accumulation of the transition and of the accelerometer window inline (every gyro sample)
and calls the small compiled steps of :mod:`filter.kernel_steps` (start-up, the measurement rows of each update),
:mod:`filter.kernel_linalg` (propagation, Kalman update) and :mod:`filter.kernel_adapt` (adaptive R, whiteness,
clone, join).

Same sequence of operations as :class:`filter.ekf.GyroCalibrationEKF` (the reference; a test runs both on the
same log and requires agreement to 1e-9). What differs is how: the transition is hand-written sparse — the
non-identity blocks of Φ = I + Σ F_k dt_k (``Σ f_n dt``, ``Σ C D⁻¹ dt``, …) are accumulated per gyro sample and
Φ P Φᵀ is applied as row operations on those blocks only — and the small matrices are plain loops. The error state
is 27 (28 nominal, with the gyro misalignment states: the ψ-row block ``Σ C_g W(ω̂) dt`` (3, 6) and the window
sums ``G_m``, ``∫[f_n×]G_m dt``). With the magnetometer, P (and the nominal x) gain the extra rows of the
relative magnetometer update after the error state: the reference-field clone δm (3; zero rows while no clone
is held), the residual hard iron δh (3) and the residual lag dτ (1) — static states (Φ = I on them), so their
cross-covariance follows Φ; the outputs are the leading 27 states. All numbers come in one typed record
(:class:`filter.coeffs.Coefficients`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from filter.coeffs import Coefficients, check, coefficients
from filter.ekf import INIT_S
from filter.errors import FilterError
from filter.health import COUNT_KEYS
from filter.kernel_adapt import (
    _adaptive_update,
    _clone_reference,
    _drop_clone,
    _join_field,
    _mag_accumulate,
    _mag_mean,
    _sigma_push,
    _spread_ok,
    _white_drive,
    _white_weight,
)
from filter.kernel_linalg import _dcm2quat, _exp3, _inv_small, _mm3, _propagate, _quat2dcm
from filter.kernel_steps import (
    _accel_window_rows,
    _capture_sample,
    _mag_relative_rows,
    _process_noise_diag,
    _pseudo_updates,
    _spread_step,
    _start_state,
    _zero_rate_update,
)
from filter.model import JOIN_N, initial_covariance, sustained_clipping
from filter.params import FilterParams
from filter.run import FilterInputs, KernelOutput


@numba.njit(cache=True, nogil=True)
def _kernel(kind, index, t_gyro, t_gyro_ns, gyro, qs, t_accel, accel, asat, asus, t_mag, mag, pid, cf, g,
            grate, p0diag, out_t, out_x, out_sig, out_flags, out_cum, counts, nis_sum,
            drive_out):  # pragma: no cover - numba
    """The event loop; fills the out_* arrays and returns the number of output epochs (−1: time not increasing).
    ``cf``: the coefficient record (:class:`filter.coeffs.Coefficients`), ``g`` gravity (m/s²), ``grate`` the
    nominal gyro rate (Hz). ``drive_out`` (3,): the gyro-bias drive in force at the end, the last whiteness
    weight (nan: none) and the factor on the reported gyro-bias σ. ``out_cum`` (K, 16): at each output epoch the
    running sums ``nis_sum`` (7: Σ NIS by kind, Σ α of the accelerometer and magnetometer updates) and ``counts``
    (9) (:data:`filter.health.CUM_COLUMNS`)."""
    # integers passed to the compiled helpers are int64 values (np.int64(3), not 3): numba compiles a helper once
    # per literal value it is called with, so literals would multiply the compile time, not the speed
    msync = cf.mag_sync_sigma_s  # the sync term's σ_t in force (mag_sync_sigma_white_s: set by the whiteness)
    # the sample averaging where the innovations are white: Σ C̃ (m − ĥ) and Σ C̃ ω̂ (n) of the samples since the
    # last update, their count, the whiteness in force (< 0: not known yet) and the other updates' count at the
    # first sample
    av_z = np.zeros(3)
    av_w = np.zeros(3)
    av_n = np.int64(0)
    av_ww = -1.0
    av_c = np.int64(0)
    ym = np.zeros(3)
    wm = np.zeros(3)
    ne = 27  # the error state with the gyro misalignment states
    rel = cf.use_mag  # the relative magnetometer update's extra states (clone, hard iron, lag)
    # with the magnetometer the state is augmented by the reference-field clone δm (3, µT, n): error rows/columns
    # ne..ne+2 (zero while no clone is held), its nominal (the reference field) in x[ne+1:ne+4]; the hard-iron
    # state δh (3, µT, b) at ih..ih+2 (nominal x[ih+1:ih+4]); the lag state dτ (s) at il (nominal x[il+1])
    ih = ne + 3
    il = ne + 6
    nea = il + 1 if rel else ne
    x = np.zeros(nea + 1)
    x[6] = 1.0
    P = np.zeros((nea, nea))
    acc = np.zeros((6, 3, 3))  # 0: dt sum, 1: Σ f_n dt (row 0), 2: Σ Ca dt, 3: Σ Caf dt, 4: Σ Cg dt, 5: Σ Cgw dt
    accm = np.zeros((3, 6))  # Σ C_g W(ω̂) dt (misalignment columns of ψ̇)
    st = np.zeros(6)  # NIS, νᵀν, tr(H P Hᵀ), standardised innovation (3, zero-padded) of the last update
    n_ad = (cf.accel_nis_window, cf.mag_nis_window)  # NIS-adaptive R windows: accelerometer window, magnetometer
    # rings of the adaptation rows: accelerometer, magnetometer, and (kind 2) the long magnetometer window
    ad = np.zeros((3, max(1, max(cf.accel_nis_window, cf.mag_nis_window, cf.mag_shrink_window)), 6))
    ad_n = np.zeros(3, np.int64)
    ls = np.zeros(8 + max(1, cf.mag_shrink_window))  # the long ring's running sums (_long_push)
    ls2 = np.zeros(4 + max(1, cf.mag_shrink_window))  # its block sums over sigma_corr_block (_sigma_push)
    sfac = 1.0  # the factor on the reported gyro-bias σ (sigma_corr_block)
    # small constant arrays filled element-wise (np.array of a list literal compiles numba's list code too)
    mis_r = np.zeros(6, np.int64)  # filter.state.MIS_PAIRS: (0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)
    mis_c = np.zeros(6, np.int64)
    for kk in range(6):  # row r = kk // 2, column the other two axes in increasing order
        mis_r[kk] = kk // 2
        mis_c[kk] = kk % 2 + 1 if kk % 2 >= kk // 2 else kk % 2
    tau_inv = np.zeros(nea)  # random walks: no decay (the propagation keeps the general Gauss–Markov form)
    qd = _process_noise_diag(cf, nea, il, ih, rel)
    T1 = np.zeros((ne, ne))  # propagation scratch (the error state; the extra rows are handled as a block)
    T2 = np.zeros((ne, ne))
    Tc = np.zeros((3, nea))  # clone scratch
    A = np.zeros((3, 3))
    Ai = np.zeros((3, 3))
    Cg = np.zeros((3, 3))
    ug = np.zeros(3)
    C0 = np.zeros((3, 3))
    E = np.zeros((3, 3))
    Cm = np.zeros((3, 3))
    C1 = np.zeros((3, 3))
    H = np.zeros((3, nea))
    R = np.zeros((3, 3))
    nu = np.zeros(3)
    w = np.zeros(3)
    f = np.zeros(3)
    tmp3 = np.zeros(3)
    gprev = np.zeros(3)
    alast = np.zeros(3)
    alast[2] = g
    have_prev = False
    have_accel = False
    init = False
    t_s = -np.inf
    init_t0 = np.nan
    init_R = np.zeros((3, 3))
    for j in range(3):
        init_R[j, j] = 1.0
    init_f = np.zeros(3)
    init_nf = np.int64(0)
    init_m = np.zeros(3)
    init_nm = np.int64(0)
    n_acc = 0
    zr_sum = np.zeros(3)
    zr_n = 0
    pp_t = 0.0
    pp_anchor = np.zeros(3)
    npp = cf.pseudo_tune_periods
    pp_hist = np.zeros(npp)
    pp_len = np.int64(0)
    mag_t = -np.inf
    mag_pid = -1
    mag_ref = np.zeros(3)
    mag_sum = np.zeros(3)
    mag_n = 0
    mag_rej = 0
    clone = False
    mag_last_t = -np.inf  # time of the last magnetometer sample inside a QSMF period
    join_pending = False  # a new period started close to the held clone's: compare its capture with the reference
    join_sc2 = 0.0  # running mean |ν|² of the accepted relative magnetometer updates (µT², forgetting JOIN_N)
    join_n = 0
    # |m| spread (MAG_JOIN_SPREAD_MAX_UT): time of the last sample, of the first (the start-up correction of the
    # EW variance), EW mean and variance (µT, µT²)
    sp = np.zeros(4)
    sp[0] = -np.inf
    cap_var = (cf.mag_noise_uT ** 2 + cf.mag_sigma_floor_uT ** 2) / cf.mag_capture_samples
    Mx = np.zeros((3, 3))
    L = np.zeros((3, 3))
    csum = np.zeros((3, 3))  # Σ C̃ over the capture samples (hard-iron state)
    aw_fn = np.zeros(3)  # window accel update: Σ f_n dt, Σ Ca dt, Σ Caf dt, Σ dt, Σ |w|² dt, saturated
    aw_w2 = 0.0
    aw_ca = np.zeros((3, 3))
    aw_caf = np.zeros((3, 3))
    aw_t = 0.0
    aw_bad = False
    aw_g = np.zeros((3, 3))  # G(t) = ∫ C_g dt and G_s(t) = ∫ C_g diag(ω̂) dt since the window start
    aw_gs = np.zeros((3, 3))
    aw_sg = np.zeros((3, 3))  # ∫ [f_n×] G dt, ∫ [f_n×] G_s dt (mid-step G)
    aw_sgs = np.zeros((3, 3))
    aw_gm = np.zeros((3, 6))  # G_m(t) = ∫ C_g W(ω̂) dt and ∫ [f_n×] G_m dt (misalignment states)
    aw_sgm = np.zeros((3, 6))
    fnv = np.zeros(3)
    asat_last = False
    asus_last = False
    flags = np.int64(0)
    next_out = np.nan
    period = 1.0 / cf.output_hz
    n_out = 0
    for e in range(kind.shape[0]):
        k = kind[e]
        i = index[e]
        if k == 0:
            # ---------------------------------------------------------------- gyro
            t = t_gyro[i]
            if not have_prev:
                for j in range(3):
                    gprev[j] = gyro[i, j]
                have_prev = True
                t_s = t
                continue
            dt = t - t_s
            if not dt > 0:
                return -1
            if not init:
                if math.isnan(init_t0):
                    if not have_accel:
                        t_s = t
                        for j in range(3):
                            gprev[j] = gyro[i, j]
                        continue
                    init_t0 = t_s
                    # element loops, not array-to-array slice assignments (each of those compiles numba's
                    # formatted shape-mismatch message, string code the kernel does not otherwise need)
                    for r in range(3):
                        init_f[r] = alast[r]
                        for c in range(3):
                            init_R[r, c] = 1.0 if r == c else 0.0
                    init_nf = np.int64(1)
                for j in range(3):
                    tmp3[j] = 0.5 * (gprev[j] + gyro[i, j]) * dt
                _exp3(tmp3, E)
                _mm3(init_R, E, C1)
                for r in range(3):
                    for c in range(3):
                        init_R[r, c] = C1[r, c]
                t_s = t
                for j in range(3):
                    gprev[j] = gyro[i, j]
                if t - init_t0 >= INIT_S:
                    _start_state(x, P, init_f, init_nf, init_m, init_nm, init_R, p0diag, rel, il, ih,
                                 cf.mag_lag_sigma0_s, cf.mag_hard_iron_sigma0_uT, C0, C1)
                    init = True
                    pp_t = t
                    for j in range(3):
                        pp_anchor[j] = x[j]
                # init epochs fall through to the output check below
            else:
                # mechanisation + accumulation of the transition blocks
                # ω̂ = A⁻¹ (gyro − b̂), A = diag(1 + ŝ) + N̂
                for r in range(3):
                    ug[r] = 0.5 * (gprev[r] + gyro[i, r]) - x[10 + r]
                    for c in range(3):
                        A[r, c] = 0.0
                    A[r, r] = 1.0 + x[16 + r]
                for kk in range(6):
                    A[mis_r[kk], mis_c[kk]] = x[22 + kk]
                _inv_small(A, np.int64(3), Ai)
                for j in range(3):
                    w[j] = Ai[j, 0] * ug[0] + Ai[j, 1] * ug[1] + Ai[j, 2] * ug[2]
                    f[j] = (alast[j] - x[13 + j]) / (1.0 + x[19 + j])
                _quat2dcm(x[6:10], C0)
                for j in range(3):
                    tmp3[j] = w[j] * (0.5 * dt)
                _exp3(tmp3, E)
                _mm3(C0, E, Cm)
                _mm3(Cm, E, C1)  # C0 exp(w dt/2) exp(w dt/2) = C0 exp(w dt)
                _mm3(Cm, Ai, Cg)
                for r in range(3):
                    for kk in range(6):
                        accm[r, kk] += Cg[r, mis_r[kk]] * w[mis_c[kk]] * dt
                acc[0, 0, 0] += dt
                aw_t += dt
                aw_w2 += (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * dt
                if asat_last:
                    aw_bad = True
                if asus_last:
                    acc[0, 0, 2] += cf.sat_vel_noise ** 2 * dt  # sustained clipping: velocity variance
                for r in range(3):
                    fn = Cm[r, 0] * f[0] + Cm[r, 1] * f[1] + Cm[r, 2] * f[2]
                    fnv[r] = fn
                    acc[1, 0, r] += fn * dt
                    aw_fn[r] += fn * dt
                    for c in range(3):
                        ca = Cm[r, c] / (1.0 + x[19 + c])
                        acc[2, r, c] += ca * dt
                        acc[3, r, c] += (ca * f[c]) * dt
                        aw_ca[r, c] += ca * dt
                        aw_caf[r, c] += (ca * f[c]) * dt
                        cg = Cg[r, c]
                        acc[4, r, c] += cg * dt
                        acc[5, r, c] += (cg * w[c]) * dt
                if True:  # the in-window attitude-error terms of the accelerometer window update
                    for c in range(3):
                        g0 = aw_g[0, c] + 0.5 * dt * Cg[0, c]
                        g1 = aw_g[1, c] + 0.5 * dt * Cg[1, c]
                        g2 = aw_g[2, c] + 0.5 * dt * Cg[2, c]
                        aw_sg[0, c] += (fnv[1] * g2 - fnv[2] * g1) * dt
                        aw_sg[1, c] += (fnv[2] * g0 - fnv[0] * g2) * dt
                        aw_sg[2, c] += (fnv[0] * g1 - fnv[1] * g0) * dt
                        g0 = aw_gs[0, c] + 0.5 * dt * Cg[0, c] * w[c]
                        g1 = aw_gs[1, c] + 0.5 * dt * Cg[1, c] * w[c]
                        g2 = aw_gs[2, c] + 0.5 * dt * Cg[2, c] * w[c]
                        aw_sgs[0, c] += (fnv[1] * g2 - fnv[2] * g1) * dt
                        aw_sgs[1, c] += (fnv[2] * g0 - fnv[0] * g2) * dt
                        aw_sgs[2, c] += (fnv[0] * g1 - fnv[1] * g0) * dt
                        for r in range(3):
                            cg = Cg[r, c]
                            aw_g[r, c] += cg * dt
                            aw_gs[r, c] += cg * w[c] * dt
                    if True:
                        for kk in range(6):
                            rr = mis_r[kk]
                            wc = w[mis_c[kk]]
                            g0 = aw_gm[0, kk] + 0.5 * dt * Cg[0, rr] * wc
                            g1 = aw_gm[1, kk] + 0.5 * dt * Cg[1, rr] * wc
                            g2 = aw_gm[2, kk] + 0.5 * dt * Cg[2, rr] * wc
                            aw_sgm[0, kk] += (fnv[1] * g2 - fnv[2] * g1) * dt
                            aw_sgm[1, kk] += (fnv[2] * g0 - fnv[0] * g2) * dt
                            aw_sgm[2, kk] += (fnv[0] * g1 - fnv[1] * g0) * dt
                            for r in range(3):
                                aw_gm[r, kk] += Cg[r, rr] * wc * dt
                n_acc += 1
                for r in range(3):
                    an = Cm[r, 0] * f[0] + Cm[r, 1] * f[1] + Cm[r, 2] * f[2] + (-g if r == 2 else 0.0)
                    v0 = x[3 + r]
                    x[3 + r] = v0 + an * dt
                    x[r] = x[r] + 0.5 * (v0 + x[3 + r]) * dt
                _dcm2quat(C1, x[6:10])
                t_s = t
                for j in range(3):
                    gprev[j] = gyro[i, j]
                if n_acc >= cf.cov_every:
                    _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                    n_acc = 0
                if aw_t >= cf.accel_window_s:
                    if not aw_bad and aw_w2 <= cf.accel_max_rate ** 2 * aw_t:
                        if n_acc > 0:
                            _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                            n_acc = 0
                        _accel_window_rows(aw_fn, aw_ca, aw_caf, aw_g, aw_gs, aw_sg, aw_sgs, aw_gm, aw_sgm, aw_t, g,
                                           cf.accel_window_sigma, nu, H, R)
                        rc, flags = _adaptive_update(
                            x, P, nu, H, R, np.int64(3), math.inf, np.int64(0), ad, ad_n, ls, n_ad[0], cf, counts,
                            flags, np.int64(2), np.int64(2), nis_sum, st
                        )
                    aw_fn[:] = 0.0
                    aw_w2 = 0.0
                    aw_ca[:] = 0.0
                    aw_caf[:] = 0.0
                    aw_t = 0.0
                    aw_bad = False
                    aw_g[:] = 0.0
                    aw_gs[:] = 0.0
                    aw_sg[:] = 0.0
                    aw_sgs[:] = 0.0
                    aw_gm[:] = 0.0
                    aw_sgm[:] = 0.0
                if True:  # zero rate in quasi-static periods
                    if qs[i]:
                        for j in range(3):
                            zr_sum[j] += gyro[i, j]
                        zr_n += 1
                        if zr_n >= cf.zero_rate_samples:
                            var = cf.gyro_noise ** 2 * grate / zr_n + cf.zero_rate_floor ** 2
                            if n_acc > 0:
                                _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                                n_acc = 0
                            flags = _zero_rate_update(x, P, zr_sum, zr_n, var, cf.gate_bias_max, nu, H, R, st, counts,
                                                      flags, nis_sum)
                            zr_sum[:] = 0.0
                            zr_n = 0
                    else:
                        zr_sum[:] = 0.0
                        zr_n = 0
                if t - pp_t >= cf.pseudo_period_s:
                    if n_acc > 0:
                        _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                        n_acc = 0
                    pp_len, flags = _pseudo_updates(x, P, pp_anchor, pp_hist, pp_len, cf, nu, H, R, st, counts, flags,
                                                    nis_sum)
                    pp_t = t_s
                    for j in range(3):
                        pp_anchor[j] = x[j]
            if init:
                if math.isnan(next_out):
                    next_out = t
                if t >= next_out:
                    out_t[n_out] = t_gyro_ns[i]
                    for j in range(ne + 1):
                        out_x[n_out, j] = x[j]
                    for j in range(ne):
                        out_sig[n_out, j] = math.sqrt(P[j, j])
                    for j in range(9, 12):
                        out_sig[n_out, j] *= sfac
                    out_flags[n_out] = flags
                    for j in range(7):
                        out_cum[n_out, j] = nis_sum[j]
                    for j in range(9):
                        out_cum[n_out, 7 + j] = counts[j]
                    flags = np.int64(0)
                    n_out += 1
                    while next_out <= t:
                        next_out += period
        elif k == 1:
            # ---------------------------------------------------------------- accelerometer
            for j in range(3):
                alast[j] = accel[i, j]
            have_accel = True
            asat_last = asat[i]
            asus_last = asus[i]
            t = t_accel[i]
            if not init:
                if not math.isnan(init_t0):
                    for r in range(3):
                        init_f[r] += init_R[r, 0] * alast[0] + init_R[r, 1] * alast[1] + init_R[r, 2] * alast[2]
                    init_nf += 1
                continue
        else:
            # ---------------------------------------------------------------- magnetometer
            t = t_mag[i]
            if not init:
                if not math.isnan(init_t0):
                    for r in range(3):
                        init_m[r] += init_R[r, 0] * mag[i, 0] + init_R[r, 1] * mag[i, 1] + init_R[r, 2] * mag[i, 2]
                    init_nm += 1
                continue
            if cf.use_mag == 0:
                continue
            # the |m| spread that gates period joins
            _spread_step(sp, math.sqrt(mag[i, 0] ** 2 + mag[i, 1] ** 2 + mag[i, 2] ** 2), t, cf.mag_join_spread_tau_s)
            p_id = pid[i]
            if p_id < 0:
                mag_pid = -1
                av_n = np.int64(0)
                continue  # the clone is held over the gap for a join
            if p_id != mag_pid:
                mag_pid = p_id
                mag_sum[:] = 0.0
                mag_n = 0
                join_pending = False
                if clone:
                    if (t - mag_last_t <= cf.mag_join_gap_s
                            and _spread_ok(sp[3], t - sp[1], cf.mag_join_spread_tau_s, cf.mag_join_spread_max_uT)):
                        join_pending = True  # keep the clone until this period's capture is compared with it
                    else:
                        clone = False
                        _drop_clone(P, ne)
            mag_last_t = t
            if mag_n < cf.mag_capture_samples:
                av_n = np.int64(0)
                _capture_sample(x, mag[i], ih, mag_n == 0, C0, csum, mag_sum, tmp3)
                mag_n += 1
                if mag_n == cf.mag_capture_samples:
                    for r in range(3):
                        mag_ref[r] = mag_sum[r] / mag_n
                    if join_pending:
                        join_pending = False
                        if _join_field(mag_ref, x[ne + 1:ne + 4], cf.mag_join_tol_uT, cf.mag_join_scatter_k, join_sc2,
                                       cf.mag_join_tol_max_uT):
                            counts[8] += 1  # one field across the split: keep the held clone and its reference
                            continue
                        clone = False
                        _drop_clone(P, ne)
                    if n_acc > 0:
                        _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                        n_acc = 0
                    for r in range(3):
                        x[ne + 1 + r] = mag_ref[r]
                    for r in range(3):
                        for c in range(3):
                            csum[r, c] /= mag_n
                    _clone_reference(P, ne, mag_ref, cap_var, Mx, ih, csum, Tc)
                    clone = True
                continue
            if av_ww > 0.0:
                av_n = _mag_accumulate(x, mag[i], w, ih, counts, av_z, av_w, av_n, av_c, C0)
                if av_n == 1:
                    av_c = counts[0] + counts[1] + counts[2] + counts[4]
            if t - mag_t < 1.0 / cf.mag_update_hz:
                continue
            mag_t = t
            if n_acc > 0:
                _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                n_acc = 0
            for r in range(3):
                mag_ref[r] = x[ne + 1 + r]
            _quat2dcm(x[6:10], C0)
            var = cf.mag_noise_uT ** 2 + cf.mag_sigma_floor_uT ** 2
            for r in range(3):
                ym[r] = mag[i, r]
                wm[r] = w[r]
            if av_n > 1:
                # the sample averaging: the mean of the samples since the last update in this epoch's body frame
                # (rotated by the attitude increments), its white R part / n^w
                _mag_mean(av_z, av_w, av_n, C0, x, ih, ym, wm)
                var *= av_n ** (-av_ww)
            av_n = np.int64(0)
            nu2 = _mag_relative_rows(x, C0, mag_ref, ym, wm, var, msync, il, ih, ne, nu, H, R, Mx, E, L, ug, tmp3)
            m_dim = np.int64(3)
            rc, flags = _adaptive_update(
                x, P, nu, H, R, m_dim, cf.mag_rel_gate_nis, np.int64(1), ad, ad_n, ls, n_ad[1], cf, counts, flags,
                np.int64(3), np.int64(4), nis_sum, st
            )
            if rc == 0:
                # the gyro-bias drive, the sync σ_t and the sample averaging by the whiteness of the long window
                ww = _white_weight(ad_n, ls, cf.mag_shrink_window, cf.mag_shrink_min_fill, cf.nis_corr_block,
                                   cf.mag_shrink_white_max)
                if ww >= 0.0:
                    drive_out[1] = ww
                    if ad_n[2] >= cf.mag_shrink_window:
                        av_ww = ww  # the averaging waits for the full window
                    dq = _white_drive(cf.gyro_bias_drive, cf.gyro_bias_drive_white, ww)
                    drive_out[0] = dq
                    for j in range(3):
                        qd[9 + j] = dq * dq
                    msync = _white_drive(cf.mag_sync_sigma_s, cf.mag_sync_sigma_white_s, ww)
            if rc == 0 and cf.sigma_corr_block > 0:
                sfac = _sigma_push(ad, ad_n, ls, ls2, cf.mag_shrink_window, cf.mag_shrink_min_fill,
                                   cf.sigma_corr_block, cf.nis_corr_block, cf.mag_shrink_white_max, m_dim)
                drive_out[2] = sfac
            if rc == 0:
                join_n += 1
                join_sc2 += (nu2 - join_sc2) / min(join_n, JOIN_N)
            if rc != 1:
                mag_rej = 0
            else:
                mag_rej += 1
                if mag_rej >= cf.mag_recapture_after:
                    mag_rej = 0
                    mag_n = 0
                    mag_sum[:] = 0.0
                    join_pending = False
                    if clone:
                        clone = False
                        _drop_clone(P, ne)
                    counts[7] += 1
    return n_out


COUNT_NAMES = COUNT_KEYS


def _readonly(a: np.ndarray, dtype: type) -> np.ndarray:
    """A read-only C-contiguous view of ``a`` as ``dtype`` (a copy only when the layout or type differs): numba
    compiles :func:`_kernel` once per combination of argument types, writable or not included, so every input
    reaches it as one type whatever the reader or the caller made."""
    v: np.ndarray = np.ascontiguousarray(a, dtype).view()
    v.flags.writeable = False
    return v


def run_numba(inp: FilterInputs, params: FilterParams, coeffs: Coefficients | None = None) -> KernelOutput:
    """The fast path over prepared inputs (same outputs as :func:`filter.run.run_python`; ``coeffs``: the record
    of every number, default :func:`filter.coeffs.coefficients` of ``params``)."""
    cf = check(coefficients(params) if coeffs is None else coeffs)
    p0 = np.diag(initial_covariance(cf)).copy()
    duration = float(inp.t_gyro[-1] - inp.t_gyro[0]) if len(inp.t_gyro) else 0.0
    n_max = int(duration * cf.output_hz) + 16
    ne = len(p0)
    out_t = np.zeros(n_max, np.int64)
    out_x = np.zeros((n_max, ne + 1))
    out_sig = np.zeros((n_max, ne))
    out_flags = np.zeros(n_max, np.int64)
    out_cum = np.zeros((n_max, 7 + len(COUNT_NAMES)))
    counts = np.zeros(len(COUNT_NAMES), np.int64)
    nis_sum = np.zeros(7)
    drive_out = np.array([cf.gyro_bias_drive, math.nan, 1.0])
    asus = sustained_clipping(inp.t_accel_ns, inp.accel_saturated, cf.accel_sat_window_s, cf.accel_sat_min_fraction)
    ro = _readonly
    n = _kernel(ro(inp.kind, np.int64), ro(inp.index, np.int64), ro(inp.t_gyro, np.float64),
                ro(inp.t_gyro_ns, np.int64), ro(inp.gyro, np.float64), ro(inp.quasi_static, np.bool_),
                ro(inp.t_accel, np.float64), ro(inp.accel, np.float64), ro(inp.accel_saturated, np.bool_),
                ro(asus, np.bool_), ro(inp.t_mag, np.float64), ro(inp.mag, np.float64), ro(inp.qsmf_id, np.int64),
                cf, float(inp.gravity),
                float(inp.gyro_rate_hz), p0, out_t, out_x, out_sig, out_flags, out_cum, counts, nis_sum, drive_out)
    if n < 0:
        raise FilterError("gyro timestamps are not strictly increasing; read the log with repair=True")
    return KernelOutput(out_t[:n].copy(), out_x[:n].copy(), out_sig[:n].copy(), out_flags[:n].copy(),
                        {name: int(c) for name, c in zip(COUNT_NAMES, counts)},
                        {name: float(v) for name, v in zip(COUNT_NAMES[:5], nis_sum)},
                        float(drive_out[0]), float(drive_out[1]), float(drive_out[2]), out_cum[:n].copy())
