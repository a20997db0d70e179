"""The in-memory model of one log: :class:`Recording` and its parts, validated on construction.

Conventions (frames, units, time) are in the :mod:`imu` package docstring.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from imu.columns import END_NS, START_NS
from imu.errors import ImuError

#: Stream names and the unit each one carries (SI, see the package docstring).
STREAM_UNITS: Mapping[str, str] = MappingProxyType(
    {
        "gyro": "rad/s",
        "accel": "m/s^2",
        "mag": "uT",
        "temperature": "degC",
        "device_bias": "rad/s",
        "gyro_bias": "rad/s",
        "accel_bias": "m/s^2",
        "attitude": "q_nb [w,x,y,z]",
        "position": "m",
        "velocity": "m/s",
        "rate": "rad/s",
    }
)

#: A gap is a sample interval longer than this many median intervals (see :meth:`Recording.gaps`).
DEFAULT_GAP_FACTOR = 5.0


def _fmt_t(t_ns: int) -> str:
    return f"t={t_ns} ns ({t_ns * 1e-9:.6f} s)"


@dataclass(frozen=True, eq=False)
class Stream:
    """One sampled signal: ``t_ns`` (N,) int64 strictly increasing, ``values`` (N, k) float64, finite.

    ``saturated`` (N,) bool marks samples at or beyond the sensor's range (kept, flagged, never silently
    clipped further). ``source`` names where it came from (``file:topic``) for error messages.
    """

    name: str
    t_ns: np.ndarray
    values: np.ndarray
    source: str = ""
    saturated: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t_ns)
        v = np.asarray(self.values, dtype=np.float64)
        where = f"stream '{self.name}'" + (f" from {self.source}" if self.source else "")
        if t.ndim != 1 or not np.issubdtype(t.dtype, np.integer):
            raise ImuError(f"{where}: t_ns must be a 1-D integer (ns) array, got dtype {t.dtype} shape {t.shape}")
        t = t.astype(np.int64, copy=False)
        if v.ndim == 1:
            v = v[:, None]
        if v.ndim != 2 or v.shape[0] != t.shape[0]:
            raise ImuError(f"{where}: values shape {v.shape} does not match {t.shape[0]} timestamps")
        if t.shape[0] == 0:
            raise ImuError(f"{where}: stream is empty (no samples)")
        dt = np.diff(t)
        if dt.size and (dt <= 0).any():
            i = int(np.argmax(dt <= 0)) + 1
            kind = "duplicate" if dt[i - 1] == 0 else "non-monotonic"
            raise ImuError(
                f"{where}: {kind} timestamp at sample {i}, {_fmt_t(int(t[i]))} after {_fmt_t(int(t[i - 1]))}; "
                "read with repair=True to sort and drop duplicates (with a warning)"
            )
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.argmax(bad.any(axis=1)))
            raise ImuError(
                f"{where}: non-finite value {v[i].tolist()} at sample {i}, {_fmt_t(int(t[i]))}; "
                "read with repair=True to drop such samples (with a warning)"
            )
        sat = None
        if self.saturated is not None:
            sat = np.asarray(self.saturated, dtype=bool)
            if sat.shape != t.shape:
                raise ImuError(f"{where}: saturated flags shape {sat.shape} != {t.shape}")
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "t_ns", t)
        object.__setattr__(self, "values", v)
        if sat is not None:
            sat.setflags(write=False)
            object.__setattr__(self, "saturated", sat)

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def dim(self) -> int:
        return int(self.values.shape[1])

    @property
    def unit(self) -> str:
        return STREAM_UNITS.get(self.name, "")

    @property
    def rate_hz(self) -> float:
        """Median sample rate in Hz (nan for a single sample)."""
        if len(self) < 2:
            return float("nan")
        return 1e9 / float(np.median(np.diff(self.t_ns)))

    @property
    def n_saturated(self) -> int:
        return 0 if self.saturated is None else int(self.saturated.sum())

    def slice(self, start_ns: int, end_ns: int) -> Stream:
        """Samples with ``start_ns <= t < end_ns`` (raises :class:`ImuError` when none)."""
        i0, i1 = np.searchsorted(self.t_ns, [start_ns, end_ns])
        sat = None if self.saturated is None else self.saturated[i0:i1]
        return Stream(self.name, self.t_ns[i0:i1], self.values[i0:i1], self.source, sat)

    def gaps(self, factor: float = DEFAULT_GAP_FACTOR) -> pd.DataFrame:
        """Intervals between consecutive samples longer than ``factor`` × the median interval.

        Columns: ``start_ns`` (last sample before), ``end_ns`` (first sample after), ``stream``, ``duration_s``.
        """
        dt = np.diff(self.t_ns)
        if dt.size == 0:
            return empty_intervals(stream=str, duration_s=float)
        idx = np.flatnonzero(dt > factor * np.median(dt))
        return pd.DataFrame(
            {
                START_NS: self.t_ns[idx],
                END_NS: self.t_ns[idx + 1],
                "stream": self.name,
                "duration_s": dt[idx] * 1e-9,
            }
        )

    def interp(self, t_ns: np.ndarray) -> np.ndarray:
        """Linear interpolation of ``values`` at ``t_ns`` (held constant outside the stream), (M, k)."""
        tq = (np.asarray(t_ns, dtype=np.int64) - self.t_ns[0]).astype(np.float64)
        ts = (self.t_ns - self.t_ns[0]).astype(np.float64)
        return np.column_stack([np.interp(tq, ts, self.values[:, j]) for j in range(self.dim)])


def empty_intervals(**extra: type) -> pd.DataFrame:
    """An interval table with no rows: ``start_ns, end_ns`` int64 plus typed extra columns."""
    cols: dict[str, Any] = {START_NS: np.array([], np.int64), END_NS: np.array([], np.int64)}
    for k, typ in extra.items():
        cols[k] = np.array([], dtype=object if typ is str else typ)
    return pd.DataFrame(cols)


@dataclass(frozen=True)
class Metadata:
    """What a log is. Free-text fields are '' when unknown.

    ``gyro_range_rad_s`` / ``accel_range_m_s2``: sensor full-scale range when known (saturation detection),
    else nan. ``extra``: any other key/values a reader found (read-only mapping).
    """

    device: str = ""
    sensor_frame: str = "b"
    carry_mode: str = ""
    environment: str = ""
    source: str = ""
    format: str = ""
    gyro_range_rad_s: float = float("nan")
    accel_range_m_s2: float = float("nan")
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "extra", MappingProxyType(dict(self.extra)))

    def vector(self, *keys: str, size: int = 3) -> np.ndarray | None:
        """The first of ``keys`` in ``extra`` that holds a finite ``size``-vector, as float64; else None.

        Known keys: ``'mag_hard_iron_uT'`` (the device's own hard-iron estimate, µT, frame b — readers),
        ``'mocap_bias_half_spread_rad_s'`` (uncertainty of a measured truth bias — tyrex reader).
        """
        for k in keys:
            v = self.extra.get(k)
            if v is None:
                continue
            a = np.asarray(v, np.float64).reshape(-1)
            if a.size == size and np.isfinite(a).all():
                return a
        return None


@dataclass(frozen=True, eq=False)
class Truth:
    """Ground truth carried with a log (simulated, or mocap-derived).

    - ``gyro_bias``: true gyro bias, rad/s, frame b (Stream 'gyro_bias', 3 columns).
    - ``accel_bias``: true accelerometer bias, m/s², frame b.
    - ``attitude``: q_nb [w,x,y,z] (Stream 'attitude', 4 columns).
    - ``position`` (m, n) / ``velocity`` (m/s, n) / ``rate`` (true angular rate, rad/s, b).
    - ``gyro_scale``: (3,) true gyro scale-factor error (dimensionless; measured = (1 + s) * true + bias).
    - ``intervals``: name -> interval table, e.g. ``'quasi_static'``, ``'qsmf'``, ``'carry_mode'``
      (the last with a ``mode`` column).
    """

    gyro_bias: Stream | None = None
    accel_bias: Stream | None = None
    attitude: Stream | None = None
    position: Stream | None = None
    velocity: Stream | None = None
    rate: Stream | None = None
    gyro_scale: np.ndarray | None = None
    intervals: Mapping[str, pd.DataFrame] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "intervals", MappingProxyType(dict(self.intervals)))
        for name, want in (("gyro_bias", 3), ("accel_bias", 3), ("attitude", 4), ("position", 3),
                           ("velocity", 3), ("rate", 3)):
            s = getattr(self, name)
            if s is not None and s.dim != want:
                raise ImuError(f"truth '{name}' must have {want} columns, got {s.dim}")


@dataclass(frozen=True, eq=False)
class Recording:
    """One log: gyro (rad/s), accelerometer specific force (m/s²), optional magnetometer (µT), temperature
    (°C), the device's own gyro-bias estimate (rad/s), truth, metadata and the repairs a reader made.

    Each stream keeps its own int-ns timestamps (phones sample asynchronously). Construct through a reader
    or directly; everything is validated here, and the arrays are read-only.
    """

    gyro: Stream
    accel: Stream
    mag: Stream | None = None
    temperature: Stream | None = None
    device_bias: Stream | None = None
    truth: Truth | None = None
    meta: Metadata = field(default_factory=Metadata)
    repairs: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name, dim in (("gyro", 3), ("accel", 3), ("mag", 3), ("temperature", 1), ("device_bias", 3)):
            s = getattr(self, name)
            if s is None:
                if name in ("gyro", "accel"):
                    raise ImuError(f"{self.meta.source or 'recording'}: no {name} stream")
                continue
            if not isinstance(s, Stream):
                raise ImuError(f"{name} must be an imu.Stream, got {type(s).__name__}")
            if s.dim != dim:
                raise ImuError(f"stream '{name}' from {s.source or self.meta.source}: expected {dim} columns, "
                               f"got {s.dim}")
        object.__setattr__(self, "repairs", tuple(self.repairs))

    # --- derived facts -------------------------------------------------------------------------------
    @property
    def streams(self) -> dict[str, Stream]:
        """The present sensor streams by name (gyro, accel, then optional ones)."""
        out: dict[str, Stream] = {}
        for name in ("gyro", "accel", "mag", "temperature", "device_bias"):
            s = getattr(self, name)
            if s is not None:
                out[name] = s
        return out

    @property
    def t0_ns(self) -> int:
        """Earliest gyro/accel timestamp: the origin of estimators' float seconds."""
        return int(min(self.gyro.t_ns[0], self.accel.t_ns[0]))

    @property
    def t1_ns(self) -> int:
        return int(max(self.gyro.t_ns[-1], self.accel.t_ns[-1]))

    @property
    def duration_s(self) -> float:
        return (self.t1_ns - self.t0_ns) * 1e-9

    def seconds(self, t_ns: np.ndarray) -> np.ndarray:
        """Float seconds since :attr:`t0_ns` (estimator-internal time)."""
        return (np.asarray(t_ns, dtype=np.int64) - self.t0_ns) * 1e-9

    def gaps(self, factor: float = DEFAULT_GAP_FACTOR) -> pd.DataFrame:
        """Gaps of every sensor stream (see :meth:`Stream.gaps`), sorted by start."""
        frames = [s.gaps(factor) for n, s in self.streams.items() if n in ("gyro", "accel", "mag")]
        frames = [f for f in frames if len(f)]
        if not frames:
            return empty_intervals(stream=str, duration_s=float)
        return pd.concat(frames, ignore_index=True).sort_values(START_NS, ignore_index=True)

    def replace(self, **changes: Any) -> Recording:
        """A new Recording with fields replaced (inputs are never mutated)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start_ns: int, end_ns: int) -> Recording:
        """The part with ``start_ns <= t < end_ns``; truth streams are sliced too, intervals clipped."""

        def cut(s: Stream | None) -> Stream | None:
            if s is None:
                return None
            i0, i1 = np.searchsorted(s.t_ns, [start_ns, end_ns])
            return s.slice(start_ns, end_ns) if i1 > i0 else None

        truth = self.truth
        if truth is not None:
            iv = {}
            for k, df in truth.intervals.items():
                d = df[(df[END_NS] > start_ns) & (df[START_NS] < end_ns)].copy()
                d[START_NS] = d[START_NS].clip(lower=start_ns)
                d[END_NS] = d[END_NS].clip(upper=end_ns)
                iv[k] = d.reset_index(drop=True)
            truth = dataclasses.replace(
                truth,
                gyro_bias=cut(truth.gyro_bias), accel_bias=cut(truth.accel_bias), attitude=cut(truth.attitude),
                position=cut(truth.position), velocity=cut(truth.velocity), rate=cut(truth.rate), intervals=iv,
            )
        return dataclasses.replace(
            self,
            gyro=self.gyro.slice(start_ns, end_ns),
            accel=self.accel.slice(start_ns, end_ns),
            mag=cut(self.mag), temperature=cut(self.temperature), device_bias=cut(self.device_bias),
            truth=truth,
        )

    def summary(self) -> dict[str, Any]:
        """Plain-data description (what ``gyroref info`` prints)."""
        return {
            "source": self.meta.source,
            "format": self.meta.format,
            "device": self.meta.device,
            "carry_mode": self.meta.carry_mode,
            "environment": self.meta.environment,
            "duration_s": round(self.duration_s, 3),
            "streams": {
                n: {"samples": len(s), "rate_hz": round(s.rate_hz, 2), "unit": s.unit,
                    "saturated": s.n_saturated, "source": s.source}
                for n, s in self.streams.items()
            },
            "has_truth": self.truth is not None,
            "repairs": list(self.repairs),
        }
