"""Device profiles: a simulated device = its physical sensor (imu.sensor) + simulator-only errors and timing."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from imu.errors import ImuError
from imu.sensor import DEFAULT_SENSOR, DEG, G0, SensorModel


@dataclass(frozen=True)
class DeviceProfile:
    """One simulated device: its physical sensor (:class:`~imu.sensor.SensorModel`) plus the simulator-only errors.

    ``sensor`` holds every quantity the estimators share (noise densities, bias random walks, turn-on bias bounds,
    ranges, nominal rates; default :data:`~imu.sensor.DEFAULT_SENSOR`, a typical current phone). The other fields
    are errors only the simulator draws (the estimators see them as unmodelled):

    Timing: ``temperature_rate_hz`` (0 = no temperature stream), ``jitter_s`` (1-sigma timestamp jitter, s; the
    value is sampled at the stamped time), ``accel_phase_s`` (offset of the accel sample grid vs the gyro grid, s),
    ``mag_lag_s`` (the mag stamps are late by this much: a mag sample stamped t measured the field at t − lag).

    Gyro (rad/s): ``gyro_noise_lowpass`` (0 = white; else the noise passes a first-order low-pass
    y_k = α y_k-1 + (1 − α) x_k with this α, as a driver's DLPF does: same density at low frequency, less
    per-sample variance), ``gyro_temp_coeff_max`` (rad/s/°C, uniform in ±),
    ``gyro_scale_range`` (|scale-factor error| uniform in [lo, hi], random sign), ``gyro_misalignment`` (1-sigma of
    each off-diagonal of M, rad), ``gyro_lsb`` (quantisation step, 0 = none).

    Accelerometer (m/s²): same fields with ``accel_`` prefix (it clips, and flags, at ``sensor.accel_range_m_s2``).

    Magnetometer (µT): ``mag_lsb``, ``mag_hard_iron`` (residual hard-iron, uniform in ± per axis, constant in b).

    Temperature (°C): ``temp_start_c`` ± ``temp_start_spread_c``, warming by ``temp_rise_c`` with time constant
    ``temp_tau_s``; the stream has ``temp_noise_c`` noise and ``temp_lsb_c`` steps.
    """

    name: str = "phone"
    description: str = "typical current phone (paper Table 1 error budget)"
    sensor: SensorModel = DEFAULT_SENSOR
    temperature_rate_hz: float = 1.0
    jitter_s: float = 1e-4
    accel_phase_s: float = 1.3e-3
    mag_lag_s: float = 0.0
    gyro_noise_lowpass: float = 0.0
    gyro_temp_coeff_max: float = 0.02 * DEG
    gyro_scale_range: tuple[float, float] = (0.01, 0.03)
    gyro_misalignment: float = 0.002
    gyro_lsb: float = 2000.0 * DEG / 32768.0
    accel_temp_coeff_max: float = 0.2e-3 * G0
    accel_scale_range: tuple[float, float] = (0.0, 0.01)
    accel_misalignment: float = 0.002
    accel_lsb: float = 8.0 * G0 / 32768.0
    mag_lsb: float = 0.15
    mag_hard_iron: float = 0.0
    temp_start_c: float = 27.0
    temp_start_spread_c: float = 3.0
    temp_rise_c: float = 2.0
    temp_tau_s: float = 300.0
    temp_noise_c: float = 0.03
    temp_lsb_c: float = 0.01

    def __post_init__(self) -> None:
        s = self.sensor
        if not (math.isfinite(s.imu_rate_hz) and math.isfinite(s.mag_rate_hz) and self.temperature_rate_hz >= 0):
            raise ImuError(f"device profile '{self.name}': the simulator needs the sensor's rates "
                           f"(imu_rate_hz={s.imu_rate_hz}, mag_rate_hz={s.mag_rate_hz}, "
                           f"temperature_rate_hz={self.temperature_rate_hz} >= 0)")
        for key in ("gyro_range_rad_s", "accel_range_m_s2"):
            if math.isnan(getattr(s, key)):
                raise ImuError(f"device profile '{self.name}': the simulator needs the sensor's {key} "
                               "(nan = unknown); use inf for no clipping")
        if not 0 <= self.mag_lag_s <= 0.5:
            raise ImuError(f"device profile '{self.name}': mag_lag_s={self.mag_lag_s} outside [0, 0.5] s")


#: Error-free device (for self-consistency checks): no noise, bias, scale, quantisation, jitter or clipping.
IDEAL = DeviceProfile(
    name="ideal", description="error-free sensors on one common time grid (self-consistency checks)",
    sensor=SensorModel(name="ideal", description="error-free sensor (no noise, bias or clipping)",
                       gyro_noise_density=0.0, gyro_bias_rw=0.0, gyro_bias_max_rad_s=0.0, gyro_range_rad_s=math.inf,
                       accel_noise_density=0.0, accel_bias_rw=0.0, accel_bias_max_m_s2=0.0,
                       accel_range_m_s2=math.inf, mag_noise_uT=0.0),
    temperature_rate_hz=0.0, jitter_s=0.0, accel_phase_s=0.0, gyro_temp_coeff_max=0.0,
    gyro_scale_range=(0.0, 0.0), gyro_misalignment=0.0, gyro_lsb=0.0, accel_temp_coeff_max=0.0,
    accel_scale_range=(0.0, 0.0), accel_misalignment=0.0, accel_lsb=0.0, mag_lsb=0.0, temp_rise_c=0.0,
    temp_start_spread_c=0.0)

#: LG Nexus 5 (InvenSense MPU-6515 + AK8963) fitted to the tyrex static recordings calib_gyr_Nexus5_d1..d3
#: (bench/realism.py): gyro Allan deviation at 1 s ≈ 0.0065 deg/s with per-sample std ≈ 0.05 deg/s (low-passed
#: noise, α = 0.54), accel per-sample std ≈ 0.026 m/s² (≈ 190 µg/√Hz), mag std ≈ 0.65 µT, values in steps of
#: 2^-16, 198.59 / 49.65 Hz with µs-level jitter; clipping at ±19.553 m/s² (±2 g); magnetometer 28 ms late
#: (REAL-DATA-NOTES pitfall 1); bias as large as its +4 deg/s on z.
NEXUS5 = DeviceProfile(
    name="nexus5", description="LG Nexus 5 fitted to the tyrex recordings (±2 g accel, mag 28 ms late)",
    sensor=SensorModel(name="nexus5", description="InvenSense MPU-6515 + AK8963 fitted to tyrex static logs",
                       gyro_noise_density=0.0065 * DEG, gyro_bias_max_rad_s=4.5 * DEG,
                       accel_noise_density=190e-6 * G0, accel_bias_max_m_s2=0.02 * G0, accel_range_m_s2=19.553,
                       mag_noise_uT=0.65, imu_rate_hz=198.59, mag_rate_hz=49.65),
    jitter_s=5e-6, accel_phase_s=0.7e-3, mag_lag_s=0.028, gyro_noise_lowpass=0.54, gyro_lsb=2.0**-16,
    accel_lsb=2.0**-16, mag_lsb=0.0)

PROFILES: Mapping[str, DeviceProfile] = MappingProxyType({p.name: p for p in (DeviceProfile(), IDEAL, NEXUS5)})


def sensor_model(profile: str | DeviceProfile) -> SensorModel:
    """The physical sensor of a simulated device (a profile or its name, :func:`get_profile`)."""
    return (get_profile(profile) if isinstance(profile, str) else profile).sensor


def get_profile(name: str) -> DeviceProfile:
    """The profile called ``name`` (raises :class:`ImuError` listing the known ones)."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ImuError(f"unknown device profile '{name}'; known: {', '.join(PROFILES)}") from None
