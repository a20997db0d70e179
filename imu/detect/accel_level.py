"""Linear-acceleration level for the accelerometer (gravity) update: Δa = | ‖f‖ − g | -> NONE / LOW / HIGH.

METHOD.md section 3.2: Δa < T1 -> NONE (accelerometer noise from its specification), T1 <= Δa < T2 -> LOW (noise
from the attitude covariance × k), Δa >= T2 -> HIGH (no update). Saturated (clipped) samples are HIGH.

Per sample and causal when ``window_s == 0`` and ``gravity_m_s2`` is given; with ``window_s > 0`` Δa is the
maximum over a trailing window (a short look back, never ahead). With ``gravity_m_s2=None`` the array form
estimates g as the median ‖f‖ of the samples it is given (an offline estimate of what the sensor reads at rest,
which absorbs an accelerometer scale/bias error); the streaming :class:`AccelLevelDetector` uses the running
mean of ‖f‖ instead (causal).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from imu.align import imu_samples
from imu.errors import ImuError
from imu.recording import Recording

G0 = 9.80665


class AccelLevel(IntEnum):
    """Acceleration level of one sample."""

    NONE = 0
    LOW = 1
    HIGH = 2


@dataclass(frozen=True)
class AccelLevelParams:
    """Thresholds on Δa = | ‖f‖ − g | (m/s²) and how g is obtained.

    - ``t1_m_s2`` (0.3): below it the sample is NONE (no linear acceleration beyond noise + bias).
    - ``t2_m_s2`` (1.5): at or above it HIGH (walking peaks reach 3–6 m/s²).
    - ``gravity_m_s2``: g as the accelerometer reads it at rest; None -> estimated (see the module docstring).
    - ``window_s`` (0.0): Δa is the max over a trailing window of this length (0: per sample).
    """

    t1_m_s2: float = 0.3
    t2_m_s2: float = 1.5
    gravity_m_s2: float | None = None
    window_s: float = 0.0

    def __post_init__(self) -> None:
        if not (0 < self.t1_m_s2 < self.t2_m_s2):
            raise ImuError(f"AccelLevelParams: need 0 < t1_m_s2 < t2_m_s2, got {self.t1_m_s2}, {self.t2_m_s2}")
        if self.gravity_m_s2 is not None and not 5.0 < self.gravity_m_s2 < 15.0:
            raise ImuError(f"AccelLevelParams.gravity_m_s2={self.gravity_m_s2} is not a plausible g (m/s²)")
        if self.window_s < 0:
            raise ImuError(f"AccelLevelParams.window_s must be >= 0, got {self.window_s}")


def _levels(da: np.ndarray, p: AccelLevelParams) -> np.ndarray:
    out = np.full(da.shape, AccelLevel.LOW, np.int8)
    out[da < p.t1_m_s2] = AccelLevel.NONE
    out[da >= p.t2_m_s2] = AccelLevel.HIGH
    return out


def _trailing_max(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    from numpy.lib.stride_tricks import sliding_window_view

    pad = np.concatenate([np.full(n - 1, -np.inf), x])
    return sliding_window_view(pad, n).max(axis=1)


def accel_level(accel_m_s2: np.ndarray, params: AccelLevelParams = AccelLevelParams(),
                rate_hz: float | None = None, saturated: np.ndarray | None = None) -> np.ndarray:
    """(N,) int8 :class:`AccelLevel` per sample of ``accel_m_s2`` (N, 3) (m/s², specific force, frame b).

    ``rate_hz`` is needed only when ``params.window_s > 0``; ``saturated`` (N,) bool marks clipped samples
    (-> HIGH).
    """
    f = np.asarray(accel_m_s2, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ImuError(f"accel_level: accel_m_s2 must have shape (N, 3), got {f.shape}")
    norm = np.linalg.norm(f, axis=1)
    g = params.gravity_m_s2 if params.gravity_m_s2 is not None else (
        float(np.median(norm)) if norm.size else G0)
    da = np.abs(norm - g)
    if params.window_s > 0:
        if rate_hz is None or not rate_hz > 0:
            raise ImuError("accel_level: AccelLevelParams.window_s > 0 needs rate_hz")
        da = _trailing_max(da, max(1, round(params.window_s * rate_hz)))
    out = _levels(da, params)
    if saturated is not None:
        out[np.asarray(saturated, bool)] = AccelLevel.HIGH
    return out


def accel_level_rec(rec: Recording, params: AccelLevelParams = AccelLevelParams(),
                    at: str = "accel") -> tuple[np.ndarray, np.ndarray]:
    """Acceleration levels of a Recording: ``(t_ns (N,) int64, levels (N,) int8)``.

    ``at='accel'``: at the accelerometer's own timestamps; ``at='gyro'``: at the gyro timestamps (accelerometer
    interpolated; a sample near a clipped one is HIGH).
    """
    if at == "accel":
        return rec.accel.t_ns, accel_level(rec.accel.values, params, rec.accel.rate_hz, rec.accel.saturated)
    if at == "gyro":
        s = imu_samples(rec)
        return s.t_ns, accel_level(s.accel_m_s2, params, rec.gyro.rate_hz, s.accel_saturated)
    raise ImuError(f"accel_level_rec: at must be 'accel' or 'gyro', got {at!r}")


class AccelLevelDetector:
    """Streaming, causal acceleration level: ``update(accel_m_s2 (3,), saturated=False) -> AccelLevel``.

    g is ``params.gravity_m_s2`` or the running mean of ‖f‖ over the samples seen so far. ``rate_hz``: the
    accelerometer's sample rate (Hz; no default — phones run at 100–200 Hz, the iPhone 4S at 90–107).
    """

    def __init__(self, params: AccelLevelParams, rate_hz: float) -> None:
        self.params = params
        self._n = max(1, round(params.window_s * rate_hz)) if params.window_s > 0 else 1
        self._hist: list[float] = []
        self._sum = 0.0
        self._count = 0

    @property
    def gravity_m_s2(self) -> float:
        if self.params.gravity_m_s2 is not None:
            return float(self.params.gravity_m_s2)
        return self._sum / self._count if self._count else G0

    def update(self, accel_m_s2: np.ndarray, saturated: bool = False) -> AccelLevel:
        f = np.asarray(accel_m_s2, dtype=np.float64).reshape(3)
        norm = float(np.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2))
        self._sum += norm
        self._count += 1
        da = abs(norm - self.gravity_m_s2)
        self._hist.append(da)
        if len(self._hist) > self._n:
            self._hist.pop(0)
        m = max(self._hist)
        if saturated or m >= self.params.t2_m_s2:
            return AccelLevel.HIGH
        return AccelLevel.NONE if m < self.params.t1_m_s2 else AccelLevel.LOW
