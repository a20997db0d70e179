"""Bias estimators to score, behind one small interface, and the registry of them by name.

An :class:`Estimator` has a ``name`` and ``estimate(rec) -> DataFrame``: a bias table with ``t_ns`` (int64),
``bias_x/y/z`` (rad/s, frame b) and optionally ``sigma_x/y/z`` (1-sigma rad/s). Built in here: our EKF
(:class:`EkfEstimator`), a bias series from a file (:class:`FileEstimator`: CSV/parquet, or an MCAP sidecar
topic of ``geometry_msgs/Vector3Stamped``), the device's own logged estimate (:class:`DeviceEstimator`). The
peers (VQF, offlineVQF, x-io Fusion) live in :mod:`compare.peers`. Other packages add estimators with
:func:`register_estimator` or through the ``gyroref.estimators`` entry-point group (a factory taking no
arguments and returning an Estimator). The bias-table helpers (:func:`bias_frame`, :func:`bias_columns`,
:func:`decimate_index`) live in :mod:`compare.bias_table` (re-exported here).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import pandas as pd

from compare import peers
from compare.bias_table import bias_columns, bias_frame, decimate_index
from compare.errors import CompareError
from compare.reference import with_sensor
from imu.recording import Recording
from imu.sensor import SensorModel

__all__ = [
    "DEFAULT_ESTIMATORS", "DeviceEstimator", "EkfEstimator", "Estimator", "EstimatorNotApplicable", "FileEstimator",
    "SensorAware", "bias_columns", "bias_frame", "decimate_index", "estimator_names", "get_estimator",
    "register_estimator",
]


class EstimatorNotApplicable(CompareError):
    """The estimator cannot run on this log (e.g. no device estimate was logged): skipped, not a failure."""


@runtime_checkable
class Estimator(Protocol):
    """Anything that turns a Recording into a gyro-bias table (see the module docstring)."""

    @property
    def name(self) -> str: ...

    def estimate(self, rec: Recording) -> pd.DataFrame: ...


@runtime_checkable
class SensorAware(Protocol):
    """An estimator that uses the physical sensor model: :func:`compare.comparison.compare_log` gives it the
    comparison's ``sensor`` (``CompareParams.sensor``) through ``with_sensor`` (returns a new estimator)."""

    def with_sensor(self, sensor: SensorModel) -> Estimator: ...


@dataclass(frozen=True)
class EkfEstimator:
    """gyroref's real-time EKF (:func:`filter.run`); ``params`` None -> ``filter.FilterParams()``; ``sensor``
    None -> the filter's default physical sensor."""

    params: Any = None
    name: str = "ekf"
    sensor: SensorModel | None = None

    def with_sensor(self, sensor: SensorModel) -> EkfEstimator:
        return dataclasses.replace(self, sensor=sensor)

    def estimate(self, rec: Recording) -> pd.DataFrame:
        import filter as ekf
        from imu._warm import wait_for

        for group in ("imu.detect", "filter"):  # background compilations (cold cache, gyroref compare): join them
            wait_for(group)
        params, extra = with_sensor(ekf.run, self.params if self.params is not None else ekf.FilterParams(),
                                    self.sensor)
        track = ekf.run(rec, params, **extra)
        if getattr(track, "status", "ok") == "failed":
            raise CompareError(f"estimator '{self.name}': the EKF failed on {rec.meta.source or 'the log'}: "
                               f"{getattr(track, 'message', '')}")
        return bias_columns(track.table)


@dataclass(frozen=True)
class DeviceEstimator:
    """The device's own gyro-bias estimate logged with the data (``rec.device_bias``; no sigma)."""

    name: str = "device"

    def estimate(self, rec: Recording) -> pd.DataFrame:
        s = rec.device_bias
        if s is None:
            raise EstimatorNotApplicable(f"{rec.meta.source or 'log'}: no device bias estimate logged "
                                         "(estimator 'device' skipped)")
        return bias_frame(s.t_ns, s.values)


@dataclass(frozen=True)
class FileEstimator:
    """A bias series from a file: ``.csv``/``.parquet`` with the bias-table columns, or ``.mcap`` with a
    ``geometry_msgs/msg/Vector3Stamped`` topic (``topic``, default ``/gyroref/bias``; sigma on
    ``<topic>/sigma`` when present) read by :func:`imu.io.sidecar.read_bias_mcap`."""

    path: str
    topic: str = "/gyroref/bias"
    name: str = "file"

    def estimate(self, rec: Recording) -> pd.DataFrame:
        p = Path(self.path)
        if not p.exists():
            raise CompareError(f"estimator '{self.name}': bias file {p} does not exist")
        suffix = p.suffix.lower()
        if suffix == ".mcap":
            from imu.io.sidecar import read_bias_mcap

            df = read_bias_mcap(str(p), self.topic)
        elif suffix in (".csv", ".parquet"):
            from imu.tables import read_table

            df = read_table(p)
        else:
            raise CompareError(f"estimator '{self.name}': {p}: unknown bias file type '{suffix}' "
                               "(use .csv, .parquet or .mcap)")
        try:
            return bias_columns(df)
        except CompareError as err:
            raise CompareError(f"estimator '{self.name}': {p}: {err}") from err


EstimatorFactory = Callable[[], Estimator]
_REGISTRY: dict[str, EstimatorFactory] = {}


def register_estimator(name: str, factory: EstimatorFactory, replace: bool = False) -> None:
    """Make ``factory()`` available as estimator ``name`` (for the CLI and studies)."""
    if name in _REGISTRY and not replace:
        raise CompareError(f"estimator '{name}' is already registered; pass replace=True to override it")
    _REGISTRY[name] = factory


def _builtin() -> None:
    if _REGISTRY:
        return
    _REGISTRY.update({
        "ekf": EkfEstimator,
        "device": DeviceEstimator,
        "vqf": peers.VqfEstimator,
        "offline_vqf": peers.OfflineVqfEstimator,
        "fusion": peers.FusionEstimator,
    })
    from importlib.metadata import entry_points

    for ep in entry_points(group="gyroref.estimators"):
        _REGISTRY.setdefault(ep.name, ep.load())


def estimator_names() -> list[str]:
    """Names of the registered estimators (built-ins first)."""
    _builtin()
    return list(_REGISTRY)


def get_estimator(name: str) -> Estimator:
    """A new estimator by registered name; :class:`CompareError` lists the known names otherwise."""
    _builtin()
    if name not in _REGISTRY:
        raise CompareError(f"unknown estimator '{name}'; known: {', '.join(_REGISTRY)}")
    est = _REGISTRY[name]()
    if not isinstance(est, Estimator):
        raise CompareError(f"estimator factory '{name}' returned {type(est).__name__}, not an Estimator")
    return est


#: Estimators run by default: ours, the phone's own (where logged) and the peers.
DEFAULT_ESTIMATORS = ("ekf", "device", "vqf", "offline_vqf", "fusion")
