"""Sample blocks collapsed into equivalent IMU measurements, so gtsam preintegrates ~5× fewer steps.

gtsam's ``integrateMeasurement`` costs ~4 µs per call from Python; an hour at 200 Hz is 720 k calls per
(re-)preintegration. Within a block of consecutive samples (never across a keyframe or a gap) the bias-corrected
increments are integrated here (compiled) exactly as gtsam integrates samples (rotation composed, velocity and
position with the rotation at the start of each sample), and the block goes to gtsam as **two** measurements of
half its duration τ whose result is the same rotation, velocity and position at the block's end:

- rotation: gtsam's tangent preintegration adds J_r(θ)⁻¹ ω τ to its θ; each half-step's ω is chosen so that θ
  lands on Log(ΔR) of the exact composition (half the block's rotation each);
- velocity and position: with Δv and D (the position increment beyond v·T) of the block in its start frame and
  E₁ the first half's rotation, the two accelerations solve Δv = (a₁ + E₁ a₂) τ and D = (3/2 a₁ + 1/2 E₁ a₂) τ².

So ΔR, Δv and Δp of every keyframe interval equal the sample-rate values (to rounding); what changes are the
bias Jacobians and the noise covariance, which gtsam accumulates over the coarser steps. An interval whose
rotation leaves |θ| < 2.5 rad is handed over sample by sample. ``bench/RESULTS.md`` records the effect on the
smoothed bias; ``tests/test_smoother_batch.py`` checks the increments against sample-rate preintegration.
"""

from __future__ import annotations

import numpy as np

from imu._jit import numba
from imu.rotations import log_so3_1, unit_quat_dcm_into

_unit_quat_dcm_into = unit_quat_dcm_into  # the name tests/test_smoother_kernels.py imports


@numba.njit(cache=True)
def _step(R: np.ndarray, x: float, y: float, z: float) -> None:  # pragma: no cover - numba
    """R ← R Exp([x, y, z]) in place (Rodrigues, scalar arithmetic)."""
    th2 = x * x + y * y + z * z
    if th2 < 1e-16:
        s, c = 1.0, 0.5
    else:
        th = np.sqrt(th2)
        s = np.sin(th) / th
        c = (1.0 - np.cos(th)) / th2
    # E = I + s K + c K², K = [v×]
    e00 = 1.0 - c * (y * y + z * z)
    e11 = 1.0 - c * (x * x + z * z)
    e22 = 1.0 - c * (x * x + y * y)
    e01 = -s * z + c * x * y
    e10 = s * z + c * x * y
    e02 = s * y + c * x * z
    e20 = -s * y + c * x * z
    e12 = -s * x + c * y * z
    e21 = s * x + c * y * z
    for r in range(3):
        a0, a1, a2 = R[r, 0], R[r, 1], R[r, 2]
        R[r, 0] = a0 * e00 + a1 * e10 + a2 * e20
        R[r, 1] = a0 * e01 + a1 * e11 + a2 * e21
        R[r, 2] = a0 * e02 + a1 * e12 + a2 * e22


@numba.njit(cache=True)
def _jr(t0: float, t1: float, t2: float) -> np.ndarray:  # pragma: no cover - numba
    """Right Jacobian of SO(3) at θ = (t0, t1, t2): I − (1 − cos t)/t² [θ×] + (t − sin t)/t³ [θ×]²."""
    th2 = t0 * t0 + t1 * t1 + t2 * t2
    K = np.array([[0.0, -t2, t1], [t2, 0.0, -t0], [-t1, t0, 0.0]])
    if th2 < 1e-12:
        return np.eye(3) - 0.5 * K + (1.0 / 6.0) * (K @ K)
    th = np.sqrt(th2)
    return np.eye(3) - ((1.0 - np.cos(th)) / th2) * K + ((th - np.sin(th)) / (th2 * th)) * (K @ K)


@numba.njit(cache=True)
def _mm3(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - numba
    """out ← A B for 3 × 3 (scalar loops: no BLAS call, no allocation)."""
    for r in range(3):
        a0, a1, a2 = A[r, 0], A[r, 1], A[r, 2]
        for c in range(3):
            out[r, c] = a0 * B[0, c] + a1 * B[1, c] + a2 * B[2, c]


@numba.njit(cache=True)
def _jr_mul(t0: float, t1: float, t2: float, v: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """J_r(θ) v for θ = (t0, t1, t2) (:func:`_jr`, applied as I v − a θ × v + b θ × (θ × v), no matrices)."""
    th2 = t0 * t0 + t1 * t1 + t2 * t2
    if th2 < 1e-12:
        a, b = 0.5, 1.0 / 6.0
    else:
        th = np.sqrt(th2)
        a = (1.0 - np.cos(th)) / th2
        b = (th - np.sin(th)) / (th2 * th)
    x0 = t1 * v[2] - t2 * v[1]
    x1 = t2 * v[0] - t0 * v[2]
    x2 = t0 * v[1] - t1 * v[0]
    y0 = t1 * x2 - t2 * x1
    y1 = t2 * x0 - t0 * x2
    y2 = t0 * x1 - t1 * x0
    out = np.empty(3)
    out[0] = v[0] - a * x0 + b * y0
    out[1] = v[1] - a * x1 + b * y1
    out[2] = v[2] - a * x2 + b * y2
    return out


@numba.njit(cache=True)
def _collapse(
    acc: np.ndarray,
    gyr: np.ndarray,
    dts: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    bias: np.ndarray,
    n_block: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - numba
    n_int = len(starts)
    cap = 0
    for i in range(n_int):
        cap += ends[i] - starts[i]  # an upper bound: sample-by-sample hand-over
    a_eq = np.zeros((cap + 2 * n_int, 3))
    w_eq = np.zeros((cap + 2 * n_int, 3))
    t_eq = np.zeros(cap + 2 * n_int)
    first = np.zeros(n_int + 1, np.int64)
    Racc = np.eye(3)
    R = np.eye(3)
    tmp = np.empty((3, 3))
    o = 0
    for i in range(n_int):
        first[i] = o
        ba = bias[i, :3]
        bg = bias[i, 3:]
        Racc[:, :] = np.eye(3)
        theta = np.zeros(3)
        o_start = o
        fallback = n_block == 1
        k = starts[i]
        while k < ends[i] and not fallback:
            stop = min(k + n_block, ends[i])
            R[:, :] = np.eye(3)
            dv0 = dv1 = dv2 = 0.0
            dp0 = dp1 = dp2 = 0.0
            T = 0.0
            for j in range(k, stop):
                dt = dts[j]
                f0 = (acc[j, 0] - ba[0]) * dt
                f1 = (acc[j, 1] - ba[1]) * dt
                f2 = (acc[j, 2] - ba[2]) * dt
                r0 = R[0, 0] * f0 + R[0, 1] * f1 + R[0, 2] * f2
                r1 = R[1, 0] * f0 + R[1, 1] * f1 + R[1, 2] * f2
                r2 = R[2, 0] * f0 + R[2, 1] * f1 + R[2, 2] * f2
                dp0 += dv0 * dt + 0.5 * r0 * dt
                dp1 += dv1 * dt + 0.5 * r1 * dt
                dp2 += dv2 * dt + 0.5 * r2 * dt
                dv0 += r0
                dv1 += r1
                dv2 += r2
                _step(R, (gyr[j, 0] - bg[0]) * dt, (gyr[j, 1] - bg[1]) * dt, (gyr[j, 2] - bg[2]) * dt)
                T += dt
            if T <= 0.0:
                k = stop
                continue
            # D = Δp − (v at block start)·T: dp above starts from zero velocity, so it is D already
            phi = log_so3_1(R)
            E1 = _expm(0.5 * phi)
            tau = 0.5 * T
            _mm3(Racc, E1, tmp)
            th_mid = log_so3_1(tmp)
            _mm3(Racc, R, tmp)
            Racc[:, :] = tmp
            th_end = log_so3_1(Racc)
            if np.sqrt(th_end @ th_end) > 2.5 or np.sqrt(th_mid @ th_mid) > 2.5:
                fallback = True
                break
            dv = np.array([dv0, dv1, dv2])
            D = np.array([dp0, dp1, dp2])
            a1 = D / (tau * tau) - 0.5 * dv / tau
            c = 1.5 * dv / tau - D / (tau * tau)
            a2 = E1.T @ c
            w1 = _jr_mul(theta[0], theta[1], theta[2], th_mid - theta) / tau
            w2 = _jr_mul(th_mid[0], th_mid[1], th_mid[2], th_end - th_mid) / tau
            a_eq[o] = a1 + ba
            w_eq[o] = w1 + bg
            t_eq[o] = tau
            a_eq[o + 1] = a2 + ba
            w_eq[o + 1] = w2 + bg
            t_eq[o + 1] = tau
            o += 2
            theta = th_end
            k = stop
        if fallback:
            o = o_start
            for j in range(starts[i], ends[i]):
                a_eq[o] = acc[j]
                w_eq[o] = gyr[j]
                t_eq[o] = dts[j]
                o += 1
    first[n_int] = o
    return a_eq[:o].copy(), w_eq[:o].copy(), t_eq[:o].copy(), first


@numba.njit(cache=True)
def _expm(phi: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    E = np.eye(3)
    _step(E, phi[0], phi[1], phi[2])
    return E


def collapse_blocks(
    accel_m_s2: np.ndarray,
    gyro_rad_s: np.ndarray,
    dt_s: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    bias_hat: np.ndarray,
    n_block: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Equivalent measurements of blocks of ``n_block`` samples within each interval [starts[i], ends[i]), two
    per block (see the module docstring).

    accel (N, 3) m/s², gyro (N, 3) rad/s (frame b), dt (N,) s hold times, ``bias_hat`` (n_int, 6) [accel, gyro]
    linearisation bias per interval (gtsam's bias_hat: the same one must be given to the preintegration).
    Returns (a_eq (n, 3), ω_eq (n, 3), τ (n,), first (n_int + 1,)): interval i's measurements are rows
    first[i]:first[i + 1]. ``n_block`` = 1 returns the samples themselves.
    """
    if n_block < 1:
        raise ValueError(f"n_block={n_block} must be >= 1")
    # writable C arrays: a read-only input (a Recording's arrays are) would compile a second
    # specialisation of the kernel (numba types read-only arrays apart; ~5 s on a cold cache)
    return _collapse(
        np.require(accel_m_s2, np.float64, ("C", "W")),
        np.require(gyro_rad_s, np.float64, ("C", "W")),
        np.ascontiguousarray(dt_s, dtype=np.float64),
        np.ascontiguousarray(starts, dtype=np.int64),
        np.ascontiguousarray(ends, dtype=np.int64),
        np.ascontiguousarray(bias_hat, dtype=np.float64),
        int(n_block),
    )


@numba.njit(cache=True)
def _rate_sums(
    q: np.ndarray,
    w: np.ndarray,
    g: np.ndarray,
    dts: np.ndarray,
    a: int,
    b: int,
    g_row: np.ndarray,
    g_col: np.ndarray,
    g_src: np.ndarray,
    SP: np.ndarray,
    SQ: np.ndarray,
    P: np.ndarray,
) -> None:  # pragma: no cover - numba
    # over samples a..b-1: SP += Σ P_k and SQ += Σ P_k G_k, P_k = R_k J_r dt_k with J_r = I − ½ [φ×] (R_k the
    # attitude after sample k), G_k the rate-Jacobian entries (g_row, g_col) <- g[k, g_src]; P is scratch
    n = len(dts)
    R = np.empty((3, 3))
    for k in range(a, b):
        kn = k + 1 if k + 1 < n else n - 1
        unit_quat_dcm_into(R, q[kn, 0], q[kn, 1], q[kn, 2], q[kn, 3])
        dt = dts[k]
        h0 = 0.5 * w[k, 0] * dt
        h1 = 0.5 * w[k, 1] * dt
        h2 = 0.5 * w[k, 2] * dt
        for r in range(3):
            a0, a1, a2 = R[r, 0], R[r, 1], R[r, 2]
            P[r, 0] = (a0 - a1 * h2 + a2 * h1) * dt
            P[r, 1] = (a0 * h2 + a1 - a2 * h0) * dt
            P[r, 2] = (-a0 * h1 + a1 * h0 + a2) * dt
        for r in range(3):
            for c in range(3):
                SP[r, c] += P[r, c]
        for e in range(len(g_row)):
            gr, gc, gv = g_row[e], g_col[e], g[k, g_src[e]]
            for r in range(3):
                SQ[r, gc] += P[r, gr] * gv


@numba.njit(cache=True)
def _scale_to_bias(
    q: np.ndarray,
    w: np.ndarray,
    g: np.ndarray,
    dts: np.ndarray,
    kf: np.ndarray,
    ok: np.ndarray,
    g_row: np.ndarray,
    g_col: np.ndarray,
    g_src: np.ndarray,
    n_params: int,
) -> np.ndarray:  # pragma: no cover - numba
    K = len(kf)
    A = np.zeros((K, 3, n_params))
    P = np.empty((3, 3))
    for i in range(K - 1):
        if not ok[i]:
            continue
        SP = np.zeros((3, 3))
        SQ = np.zeros((3, n_params))
        _rate_sums(q, w, g, dts, kf[i], kf[i + 1], g_row, g_col, g_src, SP, SQ, P)
        if abs(np.linalg.det(SP)) > 1e-12:
            A[i] = np.linalg.solve(SP, SQ)
    return A


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def _interval_args(
    w_b: np.ndarray,
    g_b: np.ndarray,
    dt_s: np.ndarray,
    kf: np.ndarray,
    ok: np.ndarray,
    pattern: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, ...]:
    """The kernels' common arguments: rates, corrected gyro, dt, keyframes, ok per keyframe, G's pattern."""
    row, col, src = (np.ascontiguousarray(x, dtype=np.int64) for x in pattern)
    okk = np.zeros(len(kf), np.bool_)
    okk[: len(ok)] = ok
    return _f64(w_b), _f64(g_b), _f64(dt_s), np.ascontiguousarray(kf, dtype=np.int64), okk, row, col, src


def scale_to_bias_sums(
    q_nb: np.ndarray,
    w_b: np.ndarray,
    g_b: np.ndarray,
    dt_s: np.ndarray,
    kf: np.ndarray,
    ok: np.ndarray,
    pattern: tuple[np.ndarray, np.ndarray, np.ndarray],
    n_params: int,
) -> np.ndarray:
    """A (K, 3, n_params) = (Σ_k R_{k+1} J_r dt)⁻¹ Σ_k R_{k+1} J_r G_k dt per keyframe interval, compiled (the
    arithmetic of :func:`smoother.kinematics.scale_to_bias`, which documents the model).

    ``q_nb`` (N, 4) attitudes integrated from ``w_b`` (N, 3) rad/s, ``g_b`` (N, 3) rad/s the corrected gyro,
    ``dt_s`` (N,), ``kf`` (K,), ``ok`` (K − 1,); ``pattern`` = (row, col, src) int arrays: G_k[row, col] =
    g_k[src] (the non-zeros of ∂(D g)/∂params)."""
    w, g, dt, k, okk, row, col, src = _interval_args(w_b, g_b, dt_s, kf, ok, pattern)
    return _scale_to_bias(_f64(q_nb), w, g, dt, k, okk, row, col, src, int(n_params))


@numba.njit(cache=True)
def _jr_into(J: np.ndarray, t0: float, t1: float, t2: float) -> None:  # pragma: no cover - numba
    """J ← the right Jacobian of SO(3) at θ = (t0, t1, t2) (as :func:`_jr`, without allocating)."""
    th2 = t0 * t0 + t1 * t1 + t2 * t2
    if th2 < 1e-12:
        a, c = 0.5, 1.0 / 6.0
    else:
        th = np.sqrt(th2)
        a = (1.0 - np.cos(th)) / th2
        c = (th - np.sin(th)) / (th2 * th)
    _jr_fill(J, a, c, t0, t1, t2, th2)


@numba.njit(cache=True)
def _jr_fill(  # pragma: no cover - numba
    J: np.ndarray, a: float, c: float, t0: float, t1: float, t2: float, th2: float
) -> None:
    """J ← I − a K + c K², K = [θ×], K² = θθᵀ − |θ|² I (the right Jacobian for its coefficients a, c)."""
    J[0, 0] = 1.0 + c * (t0 * t0 - th2)
    J[1, 1] = 1.0 + c * (t1 * t1 - th2)
    J[2, 2] = 1.0 + c * (t2 * t2 - th2)
    J[0, 1] = a * t2 + c * t0 * t1
    J[1, 0] = -a * t2 + c * t0 * t1
    J[0, 2] = -a * t1 + c * t0 * t2
    J[2, 0] = a * t1 + c * t0 * t2
    J[1, 2] = a * t0 + c * t1 * t2
    J[2, 1] = -a * t0 + c * t1 * t2


@numba.njit(cache=True)
def _jr_exp_into(J: np.ndarray, E: np.ndarray, x: float, y: float, z: float) -> None:  # pragma: no cover - numba
    """J ← J_r(φ) (as :func:`_jr_into`) and E ← Exp(φ) (as :func:`_step` from I) for φ = (x, y, z), with one
    sqrt / sin / cos: the same expressions, so bit-identical to the two calls."""
    th2 = x * x + y * y + z * z
    if th2 < 1e-16:
        s, a = 1.0, 0.5
        ja, jc = 0.5, 1.0 / 6.0
    else:
        th = np.sqrt(th2)
        sn = np.sin(th)
        a = (1.0 - np.cos(th)) / th2
        s = sn / th
        if th2 < 1e-12:
            ja, jc = 0.5, 1.0 / 6.0
        else:
            ja = a
            jc = (th - sn) / (th2 * th)
    _jr_fill(J, ja, jc, x, y, z, th2)
    # _step(I, φ): E = I + s K + a K² (its "c" is a); I · E adds exact zeros, so E holds the entries themselves
    E[0, 0] = 1.0 - a * (y * y + z * z)
    E[1, 1] = 1.0 - a * (x * x + z * z)
    E[2, 2] = 1.0 - a * (x * x + y * y)
    E[0, 1] = -s * z + a * x * y
    E[1, 0] = s * z + a * x * y
    E[0, 2] = s * y + a * x * z
    E[2, 0] = -s * y + a * x * z
    E[1, 2] = -s * x + a * y * z
    E[2, 1] = s * x + a * y * z


@numba.njit(cache=True)
def _accel_scale_map(
    w: np.ndarray,
    f: np.ndarray,
    g: np.ndarray,
    dts: np.ndarray,
    kf: np.ndarray,
    ok: np.ndarray,
    g_row: np.ndarray,
    g_col: np.ndarray,
    g_src: np.ndarray,
    n_params: int,
) -> np.ndarray:  # pragma: no cover - numba
    K = len(kf)
    ns = n_params
    C = np.zeros((K, 3, ns))
    E = np.empty((3, 3))
    R = np.empty((3, 3))
    Jr = np.empty((3, 3))
    RF = np.empty((3, 3))
    Pb = np.empty((3, 3))  # ∂φ_k/∂b_g (right perturbation of ΔR_k)
    Pd = np.empty((3, ns))  # ∂φ_k/∂δ
    Vb = np.empty((3, 3))  # ∂Δv/∂b_g
    Vd = np.empty((3, ns))  # ∂Δv/∂δ
    Va = np.empty((3, 3))  # ∂Δv/∂b_a
    Gk = np.empty((3, ns))
    Tb = np.empty((3, 3))
    Td = np.empty((3, ns))
    for i in range(K - 1):
        if not ok[i]:
            continue
        R[:, :] = 0.0
        R[0, 0] = R[1, 1] = R[2, 2] = 1.0
        Pb[:, :] = 0.0
        Pd[:, :] = 0.0
        Vb[:, :] = 0.0
        Vd[:, :] = 0.0
        Va[:, :] = 0.0
        for k in range(kf[i], kf[i + 1]):
            dt = dts[k]
            f0, f1, f2 = f[k, 0], f[k, 1], f[k, 2]
            for r in range(3):  # RF = R [f×]
                a0, a1, a2 = R[r, 0], R[r, 1], R[r, 2]
                RF[r, 0] = a1 * f2 - a2 * f1
                RF[r, 1] = -a0 * f2 + a2 * f0
                RF[r, 2] = a0 * f1 - a1 * f0
            for r in range(3):
                for c in range(3):
                    Va[r, c] -= R[r, c] * dt
                    Vb[r, c] -= (RF[r, 0] * Pb[0, c] + RF[r, 1] * Pb[1, c] + RF[r, 2] * Pb[2, c]) * dt
                for c in range(ns):
                    Vd[r, c] -= (RF[r, 0] * Pd[0, c] + RF[r, 1] * Pd[1, c] + RF[r, 2] * Pd[2, c]) * dt
            p0, p1, p2 = w[k, 0] * dt, w[k, 1] * dt, w[k, 2] * dt
            # J_r(φ) and E = Exp(φ) from one sin / cos (the arithmetic of _jr_into and _step, bit for bit)
            _jr_exp_into(Jr, E, p0, p1, p2)
            for r in range(3):
                for c in range(ns):
                    Gk[r, c] = 0.0
            for e in range(len(g_row)):
                Gk[g_row[e], g_col[e]] += g[k, g_src[e]]
            # Pb ← Eᵀ Pb − J_r dt; Pd ← Eᵀ Pd − J_r G_k dt
            for r in range(3):
                for c in range(3):
                    Tb[r, c] = E[0, r] * Pb[0, c] + E[1, r] * Pb[1, c] + E[2, r] * Pb[2, c] - Jr[r, c] * dt
                for c in range(ns):
                    jg = Jr[r, 0] * Gk[0, c] + Jr[r, 1] * Gk[1, c] + Jr[r, 2] * Gk[2, c]
                    Td[r, c] = E[0, r] * Pd[0, c] + E[1, r] * Pd[1, c] + E[2, r] * Pd[2, c] - jg * dt
            for r in range(3):
                for c in range(3):
                    Pb[r, c] = Tb[r, c]
                for c in range(ns):
                    Pd[r, c] = Td[r, c]
            # R ← R E (what _step(R, φ) computes: the same E entries, the same products)
            for r in range(3):
                a0, a1, a2 = R[r, 0], R[r, 1], R[r, 2]
                R[r, 0] = a0 * E[0, 0] + a1 * E[1, 0] + a2 * E[2, 0]
                R[r, 1] = a0 * E[0, 1] + a1 * E[1, 1] + a2 * E[2, 1]
                R[r, 2] = a0 * E[0, 2] + a1 * E[1, 2] + a2 * E[2, 2]
        if abs(np.linalg.det(Pb)) > 1e-15 and abs(np.linalg.det(Va)) > 1e-15:
            C[i] = np.linalg.solve(Va, Vd - Vb @ np.linalg.solve(Pb, Pd))
    return C


def accel_scale_map(
    w_b: np.ndarray,
    f_b: np.ndarray,
    g_b: np.ndarray,
    dt_s: np.ndarray,
    kf: np.ndarray,
    ok: np.ndarray,
    pattern: tuple[np.ndarray, np.ndarray, np.ndarray],
    n_params: int,
) -> np.ndarray:
    """C (K, 3, n_params): the accelerometer-bias shift that, together with the gyro-bias shift A δ
    (:func:`scale_to_bias_sums`), gives a gyro-matrix correction δ's first-order effect on each interval's Δv.

    A constant gyro bias and a rate-proportional scale error with the same end rotation bend the attitude path
    differently inside the interval, so they rotate the specific force differently: with Φ the rotation
    Jacobians, ∂Δv/∂b_g = −Σ ΔR_k [f_k×] Φ_b,k dt, ∂Δv/∂δ = −Σ ΔR_k [f_k×] Φ_δ,k dt and ∂Δv/∂b_a = −Σ ΔR_k dt,
    C = (∂Δv/∂b_a)⁻¹ (∂Δv/∂δ − ∂Δv/∂b_g A). ``w_b`` (N, 3) bias-corrected rates, ``f_b`` (N, 3) bias-corrected
    specific force (m/s²), ``g_b`` (N, 3) the corrected gyro; the rest as :func:`scale_to_bias_sums`."""
    w, g, dt, k, okk, row, col, src = _interval_args(w_b, g_b, dt_s, kf, ok, pattern)
    return _accel_scale_map(w, _f64(f_b), g, dt, k, okk, row, col, src, int(n_params))


def reading_rotation_jacobians(
    q_nb: np.ndarray,
    w_b: np.ndarray,
    g_b: np.ndarray,
    dt_s: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    pattern: tuple[np.ndarray, np.ndarray, np.ndarray],
    n_params: int,
) -> tuple[np.ndarray, np.ndarray]:
    """First-order sensitivities of gyro-integrated rotations ΔR = R(q[start])ᵀ R(q[stop]) (L readings, e.g. a
    keyframe to a magnetometer reading inside its interval) to a constant rate bias b and to a gyro-matrix
    correction δ (the model of :func:`smoother.kinematics.scale_to_bias`: rate = g − b − D(δ) g).

    With ΔR(b, δ) = ΔR Exp(φ): φ = J_b Δb + J_δ δ, J_b = −R_sᵀ Σ_k R_{k+1} J_r dt and J_δ = −R_sᵀ Σ_k R_{k+1} J_r
    G_k dt over the samples k = start … stop − 1 (R_s = R(q[stop]); J_r to first order, as the scale map).
    ``q_nb`` (N, 4) attitudes integrated from ``w_b`` (N, 3) rad/s, ``g_b`` (N, 3) the corrected gyro, ``dt_s``
    (N,); ``start``, ``stop`` (L,) sample indices (start <= stop); ``pattern`` as :func:`scale_to_bias_sums`.
    Returns (J_b (L, 3, 3), J_δ (L, 3, n_params)). Compiled."""
    row, col, src = (np.ascontiguousarray(x, dtype=np.int64) for x in pattern)
    return _reading_jacobians(
        _f64(q_nb),
        _f64(w_b),
        _f64(g_b),
        _f64(dt_s),
        np.ascontiguousarray(start, dtype=np.int64),
        np.ascontiguousarray(stop, dtype=np.int64),
        row,
        col,
        src,
        int(n_params),
    )


@numba.njit(cache=True)
def _reading_jacobians(
    q: np.ndarray,
    w: np.ndarray,
    g: np.ndarray,
    dts: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    g_row: np.ndarray,
    g_col: np.ndarray,
    g_src: np.ndarray,
    n_params: int,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - numba
    L = len(start)
    JB = np.zeros((L, 3, 3))
    JS = np.zeros((L, 3, n_params))
    P = np.empty((3, 3))
    Rs = np.empty((3, 3))
    for m in range(L):
        SP = np.zeros((3, 3))
        SQ = np.zeros((3, n_params))
        _rate_sums(q, w, g, dts, start[m], stop[m], g_row, g_col, g_src, SP, SQ, P)
        qs = q[stop[m]]
        unit_quat_dcm_into(Rs, qs[0], qs[1], qs[2], qs[3])
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for j in range(3):
                    acc -= Rs[j, r] * SP[j, c]
                JB[m, r, c] = acc
            for c in range(n_params):
                acc = 0.0
                for j in range(3):
                    acc -= Rs[j, r] * SQ[j, c]
                JS[m, r, c] = acc
    return JB, JS
