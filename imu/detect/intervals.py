"""Interval-table helpers shared by the detectors: masks <-> half-open ``[start_ns, end_ns)`` tables."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

from imu.columns import END_NS, START_NS


def sample_ends(t_ns: np.ndarray) -> np.ndarray:
    """End time of each sample's slot (the next timestamp; the last one gets the median interval), (N,) int64."""
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size == 0:
        return t.copy()
    dt = int(np.median(np.diff(t))) if t.size > 1 else 1
    return np.concatenate([t[1:], [t[-1] + max(dt, 1)]])


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index runs of True in a bool mask: (first (K,), last+1 (K,)) int arrays."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return np.array([], np.int64), np.array([], np.int64)
    d = np.diff(np.concatenate([[0], m.view(np.int8), [0]]).astype(np.int8))
    return np.flatnonzero(d == 1).astype(np.int64), np.flatnonzero(d == -1).astype(np.int64)


def gap_after(t_ns: np.ndarray, factor: float = 5.0) -> np.ndarray:
    """(N,) bool: True at sample i when the interval to sample i + 1 is a data gap (> factor × median)."""
    t = np.asarray(t_ns, dtype=np.int64)
    out = np.zeros(t.shape, bool)
    if t.size > 1:
        dt = np.diff(t)
        out[:-1] = dt > factor * np.median(dt)
    return out


def runs_split_at_gaps(mask: np.ndarray, t_ns: np.ndarray, factor: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Index runs of True (first, last+1) that never contain a data gap (see :func:`gap_after`)."""
    m = np.asarray(mask, dtype=bool).copy()
    g = gap_after(t_ns, factor)
    i0, i1 = runs(m)
    if not g.any() or i0.size == 0:
        return i0, i1
    starts: list[int] = []
    ends: list[int] = []
    cut = np.flatnonzero(g)
    for a, b in zip(i0.tolist(), i1.tolist()):
        inner = cut[(cut >= a) & (cut < b - 1)]
        edges = [a, *[int(c) + 1 for c in inner], b]
        for x, y in itertools.pairwise(edges):
            starts.append(x)
            ends.append(y)
    return np.array(starts, np.int64), np.array(ends, np.int64)


def mask_to_intervals(t_ns: np.ndarray, mask: np.ndarray) -> pd.DataFrame:
    """Half-open intervals covering the slots of the True samples of ``mask`` (start_ns, end_ns int64).

    A run is split at a data gap (an interval > 5 × the median), and a run ending just before a gap ends one
    median interval after its last sample (the gap itself is never covered).
    """
    t = np.asarray(t_ns, dtype=np.int64)
    i0, i1 = runs_split_at_gaps(mask, t)
    ends = sample_ends(t)
    g = gap_after(t)
    if t.size > 1:
        med = max(int(np.median(np.diff(t))), 1)
        ends = np.where(g, t + med, ends)
    return pd.DataFrame({START_NS: t[i0] if i0.size else np.array([], np.int64),
                         END_NS: ends[i1 - 1] if i1.size else np.array([], np.int64)})


def intervals_to_mask(t_ns: np.ndarray, intervals: pd.DataFrame) -> np.ndarray:
    """(N,) bool: True where ``start_ns <= t < end_ns`` for some interval."""
    t = np.asarray(t_ns, dtype=np.int64)
    out = np.zeros(t.shape, bool)
    if len(intervals) == 0:
        return out
    s = np.searchsorted(t, intervals[START_NS].to_numpy(np.int64), side="left")
    e = np.searchsorted(t, intervals[END_NS].to_numpy(np.int64), side="left")
    delta = np.zeros(t.size + 1, np.int64)
    np.add.at(delta, s, 1)
    np.add.at(delta, e, -1)
    return np.cumsum(delta[:-1]) > 0


def close_gaps(intervals: pd.DataFrame, max_gap_ns: int) -> pd.DataFrame:
    """Merge intervals separated by gaps shorter than ``max_gap_ns`` (only start/end columns kept)."""
    if len(intervals) == 0:
        return intervals[[START_NS, END_NS]].copy()
    s = intervals[START_NS].to_numpy(np.int64)
    e = intervals[END_NS].to_numpy(np.int64)
    order = np.argsort(s)
    s, e = s[order], e[order]
    run_end = np.maximum.accumulate(e)
    keep = np.concatenate([[True], s[1:] - run_end[:-1] >= max_gap_ns])
    new_s = s[keep]
    new_e = np.maximum.reduceat(e, np.flatnonzero(keep))
    return pd.DataFrame({START_NS: new_s, END_NS: new_e})


def drop_short(intervals: pd.DataFrame, min_ns: int) -> pd.DataFrame:
    """Intervals at least ``min_ns`` long (index reset)."""
    d = intervals[END_NS] - intervals[START_NS]
    return intervals[d >= min_ns].reset_index(drop=True)


def total_ns(intervals: pd.DataFrame) -> int:
    """Sum of the interval lengths (assumes no overlap), ns."""
    return int((intervals[END_NS] - intervals[START_NS]).sum()) if len(intervals) else 0


def overlap_ns(a: pd.DataFrame, b: pd.DataFrame) -> int:
    """Total length of the intersection of two interval tables (each without self-overlap), ns."""
    if len(a) == 0 or len(b) == 0:
        return 0
    sa, ea = a[START_NS].to_numpy(np.int64), a[END_NS].to_numpy(np.int64)
    sb, eb = b[START_NS].to_numpy(np.int64), b[END_NS].to_numpy(np.int64)
    lo = np.maximum(sa[:, None], sb[None, :])
    hi = np.minimum(ea[:, None], eb[None, :])
    return int(np.clip(hi - lo, 0, None).sum())
