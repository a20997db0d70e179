"""Factor family 4: the magnetometer in quasi-static field periods (QSMF, :func:`imu.detect.qsmf`) — each
reading, rotated to n by its keyframe's attitude and its gyro-integrated rotation from that keyframe, hard
iron removed, equals its period's field ``M(k)``; one hard-iron offset ``H(0)`` in b for the log.

Readings: :data:`MAG_PER_S` a second, placed through the gyro (each matched to the nearest reading). After stage
1, time-adjacent periods whose fields agree share one field variable (:mod:`smoother.fields`); after stage 2
the periods are joined once more with stage 2's attitude (:func:`rejoin`).
"""

from __future__ import annotations

from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import H, M

from imu.rotations import quat_to_dcm
from smoother.fields import join_periods
from smoother.inputs import GraphParts, Prepared

#: Magnetometer factors per second of log (placed through the gyro, max(1, round(MAG_PER_S / keyframe_hz)) per
#: keyframe interval): a 50 Hz magnetometer's readings are correlated over a stride, so more add cost, not
#: information; the residual correlation in the sigma (:mod:`smoother.residual_correlation`) accounts for it.
MAG_PER_S = 4.0
#: Robust loss of the magnetometer factors in stage 1 (cold start: convex Huber) and from stage 2 on (warm start:
#: Cauchy, which lets go of readings in a field the QSMF detector mistook; REAL-DATA-NOTES pitfall 5).
MAG_LOSS_STAGE1 = "huber"
MAG_LOSS = "cauchy"
#: Threshold of those losses, in sigmas.
MAG_LOSS_K = 3.0
#: 1-sigma of the hard-iron prior around the sphere fit (µT): a phone's uncompensated hard iron is tens of µT.
HARD_IRON_PRIOR_UT = 20.0
#: The sphere fit of the readings is the hard-iron start only where its conditioning (smallest / largest
#: singular value of the fit's design) is above this, i.e. the log rotated the phone enough; else 0.
SPHERE_FIT_MIN_CONDITIONING = 0.15
#: A query sample uses its nearest magnetometer reading only within this time (s; a 20 Hz magnetometer's
#: interval).
READING_MATCH_S = 0.05
#: A field variable needs at least this many readings (one reading only determines its own field).
MIN_READINGS_PER_FIELD = 3


def readings_per_keyframe(keyframe_hz: float) -> int:
    """Magnetometer factors per keyframe interval: :data:`MAG_PER_S` a second at any keyframe rate."""
    return max(1, round(MAG_PER_S / keyframe_hz))


def refresh_readings(prep: Prepared, q: np.ndarray, keyframe_hz: float) -> None:
    """Select the graph's readings (``prep.mag_*``) in QSMF periods and their rotations from their keyframe with
    the attitude ``q`` (N, 4) of the current bias-corrected rates."""
    mag = prep.info["_mag"]
    periods = prep.info["_periods"]
    if mag is None or not periods:
        return
    kf = prep.kf
    n = len(prep.t_s)
    t_ns = prep.info["_t_ns"]
    tm = mag.t_ns
    if len(tm) == 0:
        prep.mag_z = np.zeros((0, 3))
        return
    per_start = np.array([a for a, _ in periods], np.int64)
    per_end = np.array([b for _, b in periods], np.int64)
    m = readings_per_keyframe(keyframe_hz)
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
    sel = (np.abs(tl - tq) <= READING_MATCH_S * 1e9) & (pk < len(periods))
    sel[sel] &= per_start[pk[sel]] <= tl[sel]
    L, tl, pk, iq = L[sel], tl[sel], pk[sel], iq[sel]
    raw_pk = pk
    group = prep.info.get("_period_group")
    if group is not None:  # periods joined after stage 1 (smoother.fields) share one field variable
        pk = group[pk]
    ks = np.minimum(np.clip(np.searchsorted(t_ns, tl), kf[iq], kf[iq + 1]), n - 1)
    if len(L):
        Ri = quat_to_dcm(q[kf[iq]])
        Rs = quat_to_dcm(q[ks])
        dR = Ri.transpose(0, 2, 1) @ Rs
        u, c = np.unique(pk, return_counts=True)
        keep = np.isin(pk, u[c >= MIN_READINGS_PER_FIELD])
        prep.mag_z = mag.values[L][keep]
        prep.mag_kf = iq[keep].astype(np.int64)
        prep.mag_dR = dR[keep]
        prep.mag_period = pk[keep].astype(np.int64)
        prep.info["_mag_ks"] = ks[keep].astype(np.int64)  # the reading's sample (its rotation's end)
        prep.info["_mag_raw_period"] = raw_pk[keep].astype(np.int64)  # its detector period (before any join)
    else:
        prep.mag_z = np.zeros((0, 3))


def readings_n(values: gtsam.Values, prep: Prepared, h: np.ndarray) -> np.ndarray:
    """The graph's magnetometer readings (L, 3) µT rotated into n with the current attitudes, hard iron ``h``
    (3,) removed: R_nb(keyframe) ΔR (z − h)."""
    K = int(prep.mag_kf.max()) + 1
    R = gtsam.utilities.extractPose3(values)[:K, :9].reshape(K, 3, 3)  # X(0..K-1): the only Pose3 values
    return (R[prep.mag_kf] @ (prep.mag_dR @ (prep.mag_z - h)[:, :, None]))[:, :, 0]


def _hard_iron(values: gtsam.Values) -> np.ndarray:
    return values.atPoint3(H(0)) if values.exists(H(0)) else np.zeros(3)


def _erase_fields(values: gtsam.Values, prep: Prepared) -> None:
    for k in np.unique(prep.mag_period).tolist():
        if values.exists(M(int(k))):
            values.erase(M(int(k)))


def join_fields(prep: Prepared, values: gtsam.Values, diag: dict[str, Any]) -> None:
    """Join adjacent QSMF periods whose stage-1 fields agree (:mod:`smoother.fields`): from stage 2 on they share
    one field variable (``prep.info['_period_group']``, read by :func:`refresh_readings`); the old field
    variables leave ``values`` (stage 2 inserts the joined ones)."""
    m_n = readings_n(values, prep, _hard_iron(values))
    res = join_periods(prep.info["_periods"], prep.mag_period, m_n, "auto")
    _erase_fields(values, prep)
    prep.info["_period_group"] = res.group
    diag["mag_period_join"] = res.as_dict()


def rejoin(prep: Prepared, values: gtsam.Values, diag: dict[str, Any]) -> bool:
    """The join once more with the attitude of a later solve ``values``: the graph's readings (their detector
    periods, ``prep.info['_mag_raw_period']``) re-joined from scratch. Returns True when the grouping changed:
    then ``prep.info['_period_group']`` is the new one and the old field variables are erased from ``values``;
    else nothing is touched."""
    raw = prep.info.get("_mag_raw_period")
    old = prep.info.get("_period_group")
    if raw is None or old is None or len(raw) != len(prep.mag_z):
        return False
    m_n = readings_n(values, prep, _hard_iron(values))
    res = join_periods(prep.info["_periods"], raw, m_n, "auto")
    diag.setdefault("mag_period_rejoin", []).append(res.as_dict())
    if np.array_equal(res.group, old):
        return False
    _erase_fields(values, prep)
    prep.info["_period_group"] = res.group
    return True


def add_mag_values(values: gtsam.Values, prep: Prepared) -> None:
    """Field variables (mean of the readings rotated to n with the current attitudes) and the hard iron."""
    if not values.exists(H(0)):
        values.insert(H(0), prep.hard_iron0.copy())
    m_n = readings_n(values, prep, values.atPoint3(H(0)))
    for k in np.unique(prep.mag_period).tolist():
        mk = m_n[prep.mag_period == k].mean(axis=0)
        if values.exists(M(int(k))):
            values.update(M(int(k)), mk)
        else:
            values.insert(M(int(k)), mk)


def add_mag_factors(
    parts: GraphParts,
    prep: Prepared,
    sigma_uT: float,
    stage: int,
    mag_rotation: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> list[int]:
    """The magnetometer factors (custom factors, linearised in bulk) and the hard-iron prior; returns the field
    ids. ``mag_rotation`` = (J_b (L, 3, 3), J_S (L, 3, n_s), b_g0 (L, 3)): each reading's rotation from its
    keyframe follows that keyframe's gyro bias and S(0) to first order (:func:`smoother.factors.
    mag_scale_error_func`)."""
    periods = sorted(int(k) for k in np.unique(prep.mag_period))
    parts.batch.update(
        mag_kf=prep.mag_kf.astype(np.int64),
        mag_period=prep.mag_period.astype(np.int64),
        mag_z=np.asarray(prep.mag_z, dtype=np.float64),
        mag_dRt=np.ascontiguousarray(np.swapaxes(prep.mag_dR, 1, 2)),
        mag_sigma=float(sigma_uT),
        mag_loss=MAG_LOSS_STAGE1 if stage == 1 else MAG_LOSS,
        mag_k=float(MAG_LOSS_K),
        with_h=True,
    )
    if mag_rotation is not None:
        parts.batch.update(mag_JB=mag_rotation[0], mag_JS=mag_rotation[1], mag_B0=mag_rotation[2])
    parts.counts["mag"] += len(prep.mag_z)
    parts.active["mag"][prep.mag_kf.astype(np.int64)] = True
    parts.graph.add(
        gtsam.PriorFactorPoint3(H(0), prep.hard_iron0, gtsam.noiseModel.Isotropic.Sigma(3, HARD_IRON_PRIOR_UT))
    )
    parts.counts["prior"] += 1
    return periods
