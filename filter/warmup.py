"""Compile (or load from numba's cache) every kernel that :func:`filter.run` uses, on a tiny synthetic log.

``warm()`` runs the public :func:`filter.run` with the default :class:`FilterParams` on a 4 s
:func:`filter.synthetic.rotating_log` (gyro, accelerometer and magnetometer, float64 arrays, and accelerometer
saturation flags as every reader gives them: a (N,) bool array, read-only like all :class:`imu.recording.Stream`
arrays — numba compiles a kernel separately for a read-only and a writable argument), so the kernels are
specialised for exactly the argument types of a real run — the causal detectors of
:mod:`imu.detect` included. Used by :mod:`imu._warm` to fill the kernel cache in a background process on a cold
first run; the track it returns is discarded.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from filter.params import FilterParams
from filter.run import run
from filter.synthetic import rotating_log
from filter.track import Track
from imu.recording import Recording, Stream

#: length of the synthetic warm-up log, s: long enough for every detector window and magnetometer update to fire.
WARM_DURATION_S = 4.0


def warm(params: FilterParams | None = None) -> Track:
    """Run the EKF once on a tiny seeded synthetic log; returns its track (the point is the compiled kernels)."""
    return run(warmup_log(), params if params is not None else FilterParams())


def warmup_log() -> Recording:
    """The seeded synthetic warm-up log, with all-False accelerometer saturation flags as a reader gives them."""
    rec = rotating_log(duration_s=WARM_DURATION_S, seed=0)
    a = rec.accel
    accel = Stream(a.name, a.t_ns, a.values, a.source, saturated=np.zeros(len(a), bool))
    return dataclasses.replace(rec, accel=accel)
