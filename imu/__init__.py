"""gyroref's ground floor: the recording data model, readers/writers, shared detectors, the simulator.

Conventions (written once here; every module of gyroref follows them)
=====================================================================

Frames
------
- ``b`` — body = the sensor frame of the device (for phones: x right of the screen, y to its top, z out of
  the screen). Gyro, accelerometer and magnetometer are all expressed in ``b``; a reader that meets a device
  whose streams are in different frames rotates them into one ``b`` and says so in ``Recording.repairs``.
- ``n`` — navigation frame: local level **ENU** (x east, y north, z up). Gravity ``g_n = [0, 0, -g]``.
- Rotations are named ``R_ab`` (maps vectors from ``b`` to ``a``: ``v_a = R_ab @ v_b``). ``R_nb`` is the
  attitude. Quaternions are Hamilton, scalar first ``[w, x, y, z]``, and ``q_nb`` maps ``b`` to ``n``.

Units (SI everywhere inside gyroref)
------------------------------------
- angular rate: rad/s (``gyro_rad_s``); bias ``bias_g_b`` in rad/s; reports may *show* deg/s, and say so.
- specific force: m/s² (``accel_m_s2``, ``f_b``). The accelerometer measures specific force, so a device at
  rest reads ``f_b = -R_nb.T @ g_n`` = +g on the up axis.
- magnetic field: **microtesla** (``mag_uT``). ROS ``sensor_msgs/MagneticField`` carries tesla; readers
  convert and writers convert back.
- temperature: °C. Positions m, velocities m/s.
- time: ``int64`` nanoseconds (``t_ns``) at every I/O boundary and in the ``Recording``; estimators may use
  float seconds relative to ``Recording.t0_ns`` internally only.

Names
-----
Names carry units and frames: ``gyro_rad_s``, ``accel_m_s2``, ``mag_uT``, ``R_nb``, ``q_nb``, ``bias_g_b``,
``sigma_g_rad_s``, ``p_n_m``, ``v_n_m_s``.

Tables (fixed columns; the constants live in :mod:`imu.columns`)
-----------------------------------------------------------------
- Interval tables (detectors, gaps, truth intervals): ``start_ns, end_ns`` (int64, half-open
  ``[start, end)``) plus optional documented extra columns.
- Bias tracks (smoother Reference, filter Track, any scored estimate): ``t_ns`` and
  ``bias_x, bias_y, bias_z`` (rad/s, frame b), optional ``sigma_x, sigma_y, sigma_z`` (rad/s, 1-sigma).

Sensor physics and geometry (once)
----------------------------------
The physical sensor (noise densities, bias random walks, ranges, rates) is :class:`imu.sensor.SensorModel`
(device files: :meth:`~imu.sensor.SensorModel.load`); the simulator, smoother and filter take it from there.
SO(3)/quaternion helpers (numpy and numba) are :mod:`imu.rotations`.

Errors
------
Everything in :mod:`imu` raises :class:`imu.ImuError` (or a subclass) for bad input: the message names the file,
the topic/stream and the time or sample index, and the setting that changes the behaviour.
"""

from imu import _jit  # noqa: F401  (points numba's cache at a user folder before numba is imported)
from imu.errors import ImuError
from imu.recording import Metadata, Recording, Stream, Truth

__all__ = ["ImuError", "Metadata", "Recording", "Stream", "Truth", "read"]


def read(path: str, **options: object) -> Recording:
    """Read any supported log (format recognised from the path): see :func:`imu.io.read`."""
    from imu.io import read as _read

    return _read(path, **options)
