"""Time correlation of a solution's magnetometer and gravity residuals (the effective number of readings).

The factors treat each reading's error as white; the real walks' magnetometer error (the field's dynamic error,
the phone's swing) is correlated over seconds, so N readings carry fewer than N readings' information. The
batch-means factor of the whitened, robust-weighted residuals in time order (:mod:`imu.correlation`, as the
EKF does for its innovations),

    c = mean over blocks of |Σ_block e|² / (B · mean |e|²)   (≥ 1; ≈ 1 for white residuals),

pooled over the QSMF fields (each field's readings a sequence of their own: the field variable absorbs their
mean), is the factor by which the per-reading variance is understated. ``smoother.smooth`` reports it in
``diagnostics['residual_correlation']`` and scales the gyro-bias sigma by √c of the larger of the magnetometer's
and the gravity factors' c (:mod:`smoother.sigma`).
"""

from __future__ import annotations

from typing import Any

import gtsam
import numpy as np

from imu.correlation import batch_means_factor

__all__ = ["block_factor", "residual_correlation"]


def block_factor(e: np.ndarray, groups: np.ndarray, block: int) -> tuple[float, int]:
    """Pooled batch-means factor of residuals ``e`` (n, m) in time order, each group (``groups`` (n,) int) its
    own sequence (:func:`imu.correlation.batch_means_factor`). Returns (factor ≥ 1, the readings used)."""
    return batch_means_factor(e, groups, block)


def residual_correlation(batch: Any, values: gtsam.Values, block_s: float, readings_hz: float, kf_hz: float) -> dict:
    """The magnetometer's and the gravity factors' residual correlation factors at ``values``.

    ``batch``: the graph's ``smoother.batch.CustomBatch``; ``block_s``: block length (s); ``readings_hz``: the
    magnetometer readings per second in the graph; ``kf_hz``: keyframes per second (one gravity row each).
    Returns {'block_s', 'mag', 'mag_n', 'gravity', 'gravity_n'} (factors ≥ 1, 1.0 where there are too few)."""
    out: dict[str, Any] = {"block_s": float(block_s), "mag": 1.0, "mag_n": 0, "gravity": 1.0, "gravity_n": 0}
    n = 0 if batch is None else batch._n_kf()
    if n == 0:
        return out
    R, _ = batch._poses(values, n)
    if len(batch.mag_kf):
        e = -batch._mag(values, R, True)[4]  # whitened, robust-weighted residual (L, 3)
        order = np.argsort(batch.mag_kf, kind="stable")
        c, used = block_factor(e[order], batch.mag_period[order], max(2, round(block_s * readings_hz)))
        out.update(mag=c, mag_n=used)
    if len(batch.grav_kf):
        e = -batch._gravity(values, R, True)[3]
        kf = batch.grav_kf
        # a gap in the gravity rows (no stride mean) starts a new sequence
        seq = np.cumsum(np.r_[True, np.diff(kf) > 1])
        c, used = block_factor(e, seq, max(2, round(block_s * kf_hz)))
        out.update(gravity=c, gravity_n=used)
    return out
