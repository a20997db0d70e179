"""The reference smoother's entry point :func:`smooth`: prepare the log, build the graph, solve in two
stages (Huber, then warm-started ``mag_loss``), marginals; long logs in overlapping windows.

Stages
------
1. Time offsets (mag/accel onto the gyro clock), gyro-timed IMU samples, keyframes at ``keyframe_hz`` (split
   at gaps), detectors (quasi-static, QSMF, acceleration level), hard-iron sphere fit, complementary-filter
   initial attitude, stride cadence.
2. Stage 1: preintegrate at bias 0, Gauss–Newton with Huber losses.
3. Between the stages (``mag_join_periods``): time-adjacent QSMF periods whose stage-1 fields agree share one
   field variable from stage 2 on (:mod:`smoother.fields`; the detector splits a uniform field where the
   reading's dynamic errors move its magnitude).
4. Stage 2: re-preintegrate at the stage-1 bias, tune the pedestrian pseudo-observations from the stage-1
   trajectory (RMS speed), warm start, mag loss ``params.mag_loss`` (REAL-DATA-NOTES pitfall 5). With
   ``estimate_gyro_scale``: an outer loop of stage-2 solves with a gyro-matrix correction S(0) (the scale,
   plus the off-diagonals selected by ``gyro_misalignment``; linearised like the bias,
   :func:`smoother.kinematics.scale_to_bias`), each re-preintegrating the gyro corrected by the current matrix
   (M⁻¹ g), until S moves by < ``gyro_scale_tol`` (at most ``gyro_scale_outer`` solves; the magnetometer
   readings' rotations from their keyframes follow B(i) and S to first order, ``mag_rotation_jacobian``, so
   two solves usually do); weak priors
   ``gyro_scale_prior``, ``gyro_misalignment_prior``. ``gyro_misalignment='auto'`` (default): then a
   warm-started symmetric loop, kept only if its Wald statistic passes χ²₃ after deflation by the split-half
   over-confidence factor (:func:`_misalignment_test`). ``mag_join_passes`` (default 2): the fields joined
   again with stage 2's attitude; when the grouping changes, stage 2's solves run again from their solution.
5. Marginal covariance of every keyframe bias from the time-ordered Bayes net (Cholesky, QR fallback) by the
   compiled sparse-inverse recursion (:mod:`smoother.covariance`; with the scale: of B(i) − A_i S, so the
   scale's uncertainty is in the bias sigma). On logs without a split check (windowed or short) the marginals
   keep the model's gyro-bias random walk where √(χ²/dof) < 1 shrinks the rest (``sigma_unit_weight_rw``,
   :mod:`smoother.unit_weight`).

Where the time goes and why it is laid out so (``bench/RESULTS.md``): the custom factors are linearised in
bulk (:mod:`smoother.batch`), the samples reach gtsam's preintegration in exact blocks
(:mod:`smoother.preintegrate`), long logs are cut into the fewest equal windows, each window's gyro-matrix
estimate starts from the previous one's.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Any

import gtsam
import numpy as np
import pandas as pd
from gtsam.symbol_shorthand import B, H, M, S, V, X
from tqdm.auto import tqdm

from imu.align import imu_samples
from imu.columns import ACCEL_BIAS, ACCEL_SIGMA, BIAS, END_NS, SIGMA, START_NS, T_NS
from imu.errors import ImuError
from imu.recording import Recording
from smoother.batch import zero_biases
from smoother.errors import SmootherError
from smoother.fields import join_periods
from smoother.graph import Prepared, build_graph, preintegrate
from smoother.kinematics import (
    GYRO_MATRIX_PARAMS,
    complementary_attitude,
    dcm,
    gyro_matrix,
    gyro_matrix_params,
    integrate_gyro,
    measured_bias_map,
    rate_jacobian,
    rotate,
    rotate_inv,
    scale_to_bias,
    sphere_fit,
    stride_period,
    windowed_means,
)
from smoother.params import SmootherParams
from smoother.preintegrate import accel_scale_map, reading_rotation_jacobians
from smoother.reference import Reference, empty_constraints, empty_table
from smoother.residual_correlation import residual_correlation
from smoother.solve import bias_marginals, gauss_newton
from smoother.unit_weight import rw_unscaled_bayes_net
from smoother.velocity import DirectionCorrelation, auto_horizontal_factor, travel_direction_correlation

#: Shortest log the smoother accepts (s): a few keyframes are not a reference.
MIN_DURATION_S = 5.0
#: Time offsets are estimated on at most this many seconds from the start of the log.
TIME_OFFSET_SPAN_S = 300.0
#: The default settings (frozen, so one shared instance is safe).
DEFAULT_PARAMS = SmootherParams()


def smooth(rec: Recording, params: SmootherParams = DEFAULT_PARAMS, progress: bool = False) -> Reference:
    """Offline reference gyro bias of ``rec`` with marginal sigma at every keyframe (see module docstring).

    Raises :class:`SmootherError` for unusable input; a solve that does not converge returns
    ``status='not_converged'`` with diagnostics.
    """
    if not isinstance(params, SmootherParams):
        raise SmootherError(f"params must be a SmootherParams, got {type(params).__name__}")
    if rec.duration_s < MIN_DURATION_S:
        raise SmootherError(
            f"{rec.meta.source or 'recording'}: {rec.duration_s:.2f} s is too short for a "
            f"reference (need >= {MIN_DURATION_S} s of gyro and accelerometer)"
        )
    if rec.duration_s * params.keyframe_hz < 4:
        raise SmootherError(
            f"SmootherParams.keyframe_hz={params.keyframe_hz} gives fewer than 4 keyframes "
            f"over {rec.duration_s:.1f} s; raise it"
        )
    t_all = time.perf_counter()
    diag: dict[str, Any] = {"params": params.as_dict()}
    offsets = {"mag_ns": 0, "accel_ns": 0}
    if params.time_offsets and rec.mag is not None:
        from imu.detect import apply_time_offsets, estimate_time_offsets

        t0 = time.perf_counter()
        try:
            # the offset is a property of the device: the first minutes are enough (bounded cost)
            span = min(rec.t1_ns, rec.t0_ns + int(TIME_OFFSET_SPAN_S * 1e9))
            off = estimate_time_offsets(rec.slice(rec.t0_ns, span + 1))
            rec = apply_time_offsets(rec, off)
            offsets = {"mag_ns": int(off.mag_ns), "accel_ns": int(off.accel_ns)}
        except ImuError as e:
            warnings.warn(f"smoother: time offsets not estimated ({e}); using 0", stacklevel=2)
        diag["time_offsets_s"] = time.perf_counter() - t0
    diag["time_offsets_applied_ns"] = offsets

    split = params.sigma_split_check and 2 * params.sigma_split_min_s <= rec.duration_s <= params.window_s
    if params.sigma_unit_weight_rw == "unchecked" and not split:  # no split check: the walk keeps its sigma
        params = dataclasses.replace(params, sigma_unit_weight_rw="all")
    if rec.duration_s <= params.window_s:
        ref = _smooth_window(rec, params, progress, diag)
        if params.sigma_split_check:
            ref = _split_check(rec, params, ref)
    else:
        ref = _smooth_windows(rec, params, progress, diag)
        if params.sigma_split_check:
            ref.diagnostics["sigma_split"] = {"applied": False, "reason": "windowed log (longer than window_s)"}
    ref.diagnostics.setdefault("timings_s", {})["total"] = time.perf_counter() - t_all
    return ref


def _split_check(rec: Recording, p: SmootherParams, ref: Reference) -> Reference:
    """Split-half consistency of the model (:func:`_split_halves`): inflate every gyro-bias sigma of ``ref`` by
    f = max(1, rms(z)). Returns a new Reference (``diagnostics['sigma_split']``: z, factor, or why not)."""
    if ref.status == "failed":
        return dataclasses.replace(
            ref, diagnostics={**ref.diagnostics, "sigma_split": {"applied": False, "reason": "failed solve"}}
        )
    ts = time.perf_counter()
    chosen = ref.diagnostics.get("gyro_misalignment_test", {}).get("chosen")
    if p.gyro_misalignment == "auto" and chosen in ("off", "symmetric"):
        p = dataclasses.replace(p, gyro_misalignment=chosen)  # the halves solve the model chosen on the whole log
    if not p.residual_correlation_in_halves:
        p = dataclasses.replace(p, sigma_residual_correlation="off")  # the halves in the factors' own sigma
    res = _split_halves(rec, p)
    if isinstance(res, str):
        return dataclasses.replace(
            ref, diagnostics={**ref.diagnostics, "sigma_split": {"applied": False, "reason": res}}
        )
    z, f, statuses = res
    table = ref.table.copy()
    for c in SIGMA:
        table[c] = table[c] * f
    info = {"applied": True, "z": z.tolist(), "factor": f, "half_status": statuses}
    diag = {**ref.diagnostics, "sigma_split": info}
    diag["timings_s"] = {**diag.get("timings_s", {}), "sigma_split": time.perf_counter() - ts}
    return dataclasses.replace(ref, table=table, diagnostics=diag)


# --------------------------------------------------------------------------------------------------------
def _smooth_windows(rec: Recording, p: SmootherParams, progress: bool, diag: dict[str, Any]) -> Reference:
    """Overlapping windows of at most ``window_s``, as few as cover the log, of equal length (overlap
    ``window_overlap_s``); each keeps the keyframes nearest its own centre (bounded memory)."""
    t0, t1 = rec.t0_ns, rec.t1_ns
    ov = int(p.window_overlap_s * 1e9)
    n_win = max(2, int(np.ceil((t1 - t0 - ov) / ((p.window_s - p.window_overlap_s) * 1e9))))
    W = -(-(t1 - t0 + (n_win - 1) * ov) // n_win)  # ceil: n_win windows of W overlapping by ov cover [t0, t1]
    starts = [t0 + n * (W - ov) for n in range(n_win)]
    parts: list[pd.DataFrame] = []
    cons: list[pd.DataFrame] = []
    statuses: list[str] = []
    msgs: list[str] = []
    wdiag: list[dict[str, Any]] = []
    scales: list[np.ndarray] = []
    mis: list[np.ndarray] = []
    m_prev: Any = None
    for n, s in enumerate(starts):
        sub = rec.slice(s, s + W + 1)
        r = _smooth_window(sub, p, progress, {"window": n}, gyro_matrix0=m_prev)
        m_prev = r.diagnostics.get("gyro_matrix") if r.status == "ok" else None
        if n == 0 and p.gyro_misalignment == "auto" and r.status == "ok":
            # the misalignment is the device's: decided once, on the first window (a whole window_s of data),
            # and the later windows solve that model (each test costs a symmetric loop and two half solves)
            chosen = r.diagnostics.get("gyro_misalignment_test", {}).get("chosen")
            if chosen in ("off", "symmetric"):
                p = dataclasses.replace(p, gyro_misalignment=chosen)
                diag["gyro_misalignment_decided"] = {"window": 0, "chosen": chosen}
        lo = t0 if n == 0 else (s + (starts[n - 1] + W)) // 2
        hi = t1 + 1 if n == len(starts) - 1 else (starts[n + 1] + s + W) // 2
        tk = r.table[T_NS]
        parts.append(r.table[(tk >= lo) & (tk < hi)])
        cons.append(r.constraints)
        statuses.append(r.status)
        if r.message:
            msgs.append(f"window {n}: {r.message}")
        wdiag.append(r.diagnostics)
        if r.gyro_scale is not None:
            scales.append(r.gyro_scale)
        if r.gyro_misalignment is not None:
            mis.append(r.gyro_misalignment)
    table = pd.concat(parts, ignore_index=True)
    # one scale per window (each window estimates its own); the log's is their mean, the spread in diagnostics
    gyro_scale = np.mean(scales, axis=0) if len(scales) == len(starts) else None
    gyro_mis = np.mean(mis, axis=0) if mis and len(mis) == len(starts) else None
    if scales:
        diag["gyro_scale_windows"] = [sc.tolist() for sc in scales]
    if mis:
        diag["gyro_misalignment_windows"] = [m.tolist() for m in mis]
    status = "failed" if "failed" in statuses else "not_converged" if "not_converged" in statuses else "ok"
    diag["windows"] = wdiag
    diag["iterations"] = int(sum(d.get("iterations", 0) for d in wdiag))
    diag["factor_counts"] = {
        k: int(sum(d.get("factor_counts", {}).get(k, 0) for d in wdiag)) for k in wdiag[0].get("factor_counts", {})
    }
    timings: dict[str, float] = {}
    for d in wdiag:
        for k, v in d.get("timings_s", {}).items():
            if isinstance(v, float):
                timings[k] = timings.get(k, 0.0) + v
    diag["timings_s"] = timings
    constraints = pd.concat(cons, ignore_index=True) if cons else empty_constraints()
    return Reference(
        table=table,
        status=status,
        message="; ".join(msgs),
        gyro_scale=gyro_scale,
        constraints=constraints,
        diagnostics=diag,
        gyro_misalignment=gyro_mis,
    )


# --------------------------------------------------------------------------------------------------------
def _keyframes(t_s: np.ndarray, seg_start: np.ndarray, hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Keyframe sample indices and their segment ids (segments begin at ``seg_start`` sample indices)."""
    n = len(t_s)
    bounds = [*list(seg_start), n]
    kf: list[np.ndarray] = []
    seg: list[np.ndarray] = []
    for s in range(len(bounds) - 1):
        a, b = int(bounds[s]), int(bounds[s + 1]) - 1  # last sample index of the segment
        if t_s[b] - t_s[a] < 1.0 / hz:
            continue
        grid = np.arange(t_s[a], t_s[b] + 1e-9, 1.0 / hz)
        idx = np.unique(np.clip(np.searchsorted(t_s, grid), a, b))
        if t_s[b] - t_s[idx[-1]] > 0.5 / hz:
            idx = np.r_[idx, b]
        kf.append(idx)
        seg.append(np.full(len(idx), s))
    if not kf:
        raise SmootherError(
            "no segment between gaps is longer than one keyframe interval; lower SmootherParams.keyframe_hz"
        )
    return np.concatenate(kf).astype(np.int64), np.concatenate(seg).astype(np.int64)


def _prepare(rec: Recording, p: SmootherParams) -> tuple[Prepared, np.ndarray, pd.DataFrame]:
    """Sample-rate inputs, keyframes, detectors; returns (prepared, initial q_nb at samples, constraint rows)."""
    from imu.detect import AccelLevelParams, accel_level, qsmf, quasi_static

    s = imu_samples(rec)
    t_ns = s.t_ns
    t = (t_ns - t_ns[0]) * 1e-9
    n = len(t)
    dt = np.r_[np.diff(t), 0.0]
    gaps = rec.gyro.gaps()
    acc_gaps = rec.accel.gaps()
    gap_rows: list[tuple[int, int, str]] = []
    seg_start = [0]
    for df in (gaps, acc_gaps):
        for a, b in zip(df[START_NS].to_numpy(), df[END_NS].to_numpy()):
            gap_rows.append((int(a), int(b), "gap"))
            k = int(np.searchsorted(t_ns, b))
            if 0 < k < n:
                seg_start.append(k)
                dt[k - 1] = 0.0
    seg_start = sorted(set(seg_start))
    kf, seg = _keyframes(t, np.asarray(seg_start), p.keyframe_hz)
    K = len(kf)
    gyro = np.asarray(s.gyro_rad_s, dtype=np.float64)
    acc = np.asarray(s.accel_m_s2, dtype=np.float64)

    # hard iron and mag readings on the gyro clock
    h0 = np.zeros(3)
    mag_at = None
    info: dict[str, Any] = {}
    if rec.mag is not None and p.mag:
        if p.hard_iron == "estimate":
            h0, radius, cond = sphere_fit(rec.mag.values)
            if not (cond > 0.15 and np.isfinite(radius)):
                h0 = np.zeros(3)
            info["hard_iron_sphere_uT"] = h0.tolist()
            info["hard_iron_sphere_conditioning"] = float(cond)
        mag_at = rec.mag.interp(t_ns) - h0

    # initial attitude (complementary filter, bias 0)
    q_init = complementary_attitude(gyro, dt, acc, mag_at, tau_s=p.initial_tau_s)

    # stride cadence -> gravity window
    stride_s, ac_peak = stride_period(t, acc)
    win = p.gravity_window_s if p.gravity_window_s > 0 else stride_s
    info["stride_period_s"] = float(stride_s)
    info["stride_autocorr"] = float(ac_peak)
    info["gravity_window_s"] = float(win)

    # quasi-static periods
    static = np.zeros(K, bool)
    static_gyro = np.zeros((K, 3))
    static_n = np.zeros(K)
    qs_rows: list[tuple[int, int, str]] = []
    if p.zero_rate:
        qs = quasi_static(rec)
        for a, b in zip(qs[START_NS].to_numpy(), qs[END_NS].to_numpy()):
            i0, i1 = np.searchsorted(t_ns, [a, b])
            for i in range(K - 1):
                if kf[i] >= i0 and kf[i + 1] <= i1 and seg[i] == seg[i + 1]:
                    static[i] = True
                    static_gyro[i] = gyro[kf[i] : kf[i + 1]].mean(axis=0)
                    static_n[i] = kf[i + 1] - kf[i]
            qs_rows.append((int(a), int(b), "zero_rate"))
    # per-sample gyro noise variance (for zero-rate sigma): from the density and the rate
    rate = 1.0 / max(float(np.median(dt[dt > 0])), 1e-9)
    gyro_var = p.gyro_noise_density**2 * rate

    # saturation
    sat = s.accel_saturated | s.gyro_saturated
    clip_rows: list[tuple[int, int, str]] = []
    if sat.any():
        d = np.diff(np.r_[0, sat.astype(np.int8), 0])
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            clip_rows.append((int(t_ns[a]), int(t_ns[b - 1]) + 1, "clipped"))
    sat_cs = np.r_[0, np.cumsum(sat)]
    prep = Prepared(
        t_s=t,
        dt_s=dt,
        gyro=gyro,
        accel=acc,
        kf=kf,
        seg=seg,
        grav_f=np.full((K, 3), np.nan),
        grav_level=np.full(K, -1, np.int8),
        static=static,
        static_gyro=static_gyro,
        static_n=static_n,
        mag_z=np.zeros((0, 3)),
        mag_kf=np.zeros(0, np.int64),
        mag_dR=np.zeros((0, 3, 3)),
        mag_period=np.zeros(0, np.int64),
        hard_iron0=h0,
        gyro_var_per_sample=gyro_var,
        info=info,
    )
    prep.info["_sat_cs"] = sat_cs
    prep.info["_win"] = win
    prep.info["_accel_level"] = (accel_level, AccelLevelParams())
    prep.info["_t_ns"] = t_ns

    # QSMF periods (kept as sample-index intervals of the mag stream on the gyro clock)
    periods: list[tuple[int, int]] = []
    mag_rows: list[tuple[int, int, str]] = []
    if rec.mag is not None and p.mag:
        try:
            qp = qsmf(rec)
        except ImuError as e:
            warnings.warn(f"smoother: no QSMF periods ({e}); magnetometer unused", stacklevel=3)
            qp = pd.DataFrame({START_NS: [], END_NS: []})
        for a, b in zip(qp[START_NS].to_numpy(), qp[END_NS].to_numpy()):
            periods.append((int(a), int(b)))
            mag_rows.append((int(a), int(b), "mag"))
    prep.info["_periods"] = periods
    prep.info["_mag"] = rec.mag
    prep.info["_h0"] = h0
    rows = gap_rows + qs_rows + clip_rows + mag_rows
    cons = pd.DataFrame(rows, columns=[START_NS, END_NS, "kind"]) if rows else empty_constraints()
    return prep, q_init, cons


def _refresh(prep: Prepared, p: SmootherParams, bias_kf: np.ndarray) -> None:
    """Recompute the bias-dependent parts (stride-mean specific force, mag readings' rotations) with the gyro
    corrected by the keyframe biases ``bias_kf`` (K, 3)."""
    kf = prep.kf
    n = len(prep.t_s)
    K = len(kf)
    idx = np.clip(np.searchsorted(kf, np.arange(n), side="right") - 1, 0, K - 1)
    w = prep.gyro - bias_kf[idx]
    q, fb, i0, i1 = _stride_means(prep, w)
    prep.info["_q_refresh"] = q  # the attitude of these rates, reused by scale_to_bias in the same solve
    ok = np.isfinite(fb).all(axis=1)
    # drop windows that cross a gap or come near clipping
    sat_cs = prep.info["_sat_cs"]
    rate = 1.0 / max(float(np.median(prep.dt_s[prep.dt_s > 0])), 1e-9)
    pad = round(p.saturation_pad_s * rate)
    j0 = np.clip(i0 - pad, 0, n)
    j1 = np.clip(i1 + pad, 0, n)
    near_sat = (sat_cs[j1] - sat_cs[j0]) > 0
    zero_dt = np.r_[0, np.cumsum(prep.dt_s == 0)]
    gap_in = (zero_dt[np.clip(i1 - 1, 0, n)] - zero_dt[i0]) > 0
    lv_fn, lv_params = prep.info["_accel_level"]
    levels = np.full(K, -1, np.int8)
    good = ok & ~near_sat & ~gap_in
    if good.any():
        levels[good] = lv_fn(fb[good], lv_params)
    prep.grav_f = fb
    prep.grav_level = levels
    prep.info["n_gravity_near_clipping"] = int((ok & near_sat).sum())

    # mag readings: mag_readings_per_keyframe per interval, in QSMF periods
    mag = prep.info["_mag"]
    periods = prep.info["_periods"]
    if mag is None or not periods:
        return
    t_ns = prep.info["_t_ns"]
    tm = mag.t_ns
    if len(tm) == 0:
        prep.mag_z = np.zeros((0, 3))
        return
    per_start = np.array([a for a, _ in periods], np.int64)
    per_end = np.array([b for _, b in periods], np.int64)
    m = p.mag_readings_per_keyframe
    # m query samples per interval with an IMU factor (interval-major), each matched to its nearest mag reading
    ii = np.flatnonzero(prep.seg[:-1] == prep.seg[1:])
    span = (kf[ii + 1] - kf[ii]).astype(np.int64)
    kq = (kf[ii].astype(np.int64)[:, None] + span[:, None] * np.arange(m)[None, :] // m).ravel()
    iq = np.repeat(ii, m)
    tq = t_ns[kq]
    L = np.searchsorted(tm, tq)
    prev = np.clip(L - 1, 0, len(tm) - 1)
    nxt = np.clip(L, 0, len(tm) - 1)
    take_prev = (L > 0) & ((L == len(tm)) | (tq - tm[prev] < tm[nxt] - tq))
    L = np.where(take_prev, prev, nxt)
    tl = tm[L].astype(np.int64)
    pk = np.searchsorted(per_end, tl, side="right")
    sel = (np.abs(tl - tq) <= 0.05e9) & (pk < len(periods))
    sel[sel] &= per_start[pk[sel]] <= tl[sel]
    L, tl, pk, iq = L[sel], tl[sel], pk[sel], iq[sel]
    raw_pk = pk
    group = prep.info.get("_period_group")
    if group is not None:  # periods joined after stage 1 (smoother.fields) share one field variable
        pk = group[pk]
    ks = np.minimum(np.clip(np.searchsorted(t_ns, tl), kf[iq], kf[iq + 1]), n - 1)
    if len(L):
        Ri = _qdcm(q[kf[iq]])
        Rs = _qdcm(q[ks])
        dR = Ri.transpose(0, 2, 1) @ Rs
        # keep periods with at least 3 readings (a single one only determines its own field)
        u, c = np.unique(pk, return_counts=True)
        keep = np.isin(pk, u[c >= 3])
        prep.mag_z = mag.values[L][keep]
        prep.mag_kf = iq[keep].astype(np.int64)
        prep.mag_dR = dR[keep]
        prep.mag_period = pk[keep].astype(np.int64)
        prep.info["_mag_ks"] = ks[keep].astype(np.int64)  # the reading's sample (its rotation's end)
        prep.info["_mag_raw_period"] = raw_pk[keep].astype(np.int64)  # its detector period (before any join)
    else:
        prep.mag_z = np.zeros((0, 3))


def _stride_means(prep: Prepared, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Integrate rates ``w`` (N, 3); stride-mean specific force in each keyframe's body frame (K, 3) (NaN when
    no sample), with the attitude (N, 4) and the windows' sample ranges."""
    kf = prep.kf
    q = integrate_gyro(w, prep.dt_s)
    fn = rotate(q, prep.accel)
    means, i0, i1 = windowed_means(prep.t_s, fn, prep.t_s[kf], float(prep.info["_win"]))
    ok = np.isfinite(means).all(axis=1)
    fb = np.full((len(kf), 3), np.nan)
    fb[ok] = rotate_inv(q[kf[ok]], means[ok])
    return q, fb, i0, i1


def _qdcm(q: np.ndarray) -> np.ndarray:
    from imu.rotations import quat_to_dcm

    return quat_to_dcm(q)


def _zero_biases(K: int) -> gtsam.Values:
    """A Values with B(0..K−1) = ConstantBias() (pybind11's overload resolution makes ``Values.insert`` of a
    ConstantBias ~70–100 µs a call; extracting from a cached Values (:func:`smoother.batch.zero_biases`) is
    ~0.5 µs a key)."""
    return zero_biases(K).extract([int(B(i)) for i in range(K)])


def _initial_values(prep: Prepared, q_init: np.ndarray) -> gtsam.Values:
    v = _zero_biases(len(prep.kf))
    Rs = _qdcm(q_init[prep.kf])  # (K, 3, 3) at once: quat_to_dcm costs ~0.2 ms a call
    for i in range(len(prep.kf)):
        v.insert(X(i), gtsam.Pose3(gtsam.Rot3(Rs[i]), np.zeros(3)))
        v.insert(V(i), np.zeros(3))
    return v


def _readings_n(values: gtsam.Values, prep: Prepared, h: np.ndarray) -> np.ndarray:
    """The graph's magnetometer readings (L, 3) µT rotated into n with the current attitudes, hard iron ``h``
    (3,) removed: R_nb(keyframe) ΔR (z − h)."""
    K = int(prep.mag_kf.max()) + 1
    R = gtsam.utilities.extractPose3(values)[:K, :9].reshape(K, 3, 3)  # X(0..K-1): the only Pose3 values
    return (R[prep.mag_kf] @ (prep.mag_dR @ (prep.mag_z - h)[:, :, None]))[:, :, 0]


def _join_fields(prep: Prepared, values: gtsam.Values, p: SmootherParams, diag: dict[str, Any]) -> None:
    """Join adjacent QSMF periods whose stage-1 fields agree (:mod:`smoother.fields`): from stage 2 on they share
    one field variable (``prep.info['_period_group']``, read by :func:`_refresh`); the old field variables
    leave ``values`` (stage 2 inserts the joined ones)."""
    with_h = p.hard_iron == "estimate" and values.exists(H(0))
    m_n = _readings_n(values, prep, values.atPoint3(H(0)) if with_h else np.zeros(3))
    res = join_periods(prep.info["_periods"], prep.mag_period, m_n, p.mag_join_tol_uT)
    for k in np.unique(prep.mag_period).tolist():
        if values.exists(M(int(k))):
            values.erase(M(int(k)))
    prep.info["_period_group"] = res.group
    diag["mag_period_join"] = res.as_dict()


def _rejoin(prep: Prepared, values: gtsam.Values, p: SmootherParams, diag: dict[str, Any]) -> bool:
    """Another join (``mag_join_passes`` > 1) with the attitude of a later solve ``values``: the graph's readings
    (their detector periods, ``prep.info['_mag_raw_period']``) re-joined from scratch. Returns True when the
    grouping changed: then ``prep.info['_period_group']`` is the new one and the old field variables are erased
    from ``values``; else nothing is touched."""
    raw = prep.info.get("_mag_raw_period")
    old = prep.info.get("_period_group")
    if raw is None or old is None or len(raw) != len(prep.mag_z):
        return False
    with_h = p.hard_iron == "estimate" and values.exists(H(0))
    m_n = _readings_n(values, prep, values.atPoint3(H(0)) if with_h else np.zeros(3))
    res = join_periods(prep.info["_periods"], raw, m_n, p.mag_join_tol_uT)
    diag.setdefault("mag_period_rejoin", []).append(res.as_dict())
    if np.array_equal(res.group, old):
        return False
    for k in np.unique(prep.mag_period).tolist():
        if values.exists(M(int(k))):
            values.erase(M(int(k)))
    prep.info["_period_group"] = res.group
    return True


def _add_mag_values(values: gtsam.Values, prep: Prepared, p: SmootherParams) -> None:
    """Field variables (mean of the readings rotated to n with the current attitudes) and the hard iron."""
    with_h = p.hard_iron == "estimate"
    if with_h and not values.exists(H(0)):
        values.insert(H(0), prep.hard_iron0.copy())
    m_n = _readings_n(values, prep, values.atPoint3(H(0)) if with_h else np.zeros(3))
    for k in np.unique(prep.mag_period).tolist():
        mk = m_n[prep.mag_period == k].mean(axis=0)
        if values.exists(M(int(k))):
            values.update(M(int(k)), mk)
        else:
            values.insert(M(int(k)), mk)


def _biases(values: gtsam.Values, K: int) -> np.ndarray:
    """B(0..K−1) (K, 6) [accel, gyro] in bulk (ConstantBias's local coordinates about zero are its vector)."""
    if K == 0:
        return np.empty((0, 6))
    keys = [int(B(i)) for i in range(K)]
    return np.asarray(_zero_biases(K).localCoordinates(values.extract(keys)).vector(keys)).reshape(K, 6)


def _rms_speed(values: gtsam.Values, K: int, horizontal: bool = False) -> float:
    """RMS keyframe speed (m/s) of a solution; ``horizontal``: of the n-frame east/north components only."""
    v = np.array([values.atVector(V(i)) for i in range(K)])
    if horizontal:
        v = v[:, :2]
    return float(np.sqrt(np.mean(np.sum(v**2, axis=1))))


def _stage_info(sol: Any, st: Any) -> dict[str, Any]:
    return {
        "stage": st.stage,
        "iterations": sol.iterations,
        "initial_error": sol.initial_error,
        "final_error": sol.final_error,
        "converged": sol.converged,
        "used_qr": sol.used_qr,
        "last_bias_step_rad_s": sol.max_bias_step,
        "line_steps": list(sol.line_steps),  # accepted fraction of each Gauss–Newton step (1 = full step)
        "message": sol.message,
        "sigma_v_m_s": st.sigma_v,
        "pseudo_position_speed_m_s": st.speed_pp,
        "extent_m": st.extent,
    }


def _horizontal_factor(p: SmootherParams, travel: DirectionCorrelation) -> float:
    """Stage 2's horizontal velocity-prior factor: the parameter, or ('auto') from the travel-direction
    correlation time (:func:`smoother.velocity.auto_horizontal_factor`)."""
    vh = p.velocity_horizontal_factor
    if not isinstance(vh, str):
        return float(vh)
    return auto_horizontal_factor(
        travel.integral_s, p.velocity_auto_threshold_s, p.velocity_auto_factor, keyframe_hz=p.keyframe_hz
    )


def _travel_direction(prep: Prepared, values: gtsam.Values, K: int) -> DirectionCorrelation:
    """Travel-direction correlation time (:func:`smoother.velocity.travel_direction_correlation`) of the
    stage-1 solution: the gyro corrected by the stage-1 biases, integrated at ~50 Hz samples and anchored on each
    keyframe's attitude X(i) (R_nb(t) = R_X(i) R_q(t_i)ᵀ R_q(t) within interval i: no drift across keyframes)."""
    n = len(prep.t_s)
    idx = np.clip(np.searchsorted(prep.kf, np.arange(n), side="right") - 1, 0, K - 1)
    q = integrate_gyro(prep.gyro - _biases(values, K)[idx, 3:], prep.dt_s)
    dt_med = float(np.median(prep.dt_s[prep.dt_s > 0])) if np.any(prep.dt_s > 0) else 0.02
    sel = np.arange(0, n, max(1, round(0.02 / dt_med)))
    Rx = gtsam.utilities.extractPose3(values)[:K, :9].reshape(K, 3, 3)
    C = Rx @ dcm(q[prep.kf]).transpose(0, 2, 1)  # R_X(i) R_q(t_i)ᵀ
    R = C[idx[sel]] @ dcm(q[sel])
    return travel_direction_correlation(prep.t_s[sel], R, float(prep.info["_win"]))


def _rms_extent(values: gtsam.Values, K: int) -> float:
    """RMS distance (m) of the keyframe positions from their mean."""
    pos = np.array([values.atPose3(X(i)).translation() for i in range(K)])
    return float(np.sqrt(np.mean(np.sum((pos - pos.mean(axis=0)) ** 2, axis=1))))


def _intervals_from_mask(t_ns_kf: np.ndarray, mask: np.ndarray, kind: str) -> list[tuple[int, int, str]]:
    rows = []
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    for a, b in zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()):
        end = int(t_ns_kf[b]) if b < len(t_ns_kf) else int(t_ns_kf[-1]) + 1
        rows.append((int(t_ns_kf[a]), end, kind))
    return rows


@dataclasses.dataclass
class _Stage:
    """Settings shared by the solves of one stage (internal)."""

    stage: int
    sigma_v: float
    speed_pp: float
    extent: float
    h_factor: float = 1.0  # horizontal factor of the velocity prior (stage 2; resolved from 'auto')
    gm: tuple[float, float, float] | None = None  # Gauss–Markov walking velocity (τ, σ_w, σ_osc) or None
    velocity_prior: bool = True  # False: no velocity prior in this stage (``velocity_straight='off'``)


def _solve_stage(
    prep: Prepared,
    p: SmootherParams,
    values: gtsam.Values,
    bias: np.ndarray,
    st: _Stage,
    timings: dict[str, Any],
    label: str,
    bar: Any,
    scale: tuple[np.ndarray, np.ndarray] | None = None,
    max_iterations: int | None = None,
    bias_tol: float | None = None,
) -> tuple[Any, Any, float, np.ndarray | None]:
    """Refresh the bias-dependent inputs at ``bias`` (K, 6), preintegrate, build and solve one stage from
    ``values``. ``scale`` = (current gyro matrix I + E0 (3, 3), prior sigmas (n_s,)): add the gyro-matrix
    correction S(0) (n_s = 3 scale, 6/9 with misalignment; inserted at 0 in ``values``); ``max_iterations``
    overrides ``p.max_iterations``, ``bias_tol`` ``p.bias_tol_rad_s``. Returns (solution, built graph,
    preintegration + build seconds, A (K, 3, n_s) or None)."""
    ts = time.perf_counter()
    _refresh(prep, p, bias[:, 3:])
    pims = preintegrate(prep, p, bias, tick=bar.update)
    scale_arg = None
    A = None
    mag_rot = None
    if scale is not None:
        M0, sig = scale
        n_s = len(sig)
        K = len(prep.kf)
        idx = np.clip(np.searchsorted(prep.kf, np.arange(len(prep.t_s)), side="right") - 1, 0, K - 1)
        ok = np.array([pim is not None for pim in pims], bool)
        A = scale_to_bias(
            prep.gyro - bias[idx, 3:], prep.gyro, prep.dt_s, prep.kf, ok, n_params=n_s, q_nb=prep.info["_q_refresh"]
        )
        # prior E ~ N(0, sig) with I + E = M0 (I + D(δ)): the mean is the δ that brings E to 0, D = M0⁻¹ − I
        # (for a diagonal M0 = 1 + s0 exactly −s0 / (1 + s0))
        mean = gyro_matrix_params(np.linalg.inv(M0) - np.eye(3), n_s)
        # the accelerometer share C of δ's effect on Δv (without it the linearised δ bends Δv like a constant
        # gyro bias, and the outer loop's fixed point is off on weakly excited axes)
        src, row, col = np.nonzero(rate_jacobian(np.eye(3), n_s))
        w_b, f_b = prep.gyro - bias[idx, 3:], prep.accel - bias[idx, :3]
        C = accel_scale_map(w_b, f_b, prep.gyro, prep.dt_s, prep.kf, ok, (row, col, src), n_s)
        prep.info["_scale_C"] = C
        scale_arg = (A, mean, np.asarray(sig, dtype=np.float64) / float(np.min(np.diag(M0))), C)
        if p.mag_rotation_jacobian and p.mag and len(prep.mag_z):
            # the readings' intra-interval rotations follow b and δ too (without this the outer loop sees their
            # δ-dependence only through the re-preintegration: a linear fixed-point iteration)
            mk = prep.mag_kf
            JB, JQ = reading_rotation_jacobians(
                prep.info["_q_refresh"],
                w_b,
                prep.gyro,
                prep.dt_s,
                prep.kf[mk],
                prep.info["_mag_ks"],
                (row, col, src),
                n_s,
            )
            # B(i) is the effective bias b + A_i δ: φ = J_b (b − b0) + J_Q δ = J_b (B − b0) + (J_Q − J_b A_i) δ
            mag_rot = (JB, JQ - JB @ A[mk], np.ascontiguousarray(bias[mk, 3:]))
        if values.exists(S(0)):
            values.update(S(0), np.zeros(n_s))
        else:
            values.insert(S(0), np.zeros(n_s))
    if p.mag and len(prep.mag_z):
        _add_mag_values(values, prep, p)
    t_pre = time.perf_counter() - ts
    built = build_graph(
        prep,
        p,
        pims,
        stage=st.stage,
        sigma_v=st.sigma_v,
        speed_pp=st.speed_pp,
        values=values,
        extent_m=st.extent,
        scale=scale_arg,
        velocity_h_factor=st.h_factor,
        velocity_gm=st.gm,
        velocity_prior=st.velocity_prior,
        mag_rotation=mag_rot,
    )
    timings[f"preintegration_{label}"] = t_pre
    timings[f"graph_build_{label}"] = time.perf_counter() - ts - t_pre
    sol = gauss_newton(
        built,
        values,
        built.ordering,
        len(prep.kf),
        p.max_iterations if max_iterations is None else max_iterations,
        p.bias_tol_rad_s if bias_tol is None else bias_tol,
        tick=lambda: bar.update(1),
        predictive_stop=p.predictive_stop,
    )
    timings[f"iterations_{label}"] = sol.iter_times_s
    for part, sec in sol.split_s.items():
        timings[f"gn_{part}_{label}"] = sec
    return sol, built, time.perf_counter() - ts, A


def _chi2_per_dof(built: Any, values: gtsam.Values, final_error: float, n_s: int, with_h: bool) -> float:
    """χ² per degree of freedom of a solution, 2 × final error / (residual rows − variable dimensions) (the
    variance of unit weight: ~1 when every sigma of the model matches its residuals)."""
    c = built.counts
    rows = 9 * c["imu"] + 6 * c["bias_between"] + 9 * c["zero_rate"]
    rows += 3 * (c["gravity"] + c["mag"] + c["velocity"] + c["pseudo_position"]) + 2 * c.get("velocity_gm", 0)
    n_other = int(n_s > 0) + int(with_h) + 1  # the scale prior, the hard-iron prior, the first-bias prior
    rows += 6 * (c["prior"] - n_other) + n_s + 3 * int(with_h) + 6
    dof = rows - int(values.dim())
    return float(2.0 * final_error / dof) if dof > 0 else float("nan")


def _corrected(raw: np.ndarray, Mg: np.ndarray) -> np.ndarray:
    """Rates (N, 3) corrected by the gyro matrix: M⁻¹ g per row (a plain division while M is diagonal)."""
    if not np.any(Mg - np.diag(np.diag(Mg))):
        return raw / np.diag(Mg)
    return np.linalg.solve(Mg, raw.T).T


def _with_bias(values: gtsam.Values, bias: np.ndarray) -> gtsam.Values:
    """``values`` with B(i) = ``bias[i]`` (K, 6): one retract (ConstantBias is additive; ``Values.update`` costs
    ~90 µs a call in pybind11 overload resolution)."""
    cur = _biases(values, len(bias))
    d = gtsam.VectorValues()
    for i in range(len(bias)):
        d.insert(B(i), bias[i] - cur[i])
    return values.retract(d)


@dataclasses.dataclass
class _Loop:
    """The result of one gyro-matrix outer loop (internal): the last solve, its graph and values (S(0) = the
    last δ, not yet absorbed), the gyro matrix it was linearised about, the scale-to-bias maps A, C, the δ of
    every outer solve, and the stage records / iterations it spent."""

    sol: Any
    built: Any
    values: gtsam.Values
    Mg: np.ndarray
    scale_A: np.ndarray | None
    scale_C: np.ndarray | None
    steps: list[list[float]]
    stage_info: list[dict[str, Any]]
    iterations: int


def _gyro_matrix_loop(
    prep: Prepared,
    p: SmootherParams,
    values: gtsam.Values,
    bias: np.ndarray,
    st: _Stage,
    Mg: np.ndarray,
    n_s: int,
    timings: dict[str, Any],
    bar: Any,
    tag: str,
    warm_tol: float = 0.0,
) -> _Loop:
    """Stage 2's outer loop with an n_s-parameter gyro-matrix correction (3 scale, 6 symmetric, 9 full) from the
    gyro matrix ``Mg`` (3, 3) and ``values`` / ``bias`` (K, 6): re-preintegrate the gyro corrected by M⁻¹, solve,
    absorb δ into M, until |δ| < ``gyro_scale_tol`` (at most ``gyro_scale_outer`` solves), or < ``warm_tol``
    (> 0: ``Mg`` is the previous window's converged estimate, ``gyro_scale_warm_tol``)."""
    K = len(prep.kf)
    raw = prep.info["_gyro_raw"]
    static_raw = prep.info["_static_gyro_raw"]
    steps: list[list[float]] = []
    infos: list[dict[str, Any]] = []
    iterations = 0
    sig_s = np.r_[np.full(3, p.gyro_scale_prior), np.full(n_s - 3, p.gyro_misalignment_prior)]
    sol = built = scale_A = None
    for n_out in range(p.gyro_scale_outer):
        prep.gyro = _corrected(raw, Mg)
        prep.static_gyro = _corrected(static_raw, Mg)
        last = n_out == p.gyro_scale_outer - 1
        n_it = p.max_iterations if last else min(p.max_iterations, p.gyro_scale_inner_iterations)
        # a solve that another outer solve follows need not reach the final tolerance; one that ends the loop
        # (δ below gyro_scale_tol) continues on the same graph to it
        tol = p.bias_tol_rad_s if last else p.bias_tol_rad_s * p.early_bias_tol_factor
        sol, built, _, scale_A = _solve_stage(
            prep, p, values, bias, st, timings, f"2{tag}s{n_out}", bar, scale=(Mg, sig_s), max_iterations=n_it,
            bias_tol=tol,
        )  # fmt: skip
        d = sol.values.atVector(S(0))
        capped = not sol.converged and sol.iterations >= n_it < p.max_iterations
        ends = last or scale_A is None or (np.max(np.abs(d)) < max(p.gyro_scale_tol, warm_tol) and not capped)
        if ends and tol > p.bias_tol_rad_s and sol.converged:
            sol = _continue(sol, built, prep, p, timings, f"2{tag}s{n_out}c", bar)
        infos.append(_stage_info(sol, st))
        iterations += sol.iterations
        values = sol.values
        d = values.atVector(S(0))
        steps.append(d.tolist())
        if ends or scale_A is None:
            break
        # absorb δ into the matrix: true bias b' = B − A δ (b' = M⁻¹ b to first order, unchanged)
        bias = _biases(values, K)
        bias[:, 3:] -= np.einsum("kij,j->ki", scale_A, d)
        bias[:, :3] -= np.einsum("kij,j->ki", prep.info["_scale_C"], d)
        Mg = Mg @ (np.eye(3) + gyro_matrix(d))
        values = _with_bias(values, bias)
    return _Loop(sol, built, values, Mg, scale_A, prep.info.get("_scale_C"), steps, infos, iterations)


def _continue(
    sol: Any, built: Any, prep: Prepared, p: SmootherParams, timings: dict[str, Any], label: str, bar: Any
) -> Any:
    """Gauss–Newton on the same graph from ``sol`` (stopped at a looser tolerance) to ``p.bias_tol_rad_s``; the
    two runs' records merged (iterations, line steps, initial error of the first)."""
    more = gauss_newton(
        built,
        sol.values,
        built.ordering,
        len(prep.kf),
        max(1, p.max_iterations - sol.iterations),
        p.bias_tol_rad_s,
        tick=lambda: bar.update(1),
        predictive_stop=p.predictive_stop,
    )
    timings[f"iterations_{label}"] = more.iter_times_s
    for part, sec in more.split_s.items():
        timings[f"gn_{part}_{label}"] = sec
    return dataclasses.replace(
        more,
        iterations=sol.iterations + more.iterations,
        initial_error=sol.initial_error,
        used_qr=sol.used_qr or more.used_qr,
        iter_times_s=sol.iter_times_s + more.iter_times_s,
        line_steps=sol.line_steps + more.line_steps,
        bayes_net=more.bayes_net if more.bayes_net is not None else sol.bayes_net,
    )


def _absorbed(res: _Loop, K: int) -> tuple[gtsam.Values, np.ndarray, np.ndarray]:
    """The loop's last δ absorbed: (values with the true biases B − [C; A] δ, those biases (K, 6), the gyro matrix
    M (I + D(δ)))."""
    d = res.values.atVector(S(0))
    b = _biases(res.values, K)
    if res.scale_A is not None:
        b[:, 3:] -= np.einsum("kij,j->ki", res.scale_A, d)
    if res.scale_C is not None:
        b[:, :3] -= np.einsum("kij,j->ki", res.scale_C, d)
    return _with_bias(res.values, b), b, res.Mg @ (np.eye(3) + gyro_matrix(d))


def _s_covariance(sol: Any) -> np.ndarray | None:
    """Cov(S(0)) (n_s, n_s) from the last elimination (S is eliminated last: its conditional is R S = d, so the
    marginal is (RᵀR)⁻¹), or None without one."""
    bn = sol.bayes_net
    if bn is None or bn.size() == 0:
        return None
    R = np.asarray(bn.at(bn.size() - 1).R())
    return np.linalg.inv(R.T @ R)


def _misalignment_test(
    rec: Recording,
    prep: Prepared,
    p: SmootherParams,
    res_off: _Loop,
    st: _Stage,
    timings: dict[str, Any],
    bar: Any,
    with_h: bool,
    diag: dict[str, Any],
) -> _Loop:
    """``gyro_misalignment='auto'``: is the symmetric misalignment m (xy, xz, yz) in this log? From the converged
    scale-only loop, warm-started, the symmetric loop (n_s = 6); its Wald statistic W = m̂ᵀ Cov(m̂)⁻¹ m̂ / c
    (c = χ²/dof, the variance of unit weight: the model's sigmas are ~3× the simulator's noise, c ≈ 0.1, and
    ~1 on real walks) is χ²₃ if the symmetric model is right and m = 0. A model that is wrong elsewhere makes
    W large too (the real walks: the fitted m soaks up other errors); that shows as over-confidence, which the
    split halves measure: when W exceeds ``gyro_misalignment_threshold``, each half of ``rec`` is solved alone
    with the symmetric model and W is divided by f² (f = max(1, rms of the halves' mean-bias difference in
    their sigmas), as ``sigma_split_check``). The symmetric solution is kept when W / f² still exceeds the
    threshold, else the scale-only one; ``diagnostics['gyro_misalignment_test']`` has the numbers and the
    unchosen model's keyframe biases."""
    ts = time.perf_counter()
    K = len(prep.kf)
    info: dict[str, Any] = {"threshold": p.gyro_misalignment_threshold}
    if not res_off.sol.converged:
        info.update({"chosen": "off", "reason": "the scale-only solve did not converge"})
        diag["gyro_misalignment_test"] = info
        return res_off
    values, bias, Mg = _absorbed(res_off, K)
    if p.gyro_misalignment_screen > 0:
        # one Gauss–Newton step of the symmetric model from the converged scale-only solution: m̂ and Cov(m̂) to
        # first order (the step's elimination); clearly below the threshold -> 'off' without the loop
        sig6 = np.r_[np.full(3, p.gyro_scale_prior), np.full(3, p.gyro_misalignment_prior)]
        prep.gyro = _corrected(prep.info["_gyro_raw"], Mg)
        prep.static_gyro = _corrected(prep.info["_static_gyro_raw"], Mg)
        sol1, built1, _, _ = _solve_stage(
            prep, p, gtsam.Values(values), bias, st, timings, "2m1", bar, scale=(Mg, sig6), max_iterations=1
        )
        c1 = _chi2_per_dof(built1, sol1.values, sol1.final_error, 6, with_h)
        M1 = Mg @ (np.eye(3) + gyro_matrix(sol1.values.atVector(S(0))))
        m1 = gyro_matrix_params(M1 - np.diag(np.diag(M1)), 6)[3:]
        cov1 = _s_covariance(sol1)
        w1 = float("nan")
        if cov1 is not None and np.isfinite(c1) and c1 > 0:
            w1 = float(m1 @ np.linalg.solve(cov1[3:, 3:], m1)) / c1
        info["wald_one_step"] = w1
        full_step = bool(sol1.line_steps) and sol1.line_steps[-1] == 1.0
        if full_step and np.isfinite(w1) and w1 < p.gyro_misalignment_screen * p.gyro_misalignment_threshold:
            info.update(
                {
                    "chosen": "off",
                    "reason": f"one-step Wald {w1:.2f} below gyro_misalignment_screen × threshold",
                    "wald": float("nan"),
                    "split_factor": float("nan"),
                    "statistic": w1,
                    "misalignment": m1.tolist(),
                    "chi2_per_dof_off": _chi2_per_dof(
                        res_off.built, res_off.values, res_off.sol.final_error, 3, with_h
                    ),
                    "final_error_off": float(res_off.sol.final_error),
                }
            )
            diag["gyro_misalignment_test"] = info
            timings["misalignment_test"] = time.perf_counter() - ts
            # the loop's gyro input (prep.gyro) must be the scale-only model's again for the marginals' C/A
            prep.gyro = _corrected(prep.info["_gyro_raw"], res_off.Mg)
            prep.static_gyro = _corrected(prep.info["_static_gyro_raw"], res_off.Mg)
            return dataclasses.replace(
                res_off,
                stage_info=[*res_off.stage_info, _stage_info(sol1, st)],
                iterations=res_off.iterations + sol1.iterations,
            )
    res_sym = _gyro_matrix_loop(prep, p, values, bias, st, Mg, 6, timings, bar, "m")
    c_off = _chi2_per_dof(res_off.built, res_off.values, res_off.sol.final_error, 3, with_h)
    c_sym = _chi2_per_dof(res_sym.built, res_sym.values, res_sym.sol.final_error, 6, with_h)
    _, _, M_sym = _absorbed(res_sym, K)
    m = gyro_matrix_params(M_sym - np.diag(np.diag(M_sym)), 6)[3:]
    cov = _s_covariance(res_sym.sol)
    wald = float("nan")
    sig_m = [float("nan")] * 3
    if cov is not None and np.isfinite(c_sym) and c_sym > 0:
        cm = cov[3:, 3:]
        sig_m = np.sqrt(np.diag(cm)).tolist()
        wald = float(m @ np.linalg.solve(cm, m)) / c_sym
    f = float("nan")
    reason = ""
    take = bool(res_sym.sol.converged and np.isfinite(wald) and wald > p.gyro_misalignment_threshold)
    if not res_sym.sol.converged:
        reason = "the symmetric solve did not converge"
    elif take:
        split = _split_factor(rec, dataclasses.replace(p, gyro_misalignment="symmetric", sigma_split_check=False))
        if split is None:
            take, reason = False, "too short to split (below 2 × sigma_split_min_s) or a half failed"
        else:
            f = split
            take = wald / f**2 > p.gyro_misalignment_threshold
    chosen, other = (res_sym, res_off) if take else (res_off, res_sym)
    _, b_other, M_other = _absorbed(other, K)
    b_other_meas = b_other[:, 3:] @ M_other.T  # in the measured gyro's units, as Reference.bias
    info.update(
        {
            "chosen": "symmetric" if take else "off",
            "reason": reason,
            "wald": wald,
            "split_factor": f,
            "statistic": wald / f**2 if np.isfinite(f) else wald,
            "misalignment": m.tolist(),
            "misalignment_sigma": sig_m,
            "chi2_per_dof_off": c_off,
            "chi2_per_dof_symmetric": c_sym,
            # the two loops' final costs; not a likelihood ratio: each outer solve re-preintegrates, so the cost
            # is not one function (measured: the symmetric cost exceeds the scale-only one on 5 of 36 sims)
            "final_error_off": float(res_off.sol.final_error),
            "final_error_symmetric": float(res_sym.sol.final_error),
            "unchosen_mean_bias_rad_s": b_other_meas.mean(axis=0).tolist(),
            "unchosen_bias_rad_s": b_other_meas.tolist(),
        }
    )
    diag["gyro_misalignment_test"] = info
    timings["misalignment_test"] = time.perf_counter() - ts
    return dataclasses.replace(
        chosen,
        stage_info=res_off.stage_info + res_sym.stage_info,
        iterations=res_off.iterations + res_sym.iterations,
    )


def _split_halves(rec: Recording, p: SmootherParams) -> tuple[np.ndarray, float, list[str]] | str:
    """Split-half consistency of the model ``p`` on ``rec`` (time offsets already applied): each half solved
    alone; returns (z (3,), f, the halves' statuses) with z = (b̄₁ − b̄₂) / √(σ̄₁² + σ̄₂²) per axis (mean bias
    and mean sigma of each half) and f = max(1, rms(z)), or why not (too short, a half could not be solved or
    failed; a half that did not converge still counts: its bias is an estimate)."""
    if rec.duration_s < 2 * p.sigma_split_min_s:
        return "shorter than 2 × sigma_split_min_s"
    mid = (rec.t0_ns + rec.t1_ns) // 2
    halves = []
    try:
        for a, b in ((rec.t0_ns, mid), (mid, rec.t1_ns + 1)):
            halves.append(_smooth_window(rec.slice(a, b), p, False, {}))
    except SmootherError as e:
        return f"a half could not be solved: {e}"
    if any(h.status == "failed" for h in halves):
        return "a half failed"
    d = halves[0].bias.mean(axis=0) - halves[1].bias.mean(axis=0)
    sd = np.sqrt(np.nanmean(halves[0].sigma, axis=0) ** 2 + np.nanmean(halves[1].sigma, axis=0) ** 2)
    z = d / sd
    return z, max(1.0, float(np.sqrt(np.mean(z**2)))), [h.status for h in halves]


def _split_factor(rec: Recording, p: SmootherParams) -> float | None:
    """The misalignment test's over-confidence factor f of the model ``p`` (:func:`_split_halves`, in the model's
    own sigma units: no unit-weight scaling); None when the halves cannot say."""
    res = _split_halves(rec, dataclasses.replace(p, sigma_unit_weight=False, sigma_residual_correlation="off"))
    return None if isinstance(res, str) else res[1]


def _smooth_window(
    rec: Recording, p: SmootherParams, progress: bool, diag: dict[str, Any], gyro_matrix0: np.ndarray | None = None
) -> Reference:
    """One window. ``gyro_matrix0`` (3, 3): where the joint gyro-matrix estimate starts (the previous window's
    estimate: the outer loop then needs fewer re-preintegrations; identity when None)."""
    timings: dict[str, Any] = {}
    t0 = time.perf_counter()
    prep, q_init, cons = _prepare(rec, p)
    K = len(prep.kf)
    prep.info["_gyro_raw"] = prep.gyro
    prep.info["_static_gyro_raw"] = prep.static_gyro.copy()
    timings["prepare"] = time.perf_counter() - t0
    n_solves = 1 + (p.gyro_scale_outer if p.estimate_gyro_scale else 1)
    bar = tqdm(
        total=n_solves * (K + p.max_iterations) + K, disable=not progress, desc="smoother", unit="step", leave=False
    )
    values = _initial_values(prep, q_init)
    sigma_v = p.velocity_sigma_m_s if p.velocity_sigma_m_s > 0 else 2.0
    speed_pp = p.pseudo_position_speed_m_s if p.pseudo_position_speed_m_s > 0 else 2.0
    stage_info: list[dict[str, Any]] = []
    iterations = 0
    bias = np.zeros((K, 6))
    st = _Stage(1, sigma_v, speed_pp, float("inf"))
    bar.set_description("smoother stage 1")
    # stage 1 is always followed by stage 2's solves: it need not reach the final tolerance
    tol1 = p.bias_tol_rad_s * p.early_bias_tol_factor
    sol, built, _, _ = _solve_stage(prep, p, values, bias, st, timings, "1", bar, bias_tol=tol1)
    stage_info.append(_stage_info(sol, st))
    iterations += sol.iterations
    values = sol.values
    ts = time.perf_counter()
    travel = _travel_direction(prep, values, K)
    diag["travel_direction"] = travel.as_dict()
    if p.mag_join_periods and p.mag and len(prep.mag_z):
        _join_fields(prep, values, p, diag)
    timings["travel_direction"] = time.perf_counter() - ts
    # stage 2: tune the pedestrian pseudo-observations from the stage-1 trajectory, warm start, mag loss
    clip_frac = float(prep.info["_sat_cs"][-1]) / max(len(prep.t_s), 1)
    hz_speed = p.velocity_speed_axes == "horizontal" or (
        p.velocity_speed_axes == "auto" and clip_frac >= p.velocity_clip_fraction
    )
    diag["velocity_speed_axes"] = {"horizontal": hz_speed, "clipped_fraction": clip_frac}
    speed1 = max(0.5, _rms_speed(values, K, hz_speed))  # stage 1's RMS speed (m/s)
    st = _Stage(
        2,
        p.velocity_sigma_m_s if p.velocity_sigma_m_s > 0 else speed1,
        p.pseudo_position_speed_m_s if p.pseudo_position_speed_m_s > 0 else speed1,
        max(p.pseudo_position_min_extent_m, p.pseudo_position_extent_factor * _rms_extent(values, K))
        if p.pseudo_position_extent_factor > 0
        else float("inf"),
        _horizontal_factor(p, travel),
    )
    diag["velocity_horizontal_factor"] = st.h_factor
    if p.velocity_auto_displacement and isinstance(p.velocity_horizontal_factor, str) and st.h_factor > 1.0:
        # a straight walk: stage 1's trajectory (under the tight prior) understates the speed and the extent
        # that size the displacement bounds; loosen them by the same factor
        st = dataclasses.replace(st, speed_pp=st.speed_pp * st.h_factor, extent=st.extent * st.h_factor)
    if (
        p.velocity_straight == "off"
        and p.velocity_model == "prior"
        and isinstance(p.velocity_horizontal_factor, str)
        and st.h_factor > 1.0
    ):
        st = dataclasses.replace(st, velocity_prior=False)
    diag["velocity_prior_stage2"] = st.velocity_prior
    if p.velocity_model == "gauss_markov" and st.h_factor > 1.0 and np.isfinite(travel.integral_s):
        st = dataclasses.replace(st, gm=(travel.integral_s, p.velocity_gm_sigma_factor * st.sigma_v, st.sigma_v))
    gyro_scale = None
    gyro_mis = None
    # current gyro matrix I + E (measured = (I + E) ω + b)
    Mg = np.eye(3) if gyro_matrix0 is None else np.array(gyro_matrix0, dtype=np.float64)
    if p.gyro_misalignment == "auto":
        Mg = np.diag(np.diag(Mg))  # the test starts from the scale-only model: no fixed off-diagonals
    bar.set_description("smoother stage 2")
    bias = _biases(values, K)
    scale_A = None
    rejoin = p.mag_join_periods and p.mag and len(prep.mag_z) and "_period_group" in prep.info
    if not p.estimate_gyro_scale:
        sol, built, _, _ = _solve_stage(prep, p, values, bias, st, timings, "2", bar)
        stage_info.append(_stage_info(sol, st))
        iterations += sol.iterations
        values = sol.values
        for n_pass in range(1, p.mag_join_passes if rejoin else 1):
            if not _rejoin(prep, values, p, diag):
                break
            sol, built, _, _ = _solve_stage(prep, p, values, _biases(values, K), st, timings, f"2j{n_pass}", bar)
            stage_info.append(_stage_info(sol, st))
            iterations += sol.iterations
            values = sol.values
    else:
        # outer loop: gyro corrected by the current matrix M0 = I + E0, re-preintegrated; S(0) = δ with
        # I + E = M0 (I + D(δ)) linearised like the bias; B(i) is the effective bias b + A_i δ
        with_h = bool(p.mag and len(prep.mag_z) and p.hard_iron == "estimate")
        first = "off" if p.gyro_misalignment == "auto" else p.gyro_misalignment
        # a window that starts from the previous window's converged matrix may stop at the looser warm tolerance
        warm_tol = p.gyro_scale_warm_tol if gyro_matrix0 is not None else 0.0
        res = _gyro_matrix_loop(
            prep, p, values, bias, st, Mg, GYRO_MATRIX_PARAMS[first], timings, bar, "", warm_tol=warm_tol
        )
        if p.gyro_misalignment == "auto":
            res = _misalignment_test(rec, prep, p, res, st, timings, bar, with_h, diag)
        for n_pass in range(1, p.mag_join_passes if rejoin else 1):
            if not _rejoin(prep, res.values, p, diag):
                break
            v_j, b_j, M_j = _absorbed(res, K)
            n_s = len(res.values.atVector(S(0)))
            more = _gyro_matrix_loop(prep, p, v_j, b_j, st, M_j, n_s, timings, bar, f"j{n_pass}")
            res = dataclasses.replace(
                more, stage_info=res.stage_info + more.stage_info, iterations=res.iterations + more.iterations
            )
        stage_info += res.stage_info
        iterations += res.iterations
        sol, built, values, Mg, scale_A = res.sol, res.built, res.values, res.Mg, res.scale_A
        prep.info["_scale_C"] = res.scale_C
        diag["gyro_scale_steps"] = res.steps
        # the outer loop can end on its iteration cap with δ still large (measured: belt-outdoor z walks to
        # −25 % in steps −8.4 … −2.6 %, and on to −35 % with 15 outer solves); say so rather than hide it
        diag["gyro_scale_converged"] = bool(res.steps) and float(np.max(np.abs(res.steps[-1]))) < p.gyro_scale_tol
    converged = sol.converged
    diag["chi2_per_dof"] = _chi2_per_dof(
        built,
        values,
        sol.final_error,
        0 if scale_A is None else scale_A.shape[2],
        bool(p.mag and len(prep.mag_z) and p.hard_iron == "estimate"),
    )
    # the residuals' time correlation (sigma_residual_correlation), at the solution the marginals linearise at
    diag["residual_correlation"] = residual_correlation(
        built.batch, values, p.residual_correlation_block_s, p.keyframe_hz * p.mag_readings_per_keyframe, p.keyframe_hz
    )
    ts = time.perf_counter()
    bar.set_description("smoother: marginals")
    status = "ok" if converged else "not_converged"
    message = "" if converged else sol.message
    scale_T = scale_A
    if scale_A is not None and p.sigma_measured_bias:
        # the sigma of the reported bias (measured units): its gyro-matrix share is the rate's, not the bias's
        b_true = _biases(values, K)[:, 3:] - np.einsum("kij,j->ki", scale_A, values.atVector(S(0)))
        scale_T = measured_bias_map(scale_A, b_true, scale_A.shape[2])
    c2 = float(diag["chi2_per_dof"])
    v_rw = float(np.sqrt(c2)) if p.sigma_unit_weight and p.sigma_unit_weight_rw == "all" and 0 < c2 < 1 else 1.0
    try:
        bn = sol.bayes_net if sol.converged else None  # the last elimination: one fewer
        if v_rw < 1.0:  # the unit weight rescales the readings, not the bias random walk (smoother.unit_weight)
            bn = rw_unscaled_bayes_net(built, values, K, v_rw, built.ordering, sol.linear if sol.converged else None)
        diag["sigma_unit_weight_rw_links"] = v_rw
        cov, cov_s = bias_marginals(
            built,
            values,
            built.ordering,
            K,
            scale_T,
            None if scale_A is None else prep.info.get("_scale_C"),
            bayes_net=bn,
        )
    except RuntimeError as e:
        cov, cov_s = np.full((K, 6), np.nan), None
        status = "failed"
        message = f"marginal covariance failed: {e}"
    if scale_A is not None:
        d = values.atVector(S(0))
        est_b = _biases(values, K)
        est_b[:, 3:] -= np.einsum("kij,j->ki", scale_A, d)
        est_b[:, :3] -= np.einsum("kij,j->ki", prep.info["_scale_C"], d)
        values = _with_bias(values, est_b)
        # report b = M b' with M = M0 (I + D(δ))
        Mg = Mg @ (np.eye(3) + gyro_matrix(d))
        gyro_scale = np.diag(Mg) - 1.0
        diag["gyro_matrix"] = Mg.tolist()
        if len(d) > 3:
            gyro_mis = Mg - np.diag(np.diag(Mg))
        if cov_s is not None:
            sd = np.sqrt(np.diag(cov_s))
            diag["gyro_scale_sigma"] = (sd[:3] * np.diag(Mg)).tolist()
            if len(d) > 3:
                diag["gyro_misalignment_sigma"] = sd[3:].tolist()
    timings["marginals"] = time.perf_counter() - ts
    bar.update(K)
    bar.close()
    est = _biases(values, K)
    t_kf = prep.info["_t_ns"][prep.kf]
    table = empty_table()
    data: dict[str, Any] = {T_NS: t_kf.astype(np.int64)}
    b_meas = est[:, 3:] @ Mg.T  # the bias in the measured gyro's units (Mg = I without a scale estimate)
    unit = np.diag(Mg)  # sigma: scaled by the diagonal (the off-diagonals' share is ~0.2 % of it)
    for j, c in enumerate(BIAS):
        data[c] = b_meas[:, j]
    # a-posteriori variance of unit weight (sigma_unit_weight): the model's noise rescaled to this log's residuals
    c2 = float(diag["chi2_per_dof"])
    vuw = float(np.sqrt(c2)) if p.sigma_unit_weight and np.isfinite(c2) and c2 > 0 else 1.0
    diag["sigma_unit_weight_factor"] = vuw
    # the gyro-bias sigma × √c of the residuals' time correlation (sigma_residual_correlation)
    rc = diag["residual_correlation"]
    rcf = 1.0
    if p.sigma_residual_correlation != "off":
        rcf = float(np.sqrt(rc["mag"] if p.sigma_residual_correlation == "mag" else max(rc["mag"], rc["gravity"])))
    rc["applied_factor"] = rcf
    with np.errstate(invalid="ignore"):
        for j, c in enumerate(SIGMA):
            data[c] = np.sqrt(cov[:, 3 + j]) * unit[j] * vuw * rcf
        for j, c in enumerate(ACCEL_BIAS):
            data[c] = est[:, j]
        for j, c in enumerate(ACCEL_SIGMA):
            data[c] = np.sqrt(cov[:, j]) * vuw
    table = pd.DataFrame(data, columns=list(table.columns))
    rows = list(cons.itertuples(index=False, name=None))
    rows = [r for r in rows if r[2] != "mag"]
    for kind in ("gravity", "pseudo_position", "mag"):
        rows += _intervals_from_mask(t_kf, built.kinds_active[kind], kind)
    constraints = (
        pd.DataFrame(rows, columns=[START_NS, END_NS, "kind"]).sort_values([START_NS, "kind"], ignore_index=True)
        if rows
        else empty_constraints()
    )
    info = {k: v for k, v in prep.info.items() if not k.startswith("_")}
    if p.mag and len(prep.mag_z) and p.hard_iron == "estimate":
        info["hard_iron_uT"] = values.atPoint3(H(0)).tolist()
    diag.update(
        {
            "iterations": iterations,
            "stages": stage_info,
            "initial_error": stage_info[0]["initial_error"],
            "final_error": stage_info[-1]["final_error"],
            "factor_counts": built.counts,
            "n_keyframes": K,
            "n_qsmf_periods": len(built.periods),
            "timings_s": timings,
            "inputs": info,
            "n_gravity_levels": np.bincount(prep.grav_level[prep.grav_level >= 0].astype(int), minlength=3).tolist(),
        }
    )
    if status == "ok" and not np.isfinite(table[list(SIGMA)].to_numpy()).all():
        status, message = "failed", "non-finite marginal sigma"
    return Reference(
        table=table,
        status=status,
        message=message,
        gyro_scale=gyro_scale,
        constraints=constraints,
        diagnostics=diag,
        gyro_misalignment=gyro_mis,
    )
