"""gyroref smoother: the offline GTSAM reference smoother (see README and METHOD.md section 6).

``smooth(rec, params) -> Reference``: keyframe poses/velocities/IMU biases linked by preintegrated IMU factors
and a bias random walk, with gravity-direction, pedestrian pseudo-velocity/position, QSMF magnetometer and
zero-rate factors; solved by Gauss–Newton driven from Python; marginal sigma of the gyro bias per keyframe.
"""

from smoother.errors import SmootherError
from smoother.params import SmootherParams
from smoother.reference import Reference
from smoother.smooth import smooth

__all__ = ["Reference", "SmootherError", "SmootherParams", "smooth"]
