"""The fast path: the whole event loop of :mod:`filter.ekf` in one numba kernel.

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
from filter.model import JOIN_N, initial_covariance, sustained_clipping
from filter.params import FilterParams
from filter.run import FilterInputs, KernelOutput

# --- small helpers (3-vectors, 3x3) --------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def _quat2dcm(q, R):  # pragma: no cover - numba
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@numba.njit(cache=True, nogil=True)
def _dcm2quat(R, q):  # pragma: no cover - numba
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > max(R[0, 0], R[1, 1], R[2, 2]):
        s = 2.0 * math.sqrt(1.0 + tr)
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sg = -1.0 if q[0] < 0 else 1.0
    for i in range(4):
        q[i] = sg * q[i] / n


@numba.njit(cache=True, nogil=True)
def _exp3(phi, R):  # pragma: no cover - numba
    th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    if th2 < 1e-16:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
    x, y, z = phi[0], phi[1], phi[2]
    # I + a K + b K^2 with K = [phi x]; K^2 = phi phi^T - th2 I
    R[0, 0] = 1.0 + b * (x * x - th2)
    R[1, 1] = 1.0 + b * (y * y - th2)
    R[2, 2] = 1.0 + b * (z * z - th2)
    R[0, 1] = -a * z + b * x * y
    R[1, 0] = a * z + b * x * y
    R[0, 2] = a * y + b * x * z
    R[2, 0] = -a * y + b * x * z
    R[1, 2] = -a * x + b * y * z
    R[2, 1] = a * x + b * y * z


@numba.njit(cache=True, nogil=True)
def _mm3(A, B, C):  # pragma: no cover - numba
    for i in range(3):
        for j in range(3):
            C[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@numba.njit(cache=True, nogil=True)
def _inv_small(S, m, out):  # pragma: no cover - numba
    """Inverse of the leading m x m block of S (m <= 3) into out; False if singular."""
    if m == 1:
        if S[0, 0] == 0.0:
            return False
        out[0, 0] = 1.0 / S[0, 0]
        return True
    if m == 2:
        d = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        if d == 0.0:
            return False
        out[0, 0] = S[1, 1] / d
        out[1, 1] = S[0, 0] / d
        out[0, 1] = -S[0, 1] / d
        out[1, 0] = -S[1, 0] / d
        return True
    c00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    c01 = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
    c02 = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    d = S[0, 0] * c00 + S[0, 1] * c01 + S[0, 2] * c02
    if d == 0.0:
        return False
    out[0, 0] = c00 / d
    out[1, 0] = c01 / d
    out[2, 0] = c02 / d
    out[0, 1] = (S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]) / d
    out[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) / d
    out[2, 1] = (S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]) / d
    out[0, 2] = (S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]) / d
    out[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) / d
    out[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) / d
    return True


@numba.njit(cache=True, nogil=True)
def _retract(x, dx, Rt, Rt2, Rt3):  # pragma: no cover - numba
    for i in range(3):
        x[i] -= dx[i]
        x[3 + i] -= dx[3 + i]
    _exp3(dx[6:9], Rt)
    _quat2dcm(x[6:10], Rt2)
    _mm3(Rt, Rt2, Rt3)
    _dcm2quat(Rt3, x[6:10])
    for i in range(x.shape[0] - 10):
        x[10 + i] -= dx[9 + i]


# --- the sparse transition ------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def _phi_rows(M, out, acc, accm, decay):  # pragma: no cover - numba
    """out = Φ M for Φ = I + Σ F dt given by the accumulated blocks ``acc`` and, with the misalignment states,
    ``accm`` = Σ C_g W(ω̂) dt (3, 6) ((3, 0) without them; see _kernel). Rows from 9 on are scaled by ``decay``
    (1 for the reference-field clone of the relative magnetometer update: a static state)."""
    dts = acc[0, 0, 0]
    fx, fy, fz = acc[1, 0, 0], acc[1, 0, 1], acc[1, 0, 2]
    n = M.shape[1]
    ne = M.shape[0]
    for c in range(n):
        for i in range(3):
            out[i, c] = M[i, c] + dts * M[3 + i, c]
        # v rows: [Σ f_n dt ×] psi - Σ Ca dt ba - Σ Caf dt sa
        p0, p1, p2 = M[6, c], M[7, c], M[8, c]
        out[3, c] = M[3, c] + (-fz * p1 + fy * p2)
        out[4, c] = M[4, c] + (fz * p0 - fx * p2)
        out[5, c] = M[5, c] + (-fy * p0 + fx * p1)
        for i in range(3):
            s = 0.0
            for j in range(3):
                s -= acc[2, i, j] * M[12 + j, c] + acc[3, i, j] * M[18 + j, c]
            out[3 + i, c] += s
            t = M[6 + i, c]
            for j in range(3):
                t += acc[4, i, j] * M[9 + j, c] + acc[5, i, j] * M[15 + j, c]
            if accm.shape[1] > 0:
                for j in range(accm.shape[1]):
                    t += accm[i, j] * M[21 + j, c]
            out[6 + i, c] = t
        for i in range(9, ne):
            out[i, c] = decay[i] * M[i, c]


@numba.njit(cache=True, nogil=True)
def _propagate_rows(P, acc, accm, tau_inv, qd, T1, T2):  # pragma: no cover - numba
    """P ← Φ P Φᵀ + Qd over the accumulated blocks, the plain form (two :func:`_phi_rows` passes): the
    definition :func:`_propagate` reproduces bit for bit (``tests/test_filter_kernel.py``). The error state is
    the leading ``T1.shape[0]`` rows; rows after it (the relative magnetometer update's static extra states,
    Φ = I there) only get their cross-covariance ``Φ P_xe`` and their own process noise — so their cost is
    ne × k, not (ne + k)²."""
    dts = acc[0, 0, 0]
    ne = T1.shape[0]
    ntot = P.shape[0]
    decay = np.empty(ne)
    for i in range(ne):
        decay[i] = 1.0 - tau_inv[i] * dts
    _phi_rows(P[:ne, :ne], T1, acc, accm, decay)  # T1 = Φ P
    for i in range(ne):
        for j in range(ne):
            T2[i, j] = T1[j, i]               # T2 = P Φᵀ (P symmetric)
    _phi_rows(T2, T1, acc, accm, decay)       # T1 = Φ P Φᵀ
    for i in range(ne):
        T1[i, i] += qd[i] * dts
    for i in range(3, 6):
        T1[i, i] += acc[0, 0, 2]  # velocity variance accumulated over clipped accelerometer steps
    for i in range(ne):
        for j in range(i, ne):
            v = 0.5 * (T1[i, j] + T1[j, i])
            P[i, j] = v
            P[j, i] = v
    if ntot > ne:
        _phi_rows(P[:ne, ne:], T2, acc, accm, decay)  # T2[:, :k] = Φ P_xe
        for i in range(ne):
            for j in range(ntot - ne):
                v = T2[i, j]
                P[i, ne + j] = v
                P[ne + j, i] = v
        for j in range(ne, ntot):
            P[j, j] += qd[j] * dts
    acc[:] = 0.0
    accm[:] = 0.0


@numba.njit(cache=True, nogil=True)
def _phi_top(M, c0, c1, out, r0, o0, acc, accm):  # pragma: no cover - numba
    """out[r0 + i, o0 + c] = (Φ M)[i, c0 + c] for the rows i < 9 of Φ (p, v, ψ; the rows below are diagonal),
    columns c0..c1 of M: one straight-line body per column, so the loops over columns vectorise; each element's
    arithmetic is :func:`_phi_rows`'s, in its order (bit-identical)."""
    dts = acc[0, 0, 0]
    fx, fy, fz = acc[1, 0, 0], acc[1, 0, 1], acc[1, 0, 2]
    n = c1 - c0
    for i in range(3):
        a20, a21, a22 = acc[2, i, 0], acc[2, i, 1], acc[2, i, 2]
        a30, a31, a32 = acc[3, i, 0], acc[3, i, 1], acc[3, i, 2]
        a40, a41, a42 = acc[4, i, 0], acc[4, i, 1], acc[4, i, 2]
        a50, a51, a52 = acc[5, i, 0], acc[5, i, 1], acc[5, i, 2]
        # v row i: [Σ f_n dt ×] ψ = ca ψ_a + cb ψ_b (x − y = x + (−y) and (−a) b = −(a b) exactly)
        if i == 0:
            ja, jb, ca, cb = 7, 8, -fz, fy
        elif i == 1:
            ja, jb, ca, cb = 6, 8, fz, -fx
        else:
            ja, jb, ca, cb = 6, 7, -fy, fx
        for c in range(n):
            cc = c0 + c
            out[r0 + i, o0 + c] = M[i, cc] + dts * M[3 + i, cc]
            v = M[3 + i, cc] + (ca * M[ja, cc] + cb * M[jb, cc])
            s = 0.0
            s -= a20 * M[12, cc] + a30 * M[18, cc]
            s -= a21 * M[13, cc] + a31 * M[19, cc]
            s -= a22 * M[14, cc] + a32 * M[20, cc]
            out[r0 + 3 + i, o0 + c] = v + s
            t = M[6 + i, cc]
            t += a40 * M[9, cc] + a50 * M[15, cc]
            t += a41 * M[10, cc] + a51 * M[16, cc]
            t += a42 * M[11, cc] + a52 * M[17, cc]
            out[r0 + 6 + i, o0 + c] = t
        if accm.shape[1] > 0:
            m0, m1, m2, m3, m4, m5 = accm[i, 0], accm[i, 1], accm[i, 2], accm[i, 3], accm[i, 4], accm[i, 5]
            for c in range(n):
                cc = c0 + c
                t = out[r0 + 6 + i, o0 + c]
                t += m0 * M[21, cc]
                t += m1 * M[22, cc]
                t += m2 * M[23, cc]
                t += m3 * M[24, cc]
                t += m4 * M[25, cc]
                t += m5 * M[26, cc]
                out[r0 + 6 + i, o0 + c] = t


@numba.njit(cache=True, nogil=True)
def _propagate(P, acc, accm, tau_inv, qd, T1, T2):  # pragma: no cover - numba
    """:func:`_propagate_rows` bit for bit, with the work of the diagonal rows (9 on: decay d_i) done directly.
    With A = Φ P (P exactly symmetric: every write of P is), the plain form's result is
    sym(Φ Aᵀ) + Qd where (Φ Aᵀ)[i, j] = X[i, j] = Φ_i A[j, :] for i < 9 and d_i A[j, i] below; A's rows j >= 9
    are d_j P[j, :]. So only A's rows 0..8 (T1[0:9]) and X (T1[9:18]) are formed, the (ne − 9)² block is
    0.5 (d_i (d_j p) + d_j (d_i p)) in place, and no full transpose is made. T1 row 18 holds d."""
    dts = acc[0, 0, 0]
    ne = T1.shape[0]
    ntot = P.shape[0]
    nb = ne - 9
    d = T1[18]  # scratch row (T1 rows 0..17 hold A and X)
    unit = True  # every decay exactly 1 (no finite time constant, the default): the (ne − 9)² block only gets Qd
    for i in range(ne):
        d[i] = 1.0 - tau_inv[i] * dts
        if i >= 9 and d[i] != 1.0:
            unit = False
    # A = Φ P: its rows 0..8 into T1[0:9]; its rows i >= 9 are d_i P[i, :] (not formed)
    _phi_top(P, 0, ne, T1, 0, 0, acc, accm)
    # the columns of Aᵀ that Φ Aᵀ needs: A[j, :] for j < 9 (T1's rows transposed into T2[:, nb:ne]) and, for
    # j >= 9, d_j P[j, :] = P[:, j] d_j (P symmetric; the same product; = P[:, j] when d_j = 1)
    for k in range(ne):
        for j in range(9):
            T2[k, nb + j] = T1[j, k]
    # X = rows 0..8 of Φ Aᵀ into T1[9:18]: columns 0..8 from T2[:, nb:ne], columns 9.. from d_j P[:, j]
    _phi_top(T2, nb, ne, T1, 9, 0, acc, accm)
    if unit:
        _phi_top(P, 9, ne, T1, 9, 9, acc, accm)
    else:
        for k in range(ne):
            for j in range(nb):
                T2[k, j] = P[k, 9 + j] * d[9 + j]
        _phi_top(T2, 0, nb, T1, 9, 9, acc, accm)
    for i in range(9):
        T1[9 + i, i] += qd[i] * dts
    for i in range(3, 6):
        T1[9 + i, i] += acc[0, 0, 2]
    # P ← sym(Φ Aᵀ) + Qd: (Φ Aᵀ)[i, j] = X[i, j] (i < 9), d_i A[j, i] (i >= 9)
    for i in range(9):
        for j in range(9):
            P[i, j] = 0.5 * (T1[9 + i, j] + T1[9 + j, i])
        for j in range(9, ne):
            v = 0.5 * (T1[9 + i, j] + d[j] * T1[i, j])
            P[i, j] = v
            P[j, i] = v
    for i in range(9, ne):
        # 0.5 (d_i (d_j p) + d_j (d_i p)) (= p when the decays are 1); the diagonal 0.5 (x + x) = x
        pii = P[i, i]
        if not unit:
            di = d[i]
            for j in range(9, ne):
                p = P[i, j]
                dj = d[j]
                P[i, j] = 0.5 * (di * (dj * p) + dj * (di * p))
            pii = di * (di * pii)
        P[i, i] = pii + qd[i] * dts
    if ntot > ne:
        k = ntot - ne
        _phi_top(P, ne, ntot, T2, 0, 0, acc, accm)  # (Φ P_xe) rows 0..8
        for i in range(9):
            for j in range(k):
                v = T2[i, j]
                P[i, ne + j] = v
                P[ne + j, i] = v
        if not unit:
            for i in range(9, ne):
                di = d[i]
                for j in range(k):
                    v = di * P[i, ne + j]
                    P[i, ne + j] = v
                    P[ne + j, i] = v
        for j in range(ne, ntot):
            P[j, j] += qd[j] * dts
    acc[:] = 0.0
    accm[:] = 0.0


# --- the update ------------------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def _tally(rc, counts, flags, kind, flag, nis_sum, st):  # pragma: no cover - numba
    """Count one update's outcome (rc of :func:`_update`): accepted -> ``counts[kind]``, ``nis_sum[kind]`` and
    ``flag``; NIS-rejected -> ``counts[6]``; bias-gate rejected -> ``counts[5]`` and flag 16. Returns the new
    flags."""
    if rc == 0:
        counts[kind] += 1
        nis_sum[kind] += st[0]
        return flags | flag
    if rc == 1:
        counts[6] += 1
        return flags
    counts[5] += 1
    return flags | 16


@numba.njit(cache=True, nogil=True)
def _alpha(ad, ad_n, k, n, amin, amax, blk):  # pragma: no cover - numba
    """The NIS-adaptive R factor of kind k from its last n rows (νᵀν, tr(H P Hᵀ), tr(R0), u) in the ring ``ad``:
    covariance matching times, with ``blk`` > 1, the correlation factor of the standardised innovations u
    (:func:`filter.model.innovation_correlation_factor`), clipped to [amin, amax]."""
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
    tally, and (when accepted) its row in the adaptation ring. Returns (update code, flags)."""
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
    """:func:`filter.model.whiteness_weight`."""
    if math.isinf(cmax):
        return 1.0
    return min(max((cmax - c) / (cmax - 1.0), 0.0), 1.0)


@numba.njit(cache=True, nogil=True)
def _shrink_floor(ad_n, ls, n_l, n_min, blk, smin, cmax):  # pragma: no cover - numba
    """The lower bound of the magnetometer's R factor from the long window (n_l updates; sums in ``ls``, see
    :func:`_long_push`): covariance matching times the correlation factor c, clipped to [smin, 1], raised to the
    whiteness weight w(c) (:func:`filter.model.white_shrink_floor`); 1 until n_min (≤ n_l) updates have been seen
    (``mag_shrink_min_fill``; the window so far until it is full)."""
    if ad_n[2] < n_min:
        return 1.0
    c = _long_corr(ls, min(ad_n[2], n_l), blk)
    a = min(max((ls[0] - ls[1]) / ls[2] * c, smin), 1.0)
    if math.isinf(cmax):
        return a
    return a ** _whiteness(c, cmax)


@numba.njit(cache=True, nogil=True)
def _white_weight(ad_n, ls, n_l, n_min, blk, cmax):  # pragma: no cover - numba
    """The whiteness weight w(c) of the long magnetometer window (:func:`filter.model.whiteness_weight`; sums in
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
    """:func:`filter.model.white_drive`."""
    if drive <= 0.0 or drive_white <= 0.0:
        return drive if w <= 0.0 else (drive_white if w >= 1.0 else drive * (1.0 - w) + drive_white * w)
    return drive * (drive_white / drive) ** w


@numba.njit(cache=True, nogil=True)
def _nonzero_runs(H, m, ne, run):  # pragma: no cover - numba
    """The runs of columns 0..ne of H's leading m rows that are not exactly 0: row k's runs are
    [run[k, 0], run[k, 1]), [run[k, 2], run[k, 3]), … (``run`` (3, ne + 1)); returns the count of run bounds
    per row (3,)."""
    nrun = np.zeros(3, np.int64)
    for k in range(m):
        inside = False
        for j in range(ne):
            nz = H[k, j] != 0.0
            if nz != inside:
                run[k, nrun[k]] = j
                nrun[k] += 1
                inside = nz
        if inside:
            run[k, nrun[k]] = ne
            nrun[k] += 1
    return nrun


@numba.njit(cache=True, nogil=True)
def _update(x, P, nu, H, R, m, nis_max, bias_max, step_sigma, st):  # pragma: no cover - numba
    """Update with the leading m rows of H; returns 0 accepted, 1 NIS rejected, 2 bias gate rejected.
    ``st`` (3,) receives the NIS, νᵀν and tr(H P Hᵀ) (:func:`filter.update.kalman_update`)."""
    ne = P.shape[0]
    PHt = np.empty((ne, 3))
    S = np.zeros((3, 3))
    Si = np.zeros((3, 3))
    # the runs of H's rows that are not exactly 0: the other terms of the sums below add ±0 to a sum that starts
    # at +0, which changes nothing (P finite), so skipping them is bit-identical
    run = np.empty((3, ne + 1), np.int64)
    nrun = _nonzero_runs(H, m, ne, run)
    for i in range(ne):
        for k in range(m):
            s = 0.0
            for r in range(0, nrun[k], 2):
                for j in range(run[k, r], run[k, r + 1]):
                    s += P[i, j] * H[k, j]
            PHt[i, k] = s
    for a in range(m):
        for b in range(m):
            s = 0.0
            for r in range(0, nrun[a], 2):
                for j in range(run[a, r], run[a, r + 1]):
                    s += H[a, j] * PHt[j, b]
            S[a, b] = s + R[a, b]
    for a in range(m):
        for b in range(a + 1, m):
            v = 0.5 * (S[a, b] + S[b, a])
            S[a, b] = v
            S[b, a] = v
    st[0] = np.inf
    st[1] = 0.0
    st[2] = 0.0
    for a in range(3):
        st[3 + a] = 0.0
    for a in range(m):
        st[1] += nu[a] * nu[a]
        st[2] += S[a, a] - R[a, a]
        st[3 + a] = nu[a] / math.sqrt(S[a, a]) if S[a, a] > 0 else 0.0
    if not _inv_small(S, m, Si):
        return 1
    nis = 0.0
    for a in range(m):
        for b in range(m):
            nis += nu[a] * Si[a, b] * nu[b]
    st[0] = nis
    if not nis <= nis_max:
        return 1
    K = np.empty((ne, 3))
    dx = np.empty(ne)
    for i in range(ne):
        for b in range(m):
            s = 0.0
            for a in range(m):
                s += PHt[i, a] * Si[a, b]
            K[i, b] = s
        s = 0.0
        for b in range(m):
            s += K[i, b] * nu[b]
        dx[i] = s
    for i in range(3):
        if abs(x[10 + i] - dx[9 + i]) > bias_max:
            return 2
        if abs(dx[9 + i]) > step_sigma * math.sqrt(P[9 + i, 9 + i]):
            return 2
    # P <- P - K (H P), symmetrised (P Hᵀ = PHt, so H P = PHtᵀ)
    if m == 3:
        # the same numbers row by row over the whole square: P is exactly symmetric, so the (j, i) entry's two
        # terms are the (i, j) entry's swapped, and 0.5 (u + v) = 0.5 (v + u); no strided column writes
        KT = np.empty((3, ne))
        HT = np.empty((3, ne))
        for j in range(ne):
            for a in range(3):
                KT[a, j] = K[j, a]
                HT[a, j] = PHt[j, a]
        for i in range(ne):
            k0, k1, k2 = K[i, 0], K[i, 1], K[i, 2]
            h0, h1, h2 = PHt[i, 0], PHt[i, 1], PHt[i, 2]
            for j in range(ne):
                p = P[i, j]
                u = p - k0 * HT[0, j]
                u = u - k1 * HT[1, j]
                u = u - k2 * HT[2, j]
                v = p - KT[0, j] * h0
                v = v - KT[1, j] * h1
                v = v - KT[2, j] * h2
                P[i, j] = 0.5 * (u + v)
    else:
        for i in range(ne):
            for j in range(i, ne):
                u = P[i, j]
                v = P[j, i]
                for a in range(m):
                    u -= K[i, a] * PHt[j, a]
                    v -= K[j, a] * PHt[i, a]
                w = 0.5 * (u + v)
                P[i, j] = w
                P[j, i] = w
    _retract(x, dx, np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)))
    return 0


@numba.njit(cache=True, nogil=True)
def _clone_reference(P, ne, m, cap_var, Mx, ih, Cbar, T):  # pragma: no cover - numba
    """Fill the clone rows/columns ne..ne+2 of P (zero before) for a new reference field m (µT, n):
    δm = J dx + ε with J = [m×] on ψ and, with the hard-iron state at ih >= 0, −C̄ on δh (``Cbar``, the mean
    capture attitude) (:func:`filter.model.clone_reference`). ``T`` scratch (>= 3 rows)."""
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
    (:func:`filter.model.join_field`)."""
    tol = min(max(tol_uT, k * math.sqrt(sc2)), max(tol_max, tol_uT))
    d = math.sqrt((m_new[0] - m_ref[0]) ** 2 + (m_new[1] - m_ref[1]) ** 2 + (m_new[2] - m_ref[2]) ** 2)
    na = math.sqrt(m_new[0] ** 2 + m_new[1] ** 2 + m_new[2] ** 2)
    nb = math.sqrt(m_ref[0] ** 2 + m_ref[1] ** 2 + m_ref[2] ** 2)
    return d < tol and abs(na - nb) < tol


@numba.njit(cache=True, nogil=True)
def _spread_ok(var, age, tau, sd_max):  # pragma: no cover - numba
    """Whether the start-up-corrected EW standard deviation of |m| is below ``sd_max`` (µT;
    :func:`filter.model.spread_ok`)."""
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
    """imu.rotations.triad: R_nb from f_b (+ m_b when use_m)."""
    nf = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    up = f / nf
    ref = np.zeros(3)
    have = False
    if use_m:
        d = m[0] * up[0] + m[1] * up[1] + m[2] * up[2]
        mh = m - d * up
        nmh = math.sqrt(mh[0] ** 2 + mh[1] ** 2 + mh[2] ** 2)
        nm = math.sqrt(m[0] ** 2 + m[1] ** 2 + m[2] ** 2)
        if nmh > 1e-6 * max(nm, 1e-12):
            ref = mh / nmh
            have = True
    if not have:
        y = np.array([0.0, 1.0, 0.0]) - up[1] * up
        if math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2) < 1e-6:
            y = np.array([0.0, 0.0, 1.0]) - up[2] * up
        ref = y / math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2)
    east = np.array([ref[1] * up[2] - ref[2] * up[1], ref[2] * up[0] - ref[0] * up[2],
                     ref[0] * up[1] - ref[1] * up[0]])
    for i in range(3):
        R_nb[0, i] = east[i]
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
def _kernel(kind, index, t_gyro, t_gyro_ns, gyro, qs, t_accel, accel, asat, asus, t_mag, mag, pid, cf, g,
            grate, p0diag, out_t, out_x, out_sig, out_flags, counts, nis_sum, drive_out):  # pragma: no cover - numba
    """The event loop; fills the out_* arrays and returns the number of output epochs (−1: time not increasing).
    ``cf``: the coefficient record (:class:`filter.coeffs.Coefficients`), ``g`` gravity (m/s²), ``grate`` the
    nominal gyro rate (Hz). ``drive_out`` (3,): the gyro-bias drive in force at the end, the last whiteness
    weight (nan: none) and the factor on the reported gyro-bias σ."""
    msync = cf.mag_sync_sigma_s  # the sync term's σ_t in force (mag_sync_sigma_white_s: set by the whiteness)
    # mag_average_white: Σ C̃ (m − ĥ) and Σ C̃ ω̂ (n) of the samples since the last update, their count, the
    # whiteness in force (< 0: not known yet) and the other updates' count at the first sample
    av_z = np.zeros(3)
    av_w = np.zeros(3)
    av_n = 0
    av_ww = -1.0
    av_c = 0
    ym = np.zeros(3)
    wm = np.zeros(3)
    ne = 27  # the error state with the gyro misalignment states
    rel = cf.use_mag  # the relative magnetometer update's extra states (clone, hard iron, lag)
    lagst = rel
    hs = rel
    # with the relative magnetometer update the state is augmented by the reference-field clone δm (3, µT, n):
    # error rows/columns ne..ne+2 (zero while no clone is held), its nominal (the reference field) in
    # x[ne+1:ne+4]; with the hard-iron state δh (3, µT, b) at ih..ih+2 (nominal x[ih+1:ih+4]); with the lag
    # state dτ (s) at il (nominal x[il+1])
    ih = ne + 3
    il = ne + 3 + (3 if hs else 0)
    nea = (il + (1 if lagst else 0)) if rel else ne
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
    mis_r = np.array([0, 0, 1, 1, 2, 2])  # filter.state.MIS_PAIRS
    mis_c = np.array([1, 2, 0, 2, 0, 1])
    tau_inv = np.zeros(nea)
    qd = np.zeros(nea)
    if lagst:
        qd[il] = cf.mag_lag_drive ** 2
    if hs:
        for j in range(3):
            qd[ih + j] = cf.mag_hard_iron_drive ** 2
    for i in range(6):
        qd[21 + i] = cf.gyro_mis_drive ** 2
    for i in range(3):
        qd[3 + i] = cf.accel_noise ** 2
        qd[6 + i] = cf.gyro_noise ** 2
        qd[9 + i] = cf.gyro_bias_drive ** 2
        qd[12 + i] = cf.accel_bias_drive ** 2
        qd[15 + i] = cf.gyro_scale_drive ** 2
        qd[18 + i] = cf.accel_scale_drive ** 2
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
    alast = np.array([0.0, 0.0, g])
    have_prev = False
    have_accel = False
    init = False
    t_s = -np.inf
    init_t0 = np.nan
    init_R = np.eye(3)
    init_f = np.zeros(3)
    init_nf = 0
    init_m = np.zeros(3)
    init_nm = 0
    n_acc = 0
    zr_sum = np.zeros(3)
    zr_n = 0
    pp_t = 0.0
    pp_anchor = np.zeros(3)
    npp = cf.pseudo_tune_periods
    pp_hist = np.zeros(npp)
    pp_len = 0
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
    sp_t = -np.inf  # |m| spread (mag_join_spread_max_uT): time of the last sample, EW mean and variance (µT, µT²)
    sp_t0 = 0.0  # time of the first sample (start-up correction of the EW variance)
    sp_mean = 0.0
    sp_var = 0.0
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
    flags = 0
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
                    init_R[:] = np.eye(3)
                    init_f[:] = alast
                    init_nf = 1
                for j in range(3):
                    tmp3[j] = 0.5 * (gprev[j] + gyro[i, j]) * dt
                _exp3(tmp3, E)
                _mm3(init_R, E, C1)
                init_R[:] = C1
                t_s = t
                for j in range(3):
                    gprev[j] = gyro[i, j]
                if t - init_t0 >= INIT_S:
                    f0 = init_f / init_nf
                    m0 = init_m / init_nm if init_nm > 0 else np.zeros(3)
                    _triad(f0, m0, init_nm > 0, C0)
                    _mm3(C0, init_R, C1)
                    q = np.zeros(4)
                    _dcm2quat(C1, q)
                    nq = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
                    x[:] = 0.0
                    for j in range(4):
                        x[6 + j] = q[j] / nq
                    P[:] = 0.0
                    for j in range(ne):
                        P[j, j] = p0diag[j]
                    if lagst:
                        P[il, il] = cf.mag_lag_sigma0_s ** 2
                    if hs:
                        for j in range(3):
                            P[ih + j, ih + j] = cf.mag_hard_iron_sigma0_uT ** 2
                    init = True
                    pp_t = t
                    pp_anchor[:] = x[0:3]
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
                _inv_small(A, 3, Ai)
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
                        H[:] = 0.0
                        R[:] = 0.0
                        fbx, fby, fbz = aw_fn[0] / aw_t, aw_fn[1] / aw_t, aw_fn[2] / aw_t
                        nu[0] = -fbx
                        nu[1] = -fby
                        nu[2] = g - fbz
                        # H on psi = -[f̄ x]
                        H[0, 7] = fbz
                        H[0, 8] = -fby
                        H[1, 6] = -fbz
                        H[1, 8] = fbx
                        H[2, 6] = fby
                        H[2, 7] = -fbx
                        for r in range(3):
                            for c in range(3):
                                H[r, 12 + c] = aw_ca[r, c] / aw_t
                                H[r, 18 + c] = aw_caf[r, c] / aw_t
                            R[r, r] = cf.accel_window_sigma ** 2
                        if True:
                            # ψ(t) = ψ_end − (G(T) − G(t)) δb_g − (G_s(T) − G_s(t)) δs_g within the window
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
                                    H[r, 9 + c] = (sk - aw_sg[r, c]) / aw_t
                                    H[r, 15 + c] = (sks - aw_sgs[r, c]) / aw_t
                            if True:
                                for kk in range(6):
                                    # ([F×] G_m(T))_r − ∫[f_n×]G_m dt, F = aw_fn
                                    a0, a1, a2 = aw_gm[0, kk], aw_gm[1, kk], aw_gm[2, kk]
                                    cx0 = aw_fn[1] * a2 - aw_fn[2] * a1
                                    cx1 = aw_fn[2] * a0 - aw_fn[0] * a2
                                    cx2 = aw_fn[0] * a1 - aw_fn[1] * a0
                                    H[0, 21 + kk] = (cx0 - aw_sgm[0, kk]) / aw_t
                                    H[1, 21 + kk] = (cx1 - aw_sgm[1, kk]) / aw_t
                                    H[2, 21 + kk] = (cx2 - aw_sgm[2, kk]) / aw_t
                        rc, flags = _adaptive_update(
                            x, P, nu, H, R, 3, math.inf, 0, ad, ad_n, ls, n_ad[0], cf, counts, flags, 2, 2,
                            nis_sum, st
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
                            for j in range(3):
                                nu[j] = zr_sum[j] / zr_n - x[10 + j]
                            var = cf.gyro_noise ** 2 * grate / zr_n + cf.zero_rate_floor ** 2
                            zr_sum[:] = 0.0
                            zr_n = 0
                            if n_acc > 0:
                                _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                                n_acc = 0
                            H[:] = 0.0
                            R[:] = 0.0
                            for j in range(3):
                                H[j, 9 + j] = -1.0
                                R[j, j] = var
                            rc = _update(x, P, nu, H, R, 3, math.inf, cf.gate_bias_max, math.inf, st)
                            flags = _tally(rc, counts, flags, 4, 8, nis_sum, st)
                    else:
                        zr_sum[:] = 0.0
                        zr_n = 0
                if t - pp_t >= cf.pseudo_period_s:
                    if n_acc > 0:
                        _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                        n_acc = 0
                    dd = math.sqrt((x[0] - pp_anchor[0]) ** 2 + (x[1] - pp_anchor[1]) ** 2
                                   + (x[2] - pp_anchor[2]) ** 2)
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
                    H[:] = 0.0
                    R[:] = 0.0
                    for j in range(3):
                        nu[j] = pp_anchor[j] - x[j]
                        H[j, j] = -1.0
                        R[j, j] = sig * sig
                    rc = _update(x, P, nu, H, R, 3, math.inf, cf.gate_bias_max, cf.gate_step_sigma, st)
                    flags = _tally(rc, counts, flags, 0, 1, nis_sum, st)
                    if cf.pseudo_vel_sigma_m_s > 0:
                        H[:] = 0.0
                        R[:] = 0.0
                        for j in range(3):
                            nu[j] = -x[3 + j]
                            H[j, 3 + j] = -1.0
                            R[j, j] = cf.pseudo_vel_sigma_m_s ** 2
                        rc = _update(x, P, nu, H, R, 3, math.inf, cf.gate_bias_max, cf.gate_step_sigma, st)
                        flags = _tally(rc, counts, flags, 1, 1, nis_sum, st)
                    pp_t = t_s
                    pp_anchor[:] = x[0:3]
            if init:
                if math.isnan(next_out):
                    next_out = t
                if t >= next_out:
                    out_t[n_out] = t_gyro_ns[i]
                    out_x[n_out, :] = x[:ne + 1]
                    for j in range(ne):
                        out_sig[n_out, j] = math.sqrt(P[j, j])
                    for j in range(9, 12):
                        out_sig[n_out, j] *= sfac
                    out_flags[n_out] = flags
                    flags = 0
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
            if True:  # the |m| spread that gates period joins
                nm = math.sqrt(mag[i, 0] ** 2 + mag[i, 1] ** 2 + mag[i, 2] ** 2)
                if math.isinf(sp_t):
                    sp_mean = nm
                    sp_t0 = t
                else:
                    al = 1.0 - math.exp(-(t - sp_t) / cf.mag_join_spread_tau_s)
                    dm = nm - sp_mean
                    sp_mean += al * dm
                    sp_var = (1.0 - al) * (sp_var + al * dm * dm)
                sp_t = t
            p_id = pid[i]
            if p_id < 0:
                mag_pid = -1
                av_n = 0
                continue  # the clone is held over the gap for a join
            if p_id != mag_pid:
                mag_pid = p_id
                mag_sum[:] = 0.0
                mag_n = 0
                join_pending = False
                if clone:
                    if (t - mag_last_t <= cf.mag_join_gap_s
                            and _spread_ok(sp_var, t - sp_t0, cf.mag_join_spread_tau_s, cf.mag_join_spread_max_uT)):
                        join_pending = True  # keep the clone until this period's capture is compared with it
                    else:
                        clone = False
                        _drop_clone(P, ne)
            mag_last_t = t
            if mag_n < cf.mag_capture_samples:
                av_n = 0
                _quat2dcm(x[6:10], C0)
                if hs:
                    if mag_n == 0:
                        csum[:] = 0.0
                    for r in range(3):
                        tmp3[r] = mag[i, r] - x[ih + 1 + r]
                        for c in range(3):
                            csum[r, c] += C0[r, c]
                else:
                    for r in range(3):
                        tmp3[r] = mag[i, r]
                for r in range(3):
                    mag_sum[r] += C0[r, 0] * tmp3[0] + C0[r, 1] * tmp3[1] + C0[r, 2] * tmp3[2]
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
                    if rel:
                        if n_acc > 0:
                            _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                            n_acc = 0
                        for r in range(3):
                            x[ne + 1 + r] = mag_ref[r]
                        if hs:
                            for r in range(3):
                                for c in range(3):
                                    csum[r, c] /= mag_n
                        _clone_reference(P, ne, mag_ref, cap_var, Mx, ih if hs else -1, csum, Tc)
                        clone = True
                continue
            if av_ww > 0.0:
                av_n = _mag_accumulate(x, mag[i], w, ih if hs else -1, counts, av_z, av_w, av_n, av_c, C0)
                if av_n == 1:
                    av_c = counts[0] + counts[1] + counts[2] + counts[4]
            if t - mag_t < 1.0 / cf.mag_update_hz:
                continue
            mag_t = t
            if n_acc > 0:
                _propagate(P, acc, accm, tau_inv, qd, T1, T2)
                n_acc = 0
            if rel:
                for r in range(3):
                    mag_ref[r] = x[ne + 1 + r]
            _quat2dcm(x[6:10], C0)
            var = cf.mag_noise_uT ** 2 + cf.mag_sigma_floor_uT ** 2
            for r in range(3):
                ym[r] = mag[i, r]
                wm[r] = w[r]
            if av_n > 1:
                # mag_average_white: the mean of the samples since the last update in this epoch's body frame
                # (rotated by the attitude increments), its white R part / n^w
                _mag_mean(av_z, av_w, av_n, C0, x, ih if hs else -1, ym, wm)
                var *= av_n ** (-av_ww)
            av_n = 0
            # full model rows: y_r = (C^T m)_r, H_r(psi) = (C^T [m x])_r
            mx_, my_, mz_ = mag_ref[0], mag_ref[1], mag_ref[2]
            H[:] = 0.0
            R[:] = 0.0
            for r in range(3):
                tmp3[r] = C0[0, r] * mx_ + C0[1, r] * my_ + C0[2, r] * mz_
                # [m x] columns: col0 = (0, mz, -my), col1 = (-mz, 0, mx), col2 = (my, -mx, 0)
                H[r, 6] = C0[1, r] * mz_ - C0[2, r] * my_
                H[r, 7] = -C0[0, r] * mz_ + C0[2, r] * mx_
                H[r, 8] = C0[0, r] * my_ - C0[1, r] * mx_
            # rotation × residual mag/gyro time-sync error: |ω̂ × m̂_b| σ_t per axis
            cx = wm[1] * tmp3[2] - wm[2] * tmp3[1]
            cy = wm[2] * tmp3[0] - wm[0] * tmp3[2]
            cz = wm[0] * tmp3[1] - wm[1] * tmp3[0]
            var += (cx * cx + cy * cy + cz * cz) * msync**2
            nu2 = 0.0
            if rel:
                # relative-attitude model (filter.model.h_mag_relative): y = L C̃ᵀ (m_ref − δm), L = I + τ̂ [ω̂×];
                # H on ψ = L C̃ᵀ [m×], on δm = −L C̃ᵀ, on dτ = −(ω̂ × y_pred)
                lag = x[il + 1] if lagst else 0.0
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
                        Mx[r, c] = L[r, 0] * H[0, 6 + c] + L[r, 1] * H[1, 6 + c] + L[r, 2] * H[2, 6 + c]
                        E[r, c] = -(L[r, 0] * C0[c, 0] + L[r, 1] * C0[c, 1] + L[r, 2] * C0[c, 2])
                for r in range(3):
                    ug[r] = L[r, 0] * tmp3[0] + L[r, 1] * tmp3[1] + L[r, 2] * tmp3[2]  # y_pred
                    nu[r] = ym[r] - ug[r]
                    R[r, r] = var
                    for c in range(3):
                        H[r, 6 + c] = Mx[r, c]
                        H[r, ne + c] = E[r, c]
                if lagst:
                    H[0, il] = -(wm[1] * ug[2] - wm[2] * ug[1])
                    H[1, il] = -(wm[2] * ug[0] - wm[0] * ug[2])
                    H[2, il] = -(wm[0] * ug[1] - wm[1] * ug[0])
                if hs:
                    # y = … + h (the residual hard iron does not rotate): y_pred + ĥ, H on δh = −I
                    for r in range(3):
                        nu[r] -= x[ih + 1 + r]
                        H[r, ih + r] = -1.0
                nu2 = nu[0] * nu[0] + nu[1] * nu[1] + nu[2] * nu[2]
                m_dim = 3
            rc, flags = _adaptive_update(
                x, P, nu, H, R, m_dim, cf.mag_rel_gate_nis, 1, ad, ad_n, ls, n_ad[1], cf, counts, flags, 3, 4,
                nis_sum, st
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


COUNT_NAMES = ("pos", "vel", "accel", "mag", "zero_rate", "gate_rejected", "nis_rejected", "mag_recaptures",
               "mag_joins")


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
    counts = np.zeros(len(COUNT_NAMES), np.int64)
    nis_sum = np.zeros(5)
    drive_out = np.array([cf.gyro_bias_drive, math.nan, 1.0])
    asus = sustained_clipping(inp.t_accel_ns, inp.accel_saturated, cf.accel_sat_window_s, cf.accel_sat_min_fraction)
    n = _kernel(inp.kind, inp.index, inp.t_gyro, inp.t_gyro_ns, inp.gyro, inp.quasi_static, inp.t_accel,
                inp.accel, inp.accel_saturated, asus, inp.t_mag, inp.mag, inp.qsmf_id, cf, float(inp.gravity),
                float(inp.gyro_rate_hz), p0, out_t, out_x, out_sig, out_flags, counts, nis_sum, drive_out)
    if n < 0:
        raise FilterError("gyro timestamps are not strictly increasing; read the log with repair=True")
    return KernelOutput(out_t[:n].copy(), out_x[:n].copy(), out_sig[:n].copy(), out_flags[:n].copy(),
                        {name: int(c) for name, c in zip(COUNT_NAMES, counts)},
                        {name: float(v) for name, v in zip(COUNT_NAMES[:5], nis_sum)},
                        float(drive_out[0]), float(drive_out[1]), float(drive_out[2]))
