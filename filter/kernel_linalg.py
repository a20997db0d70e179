"""The compiled EKF's linear algebra: 3-vector / 3×3 helpers, the sparse covariance propagation Φ P Φᵀ + Qd over
the accumulated transition blocks, and the Kalman update with the sanity gate (numba; the event functions are
:mod:`filter.events`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from imu.rotations import quat_dcm_into


@numba.njit(cache=True, nogil=True)
def _quat2dcm(q, R):  # pragma: no cover - numba
    """R (3, 3) ← the DCM of the unit quaternion q (4,) = (w, x, y, z): :func:`imu.rotations.quat_dcm_into`."""
    quat_dcm_into(R, q[0], q[1], q[2], q[3])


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
    # the row/column offsets as int64 variables, not literals: numba compiles a callee once per literal value
    i0 = np.int64(0)
    i9 = np.int64(9)
    _phi_top(P, i0, ne, T1, i0, i0, acc, accm)
    # the columns of Aᵀ that Φ Aᵀ needs: A[j, :] for j < 9 (T1's rows transposed into T2[:, nb:ne]) and, for
    # j >= 9, d_j P[j, :] = P[:, j] d_j (P symmetric; the same product; = P[:, j] when d_j = 1)
    for k in range(ne):
        for j in range(9):
            T2[k, nb + j] = T1[j, k]
    # X = rows 0..8 of Φ Aᵀ into T1[9:18]: columns 0..8 from T2[:, nb:ne], columns 9.. from d_j P[:, j]
    _phi_top(T2, nb, ne, T1, i9, i0, acc, accm)
    if unit:
        _phi_top(P, i9, ne, T1, i9, i9, acc, accm)
    else:
        for k in range(ne):
            for j in range(nb):
                T2[k, j] = P[k, 9 + j] * d[9 + j]
        _phi_top(T2, i0, nb, T1, i9, i9, acc, accm)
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
        _phi_top(P, ne, ntot, T2, i0, i0, acc, accm)  # (Φ P_xe) rows 0..8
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
    ``st`` (6,) receives the NIS, νᵀν, tr(H P Hᵀ) and the standardised innovation ν / √diag S. Error-state update
    P ← P − K H P (symmetrised), feedback x ← retract(x, K ν) (:func:`_retract`); gates (rejections leave x and P
    unchanged): NIS above ``nis_max``; any axis of the new gyro bias beyond ``bias_max`` (rad/s) or a bias step
    beyond ``step_sigma`` × its prior σ."""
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
