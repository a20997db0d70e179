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

DEG = math.pi / 180.0


@dataclass(frozen=True)
class FilterParams:
    """Settings of :class:`filter.GyroCalibrationEKF` and :func:`filter.run` (SI units; angles in rad).

    Sensor noise (white, continuous-time densities; the values the filter assumes, i.e. sensor physics plus the
    walking motion the models leave out):

    - ``gyro_noise`` (rad/s/√Hz, default 3e-4 ≈ 0.017 deg/s/√Hz): the angle random walk the attitude propagation
      assumes. A phone-class gyro's datasheet white noise is about 1.2e-4 (0.007 deg/s/√Hz, e.g. the BMI160/ICM
      class); the rest stands for unmodelled rate errors on a moving device (vibration, g-sensitivity).
    - ``accel_noise`` (m/s²/√Hz, default 2e-3): the velocity random walk (datasheet class 1–2e-3).
    - ``mag_noise_uT`` (µT 1σ per sample, default 0.5): the magnetometer's white noise (AK09916/AK8963 class
      0.3–0.6 µT; the Nexus 5's second differences of |m| give 0.4 µT).

    Gyro bias b_g (rad/s): random walk (METHOD.md eq. 3 with τ = ∞: a phone's turn-on bias is several deg/s and
    a finite τ would pull the estimate toward zero), initial 1σ ``gyro_bias_sigma0`` (5 deg/s, the paper's
    Table 1 for consumer gyros). Its drive while the magnetometer innovations are time-correlated is
    ``gyro_bias_drive`` (rad/s/√s, default 1e-4: the sensor's own bias instability is ~2e-5; the rest stands for
    walking-motion errors the updates do not model, whose fingerprint is time-correlated innovations); where
    they are white the filter adapts it toward ``gyro_bias_drive_white`` (default 5e-5, a datasheet-class
    thermal drift: 0.02 deg/s/°C × 1–2 °C over a two-minute walk), geometrically in the long window's whiteness
    weight (:func:`filter.model.white_drive`). Accelerometer bias drive ``accel_bias_drive`` (m/s²/√s, 1e-4).

    Updates (the paper's structure: pseudo-position, accelerometer, QSMF magnetometer, quasi-static zero rate):

    - ``accel_window_sigma`` (m/s² per axis, default 0.5): the 1σ of the mean specific force over an
      accelerometer window (about a stride) as an observation of −g — the walker's mean acceleration over a
      stride (0.15–0.45 m/s² rms on simulated walking; the filter inflates it from its own innovations).
    - ``pseudo_vel_sigma_m_s`` (m/s, default 1.5): the pseudo-velocity v_n = 0 with this 1σ (a walker's speed
      is bounded; brisk walking is 1.5 m/s).
    - ``mag_sigma_floor_uT`` (µT, default 1.0): the field error the magnetometer model leaves out (a body moving
      through indoor field gradients of ~1 µT per 0.1 m), added in quadrature to ``mag_noise_uT``.
    - ``mag_sync_sigma_s`` (s, default 0.03): the residual magnetometer/gyro time-sync error and magnetometer
      lag that a rotating device turns into a field error ``|ω̂ × m_b| σ_t``; where the long window's
      innovations are white the filter adapts it toward ``mag_sync_sigma_white_s`` (default 0.0075 s, a quarter
      of a 10-ms sample interval's scatter plus the lag estimate's own error) like the bias drive.
    - ``zero_rate_floor`` (rad/s, default 0.05 deg/s): the residual sway of a device held "still", added in
      quadrature to the gyro white noise of the quasi-static mean.
    - ``use_mag`` (default True): use the magnetometer when the log has one.

    ``gravity``: |g| in m/s² (``nan`` = 9.80665, standard gravity; local g is within ±0.03 of it).
    ``output_hz``: rate of the output Track (flags OR-ed over each output interval). ``kernel``: ``'numba'``
    (the compiled event loop) or ``'python'`` (the streaming class, the same math uncompiled).
    """

    gyro_noise: float = 3e-4
    accel_noise: float = 2e-3
    mag_noise_uT: float = 0.5

    gyro_bias_sigma0: float = 5.0 * DEG
    gyro_bias_drive: float = 1e-4
    gyro_bias_drive_white: float = 5e-5
    accel_bias_drive: float = 1e-4

    accel_window_sigma: float = 0.5
    pseudo_vel_sigma_m_s: float = 1.5
    mag_sigma_floor_uT: float = 1.0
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
