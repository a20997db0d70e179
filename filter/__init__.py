"""gyroref filter: the real-time EKF of the paper (METHOD.md sections 1-4), its 21 states extended to 27 (six gyro
misalignment terms), with an innovation-based (NIS covariance-matching) R for the magnetometer/accelerometer
updates and a relative-attitude magnetometer update (stochastic cloning).

Public API: :class:`FilterParams`, :class:`GyroCalibrationEKF` (streaming, with :class:`Sample` and
:class:`Snapshot`), :func:`run` (a whole Recording -> :class:`Track`), :class:`Detections` (optional precomputed
causal detector outputs), :class:`FilterError`. Conventions (frames ENU/b, units) are those of :mod:`imu`; the
state layout is in :mod:`filter.state` and :mod:`filter.kstate`, the math (written once, compiled) in
:mod:`filter.events` and its helpers, every number in :mod:`filter.coeffs`.
"""

from filter.ekf import GyroCalibrationEKF, Sample, Snapshot
from filter.errors import FilterError
from filter.params import FilterParams
from filter.run import Detections, run
from filter.track import Track

__all__ = ["Detections", "FilterError", "FilterParams", "GyroCalibrationEKF", "Sample", "Snapshot", "Track",
           "run"]
