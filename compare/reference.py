"""The targets estimates are scored against: the smoothed reference (:func:`smoothed_reference`) and the
independent truths a log has (:class:`Target`): its recorded truth (:func:`truth_target`: simulated, or measured
like the tyrex mocap-derived bias) and its long still periods (:func:`compare.static.static_target`)."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from compare.errors import CompareError
from compare.metrics import truth_table
from imu.columns import END_NS, START_NS
from imu.recording import Recording
from imu.sensor import SensorModel


@dataclass(frozen=True, eq=False)
class RefTrack:
    """A reference bias track as compare uses it.

    ``table``: bias table with sigma (rad/s); ``constraints``: (start_ns, end_ns, kind) of when each constraint
    kind was active (for plots); ``status`` ('ok' | 'not_converged' | 'failed'), ``message``, ``diagnostics``.
    """

    table: pd.DataFrame
    constraints: pd.DataFrame
    status: str = "ok"
    message: str = ""
    diagnostics: Mapping[str, Any] = field(default_factory=dict)


def empty_constraints() -> pd.DataFrame:
    return pd.DataFrame({START_NS: pd.Series([], dtype="int64"), END_NS: pd.Series([], dtype="int64"),
                         "kind": pd.Series([], dtype=object)})


def from_smoother(ref: Any) -> RefTrack:
    """Wrap a :class:`smoother.Reference`."""
    cons = getattr(ref, "constraints", None)
    return RefTrack(ref.table, cons if cons is not None else empty_constraints(), str(ref.status),
                    str(getattr(ref, "message", "")), dict(getattr(ref, "diagnostics", {}) or {}))


def with_sensor(entry: Callable[..., Any], params: Any, sensor: SensorModel | None) -> tuple[Any, dict[str, Any]]:
    """How to give ``sensor`` to an estimator's entry point (:func:`smoother.smooth`, :func:`filter.run`):
    ``(params, keywords)`` for the call ``entry(rec, params, **keywords)``.

    None → unchanged (the estimator's default sensor). Else the entry point's ``sensor=`` keyword when it has one,
    or the ``sensor`` field of its params dataclass. Raises :class:`CompareError` naming the function when it
    takes neither. (Transitional: when both estimators settle on one way, call it directly and drop this.)
    """
    if sensor is None:
        return params, {}
    if "sensor" in inspect.signature(entry).parameters:
        return params, {"sensor": sensor}
    if dataclasses.is_dataclass(params) and not isinstance(params, type) and "sensor" in {
            f.name for f in dataclasses.fields(params)}:
        return dataclasses.replace(params, sensor=sensor), {}
    raise CompareError(f"{entry.__module__}.{entry.__qualname__} takes no sensor model (neither sensor= nor "
                       f"params.sensor) in this version; run without --sensor (sensor '{sensor.name}')")


def smoothed_reference(rec: Recording, params: Any = None, progress: bool = False,
                       sensor: SensorModel | None = None) -> RefTrack:
    """Run :func:`smoother.smooth` (``params`` None -> ``SmootherParams()``; ``sensor`` None -> its default
    physical sensor) and wrap its Reference.

    A smoother error is re-raised as :class:`CompareError` naming the log.
    """
    import smoother
    from smoother.errors import SmootherError

    params, extra = with_sensor(smoother.smooth, params if params is not None else smoother.SmootherParams(), sensor)
    try:
        ref = smoother.smooth(rec, params, progress=progress, **extra)
    except SmootherError as err:
        raise CompareError(f"{rec.meta.source or 'log'}: the reference smoother failed: {err}") from err
    return from_smoother(ref)


#: ``meta.extra`` keys a reader may use for the 1-sigma uncertainty (3,) rad/s of a measured truth bias (e.g. the
#: half-spread of the tyrex mocap-derived bias). Simulated truth has none: it is exact.
TRUTH_SIGMA_KEYS = ("truth_gyro_bias_sigma_rad_s", "mocap_bias_half_spread_rad_s")

#: Of those, the keys whose value is a *spread*: half the difference between the estimates from the two halves of
#: the log, per axis. Each is one draw of the 1-sigma error of the whole-log estimate, so one axis can come out
#: near zero by chance (the tyrex Nexus 5 walks have per-axis half-spreads from 0.005 to 0.23 deg/s); the
#: largest of the three is used on every axis (as the dataset's own ``half_spread_deg_s`` column).
SPREAD_KEYS = ("mocap_bias_half_spread_rad_s",)


@dataclass(frozen=True, eq=False)
class Target:
    """An independent truth of the gyro bias that estimates (and the reference) are scored against.

    ``name``: the score's target ('truth': the log's recorded truth; 'static': its still periods). ``table``: a
    bias table (sigma columns where the truth has a per-epoch 1-sigma, rad/s). ``sigma_rad_s``: (3,) stated
    1-sigma uncertainty of a measured truth (rad/s) or None. ``within``: intervals (``start_ns, end_ns``) the
    truth holds in, or None (the whole table span). ``description``: one line for the terminal.
    """

    name: str
    table: pd.DataFrame
    sigma_rad_s: np.ndarray | None = None
    within: pd.DataFrame | None = None
    description: str = ""


def truth_sigma(rec: Recording) -> np.ndarray | None:
    """The uncertainty (3,) rad/s of ``rec``'s truth bias recorded by its reader, or None (exact)."""
    for k in TRUTH_SIGMA_KEYS:
        v = rec.meta.vector(k)
        if v is not None:
            return np.full(3, float(v.max())) if k in SPREAD_KEYS else v
    return None


def truth_bias_table(rec: Recording, hz: float = 10.0) -> pd.DataFrame | None:
    """Truth gyro bias of ``rec`` as a bias table (no sigma columns) thinned to ~``hz``, or None."""
    if rec.truth is None or rec.truth.gyro_bias is None:
        return None
    s = rec.truth.gyro_bias
    if len(s) == 1:  # a constant (e.g. mocap-derived) bias: valid over the whole log
        return truth_table(np.array([rec.t0_ns, rec.t1_ns], np.int64), np.repeat(s.values, 2, axis=0))
    return truth_table(s.t_ns, s.values, hz=hz)


def truth_target(rec: Recording, hz: float = 10.0) -> Target | None:
    """The log's recorded truth bias as a :class:`Target` named 'truth' (None without one): exact unless the
    reader recorded its uncertainty (:data:`TRUTH_SIGMA_KEYS`), which then sets the resolution of scores
    against it."""
    df = truth_bias_table(rec, hz)
    if df is None:
        return None
    sig = truth_sigma(rec)
    if sig is None:
        return Target("truth", df, None, None, "truth: the log's recorded truth, taken as exact (the reader states no "
                                                  "uncertainty)")
    key = next(k for k in TRUTH_SIGMA_KEYS if rec.meta.vector(k) is not None)
    shown = "/".join(f"{v:.2f}" if v >= 0.01 else f"{v:.1g}" for v in np.degrees(sig))  # 0.0006, not 0.00
    return Target("truth", df, sig, None,
                  f"truth: measured, its 1-sigma {shown} deg/s from the "
                  f"reader ({key}{', largest axis' if key in SPREAD_KEYS else ''})")
