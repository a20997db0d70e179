"""The EKF's three event functions — :func:`on_gyro`, :func:`on_accel`, :func:`on_mag` — and the output epoch
(:func:`write_epoch`): the predict and update math written once (numba), over the state container
:class:`filter.kstate.KState` and the coefficient record :class:`filter.coeffs.Coefficients`.

The batch event loop (:func:`filter.kernel._kernel`) and the streaming class (:class:`filter.GyroCalibrationEKF`)
both call them, one per sample; :mod:`filter.plain` runs the same source uncompiled. Sequence per sample:

- before start-up: gyro samples are integrated (bias unknown, taken as zero) over ``INIT_S`` to rotate every
  accelerometer and magnetometer sample into the first body frame; their means give the initial attitude by
  TRIAD (METHOD.md eq. 12; heading from the field, or 0 without a magnetometer), rotated to the current sample.
- gyro sample: mechanisation over the interval since the previous gyro sample with the latest accelerometer
  sample (zero-order hold); the non-identity blocks of Φ = I + Σ F dt and the accelerometer window sums are
  accumulated (:func:`_gyro_step`); the covariance is propagated every ``cov_every`` samples and before every
  update; a full window triggers the window accelerometer update, then the zero-rate update (quasi-static samples,
  mean of ``zero_rate_samples``), then the pseudo-position/velocity update when a pseudo period has elapsed.
- accelerometer sample: held (zero-order hold for the mechanisation and the window sums).
- magnetometer sample (hard iron removed): inside a QSMF period the first samples capture the reference field in
  n and clone its error into the state (:func:`_capture`); later ones update at most every 1/``mag_update_hz`` s
  (NIS-gated, relative-attitude model, :func:`_mag_update`).

Compiled, the event functions are inlined into the batch loop (``inline='always'``: one compiled loop over the
helpers of :mod:`filter.kernel_steps`, :mod:`filter.kernel_linalg` and :mod:`filter.kernel_adapt`, as before
the split; a call per sample copies the state struct, and every separately compiled layer re-optimises its
callees' code), except the rare ones — start-up and the magnetometer sample — which stay calls to keep the
loop's compile time down. The streaming class calls the same functions one by one.

Integers passed to the compiled helpers are int64 values (np.int64(3), not 3): numba compiles a helper once per
literal value it is called with, so literals would multiply the compile time, not the speed.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from filter.coeffs import INIT_S, JOIN_N
from filter.kernel_adapt import (
    _adaptive_update,
    _clone_reference,
    _drop_clone,
    _guard_anchor,
    _guard_inflate,
    _guard_stat,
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
    _pseudo_updates,
    _spread_step,
    _start_state,
    _zero_rate_update,
)
from filter.kstate import (
    A_CA,
    A_CAF,
    A_G,
    A_GS,
    A_SG,
    A_SGS,
    B_ACC,
    B_ACCM,
    B_AW,
    B_CSUM,
    B_GM,
    B_INIT_R,
    B_R,
    B_SGM,
    F_AV_WW,
    F_AW_T,
    F_AW_W2,
    F_CAP_VAR,
    F_G,
    F_GRATE,
    F_INIT_T0,
    F_JOIN_SC2,
    F_MAG_LAST_T,
    F_MAG_T,
    F_MSYNC,
    F_NEXT_OUT,
    F_PP_T,
    F_SFAC,
    F_T,
    I_ASAT,
    I_ASUS,
    I_AV_C,
    I_AV_N,
    I_AW_BAD,
    I_CLONE,
    I_FLAGS,
    I_HAVE_ACCEL,
    I_HAVE_PREV,
    I_INIT,
    I_INIT_NF,
    I_INIT_NM,
    I_JOIN_N,
    I_JOIN_PENDING,
    I_MAG_HOLD,
    I_MAG_N,
    I_MAG_PID,
    I_MAG_REJ,
    I_N_ACC,
    I_N_OUT,
    I_PP_LEN,
    I_ZR_N,
    IH,
    IL,
    M_A,
    M_AI,
    M_C0,
    M_C1,
    M_CG,
    M_CM,
    M_E,
    M_L,
    M_MX,
    M_SG,
    M_SGI,
    N_COUNTS,
    N_H,
    N_QD,
    N_TAU,
    N_TC,
    NE,
    O_ADN,
    O_COUNTS,
    O_DRIVE,
    O_GD,
    O_MISC,
    O_MISR,
    O_NIS,
    O_P0,
    O_SP,
    O_ST,
    V_ALAST,
    V_ANCHOR,
    V_AVW,
    V_AVZ,
    V_AWFN,
    V_F,
    V_FNV,
    V_GPREV,
    V_INITF,
    V_INITM,
    V_MREF,
    V_MSUM,
    V_NU,
    V_TMP,
    V_UG,
    V_W,
    V_WM,
    V_YM,
    V_ZR,
)


@numba.njit(cache=True, nogil=True, inline='always')
def _flush(S):  # pragma: no cover - numba
    """Propagate the covariance over the gyro steps accumulated since the last propagation (if any)."""
    if S.i[I_N_ACC] > 0:
        _propagate(S.P, S.b33[B_ACC:B_ACC + 6], S.b36[B_ACCM], S.bn[N_TAU], S.bn[N_QD], S.T[0], S.T[1])
        S.i[I_N_ACC] = 0


@numba.njit(cache=True, nogil=True, inline='always')
def on_gyro(S, cf, t, g, qs):  # pragma: no cover - numba
    """A gyro sample ``g`` (3,) rad/s, b, at ``t`` s; ``qs``: the quasi-static flag. Returns −1 when ``t`` is not
    after the previous sample (nothing changed), else 0."""
    iv = S.i
    fs = S.f
    gprev = S.v[V_GPREV]
    if iv[I_HAVE_PREV] == 0:
        for j in range(3):
            gprev[j] = g[j]
        iv[I_HAVE_PREV] = 1
        fs[F_T] = t
        return 0
    dt = t - fs[F_T]
    if not dt > 0:
        return -1
    if iv[I_INIT] == 0:
        _startup_gyro(S, cf, t, g, dt)
        return 0
    _gyro_step(S, cf, g, dt)
    fs[F_T] = t
    for j in range(3):
        gprev[j] = g[j]
    if iv[I_N_ACC] >= cf.cov_every:
        _flush(S)
    if fs[F_AW_T] >= cf.accel_window_s:
        _accel_window(S, cf)
    _zero_rate(S, cf, g, qs)
    if t - fs[F_PP_T] >= cf.pseudo_period_s:
        _flush(S)
        pp_len, flags = _pseudo_updates(S.x, S.P, S.v[V_ANCHOR], S.pp_hist, iv[I_PP_LEN], cf, S.v[V_NU],
                                        S.bn[N_H:N_H + 3], S.b33[B_R], S.f[O_ST:O_ST + 6],
                                        S.i[O_COUNTS:O_COUNTS + N_COUNTS], iv[I_FLAGS], S.f[O_NIS:O_NIS + 7])
        iv[I_PP_LEN] = pp_len
        iv[I_FLAGS] = flags
        fs[F_PP_T] = fs[F_T]
        x = S.x
        anchor = S.v[V_ANCHOR]
        for j in range(3):
            anchor[j] = x[j]
    return 0


@numba.njit(cache=True, nogil=True)
def _startup_gyro(S, cf, t, g, dt):  # pragma: no cover - numba
    """Start-up: integrate the raw gyro into the first body frame (from the first accelerometer sample on) until
    INIT_S have passed, then the initial state (:func:`filter.kernel_steps._start_state`)."""
    iv = S.i
    fs = S.f
    init_R = S.b33[B_INIT_R]
    E = S.b33[M_E]
    C1 = S.b33[M_C1]
    tmp3 = S.v[V_TMP]
    if math.isnan(fs[F_INIT_T0]):
        if iv[I_HAVE_ACCEL] == 0:
            fs[F_T] = t
            for j in range(3):
                S.v[V_GPREV][j] = g[j]
            return
        fs[F_INIT_T0] = fs[F_T]
        # element loops, not array-to-array slice assignments (each of those compiles numba's formatted
        # shape-mismatch message, string code the kernel does not otherwise need)
        for r in range(3):
            S.v[V_INITF][r] = S.v[V_ALAST][r]
            for c in range(3):
                init_R[r, c] = 1.0 if r == c else 0.0
        iv[I_INIT_NF] = 1
    for j in range(3):
        tmp3[j] = 0.5 * (S.v[V_GPREV][j] + g[j]) * dt
    _exp3(tmp3, E)
    _mm3(init_R, E, C1)
    for r in range(3):
        for c in range(3):
            init_R[r, c] = C1[r, c]
    fs[F_T] = t
    for j in range(3):
        S.v[V_GPREV][j] = g[j]
    if t - fs[F_INIT_T0] >= INIT_S:
        _start_state(S.x, S.P, S.v[V_INITF], iv[I_INIT_NF], S.v[V_INITM], iv[I_INIT_NM], init_R, S.f[O_P0:O_P0 + NE],
                     cf.use_mag,
                     np.int64(IL), np.int64(IH), cf.mag_lag_sigma0_s, cf.mag_hard_iron_sigma0_uT, S.b33[M_C0], C1)
        iv[I_INIT] = 1
        fs[F_PP_T] = t
        for j in range(3):
            S.v[V_ANCHOR][j] = S.x[j]


@numba.njit(cache=True, nogil=True, inline='always')
def _gyro_step(S, cf, g, dt):  # pragma: no cover - numba
    """Mechanisation over ``dt`` s with the previous and this gyro sample ``g`` and the held accelerometer sample,
    and the step's share of the transition blocks and the accelerometer window sums (METHOD.md eq. 4).
    ω̂ = A⁻¹ (gyro − b̂), A = diag(1 + ŝ) + N̂; f̂ = (accel − b̂_a) / (1 + ŝ_a); C_m the mid-step attitude,
    C_g = C_m A⁻¹, C_a = C_m D_a⁻¹. Leaves the state's time and ``gprev`` to the caller."""
    x = S.x
    m = S.b33
    A = m[M_A]
    Ai = m[M_AI]
    Cg = m[M_CG]
    C0 = m[M_C0]
    E = m[M_E]
    Cm = m[M_CM]
    C1 = m[M_C1]
    ug = S.v[V_UG]
    tmp3 = S.v[V_TMP]
    fnv = S.v[V_FNV]
    w = S.v[V_W]
    f = S.v[V_F]
    acc = S.b33[B_ACC:B_ACC + 6]
    accm = S.b36[B_ACCM]
    aw_fn = S.v[V_AWFN]
    alast = S.v[V_ALAST]
    fs = S.f
    iv = S.i
    mis_r = S.i[O_MISR:O_MISR + 6]
    mis_c = S.i[O_MISC:O_MISC + 6]
    _corrected_rate(x, S.v[V_GPREV], g, mis_r, mis_c, A, Ai, ug, w)
    for j in range(3):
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
    fs[F_AW_T] += dt
    fs[F_AW_W2] += (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * dt
    if iv[I_ASAT]:
        iv[I_AW_BAD] = 1
    if iv[I_ASUS]:
        acc[0, 0, 2] += cf.sat_vel_noise ** 2 * dt  # sustained clipping: velocity variance
    aw3 = S.b33[B_AW:B_AW + 6]
    for r in range(3):
        fn = Cm[r, 0] * f[0] + Cm[r, 1] * f[1] + Cm[r, 2] * f[2]
        fnv[r] = fn
        acc[1, 0, r] += fn * dt
        aw_fn[r] += fn * dt
        for c in range(3):
            ca = Cm[r, c] / (1.0 + x[19 + c])
            acc[2, r, c] += ca * dt
            acc[3, r, c] += (ca * f[c]) * dt
            aw3[A_CA, r, c] += ca * dt
            aw3[A_CAF, r, c] += (ca * f[c]) * dt
            cg = Cg[r, c]
            acc[4, r, c] += cg * dt
            acc[5, r, c] += (cg * w[c]) * dt
    _window_gyro_terms(S, Cg, w, fnv, dt)
    iv[I_N_ACC] += 1
    gz = fs[F_G]
    for r in range(3):
        an = Cm[r, 0] * f[0] + Cm[r, 1] * f[1] + Cm[r, 2] * f[2] + (-gz if r == 2 else 0.0)
        v0 = x[3 + r]
        x[3 + r] = v0 + an * dt
        x[r] = x[r] + 0.5 * (v0 + x[3 + r]) * dt
    _dcm2quat(C1, x[6:10])


@numba.njit(cache=True, nogil=True, inline='always')
def _corrected_rate(x, g0, g1, mis_r, mis_c, A, Ai, ug, w):  # pragma: no cover - numba
    """ω̂ (3,) rad/s, b, into ``w`` over a gyro interval: the trapezoid of the raw samples ``g0``, ``g1`` with the
    bias removed, times A⁻¹ (``Ai``), A = diag(1 + ŝ_g) + N̂ (``A``; ``ug`` scratch)."""
    for r in range(3):
        ug[r] = 0.5 * (g0[r] + g1[r]) - x[10 + r]
        for c in range(3):
            A[r, c] = 0.0
        A[r, r] = 1.0 + x[16 + r]
    for kk in range(6):
        A[mis_r[kk], mis_c[kk]] = x[22 + kk]
    _inv_small(A, np.int64(3), Ai)
    for j in range(3):
        w[j] = Ai[j, 0] * ug[0] + Ai[j, 1] * ug[1] + Ai[j, 2] * ug[2]


@numba.njit(cache=True, nogil=True, inline='always')
def _window_gyro_terms(S, Cg, w, fnv, dt):  # pragma: no cover - numba
    """The step's share of the accelerometer window's in-window attitude-error terms: G = ∫ C_g dt,
    G_s = ∫ C_g diag(ω̂) dt, G_m = ∫ C_g W(ω̂) dt and ∫ [f_n×] G dt, ∫ [f_n×] G_s dt, ∫ [f_n×] G_m dt (mid-step G;
    ``fnv`` the step's f_n)."""
    aw_g = S.b33[B_AW:B_AW + 6][A_G]
    aw_gs = S.b33[B_AW:B_AW + 6][A_GS]
    aw_sg = S.b33[B_AW:B_AW + 6][A_SG]
    aw_sgs = S.b33[B_AW:B_AW + 6][A_SGS]
    aw_gm = S.b36[B_GM]
    aw_sgm = S.b36[B_SGM]
    mis_r = S.i[O_MISR:O_MISR + 6]
    mis_c = S.i[O_MISC:O_MISC + 6]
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


@numba.njit(cache=True, nogil=True, inline='always')
def _accel_window(S, cf):  # pragma: no cover - numba
    """The window accelerometer update (:func:`filter.kernel_steps._accel_window_rows`) when the window is full;
    windows holding a clipped sample, or whose rms corrected rate exceeds ``accel_max_rate``, are skipped. The
    window's sums restart."""
    fs = S.f
    aw_t = fs[F_AW_T]
    if not S.i[I_AW_BAD] and fs[F_AW_W2] <= cf.accel_max_rate ** 2 * aw_t:
        _flush(S)
        aw3 = S.b33[B_AW:B_AW + 6]
        nu = S.v[V_NU]
        _accel_window_rows(S.v[V_AWFN], aw3[A_CA], aw3[A_CAF], aw3[A_G], aw3[A_GS], aw3[A_SG], aw3[A_SGS], S.b36[B_GM],
                           S.b36[B_SGM], aw_t, fs[F_G], cf.accel_window_sigma, nu, S.bn[N_H:N_H + 3], S.b33[B_R])
        _, flags = _adaptive_update(
            S.x, S.P, nu, S.bn[N_H:N_H + 3], S.b33[B_R], np.int64(3), math.inf, np.int64(0), S.ad,
            S.i[O_ADN:O_ADN + 3], S.ls, cf.accel_nis_window, cf,
            S.i[O_COUNTS:O_COUNTS + N_COUNTS], S.i[I_FLAGS], np.int64(2), np.int64(2), S.f[O_NIS:O_NIS + 7],
            S.f[O_ST:O_ST + 6]
        )
        S.i[I_FLAGS] = flags
    S.v[V_AWFN][:] = 0.0
    fs[F_AW_W2] = 0.0
    fs[F_AW_T] = 0.0
    S.i[I_AW_BAD] = 0
    S.b33[B_AW:B_AW + 6][:] = 0.0
    S.b36[B_GM:B_SGM + 1] = 0.0


@numba.njit(cache=True, nogil=True, inline='always')
def _zero_rate(S, cf, g, qs):  # pragma: no cover - numba
    """Quasi-static zero rate (METHOD.md eq. 11): ``zero_rate_samples`` consecutive quasi-static gyro samples
    ``g`` averaged, R = gyro noise² × rate / n + ``zero_rate_floor``²."""
    iv = S.i
    zr_sum = S.v[V_ZR]
    if qs:
        for j in range(3):
            zr_sum[j] += g[j]
        iv[I_ZR_N] += 1
        zr_n = iv[I_ZR_N]
        if zr_n >= cf.zero_rate_samples:
            var = cf.gyro_noise ** 2 * S.f[F_GRATE] / zr_n + cf.zero_rate_floor ** 2
            _flush(S)
            iv[I_FLAGS] = _zero_rate_update(S.x, S.P, S.v[V_ZR], zr_n, var, cf.gate_bias_max, S.v[V_NU],
                                            S.bn[N_H:N_H + 3], S.b33[B_R], S.f[O_ST:O_ST + 6],
                                            S.i[O_COUNTS:O_COUNTS + N_COUNTS], iv[I_FLAGS], S.f[O_NIS:O_NIS + 7])
            S.v[V_ZR][:] = 0.0
            iv[I_ZR_N] = 0
    else:
        S.v[V_ZR][:] = 0.0
        iv[I_ZR_N] = 0


@numba.njit(cache=True, nogil=True, inline='always')
def on_accel(S, cf, a, sat, sustained):  # pragma: no cover - numba
    """An accelerometer sample ``a`` (3,) m/s², b (``sat``: clipped; ``sustained``: within sustained clipping):
    held for the mechanisation and the window; summed into the start-up window."""
    iv = S.i
    al = S.v[V_ALAST]
    for j in range(3):
        al[j] = a[j]
    iv[I_HAVE_ACCEL] = 1
    iv[I_ASAT] = 1 if sat else 0
    iv[I_ASUS] = 1 if sustained else 0
    if iv[I_INIT] == 0 and not math.isnan(S.f[F_INIT_T0]):
        R = S.b33[B_INIT_R]
        init_f = S.v[V_INITF]
        for r in range(3):
            init_f[r] += R[r, 0] * al[0] + R[r, 1] * al[1] + R[r, 2] * al[2]
        iv[I_INIT_NF] += 1


@numba.njit(cache=True, nogil=True)
def on_mag(S, cf, t, m, pid):  # pragma: no cover - numba
    """A magnetometer sample ``m`` (3,) µT, b, hard iron removed, at ``t`` s; ``pid``: its QSMF period (−1 outside)."""
    iv = S.i
    fs = S.f
    if iv[I_INIT] == 0:
        if not math.isnan(fs[F_INIT_T0]):
            R = S.b33[B_INIT_R]
            for r in range(3):
                S.v[V_INITM][r] += R[r, 0] * m[0] + R[r, 1] * m[1] + R[r, 2] * m[2]
            iv[I_INIT_NM] += 1
        return
    if cf.use_mag == 0:
        return
    # the |m| spread that gates period joins
    _spread_step(S.f[O_SP:O_SP + 4], math.sqrt(m[0] ** 2 + m[1] ** 2 + m[2] ** 2), t, cf.mag_join_spread_tau_s)
    if pid < 0:
        iv[I_MAG_PID] = -1
        iv[I_AV_N] = 0
        return  # the clone is held over the gap for a join
    if pid != iv[I_MAG_PID]:
        _new_period(S, cf, t, pid)
    fs[F_MAG_LAST_T] = t
    if iv[I_MAG_N] < cf.mag_capture_samples:
        _capture(S, cf, m)
        return
    if fs[F_AV_WW] > 0.0:
        av_n = _mag_accumulate(S.x, m, S.v[V_W], np.int64(IH), S.i[O_COUNTS:O_COUNTS + N_COUNTS], S.v[V_AVZ],
                               S.v[V_AVW], iv[I_AV_N], iv[I_AV_C],
                               S.b33[M_C0])
        iv[I_AV_N] = av_n
        if av_n == 1:
            c = S.i[O_COUNTS:O_COUNTS + N_COUNTS]
            iv[I_AV_C] = c[0] + c[1] + c[2] + c[4]
    if iv[I_MAG_HOLD] or t - fs[F_MAG_T] < 1.0 / cf.mag_update_hz:
        return
    fs[F_MAG_T] = t
    _mag_update(S, cf, t, m)


@numba.njit(cache=True, nogil=True, inline='always')
def _new_period(S, cf, t, pid):  # pragma: no cover - numba
    """A new QSMF period: the capture restarts; a held clone is kept for a join when the period starts within
    ``mag_join_gap_s`` of the last in-period sample and the |m| spread allows it, else dropped."""
    iv = S.i
    iv[I_MAG_PID] = pid
    iv[I_MAG_HOLD] = 0
    S.v[V_MSUM][:] = 0.0
    iv[I_MAG_N] = 0
    iv[I_JOIN_PENDING] = 0
    if iv[I_CLONE]:
        if (t - S.f[F_MAG_LAST_T] <= cf.mag_join_gap_s
                and _spread_ok(S.f[O_SP + 3], t - S.f[O_SP + 1], cf.mag_join_spread_tau_s, cf.mag_join_spread_max_uT)):
            iv[I_JOIN_PENDING] = 1  # keep the clone until this period's capture is compared with it
        else:
            iv[I_CLONE] = 0
            _drop_clone(S.P, np.int64(NE))


@numba.njit(cache=True, nogil=True, inline='always')
def _capture(S, cf, m):  # pragma: no cover - numba
    """One sample of the reference-field capture; the last one sets the reference (or joins the held one) and
    clones its error into the state (:func:`filter.kernel_adapt._clone_reference`)."""
    iv = S.i
    x = S.x
    iv[I_AV_N] = 0
    _capture_sample(x, m, np.int64(IH), iv[I_MAG_N] == 0, S.b33[M_C0], S.b33[B_CSUM], S.v[V_MSUM], S.v[V_TMP])
    iv[I_MAG_N] += 1
    mag_n = iv[I_MAG_N]
    if mag_n != cf.mag_capture_samples:
        return
    mag_ref = S.v[V_MREF]
    for r in range(3):
        mag_ref[r] = S.v[V_MSUM][r] / mag_n
    if iv[I_JOIN_PENDING]:
        iv[I_JOIN_PENDING] = 0
        if _join_field(mag_ref, x[NE + 1:NE + 4], cf.mag_join_tol_uT, cf.mag_join_scatter_k, S.f[F_JOIN_SC2],
                       cf.mag_join_tol_max_uT):
            S.i[O_COUNTS + 8] += 1  # one field across the split: keep the held clone and its reference
            return
        iv[I_CLONE] = 0
        _drop_clone(S.P, np.int64(NE))
    _flush(S)
    for r in range(3):
        x[NE + 1 + r] = mag_ref[r]
    for r in range(3):
        for c in range(3):
            S.b33[B_CSUM][r, c] /= mag_n
    _clone_reference(S.P, np.int64(NE), mag_ref, S.f[F_CAP_VAR], S.b33[M_MX], np.int64(IH), S.b33[B_CSUM],
                     S.bn[N_TC:N_TC + 3])
    iv[I_CLONE] = 1


@numba.njit(cache=True, nogil=True, inline='always')
def _mag_update(S, cf, t, m):  # pragma: no cover - numba
    """The relative-attitude magnetometer update (:func:`filter.kernel_steps._mag_relative_rows`) with the sample
    ``m`` or, where the innovations are white, the mean of the samples since the last update (its white R part
    / n^w), R scaled by the NIS-adaptive factor; then :func:`_mag_adapt`."""
    iv = S.i
    x = S.x
    _flush(S)
    mag_ref = S.v[V_MREF]
    for r in range(3):
        mag_ref[r] = x[NE + 1 + r]
    C0 = S.b33[M_C0]
    _quat2dcm(x[6:10], C0)
    var = cf.mag_noise_uT ** 2 + cf.mag_sigma_floor_uT ** 2
    ym = S.v[V_YM]
    wm = S.v[V_WM]
    for r in range(3):
        ym[r] = m[r]
        wm[r] = S.v[V_W][r]
    av_n = iv[I_AV_N]
    if av_n > 1:
        # the sample averaging: the mean of the samples since the last update in this epoch's body frame
        # (rotated by the attitude increments), its white R part / n^w
        _mag_mean(S.v[V_AVZ], S.v[V_AVW], av_n, C0, x, np.int64(IH), ym, wm)
        var *= av_n ** (-S.f[F_AV_WW])
    iv[I_AV_N] = 0
    nu = S.v[V_NU]
    nu2 = _mag_relative_rows(x, C0, mag_ref, ym, wm, var, S.f[F_MSYNC], np.int64(IL), np.int64(IH), np.int64(NE),
                             nu, S.bn[N_H:N_H + 3], S.b33[B_R], S.b33[M_MX], S.b33[M_E], S.b33[M_L], S.v[V_UG],
                             S.v[V_TMP])
    rc, flags = _adaptive_update(
        x, S.P, nu, S.bn[N_H:N_H + 3], S.b33[B_R], np.int64(3), cf.mag_rel_gate_nis, np.int64(1), S.ad,
        S.i[O_ADN:O_ADN + 3], S.ls, cf.mag_nis_window,
        cf, S.i[O_COUNTS:O_COUNTS + N_COUNTS], iv[I_FLAGS], np.int64(3), np.int64(4), S.f[O_NIS:O_NIS + 7],
        S.f[O_ST:O_ST + 6]
    )
    iv[I_FLAGS] = flags
    _mag_adapt(S, cf, t, rc, nu2)


@numba.njit(cache=True, nogil=True, inline='always')
def _mag_adapt(S, cf, t, rc, nu2):  # pragma: no cover - numba
    """After a magnetometer update at ``t`` s (``rc`` of :func:`filter.kernel_linalg._update`, ``nu2`` = |ν|²): the
    gyro-bias drive, the sync σ_t and the sample averaging by the long window's whiteness, the reported-σ factor,
    the drift guard (:func:`_guard`), the join scatter; ``mag_recapture_after`` consecutive NIS rejections drop the
    reference for a new capture."""
    iv = S.i
    fs = S.f
    if rc == 0:
        ww = _white_weight(S.i[O_ADN:O_ADN + 3], S.ls, cf.mag_shrink_window, cf.mag_shrink_min_fill, cf.nis_corr_block,
                           cf.mag_shrink_white_max)
        if ww >= 0.0:
            S.f[O_DRIVE + 1] = ww
            if S.i[O_ADN + 2] >= cf.mag_shrink_window:
                fs[F_AV_WW] = ww  # the averaging waits for the full window
            dq = _white_drive(cf.gyro_bias_drive, cf.gyro_bias_drive_white, ww)
            S.f[O_DRIVE + 0] = dq
            for j in range(3):
                S.bn[N_QD][9 + j] = dq * dq
            fs[F_MSYNC] = _white_drive(cf.mag_sync_sigma_s, cf.mag_sync_sigma_white_s, ww)
    if rc == 0 and cf.sigma_corr_block > 0:
        sfac = _sigma_push(S.ad, S.i[O_ADN:O_ADN + 3], S.ls, S.ls2, cf.mag_shrink_window, cf.mag_shrink_min_fill,
                           cf.sigma_corr_block, cf.nis_corr_block, cf.mag_shrink_white_max, np.int64(3))
        fs[F_SFAC] = sfac
        S.f[O_DRIVE + 2] = sfac
    if rc == 0:
        _guard(S, cf, t)
    if rc == 0:
        iv[I_JOIN_N] += 1
        fs[F_JOIN_SC2] += (nu2 - fs[F_JOIN_SC2]) / min(iv[I_JOIN_N], JOIN_N)
    if rc != 1:
        iv[I_MAG_REJ] = 0
        return
    iv[I_MAG_REJ] += 1
    if iv[I_MAG_REJ] >= cf.mag_recapture_after:
        # the field or the heading moved away from the reference: capture a new one in this period
        iv[I_MAG_REJ] = 0
        iv[I_MAG_N] = 0
        S.v[V_MSUM][:] = 0.0
        iv[I_JOIN_PENDING] = 0
        if iv[I_CLONE]:
            iv[I_CLONE] = 0
            _drop_clone(S.P, np.int64(NE))
        S.i[O_COUNTS + 7] += 1


@numba.njit(cache=True, nogil=True, inline='always')
def _guard(S, cf, t):  # pragma: no cover - numba
    """The drift guard after an accepted magnetometer update at ``t`` s (:data:`filter.coeffs.GUARD_NIS`): when the
    bias moved further than its model allows since the guard's baseline anchor, say so (count, flag 32), take the
    two hypotheses' moments (:func:`filter.kernel_adapt._guard_inflate`) and hold the magnetometer for the rest
    of the QSMF period."""
    x = S.x
    P = S.P
    gd = S.f[O_GD:O_GD + 28]
    _guard_anchor(x, P, gd, t, cf.guard_window_s)
    if _guard_stat(x, P, gd, t, S.bn[N_QD, 9], S.b33[M_SG], S.b33[M_SGI]) > cf.guard_nis:
        S.i[O_COUNTS + 9] += 1
        S.i[I_FLAGS] |= np.int64(32)
        _guard_inflate(x, P, gd, S.v[V_TMP])
        _guard_anchor(x, P, gd, t, -1.0)
        S.i[I_MAG_HOLD] = 1


@numba.njit(cache=True, nogil=True, inline='always')
def write_epoch(S, cf, t, t_ns, out_t, out_x, out_sig, out_flags, out_cum):  # pragma: no cover - numba
    """After a gyro sample at ``t`` s (``t_ns``) of a started filter: an output epoch every 1/``output_hz`` s
    (the first at the first sample): the nominal state (leading 28), the 1σ of the error state (leading 27; the
    gyro-bias σ times the reported-σ factor), the update flags OR-ed since the last epoch and the running sums
    (:data:`filter.health.CUM_COLUMNS`), into row ``iv[I_N_OUT]`` of the out_* arrays."""
    fs = S.f
    iv = S.i
    if math.isnan(fs[F_NEXT_OUT]):
        fs[F_NEXT_OUT] = t
    if not t >= fs[F_NEXT_OUT]:
        return
    n = iv[I_N_OUT]
    out_t[n] = t_ns
    x = S.x
    P = S.P
    for j in range(NE + 1):
        out_x[n, j] = x[j]
    for j in range(NE):
        out_sig[n, j] = math.sqrt(P[j, j])
    for j in range(9, 12):
        out_sig[n, j] *= fs[F_SFAC]
    out_flags[n] = iv[I_FLAGS]
    nis_sum = S.f[O_NIS:O_NIS + 7]
    counts = S.i[O_COUNTS:O_COUNTS + N_COUNTS]
    for j in range(7):
        out_cum[n, j] = nis_sum[j]
    for j in range(N_COUNTS):
        out_cum[n, 7 + j] = counts[j]
    iv[I_FLAGS] = 0
    iv[I_N_OUT] = n + 1
    period = 1.0 / cf.output_hz
    while fs[F_NEXT_OUT] <= t:
        fs[F_NEXT_OUT] += period
