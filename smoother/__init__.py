"""gyroref smoother: the offline GTSAM reference smoother (see README and METHOD.md section 6).

``smooth(rec, params) -> Reference``: keyframe poses/velocities/IMU biases linked by preintegrated IMU factors
and a bias random walk, with gravity-direction, pedestrian pseudo-velocity/position, QSMF magnetometer and
zero-rate factors; solved by Gauss–Newton driven from Python; marginal sigma of the gyro bias per keyframe.

Modules: ``params`` (settings), ``smooth`` (entry point, stages, windows), ``graph`` (factor graph of a window),
``factors`` (the custom factors as ``gtsam.CustomFactor``), ``batch`` (the same factors linearised in bulk),
``preintegrate`` (exact sample blocks for gtsam's preintegration, compiled sums), ``kinematics`` (attitude,
strides, gyro-matrix maps), ``solve`` (Gauss–Newton), ``covariance`` (marginals), ``reference`` (the result).
"""

from smoother.errors import SmootherError
from smoother.params import SmootherParams
from smoother.reference import Reference
from smoother.smooth import smooth

__all__ = ["Reference", "SmootherError", "SmootherParams", "smooth"]
