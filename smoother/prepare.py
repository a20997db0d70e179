"""Step 1 of the pipeline, preparing a window: the gyro-timed IMU samples, keyframes at ``keyframe_hz`` (split at
gaps), the detectors (quasi-static periods, QSMF periods, acceleration level), the hard-iron sphere fit, the
complementary-filter initial attitude and the stride period; and, before every solve, the inputs that depend on
the current bias (:func:`refresh`: stride-mean specific force, the magnetometer readings' rotations).
"""

from __future__ import annotations

import warnings
from typing import Any

import gtsam
import numpy as np
import pandas as pd
from gtsam.symbol_shorthand import B, V, X

from imu.align import imu_samples
from imu.columns import END_NS, START_NS
from imu.errors import ImuError
from imu.recording import Recording
from imu.rotations import quat_to_dcm
from smoother.batch import zero_biases
from smoother.errors import SmootherError
from smoother.gravity import refresh_gravity
from smoother.inputs import Prepared
from smoother.kinematics import complementary_attitude, dcm, integrate_gyro, sphere_fit, stride_period
from smoother.magnetometer import SPHERE_FIT_MIN_CONDITIONING, refresh_readings
from smoother.params import SmootherParams
from smoother.reference import empty_constraints
from smoother.velocity import DirectionCorrelation, travel_direction_correlation

#: Time constant of the complementary filter that initialises the attitude (s): a few strides, so that the
#: accelerometer's walking accelerations average out while the gyro bias (up to a few deg/s) tilts it little.
INITIAL_TAU_S = 2.0
#: The travel-direction statistic is computed on the attitude resampled to about this interval (s).
TRAVEL_DIRECTION_STEP_S = 0.02


def keyframes(t_s: np.ndarray, seg_start: np.ndarray, hz: float) -> tuple[np.ndarray, np.ndarray]:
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


def at_full_scale(gyro_rad_s: np.ndarray, accel_m_s2: np.ndarray, p: SmootherParams) -> np.ndarray:
    """(N,) bool: a sample with an axis at or beyond the sensor's full scale (``p.sensor.gyro_range_rad_s`` /
    ``accel_range_m_s2``; nan or inf: never), for logs whose reader does not flag clipping."""
    with np.errstate(invalid="ignore"):
        g = (np.abs(gyro_rad_s) >= p.sensor.gyro_range_rad_s).any(axis=1)
        a = (np.abs(accel_m_s2) >= p.sensor.accel_range_m_s2).any(axis=1)
    return np.asarray(g | a)


def _static_intervals(
    rec: Recording, p: SmootherParams, t_ns: np.ndarray, kf: np.ndarray, seg: np.ndarray, gyro: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int, str]]]:
    """The keyframe intervals inside a quasi-static period (:func:`imu.detect.quasi_static`): (K,) bool, their mean
    gyro (K, 3), their sample counts (K,), and the periods as constraint rows."""
    from imu.detect import quasi_static

    K = len(kf)
    static = np.zeros(K, bool)
    static_gyro = np.zeros((K, 3))
    static_n = np.zeros(K)
    qs_rows: list[tuple[int, int, str]] = []
    if p.uses("zero_rate"):
        qs = quasi_static(rec)
        for a, b in zip(qs[START_NS].to_numpy(), qs[END_NS].to_numpy()):
            i0, i1 = np.searchsorted(t_ns, [a, b])
            for i in range(K - 1):
                if kf[i] >= i0 and kf[i + 1] <= i1 and seg[i] == seg[i + 1]:
                    static[i] = True
                    static_gyro[i] = gyro[kf[i] : kf[i + 1]].mean(axis=0)
                    static_n[i] = kf[i + 1] - kf[i]
            qs_rows.append((int(a), int(b), "zero_rate"))
    return static, static_gyro, static_n, qs_rows


def prepare(rec: Recording, p: SmootherParams) -> tuple[Prepared, np.ndarray, pd.DataFrame]:
    """Sample-rate inputs, keyframes, detectors; returns (prepared, initial q_nb at samples, constraint rows)."""
    from imu.detect import AccelLevelParams, accel_level, qsmf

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
    kf, seg = keyframes(t, np.asarray(seg_start), p.keyframe_hz)
    K = len(kf)
    gyro = np.asarray(s.gyro_rad_s, dtype=np.float64)
    acc = np.asarray(s.accel_m_s2, dtype=np.float64)

    # hard iron and mag readings on the gyro clock
    h0 = np.zeros(3)
    mag_at = None
    info: dict[str, Any] = {}
    if rec.mag is not None and p.uses("mag"):
        h0, radius, cond = sphere_fit(rec.mag.values)
        if not (cond > SPHERE_FIT_MIN_CONDITIONING and np.isfinite(radius)):
            h0 = np.zeros(3)
        info["hard_iron_sphere_uT"] = h0.tolist()
        info["hard_iron_sphere_conditioning"] = float(cond)
        mag_at = rec.mag.interp(t_ns) - h0

    # initial attitude (complementary filter, bias 0)
    q_init = complementary_attitude(gyro, dt, acc, mag_at, tau_s=INITIAL_TAU_S)

    # stride cadence -> gravity window (one stride)
    stride_s, ac_peak = stride_period(t, acc)
    win = stride_s
    info["stride_period_s"] = float(stride_s)
    info["stride_autocorr"] = float(ac_peak)
    info["gravity_window_s"] = float(win)

    # quasi-static periods
    static, static_gyro, static_n, qs_rows = _static_intervals(rec, p, t_ns, kf, seg, gyro)
    # per-sample gyro noise variance (for zero-rate sigma): from the density and the rate
    rate = 1.0 / max(float(np.median(dt[dt > 0])), 1e-9)
    gyro_var = p.gyro_noise_density**2 * rate

    # saturation: the readers' flags, and any sample at the sensor's full scale (nan = unknown: none)
    sat = s.accel_saturated | s.gyro_saturated | at_full_scale(gyro, acc, p)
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
    if rec.mag is not None and p.uses("mag"):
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


def refresh(prep: Prepared, p: SmootherParams, bias_kf: np.ndarray) -> None:
    """Recompute the bias-dependent parts (stride-mean specific force, mag readings' rotations) with the gyro
    corrected by the keyframe biases ``bias_kf`` (K, 3)."""
    n = len(prep.t_s)
    K = len(prep.kf)
    idx = np.clip(np.searchsorted(prep.kf, np.arange(n), side="right") - 1, 0, K - 1)
    q = refresh_gravity(prep, prep.gyro - bias_kf[idx])
    prep.info["_q_refresh"] = q  # the attitude of these rates, reused by scale_to_bias in the same solve
    refresh_readings(prep, q, p.keyframe_hz)


def zero_bias_values(K: int) -> gtsam.Values:
    """A Values with B(0..K−1) = ConstantBias() (pybind11's overload resolution makes ``Values.insert`` of a
    ConstantBias ~70–100 µs a call; extracting from a cached Values (:func:`smoother.batch.zero_biases`) is
    ~0.5 µs a key)."""
    return zero_biases(K).extract([int(B(i)) for i in range(K)])


def initial_values(prep: Prepared, q_init: np.ndarray) -> gtsam.Values:
    v = zero_bias_values(len(prep.kf))
    Rs = quat_to_dcm(q_init[prep.kf])  # (K, 3, 3) at once: quat_to_dcm costs ~0.2 ms a call
    for i in range(len(prep.kf)):
        v.insert(X(i), gtsam.Pose3(gtsam.Rot3(Rs[i]), np.zeros(3)))
        v.insert(V(i), np.zeros(3))
    return v


def biases(values: gtsam.Values, K: int) -> np.ndarray:
    """B(0..K−1) (K, 6) [accel, gyro] in bulk (ConstantBias's local coordinates about zero are its vector)."""
    if K == 0:
        return np.empty((0, 6))
    keys = [int(B(i)) for i in range(K)]
    return np.asarray(zero_bias_values(K).localCoordinates(values.extract(keys)).vector(keys)).reshape(K, 6)


def travel_direction(prep: Prepared, values: gtsam.Values, K: int) -> DirectionCorrelation:
    """Travel-direction correlation time (:func:`smoother.velocity.travel_direction_correlation`) of the
    stage-1 solution: the gyro corrected by the stage-1 biases, integrated at ~50 Hz samples and anchored on each
    keyframe's attitude X(i) (R_nb(t) = R_X(i) R_q(t_i)ᵀ R_q(t) within interval i: no drift across keyframes)."""
    n = len(prep.t_s)
    idx = np.clip(np.searchsorted(prep.kf, np.arange(n), side="right") - 1, 0, K - 1)
    q = integrate_gyro(prep.gyro - biases(values, K)[idx, 3:], prep.dt_s)
    dt_med = float(np.median(prep.dt_s[prep.dt_s > 0])) if np.any(prep.dt_s > 0) else 0.02
    sel = np.arange(0, n, max(1, round(TRAVEL_DIRECTION_STEP_S / dt_med)))
    Rx = gtsam.utilities.extractPose3(values)[:K, :9].reshape(K, 3, 3)
    C = Rx @ dcm(q[prep.kf]).transpose(0, 2, 1)  # R_X(i) R_q(t_i)ᵀ
    R = C[idx[sel]] @ dcm(q[sel])
    return travel_direction_correlation(prep.t_s[sel], R, float(prep.info["_win"]))
