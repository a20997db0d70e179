"""gyroref smoother: the offline GTSAM reference smoother (see README and METHOD.md section 6).

``smooth(rec, params) -> Reference``: keyframe poses/velocities/IMU biases linked by preintegrated IMU factors
and a bias random walk, with gravity-direction, pedestrian pseudo-velocity/position, QSMF magnetometer and
zero-rate factors; solved by Gauss–Newton driven from Python; marginal sigma of the gyro bias per keyframe.

The pipeline: ``prepare`` (samples, keyframes, detectors, initial attitude) → factor families, one module per
constraint kind: ``imu_factors`` (IMU and bias), ``pedestrian`` (velocity prior, displacement bounds),
``gravity``, ``magnetometer`` (QSMF fields; ``fields`` joins periods), ``zero_rate`` — assembled by ``graph`` →
solve: ``stages`` (one solve), ``gyro_model`` (the gyro-matrix loop, the misalignment test), ``solve``
(Gauss–Newton) → ``sigma`` (marginals, unit weight, residual correlation, split halves; ``covariance``,
``unit_weight``, ``residual_correlation``) → ``reference`` (the result). ``smooth`` is the entry point (windows
of long logs); ``params`` the settings; ``device`` a device profile (the gyro matrix estimated once from several
logs of one device, reused as the prior: ``SmootherParams(device=...)``). Kernels: ``factors`` (custom
factors), ``batch`` (the same linearised in bulk), ``preintegrate``, ``kinematics``, ``velocity``
(travel-direction statistic).
"""

from smoother.errors import SmootherError
from smoother.params import SmootherParams
from smoother.reference import Reference
from smoother.smooth import smooth

__all__ = ["Reference", "SmootherError", "SmootherParams", "smooth"]
