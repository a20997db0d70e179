"""Run the EKF over a whole Recording: inputs (causal detectors, hard iron, time offsets), then a kernel."""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from filter.coeffs import ACCEL_SAT_MIN_FRACTION, ACCEL_SAT_WINDOW_S, Coefficients
from filter.ekf import FLAG_GATE
from filter.errors import FilterError
from filter.health import CUM_COLUMNS, health_summary, health_table, innovation_summary
from filter.params import DEFAULT_PARAMS, FilterParams
from filter.track import STATUS_NO_OUTPUT, STATUS_OK, Track, table_from_arrays
from imu.recording import Recording
from imu.sensor import SensorModel

if TYPE_CHECKING:
    from imu.detect.field import FieldFit

KIND_GYRO, KIND_ACCEL, KIND_MAG = 0, 1, 2

#: The Track's note on a log filtered without a magnetometer (a known limit, README "How good it is").
NO_MAG_NOTE = ("no magnetometer: heading and the vertical bias rely on the other updates, and the gyro-bias sigma "
               "is then over-confident on walking logs (a known limit, several times the error on simulated walks; "
               "README): treat it as a lower bound")

#: ``meta.extra`` key a reader uses for the device's own magnetometer hard-iron estimate (µT, b, (3,)).
HARD_IRON_KEYS = ("hard_iron_uT", "mag_hard_iron_uT")


@dataclass(frozen=True, eq=False)
class Detections:
    """Causal detector outputs the filter consumes: ``quasi_static`` (N_gyro,) bool, ``qsmf_id`` (N_mag,) int64
    (−1 outside a period)."""

    quasi_static: np.ndarray
    qsmf_id: np.ndarray


@dataclass(frozen=True, eq=False)
class FilterInputs:
    """Everything a kernel needs, as flat arrays in time order (float seconds since ``t0_ns``).

    ``kind``/``index`` (E,): the merged event sequence (0 gyro, 1 accel, 2 mag; ties gyro first) and the sample
    index within its stream. Streams: ``gyro`` (N, 3) rad/s, ``accel`` (M, 3) m/s², ``mag`` (K, 3) µT with the
    hard iron removed; their times ``t_*`` (s) and int ns ``t_*_ns``; flags as in :class:`Detections`.
    """

    t0_ns: int
    kind: np.ndarray
    index: np.ndarray
    t_gyro: np.ndarray
    t_gyro_ns: np.ndarray
    gyro: np.ndarray
    quasi_static: np.ndarray
    t_accel: np.ndarray
    t_accel_ns: np.ndarray
    accel: np.ndarray
    accel_saturated: np.ndarray
    t_mag: np.ndarray
    t_mag_ns: np.ndarray
    mag: np.ndarray
    qsmf_id: np.ndarray
    gravity: float
    gyro_rate_hz: float
    notes: tuple[str, ...]


def hard_iron(rec: Recording) -> np.ndarray | None:
    """The device's own hard-iron estimate (3,) µT from ``rec.meta.extra`` when a reader put it there."""
    for key in HARD_IRON_KEYS:
        if key in rec.meta.extra:
            h = np.asarray(rec.meta.extra[key], dtype=np.float64)
            if h.ndim == 2 and h.shape[1] == 3:
                h = np.median(h, axis=0)
            if h.shape != (3,) or not np.all(np.isfinite(h)):
                raise FilterError(f"{rec.meta.source}: meta.extra['{key}'] = {h!r} is not a 3-vector in µT; "
                                  "fix the reader or remove the key to have the hard iron fitted")
            return h
    return None


def fitted_hard_iron(rec: Recording) -> np.ndarray | None:
    """Hard iron (3,) µT fitted over the log by :func:`imu.detect.fit_field_model` (None when it fails).

    A calibration step over the whole log (like the device's own hard-iron calibration), not look-ahead
    estimation of the bias.
    """
    return _fit_hard_iron(_field_fit(rec))


def _field_fit(rec: Recording) -> FieldFit | None:
    """:func:`imu.detect.fit_field_model` of the log at offset 0 (None when it fails)."""
    from imu import detect
    from imu.errors import ImuError

    try:
        return detect.fit_field_model(rec)
    except ImuError:
        return None


def _fit_hard_iron(fit: FieldFit | None) -> np.ndarray | None:
    if fit is None:
        return None
    h = np.asarray(fit.hard_iron_uT, dtype=np.float64)
    return h if h.shape == (3,) and np.all(np.isfinite(h)) else None


def detect_all(rec: Recording, hard_iron_uT: np.ndarray | None = None) -> Detections:
    """The causal detectors of :mod:`imu.detect` over the whole log (default detector settings)."""
    from imu import detect

    qs = np.asarray(detect.quasi_static_causal(rec, detect.QuasiStaticParams()), bool)
    if rec.mag is not None:
        _, pid = detect.qsmf_causal(rec, detect.QsmfParams(), hard_iron_uT)
        pid = np.asarray(pid, np.int64)
    else:
        pid = np.zeros(0, np.int64)
    return Detections(qs, pid)


def prepare(rec: Recording, params: FilterParams = DEFAULT_PARAMS, detections: Detections | None = None
            ) -> FilterInputs:
    """Flat, time-ordered kernel inputs from a Recording (see :class:`FilterInputs`).

    Magnetometer: the hard iron from ``meta.extra`` is subtracted, else the one fitted by
    :func:`imu.detect.fit_field_model` (a calibration step, as a phone does: a constant offset does not rotate
    with the device and would read as attitude). The magnetometer latency vs the gyro is estimated
    (:func:`imu.detect.estimate_time_offsets`; REAL-DATA-NOTES pitfall 1) and removed first. ``detections`` None → the
    causal detectors of :mod:`imu.detect` (:func:`detect_all`); given detections are used as they are (no time
    offsets applied, so they stay aligned with the samples).
    """
    notes: list[str] = []
    g = 9.80665 if math.isnan(params.gravity) else params.gravity
    h = None
    fit0 = None  # the offset-0 field fit, made once: the hard iron and the time-offset search's start
    if rec.mag is not None and params.use_mag:
        h = hard_iron(rec)
        if h is not None:
            notes.append(f"magnetometer hard iron {np.round(h, 2).tolist()} uT removed (from meta.extra)")
        else:
            fit0 = _field_fit(rec)
            h = _fit_hard_iron(fit0)
            if h is not None:
                notes.append(f"magnetometer hard iron {np.round(h, 2).tolist()} uT removed (fitted: "
                             "imu.detect.fit_field_model)")
    if rec.mag is not None and params.use_mag and detections is None:
        from imu import detect

        off = detect.estimate_time_offsets(rec, fit=fit0)
        if off.mag_ns or off.accel_ns:
            rec = detect.apply_time_offsets(rec, off)
            notes.append(f"time offsets applied: mag {off.mag_ns * 1e-6:+.1f} ms, accel {off.accel_ns * 1e-6:+.1f} ms "
                         "(imu.detect.estimate_time_offsets)")
    if detections is None:
        detections = detect_all(rec, h)
    t0 = rec.t0_ns
    mag = np.zeros((0, 3))
    t_mag_ns = np.zeros(0, np.int64)
    if rec.mag is not None and params.use_mag:
        mag = rec.mag.values.copy()
        t_mag_ns = rec.mag.t_ns
        if h is not None:
            mag = mag - h
    elif rec.mag is None:
        notes.append(NO_MAG_NOTE)
    else:
        notes.append("magnetometer not used (FilterParams.use_mag = False): " + NO_MAG_NOTE)
    qs = np.asarray(detections.quasi_static, bool)
    pid = np.asarray(detections.qsmf_id, np.int64)
    if not params.use_mag or rec.mag is None:
        pid = np.zeros(0, np.int64)
    for name, arr, n in (("quasi_static", qs, len(rec.gyro)), ("qsmf_id", pid, len(mag))):
        if arr.shape != (n,):
            raise FilterError(f"Detections.{name} has shape {arr.shape}, expected ({n},) for {rec.meta.source}")
    t_ns = np.concatenate([rec.gyro.t_ns, rec.accel.t_ns, t_mag_ns])
    kind = np.concatenate([np.full(len(rec.gyro), KIND_GYRO), np.full(len(rec.accel), KIND_ACCEL),
                           np.full(len(t_mag_ns), KIND_MAG)]).astype(np.int64)
    index = np.concatenate([np.arange(len(rec.gyro)), np.arange(len(rec.accel)), np.arange(len(t_mag_ns))])
    order = np.argsort(t_ns, kind="stable")
    sat = rec.accel.saturated
    rng = params.sensor.accel_range_m_s2
    if sat is None and math.isfinite(rng):
        # no flags from the reader: a reading at the sensor's full scale (within 0.1 %) is clipped
        sat = np.any(np.abs(rec.accel.values) >= (1.0 - 1e-3) * rng, axis=1)
    asat = np.asarray(np.zeros(len(rec.accel), bool) if sat is None else sat, bool).view()
    asat.flags.writeable = False  # read-only like the readers' flags (and every other Stream array)
    return FilterInputs(
        t0_ns=t0, kind=kind[order], index=index[order].astype(np.int64),
        t_gyro=(rec.gyro.t_ns - t0) * 1e-9, t_gyro_ns=rec.gyro.t_ns, gyro=np.ascontiguousarray(rec.gyro.values),
        quasi_static=qs,
        t_accel=(rec.accel.t_ns - t0) * 1e-9, t_accel_ns=rec.accel.t_ns, accel=np.ascontiguousarray(rec.accel.values),
        accel_saturated=asat,
        t_mag=(t_mag_ns - t0) * 1e-9, t_mag_ns=t_mag_ns, mag=np.ascontiguousarray(mag), qsmf_id=pid,
        gravity=g, gyro_rate_hz=float(rec.gyro.rate_hz), notes=tuple(notes),
    )


@dataclass(frozen=True, eq=False)
class KernelOutput:
    """Output epochs of a kernel: ``t_ns`` (K,), ``x`` (K, 22), ``sig`` (K, 21) ((K, 28) / (K, 27) with the
    misalignment states), ``flags`` (K,), update ``counts`` by kind, ``nis_sum``: Σ NIS of the accepted updates
    by kind; ``bias_drive``: the gyro-bias drive in force at the end (rad/s/√s; adapted to the magnetometer
    innovations' whiteness) and ``whiteness``: the long magnetometer window's last whiteness weight (0..1; nan: the
    window never filled); ``sigma_factor``: the factor on the reported gyro-bias σ at the end
    (:data:`filter.coeffs.SIGMA_CORR_BLOCK`; already applied to the gyro-bias columns of ``sig``)."""

    t_ns: np.ndarray
    x: np.ndarray
    sig: np.ndarray
    flags: np.ndarray
    counts: dict[str, int]
    nis_sum: dict[str, float]
    bias_drive: float = math.nan
    whiteness: float = math.nan
    sigma_factor: float = 1.0
    #: (K, 17) the running innovation sums at each output epoch (:data:`filter.health.CUM_COLUMNS`)
    cum: np.ndarray | None = None


def run(rec: Recording, params: FilterParams = DEFAULT_PARAMS, detections: Detections | None = None, *,
        sensor: SensorModel | None = None, coeffs: Coefficients | None = None) -> Track:
    """The EKF over a whole log (``params.kernel``: 'numba' the compiled event loop, 'python' the same source
    uncompiled) -> :class:`Track`.

    Causal throughout: every estimate depends only on samples up to its time (the detectors too). ``sensor``:
    the physical sensor (replaces ``params.sensor`` when given; :meth:`imu.sensor.SensorModel.load`). ``coeffs``:
    the record of every number the filter uses (default :func:`filter.coeffs.coefficients` of ``params``; for
    tests and studies of the tuning constants, not a setting).
    """
    if sensor is not None:
        params = dataclasses.replace(params, sensor=sensor)
    t_start = time.perf_counter()
    inp = prepare(rec, params, detections)
    t_prep = time.perf_counter() - t_start
    from filter.kernel import run_numba, run_python

    out = (run_numba if params.kernel == "numba" else run_python)(inp, params, coeffs)
    elapsed = time.perf_counter() - t_start
    hcols = health_table(out.cum if out.cum is not None else np.zeros((0, len(CUM_COLUMNS))), params.output_hz)
    table = table_from_arrays(out.t_ns, out.x, out.sig, out.flags, hcols)
    t_out = (out.t_ns - rec.t0_ns) * 1e-9
    n_samples = len(inp.kind)
    notes = list(inp.notes)
    from filter.model import sustained_clipping

    sus = sustained_clipping(inp.t_accel_ns, inp.accel_saturated, ACCEL_SAT_WINDOW_S, ACCEL_SAT_MIN_FRACTION)
    sus_frac = float(sus.mean()) if len(sus) else 0.0
    if sus_frac > 0:
        notes.append(f"sustained accelerometer clipping on {100 * sus_frac:.1f} % of the accelerometer samples "
                     f"(>= {100 * ACCEL_SAT_MIN_FRACTION:g} % clipped within {ACCEL_SAT_WINDOW_S:g} s): "
                     "the velocity is decoupled there (filter.coeffs.ACCEL_SAT_VEL_NOISE); the bias relies on the "
                     "magnetometer and is less certain (larger sigma)")
    diag = {
        "updates": {k: v for k, v in out.counts.items()
                    if k not in ("gate_rejected", "nis_rejected", "mag_recaptures", "mag_joins")},
        "mag_recaptures": out.counts.get("mag_recaptures", 0),
        "mag_joins": out.counts.get("mag_joins", 0),
        "gate_rejected": out.counts.get("gate_rejected", 0),
        "nis_rejected": out.counts.get("nis_rejected", 0),
        "gate_rejected_epochs": int(((out.flags & FLAG_GATE) != 0).sum()),
        "nis_mean": {k: out.nis_sum[k] / out.counts[k] for k in out.nis_sum if out.counts.get(k, 0) > 0},
        "innovations": innovation_summary(out.cum) if out.cum is not None else {},
        "health": health_summary(hcols["health"], t_out),
        "samples": n_samples,
        "kernel": params.kernel,
        "elapsed_s": elapsed,
        "prepare_s": t_prep,
        "us_per_sample": 1e6 * (elapsed - t_prep) / max(n_samples, 1),
        "gravity_m_s2": inp.gravity,
        "gyro_bias_drive": out.bias_drive,
        "mag_whiteness": out.whiteness,
        "sigma_correlation_factor": out.sigma_factor,
        "notes": notes,
        "accel_clipped_fraction": float(inp.accel_saturated.mean()) if len(inp.accel_saturated) else 0.0,
        "accel_sustained_clipping_fraction": sus_frac,
        "quasi_static_fraction": float(inp.quasi_static.mean()) if len(inp.quasi_static) else 0.0,
        "qsmf_fraction": float((inp.qsmf_id >= 0).mean()) if len(inp.qsmf_id) else 0.0,
    }
    if len(table) == 0:
        msg = (f"{rec.meta.source or 'recording'}: the log ({rec.duration_s:.2f} s) ended before the filter "
               "started (needs about 1 s of gyro and accelerometer data)")
        warnings.warn(msg, stacklevel=2)
        return Track(table, STATUS_NO_OUTPUT, msg, diag)
    return Track(table, STATUS_OK, "", diag)
