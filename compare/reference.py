"""The targets estimates are scored against: the smoothed reference (:func:`smoothed_reference`) and, where a
log carries it, truth (:func:`truth_bias_table`)."""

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
from imu.columns import END_NS, SIGMA, START_NS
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


#: ``meta.extra`` keys a reader may use for the uncertainty (3,) rad/s of a measured truth bias (e.g. the
#: half-spread of the tyrex mocap-derived bias). Simulated truth has none: it is exact.
TRUTH_SIGMA_KEYS = ("truth_gyro_bias_sigma_rad_s", "mocap_bias_half_spread_rad_s")


def truth_sigma(rec: Recording) -> np.ndarray | None:
    """The uncertainty (3,) rad/s of ``rec``'s truth bias recorded by its reader, or None (exact)."""
    return rec.meta.vector(*TRUTH_SIGMA_KEYS)


def truth_bias_table(rec: Recording, hz: float = 10.0) -> pd.DataFrame | None:
    """Truth gyro bias of ``rec`` as a bias table thinned to ~``hz``, or None. Without sigma columns (exact)
    unless the reader recorded the truth's uncertainty (:data:`TRUTH_SIGMA_KEYS`): then it is judged like a
    reference (its sigma must be well below the threshold)."""
    if rec.truth is None or rec.truth.gyro_bias is None:
        return None
    s = rec.truth.gyro_bias
    if len(s) == 1:  # a constant (e.g. mocap-derived) bias: valid over the whole log
        df = truth_table(np.array([rec.t0_ns, rec.t1_ns], np.int64), np.repeat(s.values, 2, axis=0))
    else:
        df = truth_table(s.t_ns, s.values, hz=hz)
    sig = truth_sigma(rec)
    if sig is not None:
        df = df.assign(**{c: sig[j] for j, c in enumerate(SIGMA)})
    return df
