"""Prototype (bench only, for the integrator to port): the QSMF reference field as a random walk while it is held.

The relative magnetometer update (METHOD.md eq. 10) compares each reading with the field captured at the start of
the QSMF period, and the filter holds that clone's error δm (µT, n) constant over the period. A walker moves
~1.4 m/s through an indoor field whose direction varies over ~1 m: the field at the device drifts away from the
captured one during the period, a ramp-like error that reads exactly as gyro bias × elapsed time and is
correlated over the whole period (bench/info_share.py: magnetometer innovations k(1 s) ≈ 3, k(5 s) ≈ 6 beyond
the 0.5-s block of the adaptive R, two thirds of the vertical-axis bias information). The model below gives δm
a drive q (µT/√s) while a clone is held — ``P_ee[δm, δm] += q² Δt I`` in ``_flush`` beside the hard-iron and
lag drives — so the reference ages and the period's later updates carry less heading-rate information.
A fixed q fails outdoors, where one field holds for minutes (q = 3: simulated handheld-outdoor converges in
141 s instead of 25); negative q selects the adaptive form, q² = |q| · 2 (var_EW(|m|) − σ_mag²) / τ from the
exponentially weighted spread of |m| the filter already keeps for its period joins (τ 5 s).

    from proto_refdrive import run_refdrive
    track = run_refdrive(rec, FilterParams(), q_uT_sqrt_s=1.0)

    nice .venv/bin/python bench/proto_refdrive.py 3.0 sim --seeds 0,1    # the simulated paper protocol with it

It runs the streaming class (the plain-Python path): the compiled kernel is not changed here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def adaptive_drive2(var_uT2: float, age_s: float, tau_s: float, noise_uT: float) -> float:
    """The drive² (µT²/s per axis) of a field that wanders as a random walk, from the exponentially weighted
    variance ``var_uT2`` of |m| (time constant ``tau_s``, started ``age_s`` ago; the filter's ``_sp_var``): a random
    walk of drive q around its EW mean has variance ≈ q² τ / 2, the sensor's white noise ``noise_uT`` adds
    noise²; so q² = 2 max(var − noise², 0) / τ (0 before any spread is measured)."""
    c = 1.0 - math.exp(-age_s / tau_s) if age_s > 0 else 0.0
    if not c > 0.0:
        return 0.0
    return 2.0 * max(var_uT2 / c - noise_uT**2, 0.0) / tau_s


def refdrive_class(q_uT_sqrt_s: float) -> type:
    """A :class:`filter.GyroCalibrationEKF` whose held reference-field clone has the drive ``q_uT_sqrt_s``;
    negative: |q| × the drive the field's own |m| spread gives (:func:`adaptive_drive2`)."""
    from filter.ekf import GyroCalibrationEKF

    class RefDriveEKF(GyroCalibrationEKF):
        def _flush(self) -> None:
            if self._k and self._clone and self._n_acc:
                if q_uT_sqrt_s >= 0:
                    q2 = q_uT_sqrt_s**2
                else:
                    q2 = -q_uT_sqrt_s * adaptive_drive2(self._sp_var, self.t_s - self._sp_t0,
                                                        self.c.mag_join_spread_tau_s, self.c.mag_noise_uT)
                self._Pee[:3, :3] += np.eye(3) * q2 * self._dt_acc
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


def main() -> None:
    """``proto_refdrive.py Q [bench_filter.py arguments]``: bench/bench_filter.py (e.g. ``sim --seeds 0,1``) with
    every filter run on the prototype with drive Q µT/√s (Q 0: the streaming class as it is)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_filter

    q = float(sys.argv[1])
    bench_filter.run = lambda rec, params, coeffs=None: run_refdrive(rec, params, q, coeffs)  # type: ignore[assignment]
    sys.argv = [sys.argv[0], *sys.argv[2:]]
    print(f"prototype: QSMF reference-field drive {q:g} uT/sqrt(s) (python path)")
    bench_filter.main()


if __name__ == "__main__":
    main()
