"""Batch forms the filter keeps outside its compiled event functions: the sustained-clipping rule over a whole
log (its input flags; the streaming class applies it sample by sample) and the window statistics of the
innovations whose O(1) running forms the compiled magnetometer update keeps (:mod:`filter.kernel_adapt`:
``_corr_factor``, ``_long_push``, ``_sigma_push``) — their definitions, which the tests compare the running forms
with. The predict and update math itself is written once, in :mod:`filter.events` and its helpers.
"""

from __future__ import annotations

import math

import numpy as np

from imu.correlation import batch_means_factor


def sustained_clipping(t_ns: np.ndarray, saturated: np.ndarray, window_s: float, min_fraction: float
                       ) -> np.ndarray:
    """Clipped accelerometer samples within sustained clipping (N,) bool — causal.

    Sample k counts when it is clipped and at least ``min_fraction`` of the accelerometer samples with time in
    (t_k − ``window_s``, t_k] are clipped (integer-ns window; ``min_fraction`` 0 = every clipped sample). The
    streaming EKF computes the same flag sample by sample (:meth:`filter.GyroCalibrationEKF.step_accel`).
    """
    t = np.asarray(t_ns, np.int64)
    sat = np.asarray(saturated, bool)
    if len(t) == 0:
        return np.zeros(0, bool)
    w_ns = round(window_s * 1e9)
    first = np.searchsorted(t, t - w_ns, side="right")
    csum = np.concatenate([[0], np.cumsum(sat, dtype=np.int64)])
    idx = np.arange(len(t))
    n_all = idx + 1 - first
    n_sat = csum[idx + 1] - csum[first]
    return sat & (n_sat >= min_fraction * n_all)


def innovation_correlation_factor(u: np.ndarray, block: int) -> float:
    """Batch-means factor of a sequence of standardised innovations ``u`` (n, m) in time order (m ≤ 3; each row
    ν / √diag S of one update): mean over the n − block + 1 overlapping blocks of |Σ_block u|², divided by
    block · mean |u|², at least 1 (1 = white innovations; an AR(1) sequence with lag-1 correlation ρ gives
    ≈ (1 + ρ)/(1 − ρ) for a long block). The effective number of independent updates in a block is block /
    factor, so scaling R by it stops time-correlated errors from being averaged down as if they were white.
    1 when ``block`` ≤ 1, the sequence is shorter than the block, or all zero."""
    return batch_means_factor(u, None, block)[0]


def block_nis(u: np.ndarray, block: int, dim: int) -> float:
    """The NIS of block sums of standardised innovations ``u`` (n, 3; rows ν/√diag S, zero-padded to 3) in time
    order: mean over the n − block + 1 overlapping blocks of |Σ_block u|² / (block · ``dim``) (``dim`` the
    update's dimension). 1 for innovations that are white with the covariance S the filter assumes; above 1
    when their low-frequency power exceeds it (errors correlated over the block that the filter averages down
    as if white); 1 when the sequence is shorter than the block. Unlike :func:`innovation_correlation_factor`
    it is normalised by the filter's S, not by the innovations' own scatter, so an R already inflated by the
    adaptation (``mag_nis_window``) counts."""
    u = np.asarray(u, dtype=np.float64)
    if block < 1 or len(u) < block:
        return 1.0
    c = np.cumsum(np.vstack([np.zeros((1, u.shape[1])), u]), axis=0)
    s = c[block:] - c[:-block]
    return float(np.sum(s * s) / (len(s) * block * dim))


def correlation_sigma_factor(k_block: float, w: float) -> float:
    """The factor on the reported gyro-bias σ (``FilterParams.sigma_corr_block``): √(max(k_B, 1)^(1 − w)) with
    ``k_block`` k_B the long magnetometer window's :func:`block_nis` over blocks of ``sigma_corr_block`` updates
    and ``w`` (0..1) its whiteness weight (:func:`whiteness_weight`): 1 for white innovations (w = 1), √k_B for
    correlated ones (w = 0)."""
    return float(math.sqrt(max(k_block, 1.0) ** (1.0 - min(max(w, 0.0), 1.0))))


def bias_motion_stat(db: np.ndarray, P0_bb: np.ndarray, P_bb: np.ndarray, q2_dt: float) -> float:
    """The drift guard's statistic (:data:`filter.coeffs.GUARD_NIS`): Δbᵀ S⁻¹ Δb for the gyro-bias estimate's
    motion Δb (3,) since an anchor where its covariance was ``P0_bb`` (3, 3), now ``P_bb``, with the bias drive's
    variance ``q2_dt`` (q² Δt, (rad/s)²) in between. For a consistent filter b̂_t − b̂_0 = E[b_t | y_≤t] −
    E[b_t | y_≤0] has covariance S = P0_bb + q² Δt I − P_bb (the information gained plus the drive), so the
    statistic is χ²₃; 0 when S is singular."""
    S = P0_bb + q2_dt * np.eye(3) - P_bb
    try:
        return float(db @ np.linalg.solve(S, db))
    except np.linalg.LinAlgError:
        return 0.0


def guard_moments(b: np.ndarray, P_bb: np.ndarray, db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The drift guard's action: the gyro-bias estimate ``b`` (3,) and its covariance ``P_bb`` (3, 3) after a
    motion ``db`` (3,) the model does not allow (:func:`bias_motion_stat`). Either the motion is right (the filter
    was over-confident before) or the updates that made it are wrong (a field the held reference does not
    describe); with both hypotheses equally likely, the moments of the mixture of N(b, P) and N(b − Δb, P):
    mean b − Δb / 2, covariance P + Δb Δbᵀ / 4."""
    return b - 0.5 * db, P_bb + 0.25 * np.outer(db, db)
