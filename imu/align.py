"""Put asynchronous gyro and accelerometer streams on one time base (the gyro's)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imu.recording import Recording


@dataclass(frozen=True, eq=False)
class ImuSamples:
    """Gyro samples with the accelerometer interpolated to their times.

    ``t_ns`` (N,) int64; ``gyro_rad_s`` (N, 3); ``accel_m_s2`` (N, 3), frame b; ``accel_saturated`` (N,) bool:
    True where a saturated accelerometer sample is within one accelerometer interval; ``gyro_saturated`` (N,).
    """

    t_ns: np.ndarray
    gyro_rad_s: np.ndarray
    accel_m_s2: np.ndarray
    gyro_saturated: np.ndarray
    accel_saturated: np.ndarray

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


def imu_samples(rec: Recording) -> ImuSamples:
    """Gyro-timed IMU samples: accelerometer linearly interpolated to each gyro timestamp (held at the ends)."""
    t = rec.gyro.t_ns
    acc = rec.accel.interp(t)
    gsat = np.zeros(len(t), bool) if rec.gyro.saturated is None else rec.gyro.saturated.copy()
    asat = np.zeros(len(t), bool)
    if rec.accel.saturated is not None and rec.accel.saturated.any():
        ta = rec.accel.t_ns
        j = np.clip(np.searchsorted(ta, t), 1, len(ta) - 1)
        asat = rec.accel.saturated[j] | rec.accel.saturated[j - 1]
    return ImuSamples(t, rec.gyro.values, acc, gsat, asat)
