"""gyroref filter: the real-time 21-state EKF of the paper (METHOD.md sections 1-4), with an optional extension
to 27 states (six gyro misalignment terms, ``FilterParams.use_gyro_misalignment``) and an optional
innovation-based (NIS covariance-matching) R for the magnetometer/accelerometer updates.

Public API: :class:`FilterParams`, :class:`GyroCalibrationEKF` (streaming, with :class:`Sample` and
:class:`Snapshot`), :func:`run` (a whole Recording -> :class:`Track`), :class:`Detections` (optional precomputed
causal detector outputs), :class:`FilterError`. Conventions (frames ENU/b, units) are those of :mod:`imu`; the
state layout is in :mod:`filter.state`, the math in :mod:`filter.model`.
"""

from filter.ekf import GyroCalibrationEKF, Sample, Snapshot
from filter.errors import FilterError
from filter.params import FilterParams
from filter.run import Detections, run
from filter.track import Track

__all__ = ["Detections", "FilterError", "FilterParams", "GyroCalibrationEKF", "Sample", "Snapshot", "Track",
           "run"]
