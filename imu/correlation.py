"""Time correlation of a residual or innovation sequence: the batch-means factor (the effective sample size).

An estimator that treats N time-correlated errors as white counts N readings' information where there is less.
For a sequence ``e`` (n, m) in time order and a block of B consecutive rows,

    c = mean over the n − B + 1 overlapping blocks of |Σ_block e|² / (B · mean |e|²)   (≥ 1),

is 1 for white errors and ≈ (1 + ρ)/(1 − ρ) for a long block of an AR(1) sequence with lag-1 correlation ρ;
B / c is the effective number of independent rows in a block. Shared by the smoother (its magnetometer and
gravity residuals, ``smoother.residual_correlation``) and the filter (its innovations,
``filter.model.innovation_correlation_factor``).

:func:`mean_sigma`: the 1-sigma of the mean of a still period's readings, ``s / sqrt(n_eff)`` with ``s`` the
sample std and ``n_eff = n (1 - rho) / (1 + rho)`` the effective number of samples of an AR(1) sequence with the
lag-1 autocorrelation ``rho`` (clipped to [0, 0.99]). Shared by the still-period truth
(``compare.static``) and readers that record a rest-phase truth (``imu.io.broad``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["batch_means_factor", "mean_sigma"]


def batch_means_factor(e: np.ndarray, groups: np.ndarray | None, block: int) -> tuple[float, int]:
    """Pooled batch-means factor of ``e`` (n, m) in time order, each group (``groups`` (n,) int; None = one
    sequence) its own sequence: Σ over groups and overlapping blocks of |Σ_block e|² / (number of blocks),
    divided by B · Σ|e|² / n over the groups that hold at least one block. Returns (factor ≥ 1, the rows used);
    (1.0, 0) when no group is as long as ``block``, ``block`` ≤ 1, or the rows are all zero."""
    e = np.asarray(e, dtype=np.float64)
    if block <= 1 or len(e) < block:
        return 1.0, 0
    seqs = [e] if groups is None else [e[groups == g] for g in np.unique(groups)]
    num = 0.0
    n_blocks = 0
    den = 0.0
    n_used = 0
    for u in seqs:
        n = len(u)
        if n < block:
            continue
        c = np.cumsum(np.vstack([np.zeros((1, u.shape[1])), u]), axis=0)
        s = c[block:] - c[:-block]
        num += float(np.sum(s * s))
        n_blocks += n - block + 1
        den += float(np.sum(u * u))
        n_used += n
    if n_blocks == 0 or not den > 0:
        return 1.0, 0
    return max((num / n_blocks) / (block * den / n_used), 1.0), n_used


def mean_sigma(x: np.ndarray) -> float:
    """1-sigma of the mean of the samples ``x`` (N,) with the AR(1) effective sample size (module docstring);
    nan for fewer than 3 samples."""
    n = x.size
    if n < 3:
        return float("nan")
    d = x - x.mean()
    var = float(np.mean(d * d))
    if var <= 0.0:
        return 0.0
    rho = float(np.clip(np.mean(d[1:] * d[:-1]) / var, 0.0, 0.99))
    n_eff = n * (1.0 - rho) / (1.0 + rho)
    return math.sqrt(var * n / (n - 1) / n_eff)
