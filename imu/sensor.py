"""The physical sensor: one frozen description of an IMU + magnetometer, shared by simulator and estimators.

:class:`SensorModel` holds what a datasheet (or a static recording) says about the device: white-noise densities,
bias random walks, turn-on bias bounds, full-scale ranges and nominal rates, in SI units (the magnetometer in µT,
as everywhere in gyroref). There is **one value per physical quantity**: the simulator draws its errors from it
(``imu.sim`` device profiles) and the smoother and the EKF take their sensor noise from it.

What this model is *not*: the estimators' own tuning. Their process noise must also absorb walking motion that
their models do not describe (the pseudo-position/velocity constraints, gravity factors during accelerations,
vibration, residual sync errors). Until issue 15 the estimators carried inflated "sensor" noise for that
(smoother ``gyro_noise_density`` 2e-4 rad/s/√Hz, filter ``gyro_noise`` 3e-4 rad/s/√Hz, against the 1.22e-4
rad/s/√Hz = 0.007 deg/s/√Hz of the phone class below). That excess is not sensor physics: it becomes an
estimator-side *motion noise* term, with its own name and docstring, in ``smoother.SmootherParams`` and
``filter.FilterParams`` — never a second value for a quantity defined here.

Device files: :meth:`SensorModel.load` reads a small TOML or JSON file whose keys are the field names below
(values in the field's unit; keys left out keep the default). A few datasheet units are accepted in explicit
keys (:data:`UNIT_KEYS`, e.g. ``gyro_noise_density_deg_s_rthz = 0.007``); any other key is an error naming the
key and the file. ``nan`` means unknown, ``inf`` (ranges only) means "never clips".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from imu.errors import ImuError
from imu.settings import read_settings, write_settings

DEG = math.pi / 180.0
G0 = 9.80665  # standard gravity, m/s² (datasheets quote accelerometer figures in g)

#: Device-file keys that carry a datasheet unit: key → (field, divisor, unit); the field gets
#: value / divisor × unit (so ``accel_noise_density_ug_rthz = 150`` is exactly ``150e-6 * G0``).
UNIT_KEYS: Mapping[str, tuple[str, float, float]] = MappingProxyType({
    "gyro_noise_density_deg_s_rthz": ("gyro_noise_density", 1.0, DEG),
    "accel_noise_density_ug_rthz": ("accel_noise_density", 1e6, G0),
    "gyro_bias_max_deg_s": ("gyro_bias_max_rad_s", 1.0, DEG),
    "accel_bias_max_mg": ("accel_bias_max_m_s2", 1e3, G0),
    "gyro_range_deg_s": ("gyro_range_rad_s", 1.0, DEG),
    "accel_range_g": ("accel_range_m_s2", 1.0, G0),
})

_NONNEGATIVE = ("gyro_noise_density", "gyro_bias_rw", "gyro_bias_max_rad_s", "accel_noise_density",
                "accel_bias_rw", "accel_bias_max_m_s2", "mag_noise_uT")
_RANGES = ("gyro_range_rad_s", "accel_range_m_s2")
_RATES = ("imu_rate_hz", "mag_rate_hz")
_TEXT = ("name", "description")


@dataclass(frozen=True)
class SensorModel:
    """The physical sensor error budget and nominal timing of one device (SI units; mag in µT).

    Defaults: the class of a current phone IMU (Bosch BMI160 / BMI270, TDK ICM-42688 / MPU-6500 datasheets) with
    an AKM AK0991x-class magnetometer; identical to the simulator's default ``phone`` profile
    (``imu.sim.profiles.DeviceProfile()``), which draws its errors from these values.

    Attributes:
        name: short device name (free text, used in reports only; library code never branches on it).
        description: one line on where the values come from.
        gyro_noise_density: white gyro noise (angle random walk), rad/s/√Hz, per axis. Default 0.007 deg/s/√Hz
            = 1.22e-4: BMI270 datasheet typical (performance mode); BMI160 0.008, ICM-42688-P 0.0028,
            MPU-6500 0.01 deg/s/√Hz. Per-sample 1σ at rate f: density·√f.
        gyro_bias_rw: gyro bias random walk, rad/s/√s, per axis. Default 2e-5: not a datasheet figure; of the order
            of the class's in-run bias instability (BMI160 ≈ 6 deg/h ≈ 3e-5 rad/s) over seconds; the
            simulator's phone profile value.
        gyro_bias_max_rad_s: turn-on gyro bias bound per axis, rad/s (the simulator draws uniformly in ±).
            Default 2 deg/s: within the class's typical zero-rate offset (ICM-42688 0.5, BMI160 3 deg/s);
            METHOD.md Table 1 gives ±5 deg/s as the uncalibrated worst case.
        gyro_range_rad_s: gyro full scale, rad/s (readings clip at ±; nan = unknown, inf = never clips).
            Default 2000 deg/s, the usual phone setting of these parts.
        accel_noise_density: white accelerometer noise, m/s²/√Hz, per axis. Default 150 µg/√Hz = 1.47e-3:
            BMI160 datasheet typical; BMI270 160, ICM-42688-P ≈ 70, MPU-6500 300 µg/√Hz.
        accel_bias_rw: accelerometer bias random walk, m/s²/√s, per axis. Default 1e-4: not a datasheet figure;
            consumer-MEMS order of magnitude; the simulator's phone profile value.
        accel_bias_max_m_s2: turn-on accelerometer bias bound per axis, m/s². Default 30 mg: the class's typical
            zero-g offsets are a few tens of mg; METHOD.md Table 1 gives ±60 mg as the worst case.
        accel_range_m_s2: accelerometer full scale, m/s² (nan = unknown, inf = never clips). Default 8 g.
        mag_noise_uT: magnetometer white noise, µT 1σ per sample, per axis. Default 0.4: AK09918-class (0.15 µT
            steps, a few LSB of noise); the tyrex Nexus 5 (AK8963) measures 0.65 µT (imu/sim/profiles.py).
        imu_rate_hz: nominal gyro/accel rate, Hz (nan = take it from the log). Default 200 Hz, Android's
            SENSOR_DELAY_FASTEST class. Estimators use the log's time stamps; this is the simulator's rate.
        mag_rate_hz: nominal magnetometer rate, Hz (nan = from the log). Default 50 Hz.
    """

    name: str = "phone"
    description: str = "typical current phone IMU (BMI160/BMI270 class) with an AK0991x-class magnetometer"
    gyro_noise_density: float = 0.007 * DEG
    gyro_bias_rw: float = 2e-5
    gyro_bias_max_rad_s: float = 2.0 * DEG
    gyro_range_rad_s: float = 2000.0 * DEG
    accel_noise_density: float = 150e-6 * G0
    accel_bias_rw: float = 1e-4
    accel_bias_max_m_s2: float = 0.03 * G0
    accel_range_m_s2: float = 8.0 * G0
    mag_noise_uT: float = 0.4
    imu_rate_hz: float = 200.0
    mag_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        for key in _TEXT:
            if not isinstance(getattr(self, key), str):
                raise ImuError(f"sensor model: {key}={getattr(self, key)!r} must be a string")
        if not self.name:
            raise ImuError("sensor model: name must not be empty")
        for key in _NONNEGATIVE + _RANGES + _RATES:
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ImuError(f"sensor model '{self.name}': {key}={value!r} must be a number")
            object.__setattr__(self, key, float(value))
        for key in _NONNEGATIVE:
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0.0):
                raise ImuError(f"sensor model '{self.name}': {key}={value} must be finite and >= 0")
        for key in _RANGES:
            value = getattr(self, key)
            if not (math.isnan(value) or value > 0.0):
                raise ImuError(f"sensor model '{self.name}': {key}={value} must be > 0 (nan = unknown, "
                               "inf = never clips)")
        for key in _RATES:
            value = getattr(self, key)
            if not (math.isnan(value) or (math.isfinite(value) and value > 0.0)):
                raise ImuError(f"sensor model '{self.name}': {key}={value} must be finite and > 0 "
                               "(nan = from the log)")

    def to_dict(self) -> dict[str, str | float]:
        """The fields as a plain dict (SI keys only; what :meth:`load` reads back to an equal model)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, values: Mapping[str, object], source: str = "sensor model") -> SensorModel:
        """A model from field-name keys (or :data:`UNIT_KEYS`); keys left out keep the defaults.

        Raises :class:`ImuError` naming ``source`` and the key for an unknown key, a key given twice (SI and
        unit key) or a bad value.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        kwargs: dict[str, object] = {}
        for key, value in values.items():
            if key in known:
                field, divisor, unit = key, 1.0, None
            elif key in UNIT_KEYS:
                field, divisor, unit = UNIT_KEYS[key]
            else:
                raise ImuError(f"{source}: unknown key '{key}'; known: {', '.join(sorted(known | set(UNIT_KEYS)))}")
            if field in kwargs:
                raise ImuError(f"{source}: '{key}' sets {field} a second time; give one of {field} or its unit key")
            if unit is not None:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ImuError(f"{source}: {key}={value!r} must be a number")
                value = float(value) / divisor * unit
            kwargs[field] = value
        try:
            return cls(**kwargs)  # type: ignore[arg-type]
        except ImuError as exc:
            raise ImuError(f"{source}: {exc}") from None

    @classmethod
    def load(cls, path: str | Path) -> SensorModel:
        """Read a device file: ``.toml`` (flat table) or ``.json`` (one object); see the module docstring."""
        return cls.from_dict(read_settings(path, "sensor file"), source=f"sensor file {Path(path)}")

    def save(self, path: str | Path) -> Path:
        """Write the model as ``.toml`` or ``.json`` (by the extension), SI keys, atomically (an existing file is
        replaced); returns the path."""
        return write_settings(path, self.to_dict(), "sensor file", overwrite=True)


#: The default physical sensor (a current phone; equal to the simulator's default ``phone`` profile).
DEFAULT_SENSOR = SensorModel()
