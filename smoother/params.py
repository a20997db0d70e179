"""Settings of the reference smoother (:class:`SmootherParams`): one frozen dataclass, SI units.

Only physical inputs, the estimator's own noise terms and the compute budget are settings. Everything the
smoother derives from the log (stride period, walking speed and extent, travel-direction correlation, the
misalignment model, the magnetic field grouping, the sigma's unit weight and residual correlation) is estimated
on every log and reported in ``Reference.diagnostics``; the remaining numeric constants are documented where
they are used (module-level constants of :mod:`smoother.imu_factors`, :mod:`smoother.gravity`,
:mod:`smoother.velocity`, :mod:`smoother.magnetometer`, :mod:`smoother.zero_rate`, :mod:`smoother.gyro_matrix`,
:mod:`smoother.sigma`, :mod:`smoother.solve`, :mod:`smoother.smooth`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from imu.sensor import DEFAULT_SENSOR, G0, SensorModel
from smoother.device import DeviceProfile
from smoother.errors import SmootherError

#: The constraint families and estimated states of the model (:attr:`SmootherParams.model_parts`).
MODEL_PARTS: frozenset[str] = frozenset(
    ("gravity", "velocity", "pseudo_position", "mag", "zero_rate", "gyro_scale", "time_offsets")
)

# The smoother's total noise per quantity: sensor (DEFAULT_SENSOR) and estimator term combined in quadrature.
# These totals are the values the smoother's model was built and validated with (the simulated paper
# protocol and the real walks in bench/RESULTS.md); the estimator terms' defaults are what they add to the
# default sensor, so that a user's own sensor file changes the sensor share only.
_TOTAL_GYRO_NOISE = 2.0e-4  # rad/s/√Hz
_TOTAL_ACCEL_NOISE = 2.0e-3  # m/s²/√Hz
_TOTAL_GYRO_BIAS_RW = 5.0e-5  # rad/s/√s
_TOTAL_ACCEL_BIAS_RW = 1.0e-3  # m/s²/√s
_TOTAL_MAG_NOISE_UT = 1.0  # µT


def _excess(total: float, sensor: float) -> float:
    """√(total² − sensor²), the estimator term that brings ``sensor`` to ``total`` in quadrature."""
    return math.sqrt((total - sensor) * (total + sensor))


def in_quadrature(a: float, b: float) -> float:
    """√(a² + b²): a sensor noise and the estimator's term on top of it."""
    return math.hypot(a, b)


@dataclass(frozen=True)
class SmootherParams:
    """Every setting of :func:`smoother.smooth`.

    Physical inputs
        sensor: the physical sensor (:class:`imu.sensor.SensorModel`; default ``DEFAULT_SENSOR``, a current
            phone IMU class, datasheet values): white gyro / accelerometer noise densities, gyro / accelerometer
            bias random walks, magnetometer white noise, and the full-scale ranges (a sample at the range counts
            as clipped, as the readers' saturation flags do). A device file: ``SensorModel.load(path)``.
        gravity_m_s2: local gravity magnitude (m/s²; default ``imu.sensor.G0`` = 9.80665, standard gravity) of
            the IMU factors' navigation frame (ENU, z up).
        gyro_scale_prior: 1-sigma prior of each gyro scale-factor error around 0 (dimensionless; default 0.03:
            consumer MEMS gyro datasheets give a sensitivity tolerance of ±1–3 %).
        gyro_misalignment_prior: 1-sigma prior of each symmetric off-diagonal gyro-matrix term around 0
            (dimensionless; default 0.01: datasheet cross-axis sensitivity of consumer gyros, ±1 %).
        device: the device's gyro matrix measured on several of its logs (:class:`smoother.device.DeviceProfile`,
            from :func:`smoother.device.estimate_profile` or a file, ``DeviceProfile.load(path)``) or None
            (default: no profile). With one, the gyro-matrix prior is centred on the profile's mean with its 1σ
            for a new log of the device, in place of 0 ± ``gyro_scale_prior`` (and 0 ± ``gyro_misalignment_prior``
            where the profile has the misalignment); the loop starts from that matrix, and the misalignment test
            asks whether the log's misalignment differs from the profile's.

    Estimator terms (what the model does not describe, combined in quadrature with the sensor's values)
        motion_gyro_noise: white gyro-rate error of the IMU factors beyond the sensor's noise (rad/s/√Hz):
            unmodelled high-frequency motion of a hand-held or carried phone (vibration, the keyframe
            discretisation of the preintegration blocks), and the zero-rate factors' per-sample noise. Default:
            the smoother's 2e-4 rad/s/√Hz total less ``DEFAULT_SENSOR`` (1.58e-4).
        motion_accel_noise: the same for the specific force (m/s²/√Hz): impacts and vibration of walking.
            Default: a 2e-3 m/s²/√Hz total less the default sensor's (1.36e-3).
        gyro_bias_drift: gyro bias random walk beyond the sensor's (rad/s/√s): temperature-driven and
            turn-on drift of a phone warming in a hand or pocket, which a pure random walk understates over a
            log. Default: a 5e-5 total less the default sensor's 2e-5 (4.58e-5).
        accel_bias_drift: the same for the accelerometer bias (m/s²/√s; default: a 1e-3 total less the default
            sensor's 1e-4, 9.95e-4): the accelerometer bias also absorbs the slowly varying specific-force error
            of the stride-averaged gravity direction.
        mag_disturbance_uT: magnetometer error beyond the sensor's white noise (µT, 1-sigma per axis per
            reading): residual field gradients inside a quasi-static field period and the reading's dynamic errors
            (hard-iron residual, timing). Default: a 1 µT total less the default sensor's 0.4 (0.92).

    Keyframes, model and compute budget
        keyframe_hz: keyframe rate (Hz; default 1): one pose/velocity/bias state per keyframe, one gravity factor
            and one velocity prior each. Everything spacing-dependent is in seconds (the bias random walk ∝ √Δt,
            displacement baselines, magnetometer readings a second), so the rate sets the discretisation only.
        model_parts: which constraint families and estimated states the model contains (default: all of
            :data:`MODEL_PARTS`: 'gravity', 'velocity' (pedestrian velocity prior), 'pseudo_position'
            (displacement bounds), 'mag' (QSMF magnetometer fields), 'zero_rate', 'gyro_scale' (the joint gyro
            scale/misalignment matrix), 'time_offsets' (mag/accel time offsets against the gyro)). Leaving one
            out is for ablation studies and for logs where a constraint does not hold (e.g. no magnetometer use
            in a steel structure).
        window_s: logs longer than this are solved in overlapping windows of at most this length (s; default
            1200: bounded memory, cost linear in length; :data:`smoother.smooth.WINDOW_OVERLAP_FRACTION` of it
            overlaps).
        max_iterations: Gauss–Newton iterations per solve (default 30; a solve that needs more returns
            ``status='not_converged'``).
        bias_tol_rad_s: a solve has converged when no keyframe gyro bias moves by more than this (rad/s; default
            1e-5 = 0.0006 deg/s, 30× below the 0.02 deg/s accuracy target of the simulated protocol).
    """

    sensor: SensorModel = DEFAULT_SENSOR
    gravity_m_s2: float = G0
    gyro_scale_prior: float = 0.03
    gyro_misalignment_prior: float = 0.01
    device: DeviceProfile | None = None

    motion_gyro_noise: float = _excess(_TOTAL_GYRO_NOISE, DEFAULT_SENSOR.gyro_noise_density)
    motion_accel_noise: float = _excess(_TOTAL_ACCEL_NOISE, DEFAULT_SENSOR.accel_noise_density)
    gyro_bias_drift: float = _excess(_TOTAL_GYRO_BIAS_RW, DEFAULT_SENSOR.gyro_bias_rw)
    accel_bias_drift: float = _excess(_TOTAL_ACCEL_BIAS_RW, DEFAULT_SENSOR.accel_bias_rw)
    mag_disturbance_uT: float = _excess(_TOTAL_MAG_NOISE_UT, DEFAULT_SENSOR.mag_noise_uT)

    keyframe_hz: float = 1.0
    model_parts: frozenset[str] = MODEL_PARTS
    window_s: float = 1200.0
    max_iterations: int = 30
    bias_tol_rad_s: float = 1.0e-5

    def __post_init__(self) -> None:
        if self.device is not None and not isinstance(self.device, DeviceProfile):
            raise SmootherError(
                "SmootherParams.device must be a smoother.device.DeviceProfile or None, got "
                f"{type(self.device).__name__}"
            )
        if not isinstance(self.sensor, SensorModel):
            raise SmootherError(
                f"SmootherParams.sensor must be an imu.sensor.SensorModel, got {type(self.sensor).__name__}"
            )
        for name in ("gravity_m_s2", "gyro_scale_prior", "gyro_misalignment_prior", "keyframe_hz", "window_s",
                     "bias_tol_rad_s"):  # fmt: skip
            v = getattr(self, name)
            if not (v > 0):
                raise SmootherError(f"SmootherParams.{name} must be > 0, got {v!r}")
        for name in ("motion_gyro_noise", "motion_accel_noise", "gyro_bias_drift", "accel_bias_drift",
                     "mag_disturbance_uT"):  # fmt: skip
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise SmootherError(f"SmootherParams.{name} must be finite and >= 0, got {v!r}")
        for name, total in (("gyro_noise_density", self.gyro_noise_density), ("accel_noise_density",
                            self.accel_noise_density), ("gyro_bias_rw", self.gyro_bias_rw),
                            ("accel_bias_rw", self.accel_bias_rw), ("mag_noise_uT", self.mag_sigma_uT)):  # fmt: skip
            if not total > 0:
                raise SmootherError(
                    f"SmootherParams: sensor.{name} and its estimator term are both 0; the model needs a noise > 0"
                )
        if self.keyframe_hz > 50:
            raise SmootherError(f"SmootherParams.keyframe_hz={self.keyframe_hz} is above 50 Hz; use 1-10 Hz")
        parts = self.model_parts
        if not isinstance(parts, frozenset) or not parts <= MODEL_PARTS:
            raise SmootherError(
                f"SmootherParams.model_parts must be a frozenset of {sorted(MODEL_PARTS)}, got {parts!r}"
            )
        if self.device is not None and "gyro_scale" not in parts:
            raise SmootherError(
                f"SmootherParams.device (profile '{self.device.name}') is the prior of the gyro matrix, but "
                "'gyro_scale' is not in model_parts; add it or leave device=None"
            )
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int) or self.max_iterations < 1:
            raise SmootherError(f"SmootherParams.max_iterations must be an integer >= 1, got {self.max_iterations!r}")

    def uses(self, part: str) -> bool:
        """Whether ``part`` (one of :data:`MODEL_PARTS`) is in the model."""
        return part in self.model_parts

    def gyro_matrix_prior(self, n_params: int) -> tuple[np.ndarray, np.ndarray]:
        """The prior of the gyro matrix I + E (measured = (I + E) ω + b): its mean E0 (3, 3) and the 1σ (n_params,)
        of the n_params estimated terms (3: the scale; 6: + the symmetric misalignment [xy, xz, yz]). Without a
        ``device`` profile E0 = 0 with ``gyro_scale_prior`` / ``gyro_misalignment_prior``; with one, the
        profile's mean and 1σ (the misalignment's datasheet prior where the profile has none)."""
        mis_sigma = np.full(3, self.gyro_misalignment_prior)
        if self.device is None:
            return np.zeros((3, 3)), np.r_[np.full(3, self.gyro_scale_prior), mis_sigma][:n_params]
        d = self.device
        if d.gyro_misalignment_sigma is not None:
            mis_sigma = np.asarray(d.gyro_misalignment_sigma, dtype=np.float64)
        return d.gyro_matrix_error(), np.r_[np.asarray(d.gyro_scale_sigma, dtype=np.float64), mis_sigma][:n_params]

    # the model's noise per quantity: sensor ⊕ estimator term
    @property
    def gyro_noise_density(self) -> float:
        """White gyro noise of the IMU factors, rad/s/√Hz: ``sensor.gyro_noise_density`` ⊕ ``motion_gyro_noise``."""
        return in_quadrature(self.sensor.gyro_noise_density, self.motion_gyro_noise)

    @property
    def accel_noise_density(self) -> float:
        """White specific-force noise, m/s²/√Hz: ``sensor.accel_noise_density`` ⊕ ``motion_accel_noise``."""
        return in_quadrature(self.sensor.accel_noise_density, self.motion_accel_noise)

    @property
    def gyro_bias_rw(self) -> float:
        """Gyro bias random walk of the bias links, rad/s/√s: ``sensor.gyro_bias_rw`` ⊕ ``gyro_bias_drift``."""
        return in_quadrature(self.sensor.gyro_bias_rw, self.gyro_bias_drift)

    @property
    def accel_bias_rw(self) -> float:
        """Accelerometer bias random walk, m/s²/√s: ``sensor.accel_bias_rw`` ⊕ ``accel_bias_drift``."""
        return in_quadrature(self.sensor.accel_bias_rw, self.accel_bias_drift)

    @property
    def mag_sigma_uT(self) -> float:
        """Magnetometer sigma of the field factors, µT: ``sensor.mag_noise_uT`` ⊕ ``mag_disturbance_uT``."""
        return in_quadrature(self.sensor.mag_noise_uT, self.mag_disturbance_uT)

    def as_dict(self) -> dict[str, object]:
        """Plain-data copy (for diagnostics; the sensor as its dict, the parts sorted)."""
        out: dict[str, object] = {f.name: getattr(self, f.name) for f in fields(self)}
        out["sensor"] = self.sensor.to_dict()
        out["model_parts"] = sorted(self.model_parts)
        out["device"] = None if self.device is None else self.device.to_dict()
        return out
