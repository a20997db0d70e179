"""What every reader does to raw samples before they become a :class:`imu.Stream`: units, repairs, saturation.

Repairs (``repair=True``, the default of every reader) are documented, warned (:class:`RepairWarning`) and
listed in ``Recording.repairs``; with ``repair=False`` the same findings raise :class:`imu.ImuError`:

- non-finite samples (NaN/inf in any axis) are dropped;
- timestamps out of order are sorted (stable) when *a few* are: at most :data:`MAX_BACK_FRACTION` (1 %) of
  the time steps go back (at least one step is always allowed). More — a reversed or mostly non-monotonic
  time column — is an error even with ``repair=True``: such a clock is broken, and sorting would invent a
  motion. Duplicate timestamps keep the first sample (any number of them);
- an empty stream (before or after repairs) is always an error.

Unit plausibility (always on unless ``check_units=False``; an error, never a silent guess) — statistics on
the values *after* converting from the declared unit:

- gyro: 99th percentile of ``|ω|`` above 40 rad/s (beyond any phone gyro's 2000 deg/s range) -> the field
  holds deg/s: pass ``gyro_unit='deg/s'``. (A static log in deg/s cannot be told apart; nothing is claimed.)
- accel: median ``‖f‖`` must lie in [3, 40] m/s²; about 1 means g (``accel_unit='g'``).
- mag: median ``‖m‖`` must lie in [5, 3000] µT (raw phone magnetometers carry offsets of hundreds of µT);
  below 0.01 means tesla (``mag_unit='T'``), 0.05–30 gauss (``mag_unit='G'``), above 3000 nT or a tesla
  field holding µT (``mag_unit='nT'`` / ``'uT'``).

Saturation (gyro and accel; flags only, values kept): a sample is flagged when any axis is at a *plateau*
at that axis' extreme (the exact extreme value occurs >= 3 times and its magnitude is at least 4 rad/s or
14.7 m/s² = 1.5 g — below that a repeated extreme is quantisation, not clipping), or when ``|value| >=
0.995 × range`` for a known full-scale range (``Metadata.gyro_range_rad_s`` / ``accel_range_m_s2``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping

import numpy as np

from imu.errors import ImuError
from imu.recording import Stream


class RepairWarning(UserWarning):
    """A reader changed the data (dropped, sorted, skipped, converted); the same text is in Recording.repairs."""


UNIT_FACTORS: Mapping[str, Mapping[str, float]] = {
    "gyro": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "accel": {"m/s^2": 1.0, "m/s2": 1.0, "g": 9.80665, "mg": 9.80665e-3},
    "mag": {"uT": 1.0, "T": 1e6, "G": 100.0, "mG": 0.1, "nT": 1e-3},
    "device_bias": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
}
SAT_MIN = {"gyro": 4.0, "accel": 14.7}
SAT_MIN_COUNT = 3
#: Largest fraction of backward time steps the sorting repair accepts (module docstring).
MAX_BACK_FRACTION = 0.01
RANGE_FRACTION = 0.995


def note(repairs: list[str], msg: str) -> None:
    """Record a repair: warn and append to ``repairs``."""
    warnings.warn(msg, RepairWarning, stacklevel=3)
    repairs.append(msg)


def unit_factor(kind: str, unit: str, option: str) -> float:
    """Multiplier from ``unit`` to gyroref's SI unit for stream ``kind``; ImuError names the valid units."""
    table = UNIT_FACTORS[kind]
    if unit not in table:
        raise ImuError(f"unknown {option}={unit!r}; use one of {', '.join(repr(u) for u in table)}")
    return table[unit]


def _sum_sq(v: np.ndarray) -> np.ndarray:
    """Row sums of squares (N,) of ``v`` (N, k): ``np.add.reduce(v * v, axis=1)`` (what ``np.linalg.norm(v, axis=1)``
    squares), for k = 3 as column products added in the same order (bit-identical, ~3× faster)."""
    if v.ndim == 2 and v.shape[1] == 3:
        return v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2]
    return np.add.reduce(v * v, axis=1)


def check_units(kind: str, values: np.ndarray, where: str, option: str) -> None:
    """Raise :class:`ImuError` when ``values`` (already in SI) are implausible for ``kind``; see module doc."""
    v = np.asarray(values, dtype=np.float64)
    if not np.isfinite(v).all():  # (one pass; the per-sample test only when needed)
        v = v[np.isfinite(v).all(axis=1)]
    if v.shape[0] == 0:  # no finite sample (or none at all)
        return
    norm = np.sqrt(_sum_sq(v))
    if kind == "gyro":
        p99 = float(np.percentile(norm, 99))
        if p99 > 40.0:
            raise ImuError(f"{where}: gyro values look like deg/s, not rad/s (99th percentile of |ω| = {p99:.1f} "
                           f"rad/s, above 40 rad/s = 2300 deg/s); pass {option}='deg/s' (or check_units=False)")
    elif kind == "accel":
        med = float(np.median(norm))
        if not 3.0 <= med <= 40.0:
            if 0.3 <= med < 3.0:
                hint = f"{option}='g' (values look like g)"
            elif 400.0 <= med <= 40000.0:
                hint = f"{option}='mg' (values look like milli-g)"
            else:
                hint = f"the right {option} ('m/s^2', 'g', 'mg')"
            raise ImuError(f"{where}: accelerometer median |f| = {med:.4g} m/s², implausible (expected about 9.8); "
                           f"pass {hint} (or check_units=False)")
    elif kind == "mag":
        med = float(np.median(norm))
        if not 5.0 <= med <= 3000.0:
            if med < 0.01:
                hint = f"{option}='T' (values look like tesla)"
            elif 0.05 <= med < 5.0:
                hint = f"{option}='G' (values look like gauss)"
            elif med > 3000.0:
                hint = f"{option}='nT' or {option}='uT' (values look like nT, or µT written into a tesla field)"
            else:
                hint = f"the right {option} ('uT', 'T', 'G', 'nT')"
            raise ImuError(f"{where}: magnetometer median |m| = {med:.4g} µT, implausible (expected 5–3000 µT); "
                           f"pass {hint} (or check_units=False)")


def saturation_flags(kind: str, values: np.ndarray, known_range: float = float("nan")) -> np.ndarray | None:
    """Per-sample saturation flags (N,) bool for gyro/accel (see module doc); None for other streams."""
    if kind not in SAT_MIN:
        return None
    v = np.asarray(values, dtype=np.float64)
    flags = np.zeros(v.shape[0], dtype=bool)
    for j in range(v.shape[1]):
        col = v[:, j]
        for ext in (col.max(), col.min()):
            if abs(ext) >= SAT_MIN[kind]:
                at = col == ext
                if int(at.sum()) >= SAT_MIN_COUNT:
                    flags |= at
    if np.isfinite(known_range) and known_range > 0:
        flags |= (np.abs(v) >= RANGE_FRACTION * known_range).any(axis=1)
    return flags


def make_stream(
    name: str,
    t_ns: np.ndarray,
    values: np.ndarray,
    source: str,
    repairs: list[str],
    repair: bool = True,
    known_range: float = float("nan"),
    saturated: np.ndarray | None = None,
    detect_saturation: bool = True,
) -> Stream:
    """Validate/repair raw samples into a :class:`Stream` (see the module docstring for what is repaired).

    ``t_ns`` (N,) int64, ``values`` (N, k) float64 in SI. ``saturated``: stored flags (kept as given, reordered
    with the samples) — otherwise flags are detected for gyro/accel when ``detect_saturation``.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    sat = None if saturated is None else np.asarray(saturated, dtype=bool)
    where = f"{source}: stream '{name}'"
    if t.shape[0] == 0:
        raise ImuError(f"{where} is empty (no samples)")
    bad = np.zeros(0, bool) if np.isfinite(v).all() else ~np.isfinite(v).all(axis=1)  # one pass when all finite
    if bad.any():
        i = int(np.argmax(bad))
        msg = (f"{where}: {int(bad.sum())} of {t.shape[0]} samples non-finite (first at sample {i}, t={int(t[i])} ns: "
               f"{v[i].tolist()})")
        if not repair:
            raise ImuError(msg + "; read with repair=True to drop them (with a warning)")
        keep = ~bad
        t, v = t[keep], v[keep]
        sat = None if sat is None else sat[keep]
        if t.shape[0] == 0:
            raise ImuError(f"{where}: every sample is non-finite; nothing left to read")
        note(repairs, msg + " — dropped")
    dt = np.diff(t)
    if dt.size and (dt <= 0).any():
        i = int(np.argmax(dt <= 0)) + 1
        n_back = int((dt < 0).sum())
        n_dup = int((dt == 0).sum())
        msg = (f"{where}: timestamps not strictly increasing ({n_back} steps back, {n_dup} repeats; first at sample "
               f"{i}, t={int(t[i])} ns after {int(t[i - 1])} ns)")
        if n_back > max(1, MAX_BACK_FRACTION * dt.size):
            j = int(np.argmax(dt < 0)) + 1
            raise ImuError(f"{where}: time column is not a clock: {n_back} of {dt.size} steps go back (first at "
                           f"sample {j}, t={int(t[j])} ns after {int(t[j - 1])} ns), beyond the "
                           f"{MAX_BACK_FRACTION:.0%} a sorting repair accepts; fix the file's timestamps")
        if not repair:
            raise ImuError(msg + "; read with repair=True to sort and drop duplicates (with a warning)")
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
        sat = None if sat is None else sat[order]
        keep = np.concatenate([[True], np.diff(t) > 0])
        dropped = int((~keep).sum())
        t, v = t[keep], v[keep]
        sat = None if sat is None else sat[keep]
        note(repairs, msg + f" — sorted by time, {dropped} duplicate-time samples dropped (first kept)")
    if sat is None and detect_saturation:
        sat = saturation_flags(name, v, known_range)
    return Stream(name, t, v, source, sat)


def runs_of(flags: np.ndarray) -> list[list[int]]:
    """Half-open index runs [[i0, i1], ...] where ``flags`` is True (compact storage of saturation flags)."""
    f = np.concatenate([[False], np.asarray(flags, bool), [False]])
    d = np.flatnonzero(np.diff(f.astype(np.int8)))
    return [[int(a), int(b)] for a, b in zip(d[::2], d[1::2])]


def flags_of(runs: list[list[int]], n: int) -> np.ndarray:
    """Inverse of :func:`runs_of`."""
    out = np.zeros(n, dtype=bool)
    for a, b in runs:
        out[int(a) : int(b)] = True
    return out
