"""CSV layouts: the x-io Fusion layout and a generic one with explicit columns and units.

``layout='xio'`` (also chosen by ``'auto'`` from the header): ``Time (s), Gyroscope X/Y/Z (deg/s),
Accelerometer X/Y/Z (g), Magnetometer X/Y/Z (uT)`` — units are read from the parentheses of the header
(deg/s, g, uT expected; others in the unit tables work too). The x-io magnetometer updates slower than
the IMU and the CSV *holds* its last value: only the rows where the field changes are kept as mag samples
(repair noted), so the mag stream has its true rate.

``layout='generic'``: give ``time_column`` (+ ``time_unit`` 's'|'ms'|'us'|'ns'), ``gyro_columns`` (3 names) +
``gyro_unit``, ``accel_columns`` + ``accel_unit``, optional ``mag_columns`` + ``mag_unit``, ``delimiter``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imu.errors import ImuError
from imu.io._clean import note
from imu.io._tabular import build, columns, read_frame, time_ns
from imu.recording import Recording

_XIO = re.compile(r"^(Gyroscope|Accelerometer|Magnetometer) ([XYZ]) \((.+)\)$")
_UNIT_ALIASES = {"deg/s": "deg/s", "dps": "deg/s", "rad/s": "rad/s", "g": "g", "m/s^2": "m/s^2", "m/s2": "m/s^2",
                 "uT": "uT", "µT": "uT", "a.u.": "uT"}


def _xio_columns(df: pd.DataFrame, where: str) -> dict[str, tuple[list[str], str]]:
    out: dict[str, tuple[list[str], str]] = {}
    for c in df.columns:
        m = _XIO.match(str(c).strip())
        if m:
            kind = {"Gyroscope": "gyro", "Accelerometer": "accel", "Magnetometer": "mag"}[m.group(1)]
            cols, unit = out.get(kind, ([], m.group(3)))
            cols.append(str(c))
            out[kind] = (cols, unit)
    for kind, (cols, unit) in out.items():
        if len(cols) != 3:
            raise ImuError(f"{where}: expected X, Y, Z columns for {kind}, found {cols}")
        if unit not in _UNIT_ALIASES:
            raise ImuError(f"{where}: unknown unit '({unit})' in the {kind} columns; use layout='generic' with "
                           f"{kind}_unit=")
    return out


def read_csv(path: str | Path, layout: str = "auto", repair: bool = True, *, time_column: str | None = None,
             time_unit: str = "s", gyro_columns: list[str] | None = None, gyro_unit: str = "rad/s",
             accel_columns: list[str] | None = None, accel_unit: str = "m/s^2", mag_columns: list[str] | None = None,
             mag_unit: str = "uT", delimiter: str = ",", check_units: bool = True) -> Recording:
    """Read an IMU CSV -> :class:`Recording` (layouts in the module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise ImuError(f"{p}: no such file")
    df = read_frame(p, str(p), sep=delimiter)
    df.columns = [str(c).strip() for c in df.columns]
    if layout == "auto":
        layout = "xio" if "Time (s)" in df.columns and any(_XIO.match(c) for c in df.columns) else ""
        if not layout:
            if gyro_columns and accel_columns and time_column:
                layout = "generic"
            else:
                raise ImuError(f"{p}: CSV layout not recognised (columns: {', '.join(df.columns[:12])}); pass "
                               "layout='xio', or layout='generic' with time_column=, gyro_columns=, accel_columns= "
                               "and their units")
    repairs: list[str] = []
    raw: dict[str, Any] = {}
    units: dict[str, tuple[str, str]] = {}
    if layout == "xio":
        found = _xio_columns(df, str(p))
        t = time_ns(columns(df, ["Time (s)"], str(p), "time_column")[:, 0], "s", str(p))
        for kind in ("gyro", "accel", "mag"):
            if kind not in found:
                continue
            cols, unit = found[kind]
            v = columns(df, cols, str(p), f"{kind}_columns")
            tk = t
            if kind == "mag":
                change = np.concatenate([[True], (np.diff(v, axis=0) != 0).any(axis=1)])
                if change.mean() < 0.9:
                    note(repairs, f"{p}: magnetometer values are held between updates; kept the {int(change.sum())} "
                                  f"rows where the field changes (of {len(v)}) as mag samples")
                    tk, v = t[change], v[change]
            raw[kind] = (tk, v, f"{p}:{cols[0].split(' ')[0]}")
            units[kind] = (_UNIT_ALIASES[unit], f"{kind}_unit")
        fmt = "csv-xio"
    elif layout == "generic":
        if not (time_column and gyro_columns and accel_columns):
            raise ImuError(f"{p}: layout='generic' needs time_column=, gyro_columns= and accel_columns= (3 names each)")
        t = time_ns(df[time_column] if time_column in df.columns else columns(df, [time_column], str(p), "time_column"),
                    time_unit, str(p))
        specs: list[tuple[str, list[str] | None, str]] = [
            ("gyro", gyro_columns, gyro_unit), ("accel", accel_columns, accel_unit), ("mag", mag_columns, mag_unit)]
        for kind, names, unit in specs:
            if names is None:
                continue
            if len(names) != 3:
                raise ImuError(f"{p}: {kind}_columns must name 3 columns, got {names}")
            raw[kind] = (t, columns(df, names, str(p), f"{kind}_columns"), f"{p}:{','.join(names)}")
            units[kind] = (unit, f"{kind}_unit")
        fmt = "csv"
    else:
        raise ImuError(f"{p}: unknown layout={layout!r}; use 'auto', 'xio' or 'generic'")
    return build(str(p), fmt, raw, units, repair, check_units, repairs)
