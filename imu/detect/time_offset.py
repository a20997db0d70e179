"""Inter-stream time offsets: put the magnetometer (and accelerometer) on the gyro clock.

Magnetometer: the field, hard-iron removed and rotated into a frame that follows the gyro-integrated attitude
(a pseudo-navigation frame, :mod:`imu.detect.qsmf`), stays put where the field is constant in ``n`` — but only if
the magnetometer and gyro timestamps agree: with a time error δ the rotated field wobbles by ≈ δ·|ω × m|. The
offset ``o`` added to the magnetometer timestamps is found by a grid search minimising the clipped RMS of the
pseudo-navigation field change over ``lag_s`` (coarse grid, then a fine one around the best point, then a
parabola). The hard-iron offset and the gyro bias come from :func:`imu.detect.field.fit_field_model`, refitted
at the estimate. With little rotation the cost is flat: the estimate is then reported unreliable (diagnostics)
and set to 0. On the Nexus 5 walks this finds the magnetometer lagging by 24–36 ms (28 ms on most). The cost is
evaluated by a compiled kernel (:func:`_field_change`) with the numpy path's arithmetic, bit-identical to
:func:`_pseudo_nav_cost` (kept as the reference; ``tests/test_detect_time_offset.py``).

Accelerometer: no sound criterion on natural motion was found. The same search on the specific force (rotated
into the pseudo-navigation frame, where only the linear jerk should remain) gives flat costs (contrast ~1 %) and
offsets scattered over −50..+50 ms on the Nexus 5 walks: the jerk of gait is correlated with the tilt rate, so
it biases any rotation-consistency criterion. ``accel_ns`` is therefore 0 and the diagnostics say so; a known
offset can be applied with :func:`apply_time_offsets`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from imu._jit import numba
from imu.columns import END_NS, START_NS
from imu.detect.field import (
    FieldFit,
    block_indices,
    fit_field_model,
    gyro_angle_integral,
    integrate_gyro,
    interp_quat,
    rotate,
)
from imu.detect.intervals import close_gaps
from imu.errors import ImuError
from imu.recording import Recording, Stream

#: A field-fit gyro bias above this on any axis (rad/s, 10 deg/s) is not trusted for integrating the attitude.
MAX_FIT_BIAS_RAD_S = 0.175


@dataclass(frozen=True)
class TimeOffsets:
    """Amounts (int ns) to ADD to each stream's timestamps to put it on the gyro clock.

    A magnetometer lagging the gyro by 28 ms has ``mag_ns = -28_000_000``. ``diagnostics``: the grid, costs,
    reliability, and why a stream got 0.
    """

    mag_ns: int = 0
    accel_ns: int = 0
    diagnostics: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mag_ns", int(self.mag_ns))
        object.__setattr__(self, "accel_ns", int(self.accel_ns))
        object.__setattr__(self, "diagnostics", MappingProxyType(dict(self.diagnostics)))

    @property
    def mag_lag_ms(self) -> float:
        """How late the magnetometer is vs the gyro, ms (= −mag_ns / 1e6)."""
        return -self.mag_ns * 1e-6


def _pseudo_nav_cost(tg: np.ndarray, q: np.ndarray, tm: np.ndarray, u: np.ndarray, o_ns: int,
                     lag: int, sel: np.ndarray) -> float:
    """Clipped RMS (µT) of the pseudo-navigation field change between samples ``sel`` and ``sel + lag``,
    magnetometer shifted by ``o_ns``."""
    t0 = tm[sel] + np.int64(o_ns)
    t1 = tm[sel + lag] + np.int64(o_ns)
    ok = (t0 >= tg[0]) & (t1 <= tg[-1])
    if ok.sum() < 20:
        raise ImuError(f"only {int(ok.sum())} magnetometer samples overlap the gyro at offset "
                       f"{o_ns * 1e-6:.1f} ms")
    a = rotate(interp_quat(tg, q, t0[ok]), u[sel][ok])
    b = rotate(interp_quat(tg, q, t1[ok]), u[sel + lag][ok])
    d = np.linalg.norm(b - a, axis=1)
    return float(np.sqrt(np.mean(np.minimum(d, 5.0 * np.median(d)) ** 2)))


@numba.njit(cache=True)
def _search_right(t, v, hint):  # pragma: no cover - numba
    """= np.searchsorted(t, v, side='right') (t increasing), walking from index ``hint`` (nearby queries)."""
    n = t.shape[0]
    j = min(max(hint, 0), n)
    if j > 0 and t[j - 1] > v:  # answer below the hint
        lo, hi = 0, j - 1
    else:
        for _ in range(8):  # a few steps forward
            if j >= n or t[j] > v:
                return j
            j += 1
        lo, hi = j, n
    while lo < hi:  # smallest index in [lo, hi] with t[index] > v (hi = n: none)
        mid = (lo + hi) // 2
        if t[mid] > v:
            hi = mid
        else:
            lo = mid + 1
    return lo


@numba.njit(cache=True)
def _field_change(tg, q, t0, t1, u0, u1, out):  # pragma: no cover - numba
    """Compiled :func:`_pseudo_nav_cost` core: for each pair ``t0[i]``, ``t1[i]`` (int64 ns) inside the gyro span,
    |R(q(t1)) u1[i] − R(q(t0)) u0[i]| (µT) into ``out`` (compacted, in order); returns how many. The numpy
    path's arithmetic in scalars (interp_quat, rotate, norm; sums in numpy's order): bit-identical."""
    n = tg.shape[0]
    k = 0
    r = np.empty((2, 3))
    hint = np.zeros(2, np.int64)
    for i in range(t0.shape[0]):
        if t0[i] < tg[0] or t1[i] > tg[n - 1]:
            continue
        for s in range(2):
            tq = t0[i] if s == 0 else t1[i]
            if n > 1:
                j = _search_right(tg, tq, hint[s])
                hint[s] = j
                j = min(max(j, 1), n - 1)
                ta = tg[j - 1]
                a = min(max(float(tq - ta) / float(tg[j] - ta), 0.0), 1.0)
                w = q[j - 1, 0] * (1.0 - a) + q[j, 0] * a
                x = q[j - 1, 1] * (1.0 - a) + q[j, 1] * a
                y = q[j - 1, 2] * (1.0 - a) + q[j, 2] * a
                z = q[j - 1, 3] * (1.0 - a) + q[j, 3] * a
                nn = np.sqrt(w * w + x * x + y * y + z * z)
                w, x, y, z = w / nn, x / nn, y / nn, z / nn
            else:
                w, x, y, z = q[0, 0], q[0, 1], q[0, 2], q[0, 3]
            v = u0[i] if s == 0 else u1[i]
            v0, v1, v2 = v[0], v[1], v[2]
            c0 = 2.0 * (y * v2 - z * v1)
            c1 = 2.0 * (z * v0 - x * v2)
            c2 = 2.0 * (x * v1 - y * v0)
            r[s, 0] = v0 + w * c0 + (y * c2 - z * c1)
            r[s, 1] = v1 + w * c1 + (z * c0 - x * c2)
            r[s, 2] = v2 + w * c2 + (x * c1 - y * c0)
        d0 = r[1, 0] - r[0, 0]
        d1 = r[1, 1] - r[0, 1]
        d2 = r[1, 2] - r[0, 2]
        out[k] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        k += 1
    return k


class _CostAt:
    """``_pseudo_nav_cost(tg, q, tm, u, o_ns, lag, sel)`` with the sample pairs gathered once (compiled core)."""

    def __init__(self, tg: np.ndarray, q: np.ndarray, tm: np.ndarray, u: np.ndarray, lag: int,
                 sel: np.ndarray) -> None:
        self.tg = np.ascontiguousarray(tg, np.int64)
        self.q = np.ascontiguousarray(q, np.float64)
        self.tm0 = np.ascontiguousarray(tm[sel], np.int64)
        self.tm1 = np.ascontiguousarray(tm[sel + lag], np.int64)
        self.u0 = np.ascontiguousarray(u[sel], np.float64)
        self.u1 = np.ascontiguousarray(u[sel + lag], np.float64)
        self.out = np.empty(self.tm0.shape[0])

    def __call__(self, o_ns: int) -> float:
        off = np.int64(o_ns)
        k = _field_change(self.tg, self.q, self.tm0 + off, self.tm1 + off, self.u0, self.u1, self.out)
        if k < 20:
            raise ImuError(f"only {k} magnetometer samples overlap the gyro at offset {o_ns * 1e-6:.1f} ms")
        d = self.out[:k]
        return float(np.sqrt(np.mean(np.minimum(d, 5.0 * np.median(d)) ** 2)))


def _refine(cost_at: Callable[[float], float], center: float, step: float) -> float:
    """Best of a ±8-point grid of ``step`` around ``center``, refined by a parabola."""
    fine = center + np.arange(-8, 9) * step
    fc = np.array([cost_at(o) for o in fine])
    j = int(np.argmin(fc))
    o = float(fine[j])
    if 0 < j < fine.size - 1:
        den = fc[j - 1] - 2 * fc[j] + fc[j + 1]
        if den > 0:
            o += 0.5 * step * (fc[j - 1] - fc[j + 1]) / den
    return o


def _usable_bias(fit: FieldFit) -> np.ndarray:
    b = fit.gyro_bias_rad_s
    return b if np.abs(b).max() < MAX_FIT_BIAS_RAD_S else np.zeros(3)


def estimate_time_offsets(rec: Recording, max_offset_s: float = 0.1, step_s: float = 0.01,
                          lag_s: float = 0.04, min_contrast: float = 0.015,
                          max_samples: int = 10_000, fit: FieldFit | None = None) -> TimeOffsets:
    """Estimate the magnetometer time offset vs the gyro over ±``max_offset_s``; ``accel_ns`` = 0.

    ``step_s``: coarse grid step (the fine grid is 8× finer); ``lag_s``: horizon of the field-change cost;
    ``min_contrast``: the cost at both grid edges must exceed the minimum by this fraction, else the estimate is
    unreliable and 0 is returned (``diagnostics['mag_reliable'] = False``); ``max_samples``: magnetometer
    samples used at most (evenly spaced blocks of a long log); ``fit``: ``fit_field_model(rec)`` when the caller
    has made it already (it is the search's starting fit; not refitted then). No magnetometer -> 0.
    """
    if not (np.isfinite(max_offset_s) and max_offset_s > 0):
        raise ImuError(f"estimate_time_offsets: max_offset_s must be positive, got {max_offset_s}")
    if not (np.isfinite(step_s) and 0 < step_s <= max_offset_s):
        raise ImuError(f"estimate_time_offsets: step_s must be in (0, max_offset_s], got {step_s}")
    diag: dict[str, Any] = {"accel": "not estimated (no sound criterion on natural motion); accel_ns = 0"}
    if rec.mag is None:
        diag["mag"] = "no magnetometer stream; mag_ns = 0"
        return TimeOffsets(0, 0, diag)
    lag = max(1, round(lag_s * rec.mag.rate_hz))
    tg = rec.gyro.t_ns
    tm = rec.mag.t_ns
    if tm.size <= lag + 20:
        diag["mag"] = f"only {tm.size} magnetometer samples; mag_ns = 0"
        return TimeOffsets(0, 0, diag)
    sel = block_indices(tm.size - lag, max_samples)
    sel = np.arange(tm.size - lag) if sel is None else sel
    k = int(np.floor(max_offset_s / step_s + 1e-9))
    grid = np.arange(-k, k + 1) * step_s
    try:
        theta = gyro_angle_integral(rec)
        if fit is None or fit.mag_offset_ns != 0:
            fit = fit_field_model(rec, theta=theta)
        q = integrate_gyro(tg, rec.gyro.values, _usable_bias(fit))
        u = rec.mag.values - fit.hard_iron_uT

        cost_ns = _CostAt(tg, q, tm, u, lag, sel)  # = _pseudo_nav_cost(tg, q, tm, u, o_ns, lag, sel), compiled

        def cost_at(o: float) -> float:
            return cost_ns(round(o * 1e9))

        cost = np.array([cost_at(o) for o in grid])
        o = _refine(cost_at, float(grid[int(np.argmin(cost))]), step_s / 8.0)
        # refit hard iron and bias at the estimate, then refine once more
        fit = fit_field_model(rec, round(o * 1e9), theta=theta)
        q = integrate_gyro(tg, rec.gyro.values, _usable_bias(fit))
        u = rec.mag.values - fit.hard_iron_uT
        cost_ns = _CostAt(tg, q, tm, u, lag, sel)
        o = _refine(cost_at, o, step_s / 8.0)
    except ImuError as err:
        diag["mag"] = f"field model unusable ({err}); mag_ns = 0"
        return TimeOffsets(0, 0, diag)
    i = int(np.argmin(cost))
    contrast = float(min(cost[0], cost[-1]) / cost[i] - 1.0)
    at_edge = i in (0, grid.size - 1)
    reliable = bool(contrast >= min_contrast and not at_edge)
    diag.update({"mag_grid_s": grid.tolist(), "mag_cost_uT": cost.tolist(), "mag_contrast": contrast,
                 "mag_reliable": reliable, "mag_estimate_s": o, "hard_iron_uT": fit.hard_iron_uT.tolist()})
    if not reliable:
        why = "minimum at the grid edge (raise max_offset_s)" if at_edge else "cost too flat (little rotation)"
        diag["mag"] = f"unreliable: {why}; mag_ns = 0"
        return TimeOffsets(0, 0, diag)
    diag["mag"] = f"magnetometer {'lags' if o < 0 else 'leads'} the gyro by {abs(o) * 1e3:.1f} ms"
    return TimeOffsets(round(o * 1e9), 0, diag)


def _shift(s: Stream, ns: int) -> Stream:
    return dataclasses.replace(s, t_ns=s.t_ns + np.int64(ns))


def apply_time_offsets(rec: Recording, offsets: TimeOffsets) -> Recording:
    """A new Recording with the magnetometer / accelerometer timestamps shifted by ``offsets`` (gyro clock).

    A note is appended to ``repairs`` for each non-zero shift (no warning: this is a requested change).
    """
    changes: dict[str, Any] = {}
    notes = list(rec.repairs)
    if offsets.mag_ns and rec.mag is not None:
        changes["mag"] = _shift(rec.mag, offsets.mag_ns)
        notes.append(f"magnetometer timestamps shifted by {offsets.mag_ns * 1e-6:+.1f} ms onto the gyro clock "
                     "(imu.detect.apply_time_offsets)")
    if offsets.accel_ns:
        changes["accel"] = _shift(rec.accel, offsets.accel_ns)
        notes.append(f"accelerometer timestamps shifted by {offsets.accel_ns * 1e-6:+.1f} ms onto the gyro "
                     "clock (imu.detect.apply_time_offsets)")
    if not changes:
        return rec
    return rec.replace(repairs=tuple(notes), **changes)


def saturated_intervals(stream: Stream, pad_s: float = 0.1) -> pd.DataFrame:
    """Intervals around saturated samples of ``stream``, padded by ``pad_s`` on each side and merged.

    Columns ``start_ns, end_ns`` (int64, half-open) and ``n_saturated``. Empty when nothing is flagged.
    """
    if pad_s < 0:
        raise ImuError(f"saturated_intervals: pad_s must be >= 0, got {pad_s}")
    if stream.saturated is None or not stream.saturated.any():
        return pd.DataFrame({START_NS: np.array([], np.int64), END_NS: np.array([], np.int64),
                             "n_saturated": np.array([], np.int64)})
    t = stream.t_ns[stream.saturated]
    pad = round(pad_s * 1e9)
    iv = close_gaps(pd.DataFrame({START_NS: t - pad, END_NS: t + pad + 1}), 1)
    s = iv[START_NS].to_numpy(np.int64)
    e = iv[END_NS].to_numpy(np.int64)
    cnt = np.searchsorted(t, e) - np.searchsorted(t, s)
    return pd.DataFrame({START_NS: s, END_NS: e, "n_saturated": cnt.astype(np.int64)})
