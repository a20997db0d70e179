"""Prototype (bench only, for the integrator to port): the QSMF reference field as a random walk while it is held.

The relative magnetometer update (METHOD.md eq. 10) compares each reading with the field captured at the start of
the QSMF period, and the filter holds that clone's error δm (µT, n) constant over the period. A walker moves
~1.4 m/s through an indoor field whose direction varies over ~1 m: the field at the device drifts away from the
captured one during the period, a ramp-like error that reads exactly as gyro bias × elapsed time and is
correlated over the whole period (bench/info_share.py: magnetometer innovations k(1 s) ≈ 3, k(5 s) ≈ 6 beyond
the 0.5-s block of the adaptive R, two thirds of the vertical-axis bias information). The model below gives δm
a drive q (µT/√s) while a clone is held — ``P_ee[δm, δm] += q² Δt I`` in ``_flush`` beside the hard-iron and
lag drives — so the reference ages and the period's later updates carry less heading-rate information.

    from proto_refdrive import run_refdrive
    track = run_refdrive(rec, FilterParams(), q_uT_sqrt_s=1.0)

It runs the streaming class (the plain-Python path): the compiled kernel is not changed here.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def refdrive_class(q_uT_sqrt_s: float) -> type:
    """A :class:`filter.GyroCalibrationEKF` whose held reference-field clone has the drive ``q_uT_sqrt_s``."""
    from filter.ekf import GyroCalibrationEKF

    class RefDriveEKF(GyroCalibrationEKF):
        def _flush(self) -> None:
            if self._k and self._clone and self._n_acc:
                self._Pee[:3, :3] += np.eye(3) * q_uT_sqrt_s**2 * self._dt_acc
            super()._flush()

    return RefDriveEKF


def run_refdrive(rec: Any, params: Any, q_uT_sqrt_s: float, coeffs: Any = None) -> Any:
    """:func:`filter.run` on the python path with the reference-field drive (``params.kernel`` is ignored)."""
    import dataclasses
    import importlib

    frun = importlib.import_module("filter.run")  # the module (``filter.run`` the attribute is the function)

    orig = frun.GyroCalibrationEKF
    frun.GyroCalibrationEKF = refdrive_class(q_uT_sqrt_s)  # type: ignore[misc]
    try:
        return frun.run(rec, dataclasses.replace(params, kernel="python"), coeffs=coeffs)
    finally:
        frun.GyroCalibrationEKF = orig  # type: ignore[misc]
