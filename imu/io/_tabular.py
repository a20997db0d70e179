"""Helpers for the CSV-family readers (EuRoC, Sensor Logger, x-io, generic): time columns, axes, assembly."""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imu.errors import ImuError
from imu.io._clean import check_units, make_stream, unit_factor
from imu.io._limits import gunzip_file, is_gzip
from imu.recording import Metadata, Recording, Stream, Truth

TIME_UNITS = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}


def time_ns(values: pd.Series | np.ndarray, unit: str, where: str) -> np.ndarray:
    """Timestamps -> int64 ns. Integer ns columns are taken exactly; floats are rounded to the nearest ns."""
    if unit not in TIME_UNITS:
        raise ImuError(f"{where}: unknown time_unit={unit!r}; use one of {', '.join(TIME_UNITS)}")
    v = np.asarray(values)
    if v.dtype == object and isinstance(values, pd.Series):
        v = _as_float(values, where)
    if np.issubdtype(v.dtype, np.integer):
        return v.astype(np.int64) * int(TIME_UNITS[unit])
    v = v.astype(np.float64)
    return np.rint(v * TIME_UNITS[unit]).astype(np.int64) if np.isfinite(v).all() else _nan_times(v, unit, where)


def _nan_times(v: np.ndarray, unit: str, where: str) -> np.ndarray:
    raise ImuError(f"{where}: {int((~np.isfinite(v)).sum())} missing/non-finite timestamps (first at row "
                   f"{int(np.argmax(~np.isfinite(v)))}); fix the file's time column")


def _as_float(col: pd.Series, where: str, colno: int | None = None) -> np.ndarray:
    """A column as float64; a cell that is not a number is an :class:`ImuError` naming its line and column
    (line = row + 2: the header is line 1, as in a file without blank or comment lines)."""
    try:
        return col.to_numpy(dtype=np.float64)
    except (ValueError, TypeError):
        pass
    num = pd.to_numeric(col, errors="coerce")
    bad = (num.isna() & col.notna()).to_numpy()
    i = int(np.argmax(bad))
    at = f"column {colno} ({col.name!r})" if colno is not None else f"column {col.name!r}"
    raise ImuError(f"{where}: line {i + 2}, {at}: {str(col.iloc[i])[:40]!r} is not a number; fix the cell "
                   "(or give the file's delimiter)")


def columns(df: pd.DataFrame, names: tuple[str, ...] | list[str], where: str, option: str) -> np.ndarray:
    missing = [c for c in names if c not in df.columns]
    if missing:
        raise ImuError(f"{where}: no column(s) {', '.join(repr(c) for c in missing)} (columns: "
                       f"{', '.join(map(str, df.columns))}); pass {option}=")
    try:
        return df[list(names)].to_numpy(dtype=np.float64)
    except (ValueError, TypeError):  # text in a number cell: find and name it
        cols = list(df.columns)
        return np.column_stack([_as_float(df[c], where, cols.index(c) + 1) for c in names])


def read_frame(f: Any, where: str, **kw: Any) -> pd.DataFrame:
    if isinstance(f, (str, Path)):  # pandas never inflates a file itself: gzip within the budget, else as is
        if is_gzip(f):
            f = io.BytesIO(gunzip_file(f))
        else:
            kw.setdefault("compression", None)
    try:
        df = pd.read_csv(f, **kw)
    except (ValueError, OSError, pd.errors.ParserError, UnicodeDecodeError) as err:
        raise ImuError(f"{where}: cannot parse as CSV: {err}") from err
    if len(df) == 0:
        raise ImuError(f"{where}: no data rows (empty stream)")
    return df


def build(
    where: str,
    fmt: str,
    raw: Mapping[str, tuple[np.ndarray, np.ndarray, str] | None],
    units: Mapping[str, tuple[str, str]],
    repair: bool,
    check: bool,
    repairs: list[str],
    meta: Mapping[str, Any] | None = None,
    truth: Truth | None = None,
) -> Recording:
    """raw: stream -> (t_ns, values in the declared unit, source); units: stream -> (unit, option name)."""
    m = dict(meta or {})
    g_rng = float(m.pop("gyro_range_rad_s", math.nan))
    a_rng = float(m.pop("accel_range_m_s2", math.nan))
    streams: dict[str, Stream | None] = {}
    for name in ("gyro", "accel", "mag", "temperature", "device_bias"):
        item = raw.get(name)
        if item is None:
            if name in ("gyro", "accel"):
                raise ImuError(f"{where}: no {name} data found")
            streams[name] = None
            continue
        t, v, src = item
        if name in units:
            unit, opt = units[name]
            kind = "gyro" if name == "device_bias" else name
            v = v * unit_factor(kind, unit, opt)
            if check and name in ("gyro", "accel", "mag"):
                check_units(name, v, src, opt)
        rng = g_rng if name == "gyro" else a_rng if name == "accel" else math.nan
        streams[name] = make_stream(name, t, v, src, repairs, repair=repair, known_range=rng)
    md = Metadata(source=where, format=fmt, gyro_range_rad_s=g_rng, accel_range_m_s2=a_rng, **m)
    gyro, accel = streams["gyro"], streams["accel"]
    assert gyro is not None and accel is not None
    return Recording(gyro=gyro, accel=accel, mag=streams["mag"], temperature=streams["temperature"],
                     device_bias=streams["device_bias"], truth=truth, meta=md, repairs=tuple(repairs))
