"""Bias tables, the contract between estimators and scoring: ``t_ns`` (int64), ``bias_x/y/z`` (rad/s, frame b),
optionally ``sigma_x/y/z`` (1-sigma rad/s)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from compare.errors import CompareError
from imu.columns import BIAS, SIGMA, T_NS


def bias_frame(t_ns: np.ndarray, bias: np.ndarray, sigma: np.ndarray | None = None) -> pd.DataFrame:
    """A bias table from arrays: ``t_ns`` (N,) int64, ``bias`` (N, 3) rad/s, ``sigma`` (N, 3) or (N,) or None."""
    d: dict[str, Any] = {T_NS: np.asarray(t_ns, np.int64)}
    b = np.asarray(bias, np.float64)
    for j, c in enumerate(BIAS):
        d[c] = b[:, j]
    if sigma is not None:
        s = np.asarray(sigma, np.float64)
        if s.ndim == 1:
            s = np.repeat(s[:, None], 3, axis=1)
        for j, c in enumerate(SIGMA):
            d[c] = s[:, j]
    return pd.DataFrame(d)


def decimate_index(t_ns: np.ndarray, hz: float) -> np.ndarray:
    """Indices of about ``hz`` samples per second of ``t_ns`` (the first sample at/after each grid time; the
    last sample always kept)."""
    t = np.asarray(t_ns, np.int64)
    if t.size == 0:
        return np.zeros(0, np.int64)
    step = round(1e9 / hz)
    grid = np.arange(t[0], t[-1] + 1, step, dtype=np.int64)
    idx = np.clip(np.searchsorted(t, grid), 0, t.size - 1)
    return np.unique(np.r_[idx, t.size - 1])


def bias_columns(df: pd.DataFrame) -> pd.DataFrame:
    """The bias-table columns of ``df`` (t_ns, bias_*, sigma_* when present), as a new frame."""
    cols = [T_NS, *BIAS] + ([*SIGMA] if all(c in df.columns for c in SIGMA) else [])
    missing = [c for c in (T_NS, *BIAS) if c not in df.columns]
    if missing:
        raise CompareError(f"bias table lacks columns {missing}; it has {list(df.columns)}")
    return df[cols].copy()
