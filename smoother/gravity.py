"""Factor family 3: gravity direction — the specific force averaged over one stride, in each keyframe's body
frame, points along up; its sigma follows the log's acceleration level (:func:`imu.detect.accel_level`).

The averaging window is one stride, estimated from the log's step cadence (:func:`smoother.kinematics.
stride_period`): over a whole stride a walker's horizontal and vertical accelerations average out. Windows that
cross a gap or come near a clipped sample get no factor (a clipped sample records the range, not the specific
force).
"""

from __future__ import annotations

import numpy as np

from smoother.inputs import GraphParts, Prepared
from smoother.kinematics import integrate_gyro, rotate, rotate_inv, windowed_means

#: 1-sigma of the direction (rad) at acceleration level 0 (near rest) and 1 (ordinary walking); level 2 (strong
#: accelerations) gets no factor. 0.1 rad is the tilt a stride-averaged 1 m/s² residual acceleration makes
#: against 9.8 m/s²; 0.3 rad three times that.
GRAVITY_SIGMA_RAD = (0.1, 0.3)
#: Huber threshold of the gravity factors, in sigmas (the usual 2σ: outlying strides down-weighted linearly).
GRAVITY_HUBER_K = 2.0
#: No gravity factor whose window comes within this many seconds of a clipped sample (about a quarter stride:
#: the impact's ringing either side of the clipped samples).
SATURATION_PAD_S = 0.25


def stride_means(prep: Prepared, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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


def refresh_gravity(prep: Prepared, w: np.ndarray) -> np.ndarray:
    """The gravity inputs at the bias-corrected rates ``w`` (N, 3): ``prep.grav_f`` (stride means) and
    ``prep.grav_level`` (−1 where no factor). Returns the attitude (N, 4) of those rates."""
    n = len(prep.t_s)
    K = len(prep.kf)
    q, fb, i0, i1 = stride_means(prep, w)
    ok = np.isfinite(fb).all(axis=1)
    # drop windows that cross a gap or come near clipping
    sat_cs = prep.info["_sat_cs"]
    rate = 1.0 / max(float(np.median(prep.dt_s[prep.dt_s > 0])), 1e-9)
    pad = round(SATURATION_PAD_S * rate)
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
    return q


def add_gravity_factors(parts: GraphParts, prep: Prepared, g: float, C: np.ndarray | None) -> None:
    """One gravity factor per keyframe at level 0 or 1 (custom factors, linearised in bulk); ``C`` (K, 3, n_s):
    the accelerometer share of the gyro-matrix correction (:func:`smoother.preintegrate.accel_scale_map`)."""
    gsig = np.asarray(GRAVITY_SIGMA_RAD, dtype=np.float64)
    lv = prep.grav_level.astype(np.int64)
    sel = np.flatnonzero(((lv == 0) | (lv == 1)) & np.isfinite(prep.grav_f).all(axis=1))
    parts.batch.update(
        grav_kf=sel, grav_f=prep.grav_f[sel], grav_sigma=g * gsig[lv[sel]], grav_k=float(GRAVITY_HUBER_K)
    )
    if C is not None:
        parts.batch.update(grav_C=np.ascontiguousarray(C[sel]))
    parts.counts["gravity"] += len(sel)
    parts.active["gravity"][sel] = True
