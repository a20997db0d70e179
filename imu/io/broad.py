"""BROAD benchmark trials (HDF5): myon aktos-t IMU with OptiTrack orientation, long rest phases.

Datasets: ``imu_gyr`` (rad/s, raw), ``imu_acc`` (m/s²), ``imu_mag`` (µT), ``opt_quat`` (w, x, y, z; body ->
ENU; NaN where tracking was lost), ``opt_pos`` (m), ``movement`` (bool); attribute ``sampling_rate`` (Hz,
one clock for all). Timestamps are ``round(k / rate)`` ns. Truth: ``attitude`` and ``position`` (valid
frames), ``intervals['quasi_static']`` = the rest phases (``movement == False``), and ``gyro_bias`` = the
mean gyro over the rest phases with 0.5 s trimmed at each edge (the dataset PROVENANCE reference; constant
stream at the gyro times). Its uncertainty, ``meta.extra['truth_gyro_bias_sigma_rad_s']`` (3,) rad/s 1-sigma,
is the noise over the length of the rest phases: each trimmed phase's mean has the 1-sigma
:func:`imu.correlation.mean_sigma` (AR(1) effective sample size), and the pooled mean of phases of n_i samples
has ``sqrt(sum n_i^2 sigma_i^2) / sum n_i``. A bias that drifts between the phases is not in it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imu.correlation import mean_sigma
from imu.errors import ImuError
from imu.io._limits import Budget
from imu.io._tabular import build
from imu.recording import Stream, Truth

TRIM_S = 0.5
#: ``meta.extra`` key of the rest-phase truth's 1-sigma (3,) rad/s (read by ``compare.reference.truth_sigma``).
TRUTH_SIGMA_KEY = "truth_gyro_bias_sigma_rad_s"


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    f = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.flatnonzero(np.diff(f))
    return list(zip(d[::2].tolist(), d[1::2].tolist()))


def _take_dataset(budget: Budget, name: str, ds: Any) -> None:
    """Spend a dataset's size from the file's decompression budget before reading it: shape x the itemsize it
    is read as (float64; bool for ``movement``), at least its stored itemsize. A filtered (compressed) or sparse
    chunked dataset can declare far more than the file holds."""
    n = int(np.prod(ds.shape, dtype=np.float64)) if ds.shape else 1
    itemsize = max(ds.dtype.itemsize, 1 if name == "movement" else 8)
    filters = [f for f in (ds.compression, "shuffle" if ds.shuffle else None,
                           "scaleoffset" if ds.scaleoffset else None) if f] or ["no filter"]
    budget.take(n * itemsize, f"HDF5 dataset '{name}' (shape {tuple(ds.shape)} {ds.dtype}, {', '.join(filters)}) "
                "declares")


def _rest_sigma(gyr: np.ndarray, phases: list[tuple[int, int]]) -> np.ndarray:
    """1-sigma (3,) of the pooled mean gyro over ``phases`` (module docstring); a phase of < 3 samples counts
    its samples in the mean but has no sigma of its own (nan makes the whole sigma nan)."""
    n_i = np.array([b - a for a, b in phases], np.float64)
    sig = np.array([[mean_sigma(gyr[a:b, j]) for j in range(3)] for a, b in phases])
    return np.sqrt(((n_i[:, None] * sig) ** 2).sum(axis=0)) / n_i.sum()


def read_broad(path: str | Path, repair: bool = True, check_units: bool = True):
    """Read a BROAD ``.hdf5`` trial -> :class:`imu.Recording` (see the module docstring)."""
    import h5py

    p = Path(path)
    try:
        with h5py.File(p, "r") as h:
            need = ("imu_gyr", "imu_acc")
            missing = [k for k in need if k not in h]
            if missing:
                raise ImuError(f"{p}: not a BROAD trial (no dataset {', '.join(missing)}; has {', '.join(h.keys())})")
            rate = float(np.asarray(h.attrs.get("sampling_rate", np.nan)).reshape(-1)[0])
            if not np.isfinite(rate) or rate <= 0:
                raise ImuError(f"{p}: missing or bad 'sampling_rate' attribute ({rate})")
            budget = Budget.for_file(p)
            for name in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "opt_pos", "movement"):
                if name in h:
                    _take_dataset(budget, name, h[name])
            gyr = np.asarray(h["imu_gyr"], np.float64)
            acc = np.asarray(h["imu_acc"], np.float64)
            mag = np.asarray(h["imu_mag"], np.float64) if "imu_mag" in h else None
            quat = np.asarray(h["opt_quat"], np.float64) if "opt_quat" in h else None
            pos = np.asarray(h["opt_pos"], np.float64) if "opt_pos" in h else None
            move = np.asarray(h["movement"], bool) if "movement" in h else None
    except OSError as err:
        raise ImuError(f"{p}: cannot read as HDF5: {err}") from err
    n = gyr.shape[0]
    t = np.rint(np.arange(n) / rate * 1e9).astype(np.int64)
    src = str(p)
    raw = {"gyro": (t, gyr, f"{src}:imu_gyr"), "accel": (t, acc, f"{src}:imu_acc")}
    if mag is not None:
        raw["mag"] = (t, mag, f"{src}:imu_mag")
    truth_kw: dict[str, object] = {}
    extra: dict[str, object] = {"sampling_rate_hz": rate}
    if quat is not None:
        ok = np.isfinite(quat).all(axis=1) & (np.linalg.norm(np.nan_to_num(quat), axis=1) > 0.5)
        q = quat[ok] / np.linalg.norm(quat[ok], axis=1, keepdims=True)
        truth_kw["attitude"] = Stream("attitude", t[ok], q, f"{src}:opt_quat")
        if pos is not None:
            okp = ok & np.isfinite(pos).all(axis=1)
            truth_kw["position"] = Stream("position", t[okp], pos[okp], f"{src}:opt_pos")
    if move is not None:
        rest = _runs(~move)
        truth_kw["intervals"] = {"quasi_static": pd.DataFrame({
            "start_ns": np.array([t[a] for a, _ in rest], np.int64),
            "end_ns": np.array([t[b - 1] + int(1e9 / rate) for _, b in rest], np.int64)})}
        k = round(TRIM_S * rate)
        phases = [(a + k, b - k) for a, b in rest if b - a > 2 * k]
        sel = np.zeros(n, bool)
        for a, b in phases:
            sel[a:b] = True
        if sel.any() and np.isfinite(gyr[sel]).all():
            bias = gyr[sel].mean(axis=0)
            truth_kw["gyro_bias"] = Stream("gyro_bias", t, np.tile(bias, (n, 1)), f"{src} (rest-phase mean gyro)")
            extra["rest_bias_rad_s"] = bias.tolist()
            extra[TRUTH_SIGMA_KEY] = _rest_sigma(gyr, phases).tolist()
    truth = Truth(**truth_kw) if truth_kw else None  # type: ignore[arg-type]
    units = {"gyro": ("rad/s", "gyro_unit"), "accel": ("m/s^2", "accel_unit"), "mag": ("uT", "mag_unit")}
    return build(src, "broad", raw, units, repair, check_units, [], {"device": "myon aktos-t", "extra": extra}, truth)
