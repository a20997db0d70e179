"""Compile (or load from numba's cache) every kernel that :func:`filter.run` uses, on a tiny synthetic log.

The warm-up log (:func:`warmup_log`) is a 4 s :func:`filter.synthetic.rotating_log` (gyro, accelerometer and
magnetometer, float64 arrays) with accelerometer saturation flags as every reader gives them: a (N,) bool array,
read-only like all :class:`imu.recording.Stream` arrays (numba compiles a kernel separately for a read-only and a
writable argument). The default :class:`FilterParams` are used, so the kernels are specialised for exactly the
argument types of a real run. Two halves, which :mod:`imu._warm` runs in two background processes on a cold first
run (the EKF's kernel is the long one; the detectors do not wait for it):

- :func:`warm_detectors`: :func:`filter.run.prepare` — the time-offset estimate and the causal detectors of
  :mod:`imu.detect`, as a real run calls them (no EKF kernel);
- :func:`warm_kernel`: :func:`filter.run` with given (all-quiet) :class:`Detections` — the EKF kernel only.

:func:`warm` runs the whole :func:`filter.run` (both). The results are discarded; the point is the compiled kernels.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from filter.params import FilterParams
from filter.run import Detections, FilterInputs, prepare, run
from filter.synthetic import rotating_log
from filter.track import Track
from imu.recording import Recording, Stream

#: length of the synthetic warm-up log, s: long enough for every detector window and magnetometer update to fire.
WARM_DURATION_S = 4.0


def warmup_log() -> Recording:
    """The seeded synthetic warm-up log, with all-False accelerometer saturation flags as a reader gives them."""
    rec = rotating_log(duration_s=WARM_DURATION_S, seed=0)
    a = rec.accel
    accel = Stream(a.name, a.t_ns, a.values, a.source, saturated=np.zeros(len(a), bool))
    return dataclasses.replace(rec, accel=accel)


def warm(params: FilterParams | None = None) -> Track:
    """Run the EKF once, detectors included, on the warm-up log; returns its track."""
    return run(warmup_log(), params if params is not None else FilterParams())


def warm_detectors(params: FilterParams | None = None) -> FilterInputs:
    """The detector half: the kernel inputs of the warm-up log (time offsets and causal detectors computed)."""
    return prepare(warmup_log(), params if params is not None else FilterParams())


def warm_kernel(params: FilterParams | None = None) -> Track:
    """The kernel half: the EKF on the warm-up log with given detections (nothing still, no field period), of the
    types :func:`filter.run.detect_all` returns — bool, int64."""
    rec = warmup_log()
    n_mag = 0 if rec.mag is None else len(rec.mag)
    det = Detections(np.zeros(len(rec.gyro), bool), np.full(n_mag, -1, np.int64))
    return run(rec, params if params is not None else FilterParams(), det)
