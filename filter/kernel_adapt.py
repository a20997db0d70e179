"""The compiled EKF's adaptive noise and magnetometer bookkeeping: the NIS covariance-matching rings, the long
window's whiteness and block NIS (the R floor, the bias drive, the reported-σ factor), the reference-field clone,
the period join and the start-up TRIAD (numba; the event loop is :mod:`filter.kernel`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from filter.kernel_linalg import _inv_small, _quat2dcm, _tally, _update


@numba.njit(cache=True, nogil=True)
def _alpha(ad, ad_n, k, n, amin, amax, blk):  # pragma: no cover - numba
    """The NIS-adaptive R factor of kind k from its last n rows (νᵀν, tr(H P Hᵀ), tr(R0), u) in the ring ``ad``:
    covariance matching times, with ``blk`` > 1, the correlation factor of the standardised innovations u
    (:func:`filter.model.innovation_correlation_factor` on the ring), clipped to [amin, amax]."""
    if n == 0 or ad_n[k] < n:
        return 1.0
    e = 0.0
    h = 0.0
    r = 0.0
    for j in range(n):
        e += ad[k, j, 0]
        h += ad[k, j, 1]
        r += ad[k, j, 2]
    a = (e - h) / r
    if blk > 1 and n >= blk:
        a *= _corr_factor(ad, ad_n, k, n, blk)
    return min(max(a, amin), amax)


@numba.njit(cache=True, nogil=True)
def _corr_factor(ad, ad_n, k, n, blk):  # pragma: no cover - numba
    """Batch-means factor of the ring's standardised innovations (chronological order, overlapping blocks of
    ``blk``): mean |Σ_block u|² / (blk · mean |u|²), at least 1."""
    j0 = ad_n[k] % n  # the oldest row
    den = 0.0
    for j in range(n):
        den += ad[k, j, 3] ** 2 + ad[k, j, 4] ** 2 + ad[k, j, 5] ** 2
    if not den > 0:
        return 1.0
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    num = 0.0
    for i in range(n):
        j = (j0 + i) % n
        s0 += ad[k, j, 3]
        s1 += ad[k, j, 4]
        s2 += ad[k, j, 5]
        if i >= blk:
            jo = (j0 + i - blk) % n
            s0 -= ad[k, jo, 3]
            s1 -= ad[k, jo, 4]
            s2 -= ad[k, jo, 5]
        if i >= blk - 1:
            num += s0 * s0 + s1 * s1 + s2 * s2
    f = (num / (n - blk + 1)) / (blk * den / n)
    return max(f, 1.0)


@numba.njit(cache=True, nogil=True)
def _adapt_push(ad, ad_n, k, n, st, r0):  # pragma: no cover - numba
    """Store an accepted update's (νᵀν, tr(H P Hᵀ), tr(R0)) in kind k's ring of n rows."""
    if n == 0:
        return
    j = ad_n[k] % n
    ad[k, j, 0] = st[1]
    ad[k, j, 1] = st[2]
    ad[k, j, 2] = r0
    for a in range(3):
        ad[k, j, 3 + a] = st[3 + a]
    ad_n[k] += 1


@numba.njit(cache=True, nogil=True)
def _adaptive_update(
    x, P, nu, H, R, m, nis_max, k, ad, ad_n, ls, n_k, cf, counts, flags, kind, flag, nis_sum, st
):  # pragma: no cover - numba
    """One update of kind k with its R (m, m) scaled in place by the NIS-adaptive factor (:func:`_alpha`), its
    tally, and (when accepted) its row in the adaptation ring and α added to ``nis_sum[5 + k]``. Returns (update
    code, flags)."""
    r0 = 0.0
    for a in range(m):
        r0 += R[a, a]
    amin = 1.0  # R is only ever inflated, except by the white-gated floor of the magnetometer's long window
    n_l = cf.mag_shrink_window if k == 1 else 0
    if n_l > 0:
        amin = min(amin, _shrink_floor(ad_n, ls, n_l, cf.mag_shrink_min_fill, cf.nis_corr_block, cf.mag_shrink_min,
                                       cf.mag_shrink_white_max))
    alpha = _alpha(ad, ad_n, k, n_k, amin, cf.nis_adapt_max, cf.nis_corr_block)
    if alpha != 1.0:
        for a in range(m):
            for b in range(m):
                R[a, b] *= alpha
    rc = _update(x, P, nu, H, R, m, nis_max, cf.gate_bias_max, cf.gate_step_sigma, st)
    flags = _tally(rc, counts, flags, kind, flag, nis_sum, st)
    if rc == 0:
        nis_sum[5 + k] += alpha  # Σ α of the accepted updates (filter.health: the innovations' consistency)
        _adapt_push(ad, ad_n, k, n_k, st, r0)
        if n_l > 0:
            _long_push(ad, ad_n, ls, n_l, cf.nis_corr_block, st, r0)
    return rc, flags


@numba.njit(cache=True, nogil=True)
def _long_push(ad, ad_n, ls, n_l, blk, st, r0):  # pragma: no cover - numba
    """Push an accepted magnetometer update into the long ring (kind 2 of ``ad``, n_l rows) and keep its sums in
    ``ls`` up to date in O(1): ls[0:5] = Σ νᵀν, Σ tr(H P Hᵀ), Σ tr(R0), Σ |u|², Σ over the window's overlapping
    blocks of ``blk`` rows of |Σ_block u|²; ls[5:8] the running sum of the last ``blk`` u; ls[8 + j] the block
    norm of the block ending at row j (mod n_l)."""
    n = ad_n[2]
    j = n % n_l
    if n >= n_l:  # the oldest row leaves the window
        ls[0] -= ad[2, j, 0]
        ls[1] -= ad[2, j, 1]
        ls[2] -= ad[2, j, 2]
        ls[3] -= ad[2, j, 3] ** 2 + ad[2, j, 4] ** 2 + ad[2, j, 5] ** 2
    if blk > 1 and n_l >= blk:
        if n >= blk:  # the row leaving the running block
            jo = (n - blk) % n_l
            for a in range(3):
                ls[5 + a] -= ad[2, jo, 3 + a]
        if n >= n_l:  # the block ending at row n - n_l + blk - 1 leaves the window
            ls[4] -= ls[8 + (n - n_l + blk - 1) % n_l]
    ad[2, j, 0] = st[1]
    ad[2, j, 1] = st[2]
    ad[2, j, 2] = r0
    for a in range(3):
        ad[2, j, 3 + a] = st[3 + a]
    ls[0] += st[1]
    ls[1] += st[2]
    ls[2] += r0
    ls[3] += st[3] ** 2 + st[4] ** 2 + st[5] ** 2
    if blk > 1 and n_l >= blk:
        for a in range(3):
            ls[5 + a] += st[3 + a]
        if n >= blk - 1:
            q = ls[5] ** 2 + ls[6] ** 2 + ls[7] ** 2
            ls[8 + j] = q
            ls[4] += q
    ad_n[2] = n + 1


@numba.njit(cache=True, nogil=True)
def _long_corr(ls, n_l, blk):  # pragma: no cover - numba
    """The correlation factor c ≥ 1 of the long magnetometer window's innovations (block ``blk``; sums in ``ls``,
    see :func:`_long_push`)."""
    if blk > 1 and n_l >= blk and ls[3] > 0:
        return max((ls[4] / (n_l - blk + 1)) / (blk * ls[3] / n_l), 1.0)
    return 1.0


@numba.njit(cache=True, nogil=True)
def _whiteness(c, cmax):  # pragma: no cover - numba
    """The whiteness weight w = clip((``cmax`` − c) / (``cmax`` − 1), 0, 1) of a correlation factor c ≥ 1: 1 for
    white innovations, 0 at or above ``cmax``; ``cmax`` inf → 1."""
    if math.isinf(cmax):
        return 1.0
    return min(max((cmax - c) / (cmax - 1.0), 0.0), 1.0)


@numba.njit(cache=True, nogil=True)
def _shrink_floor(ad_n, ls, n_l, n_min, blk, smin, cmax):  # pragma: no cover - numba
    """The lower bound of the magnetometer's R factor from the long window (n_l updates; sums in ``ls``, see
    :func:`_long_push`): covariance matching times the correlation factor c, clipped to [smin, 1], raised to the
    whiteness weight w(c) (:func:`_whiteness`): white innovations earn the whole shrink, correlated ones none;
    1 until n_min (≤ n_l) updates have been seen (``mag_shrink_min_fill``; the window so far until it is full)."""
    if ad_n[2] < n_min:
        return 1.0
    c = _long_corr(ls, min(ad_n[2], n_l), blk)
    a = min(max((ls[0] - ls[1]) / ls[2] * c, smin), 1.0)
    if math.isinf(cmax):
        return a
    return a ** _whiteness(c, cmax)


@numba.njit(cache=True, nogil=True)
def _white_weight(ad_n, ls, n_l, n_min, blk, cmax):  # pragma: no cover - numba
    """The whiteness weight w(c) of the long magnetometer window (:func:`_whiteness`; sums in
    ``ls``, see :func:`_long_push`); −1 until n_min (≤ n_l) updates have been seen (the window so far until full)."""
    if ad_n[2] < n_min:
        return -1.0
    return _whiteness(_long_corr(ls, min(ad_n[2], n_l), blk), cmax)


@numba.njit(cache=True, nogil=True)
def _sigma_push(ad, ad_n, ls, ls2, n_l, n_min, blk2, blk, cmax, dim):  # pragma: no cover - numba
    """After :func:`_long_push` of an accepted magnetometer update: keep the long window's block sums over blocks
    of ``blk2`` (< n_l) rows in ``ls2`` up to date in O(1) (ls2[0:3] the running sum of the last ``blk2`` u,
    ls2[3] Σ over the window's overlapping blocks of |Σ_block u|², ls2[4 + j] the norm of the block ending at row
    j) and return the factor on the reported gyro-bias σ (:func:`filter.model.correlation_sigma_factor` of the
    window's :func:`filter.model.block_nis`, ``dim`` the update's dimension; 1 until ``n_min`` updates are in
    (``mag_shrink_min_fill``; the window so far until it is full); ``FilterParams.sigma_corr_block``)."""
    n = ad_n[2] - 1  # the index of the update just pushed (row n % n_l)
    j = n % n_l
    for a in range(3):
        ls2[a] += ad[2, j, 3 + a]
    if n >= blk2:  # the row leaving the running block (still in the ring: blk2 < n_l)
        jo = (n - blk2) % n_l
        for a in range(3):
            ls2[a] -= ad[2, jo, 3 + a]
    if n >= n_l:  # the block ending at row n - n_l + blk2 - 1 leaves the window
        ls2[3] -= ls2[4 + (n - n_l + blk2 - 1) % n_l]
    if n >= blk2 - 1:
        q = ls2[0] ** 2 + ls2[1] ** 2 + ls2[2] ** 2
        ls2[4 + j] = q
        ls2[3] += q
    nf = min(n + 1, n_l)  # the window's rows so far
    if n + 1 < n_min or nf < blk2:
        return 1.0
    k = max(ls2[3] / ((nf - blk2 + 1) * blk2 * dim), 1.0)
    return math.sqrt(k ** (1.0 - _whiteness(_long_corr(ls, nf, blk), cmax)))


@numba.njit(cache=True, nogil=True)
def _white_drive(drive, drive_white, w):  # pragma: no cover - numba
    """The gyro-bias drive (or the sync σ_t) at whiteness weight ``w`` (0..1): geometric between ``drive``
    (w = 0, correlated innovations: motion errors the updates do not model) and ``drive_white`` (w = 1, white),
    drive · (drive_white / drive)^w; linear when either is 0."""
    if drive <= 0.0 or drive_white <= 0.0:
        return drive if w <= 0.0 else (drive_white if w >= 1.0 else drive * (1.0 - w) + drive_white * w)
    return drive * (drive_white / drive) ** w


@numba.njit(cache=True, nogil=True)
def _clone_reference(P, ne, m, cap_var, Mx, ih, Cbar, T):  # pragma: no cover - numba
    """Fill the clone rows/columns ne..ne+2 of P (zero before) for a new reference field m (µT, n):
    δm = J dx + ε with J = [m×] on ψ and, with the hard-iron state at ih >= 0, −C̄ on δh (``Cbar``, the mean
    capture attitude); ε the capture mean's noise, variance ``cap_var`` (µT² per axis). The clone is static
    afterwards (Φ = I on it), so its cross-covariance follows the state's transition. ``T`` scratch (>= 3 rows)."""
    Mx[0, 0] = 0.0
    Mx[0, 1] = -m[2]
    Mx[0, 2] = m[1]
    Mx[1, 0] = m[2]
    Mx[1, 1] = 0.0
    Mx[1, 2] = -m[0]
    Mx[2, 0] = -m[1]
    Mx[2, 1] = m[0]
    Mx[2, 2] = 0.0
    n = P.shape[0]
    for a in range(3):  # rows J P
        for j in range(n):
            s = 0.0
            for b in range(3):
                s += Mx[a, b] * P[6 + b, j]
                if ih >= 0:
                    s -= Cbar[a, b] * P[ih + b, j]
            T[a, j] = s
    for a in range(3):
        for j in range(n):
            if ne <= j < ne + 3:
                continue
            P[ne + a, j] = T[a, j]
            P[j, ne + a] = T[a, j]
    for a in range(3):  # block J P Jᵀ + cap_var I
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += T[a, 6 + c] * Mx[b, c]
                if ih >= 0:
                    s -= T[a, ih + c] * Cbar[b, c]
            P[ne + a, ne + b] = s + (cap_var if a == b else 0.0)
    for a in range(3):
        for b in range(a + 1, 3):
            v = 0.5 * (P[ne + a, ne + b] + P[ne + b, ne + a])
            P[ne + a, ne + b] = v
            P[ne + b, ne + a] = v


@numba.njit(cache=True, nogil=True)
def _join_field(m_new, m_ref, tol_uT, k, sc2, tol_max):  # pragma: no cover - numba
    """Whether a new period's captured field ``m_new`` (µT, n) is the held reference ``m_ref``'s field
    — a false split of one uniform field: vector and magnitude agree within max(``tol_uT``, ``k`` √``sc2``) (``sc2``
    the running mean |ν|² of the accepted relative updates, µT²), capped at ``tol_max`` (never below ``tol_uT``)."""
    tol = min(max(tol_uT, k * math.sqrt(sc2)), max(tol_max, tol_uT))
    d = math.sqrt((m_new[0] - m_ref[0]) ** 2 + (m_new[1] - m_ref[1]) ** 2 + (m_new[2] - m_ref[2]) ** 2)
    na = math.sqrt(m_new[0] ** 2 + m_new[1] ** 2 + m_new[2] ** 2)
    nb = math.sqrt(m_ref[0] ** 2 + m_ref[1] ** 2 + m_ref[2] ** 2)
    return d < tol and abs(na - nb) < tol


@numba.njit(cache=True, nogil=True)
def _spread_ok(var, age, tau, sd_max):  # pragma: no cover - numba
    """Whether the start-up-corrected EW standard deviation of |m| is below ``sd_max`` (µT;
    ``var`` the EW variance of |m| over every sample since the first, ``age`` s ago, time constant ``tau``; none at
    age 0 → no join; ``sd_max`` inf = no test). A field whose magnitude moves by that much is no uniform field."""
    if math.isinf(sd_max):
        return True
    c = 1.0 - math.exp(-age / tau)
    if not c > 0.0:
        return False
    return math.sqrt(var / c) < sd_max


@numba.njit(cache=True, nogil=True)
def _drop_clone(P, ne):  # pragma: no cover - numba
    """Zero the clone rows/columns ne..ne+2 of P (no clone held: they then take part in nothing)."""
    for a in range(ne, ne + 3):
        for j in range(P.shape[0]):
            P[a, j] = 0.0
            P[j, a] = 0.0


@numba.njit(cache=True, nogil=True)
def _triad(f, m, use_m, R_nb):  # pragma: no cover - numba
    """imu.rotations.triad: R_nb from f_b (+ m_b when use_m). Element-wise (the same operations as the array
    expressions of imu.rotations.triad, without compiling numba's array-expression loops)."""
    nf = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    up = np.zeros(3)
    ref = np.zeros(3)
    y = np.zeros(3)
    for i in range(3):
        up[i] = f[i] / nf
    have = False
    if use_m:
        d = m[0] * up[0] + m[1] * up[1] + m[2] * up[2]
        for i in range(3):
            y[i] = m[i] - d * up[i]
        nmh = math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2)
        nm = math.sqrt(m[0] ** 2 + m[1] ** 2 + m[2] ** 2)
        if nmh > 1e-6 * max(nm, 1e-12):
            for i in range(3):
                ref[i] = y[i] / nmh
            have = True
    if not have:
        for i in range(3):
            y[i] = (1.0 if i == 1 else 0.0) - up[1] * up[i]
        if math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2) < 1e-6:
            for i in range(3):
                y[i] = (1.0 if i == 2 else 0.0) - up[2] * up[i]
        ny = math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2)
        for i in range(3):
            ref[i] = y[i] / ny
    for i in range(3):
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        R_nb[0, i] = ref[i1] * up[i2] - ref[i2] * up[i1]  # east = ref × up
        R_nb[1, i] = ref[i]
        R_nb[2, i] = up[i]


@numba.njit(cache=True, nogil=True)
def _mag_accumulate(x, m, w, ih, counts, av_z, av_w, av_n, av_c, C):  # pragma: no cover - numba
    """Add one magnetometer sample (µT, b) and the rate ω̂ (rad/s, b) to the sums Σ C̃ (m − ĥ), Σ C̃ ω̂ (n)
    (``mag_average_white``; C̃ from the state's attitude, ĥ the hard-iron state when ih ≥ 0). The sums restart when
    another update (pos, vel, accel, zero rate: their counts changed since av_c) moved the state in between, so
    each sample is rotated by the gyro's attitude increment only. Returns the new count; C (3, 3) is scratch."""
    if av_n > 0 and counts[0] + counts[1] + counts[2] + counts[4] != av_c:
        av_n = 0
    if av_n == 0:
        for r in range(3):
            av_z[r] = 0.0
            av_w[r] = 0.0
    _quat2dcm(x[6:10], C)
    for r in range(3):
        s = 0.0
        for c in range(3):
            s += C[r, c] * (m[c] - (x[ih + 1 + c] if ih >= 0 else 0.0))
        av_z[r] += s
        av_w[r] += C[r, 0] * w[0] + C[r, 1] * w[1] + C[r, 2] * w[2]
    return av_n + 1


@numba.njit(cache=True, nogil=True)
def _mag_mean(av_z, av_w, av_n, C, x, ih, ym, wm):  # pragma: no cover - numba
    """The mean sample in the body frame of the attitude C (3, 3): ym = Cᵀ Σ C̃ (m − ĥ) / n + ĥ (µT) and the mean
    rate wm = Cᵀ Σ C̃ ω̂ / n (rad/s) — what the lag and sync terms of the mean see."""
    for r in range(3):
        ym[r] = (C[0, r] * av_z[0] + C[1, r] * av_z[1] + C[2, r] * av_z[2]) / av_n
        wm[r] = (C[0, r] * av_w[0] + C[1, r] * av_w[1] + C[2, r] * av_w[2]) / av_n
        if ih >= 0:
            ym[r] += x[ih + 1 + r]


@numba.njit(cache=True, nogil=True)
def _guard_anchor(x, P, gd, t, w):  # pragma: no cover - numba
    """Roll the drift guard's anchors at time ``t`` (s): ``gd`` = two anchors [b̂_g (3), P_bb (9, row-major), t,
    valid] (the older at 0..13, the newer at 14..27); the newer is taken at the first call and moves to the older
    every ``w`` s (``w`` < 0: restart, the newer one now and no older), so the guard's baseline is w..2w long."""
    if w >= 0.0 and gd[27] != 0.0 and t - gd[26] < w:
        return
    if w >= 0.0 and gd[27] != 0.0:
        for j in range(14):
            gd[j] = gd[14 + j]
    else:
        gd[13] = 0.0
    for r in range(3):
        gd[14 + r] = x[10 + r]
        for c in range(3):
            gd[17 + 3 * r + c] = P[9 + r, 9 + c]
    gd[26] = t
    gd[27] = 1.0


@numba.njit(cache=True, nogil=True)
def _guard_stat(x, P, gd, t, q2, S, Si):  # pragma: no cover - numba
    """The bias-motion statistic Δbᵀ S⁻¹ Δb since the guard's baseline anchor (the older of ``gd``'s two when
    valid, else the newer; :func:`_guard_anchor`), Δb = b̂_g − b̂_0, S = P_bb(anchor) + q2 Δt I − P_bb(now)
    (``q2``: the bias drive², (rad/s)²/s): what a consistent filter's estimate can move by
    (:func:`filter.model.bias_motion_stat`); 0 without an anchor. ``S``, ``Si`` (3, 3) scratch."""
    o = 0 if gd[13] != 0.0 else 14
    if gd[o + 13] == 0.0:
        return 0.0
    dtq = q2 * (t - gd[o + 12])
    for r in range(3):
        for c in range(3):
            S[r, c] = gd[o + 3 + 3 * r + c] - P[9 + r, 9 + c] + (dtq if r == c else 0.0)
    if not _inv_small(S, np.int64(3), Si):
        return 0.0
    d = 0.0
    for r in range(3):
        for c in range(3):
            d += (x[10 + r] - gd[o + r]) * Si[r, c] * (x[10 + c] - gd[o + c])
    return d


@numba.njit(cache=True, nogil=True)
def _guard_inflate(x, P, gd, db):  # pragma: no cover - numba
    """The guard's action on the bias (:func:`filter.model.guard_moments`): with Δb its motion since the baseline
    anchor, b̂_g −= Δb / 2 and P_bb += Δb Δbᵀ / 4 (``db`` (3,) scratch)."""
    o = 0 if gd[13] != 0.0 else 14
    for r in range(3):
        db[r] = x[10 + r] - gd[o + r]
    for r in range(3):
        x[10 + r] -= 0.5 * db[r]
        for c in range(3):
            P[9 + r, 9 + c] += 0.25 * db[r] * db[c]
