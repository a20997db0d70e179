"""Detectors shared by the smoother and the filter, and stream time offsets.

Every detector is a pure function of a :class:`imu.Recording` (or arrays) with an **offline** form (may look ahead:
centred windows, gap closing, minimum durations) returning an interval table (``start_ns, end_ns`` int64,
half-open, plus documented columns) and a **causal** form (past samples only) both vectorised over a log and as
a streaming object; the two causal forms run the same kernel and agree exactly.

- quasi-static (device at rest): :func:`quasi_static`, :func:`quasi_static_causal`, :class:`QuasiStaticDetector`;
- quasi-static magnetic field: :func:`qsmf`, :func:`qsmf_causal`, :class:`QsmfDetector`, and the field model
  behind them (:func:`fit_field_model`, :func:`hard_iron_and_bias`: hard-iron offset and gyro bias from the
  field's rotation);
- acceleration level for the gravity update: :class:`AccelLevel`, :func:`accel_level`, :func:`accel_level_rec`,
  :class:`AccelLevelDetector`;
- stream time offsets: :func:`estimate_time_offsets`, :func:`apply_time_offsets`; saturation:
  :func:`saturated_intervals`.
"""

from imu.detect.accel_level import (
    AccelLevel,
    AccelLevelDetector,
    AccelLevelParams,
    accel_level,
    accel_level_rec,
)
from imu.detect.field import FieldFit, fit_field_model
from imu.detect.period_join import join_tolerance_uT, same_field
from imu.detect.qsmf import QsmfDetector, QsmfParams, coverage, hard_iron_and_bias, mag_step_gyro, qsmf, qsmf_causal
from imu.detect.quasi_static import QuasiStaticDetector, QuasiStaticParams, quasi_static, quasi_static_causal
from imu.detect.time_offset import TimeOffsets, apply_time_offsets, estimate_time_offsets, saturated_intervals

__all__ = [
    "AccelLevel",
    "AccelLevelDetector",
    "AccelLevelParams",
    "FieldFit",
    "QsmfDetector",
    "QsmfParams",
    "QuasiStaticDetector",
    "QuasiStaticParams",
    "TimeOffsets",
    "accel_level",
    "accel_level_rec",
    "apply_time_offsets",
    "coverage",
    "estimate_time_offsets",
    "fit_field_model",
    "hard_iron_and_bias",
    "join_tolerance_uT",
    "mag_step_gyro",
    "qsmf",
    "qsmf_causal",
    "quasi_static",
    "quasi_static_causal",
    "same_field",
    "saturated_intervals",
]
