"""Parameters of the real-time EKF (one frozen dataclass, documented defaults and units).

The public settings are the physical inputs of the filter (sensor noise, the walker's motion it does not model,
local gravity) and the output choices. Every other number the EKF uses is a documented tuning constant of
:mod:`filter.coeffs` (meaning, unit, rationale), gathered with these into one typed record,
:class:`filter.coeffs.Coefficients`, that both the streaming class and the compiled event loop read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

from filter.errors import FilterError
from imu.sensor import DEFAULT_SENSOR, SensorModel

DEG = math.pi / 180.0


def _excess(total: float, sensor_part: float) -> float:
    """The estimator's own term that, combined in quadrature with ``sensor_part``, gives ``total``."""
    return math.sqrt(total * total - sensor_part * sensor_part)


@dataclass(frozen=True)
class FilterParams:
    """Settings of :class:`filter.GyroCalibrationEKF` and :func:`filter.run` (SI units; angles in rad).

    The physical sensor, ``sensor`` (:class:`imu.sensor.SensorModel`, default ``DEFAULT_SENSOR``): its white
    noise densities (gyro angle random walk, accelerometer velocity random walk), bias random walks and
    magnetometer noise are the sensor physics of the process and measurement noise; its accelerometer range marks
    clipped samples when the reader gives no saturation flags. On top of it the filter adds its own terms for what
    its models leave out, each combined in quadrature with the sensor's value:

    - ``gyro_motion_noise`` (rad/s/√Hz, default 2.74e-4): unmodelled rate errors on a moving device (vibration,
      g-sensitivity, the mechanisation's discretisation over a swing); with the default sensor's 1.22e-4 the
      attitude propagation assumes 3e-4 (≈ 0.017 deg/s/√Hz).
    - ``accel_motion_noise`` (m/s²/√Hz, default 1.36e-3): unmodelled specific-force errors (vibration, lever arm
      of a swinging device); 2e-3 in total with the default sensor.

    Gyro bias b_g (rad/s): random walk (METHOD.md eq. 3 with τ = ∞: a phone's turn-on bias is several deg/s and
    a finite τ would pull the estimate toward zero), initial 1σ ``gyro_bias_sigma0`` (5 deg/s, the paper's
    Table 1 for consumer gyros). Its drive is the sensor's bias random walk plus, in quadrature, a walking-motion
    term the filter adapts from its own magnetometer innovations: ``gyro_bias_motion_drive`` (rad/s/√s, default
    9.8e-5, 1e-4 in total with the default sensor's 2e-5) while they are time-correlated (the fingerprint of
    walking-motion errors the updates do not model), toward ``gyro_bias_motion_drive_white`` (default 4.6e-5,
    5e-5 in total: a datasheet-class thermal drift, 0.02 deg/s/°C × 1–2 °C over a two-minute walk) where they are
    white, geometrically in the long window's whiteness weight (:func:`filter.kernel_adapt._white_drive`). The
    accelerometer bias drive is the sensor's random walk.

    Updates (the paper's structure: pseudo-position, accelerometer, QSMF magnetometer, quasi-static zero rate):

    - ``accel_window_sigma`` (m/s² per axis, default 0.5): the 1σ of the mean specific force over an
      accelerometer window (about a stride) as an observation of −g — the walker's mean acceleration over a
      stride (0.15–0.45 m/s² rms on simulated walking; the filter inflates it from its own innovations).
    - ``pseudo_vel_sigma_m_s`` (m/s, default 1.5): the pseudo-velocity v_n = 0 with this 1σ (a walker's speed
      is bounded; brisk walking is 1.5 m/s).
    - ``mag_sigma_floor_uT`` (µT, default 1.04): the field error the magnetometer model leaves out (a body moving
      through indoor field gradients of ~1 µT per 0.1 m), added in quadrature to the sensor's magnetometer noise
      (1.25 µT² in total with the default sensor's 0.4 µT).
    - ``mag_sync_sigma_s`` (s, default 0.03): the residual magnetometer/gyro time-sync error and magnetometer
      lag that a rotating device turns into a field error ``|ω̂ × m_b| σ_t``; where the long window's
      innovations are white the filter adapts it toward ``mag_sync_sigma_white_s`` (default 0.0075 s, a quarter
      of a 10-ms sample interval's scatter plus the lag estimate's own error) like the bias drive.
    - ``zero_rate_floor`` (rad/s, default 0.05 deg/s): the residual sway of a device held "still", added in
      quadrature to the gyro white noise of the quasi-static mean.
    - ``use_mag`` (default True): use the magnetometer when the log has one.

    ``gravity``: |g| in m/s² (``nan`` = 9.80665, standard gravity; local g is within ±0.03 of it).
    ``output_hz``: rate of the output Track (flags OR-ed over each output interval). ``kernel``: ``'numba'``
    (the compiled event loop) or ``'python'`` (the same event loop and functions run uncompiled, :mod:`filter.plain`;
    for tests: a few hundred times slower).
    """

    sensor: SensorModel = DEFAULT_SENSOR
    gyro_motion_noise: float = _excess(3e-4, DEFAULT_SENSOR.gyro_noise_density)
    accel_motion_noise: float = _excess(2e-3, DEFAULT_SENSOR.accel_noise_density)

    gyro_bias_sigma0: float = 5.0 * DEG
    gyro_bias_motion_drive: float = _excess(1e-4, DEFAULT_SENSOR.gyro_bias_rw)
    gyro_bias_motion_drive_white: float = _excess(5e-5, DEFAULT_SENSOR.gyro_bias_rw)

    accel_window_sigma: float = 0.5
    pseudo_vel_sigma_m_s: float = 1.5
    mag_sigma_floor_uT: float = _excess(math.sqrt(1.0**2 + 0.5**2), DEFAULT_SENSOR.mag_noise_uT)
    mag_sync_sigma_s: float = 0.03
    mag_sync_sigma_white_s: float = 0.0075
    zero_rate_floor: float = 0.05 * DEG
    use_mag: bool = True

    gravity: float = float("nan")
    output_hz: float = 10.0
    kernel: Literal["numba", "python"] = "numba"

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("use_mag", "kernel"):
                continue
            if f.name == "sensor":
                if not isinstance(v, SensorModel):
                    raise FilterError(f"FilterParams.sensor = {v!r}: must be an imu.sensor.SensorModel "
                                      "(SensorModel.load(path) reads a device file)")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise FilterError(f"FilterParams.{f.name} = {v!r}: must be a number")
            if f.name != "gravity" and (math.isnan(v) or v < 0 or math.isinf(v)):
                raise FilterError(f"FilterParams.{f.name} = {v}: must be a non-negative finite number")
        if not self.output_hz > 0:
            raise FilterError(f"FilterParams.output_hz = {self.output_hz}: must be a positive finite number")
        if self.kernel not in ("numba", "python"):
            raise FilterError(f"FilterParams.kernel = {self.kernel!r}: use 'numba' or 'python'")
        g = self.gravity
        if not math.isnan(g) and not 9.0 < g < 10.5:
            raise FilterError(f"FilterParams.gravity = {g} m/s^2 is implausible; use nan for standard gravity")


#: The default settings (a module-level instance, usable as a function default).
DEFAULT_PARAMS = FilterParams()
