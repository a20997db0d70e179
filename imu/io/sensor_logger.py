"""Android "Sensor Logger" app exports (a folder of CSVs or the zip the app shares).

Each sensor file has ``time`` (UNIX ns, integer), ``seconds_elapsed``, and the axes in the order ``z, y, x``
(read by name here). Files used, first found wins:

- gyro: ``GyroscopeUncalibrated.csv`` (raw; its bias columns, e.g. ``xBias`` -> ``device_bias``), else
  ``Gyroscope.csv``. rad/s.
- accel: ``TotalAcceleration.csv`` (gravity included), else ``AccelerometerUncalibrated.csv``, else
  ``Accelerometer.csv`` + ``Gravity.csv`` summed (Android's ``Accelerometer.csv`` excludes gravity; repair
  noted). m/s² (iOS uncalibrated acceleration is in g unless "Standardise Units & Frames" is on: the unit
  check then asks for ``accel_unit='g'``).
- mag: ``MagnetometerUncalibrated.csv`` (its bias columns -> ``meta.extra['mag_hard_iron_uT']``), else
  ``Magnetometer.csv``. µT.
- ``Metadata.csv``: device name, platform, app version -> ``meta``. iOS exports need "Standardise Units &
  Frames" (their default frames differ from Android's); ``meta.extra['platform']`` says which.
"""

from __future__ import annotations

import io
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imu.errors import ImuError
from imu.io._clean import note
from imu.io._limits import Budget
from imu.io._tabular import build, columns, read_frame, time_ns
from imu.recording import Recording


class _Source:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.zip: zipfile.ZipFile | None = None
        self.names: dict[str, str] = {}
        self.budget = Budget.for_file(path)
        if path.is_dir():
            self.names = {f.name.lower(): str(f) for f in path.iterdir() if f.suffix.lower() == ".csv"}
        else:
            try:
                self.zip = zipfile.ZipFile(path)
            except (zipfile.BadZipFile, OSError) as err:
                raise ImuError(f"{path}: not a Sensor Logger folder or zip: {err}") from err
            for n in self.zip.namelist():
                if n.lower().endswith(".csv") and not n.startswith("__MACOSX"):
                    self.names[Path(n).name.lower()] = n

    def has(self, name: str) -> bool:
        return name.lower() in self.names

    def frame(self, name: str) -> pd.DataFrame:
        key = self.names[name.lower()]
        where = f"{self.path}/{Path(key).name}" if self.zip else key
        if self.zip is not None:
            info = self.zip.getinfo(key)
            self.budget.take(info.file_size, f"{Path(key).name} declares")  # before inflating anything
            try:
                with self.zip.open(info) as fh:
                    data = fh.read(info.file_size + 1)
            except (zipfile.BadZipFile, OSError, EOFError, zlib.error) as err:
                raise ImuError(f"{where}: corrupt zip member: {err}") from err
            if len(data) > info.file_size:
                raise ImuError(f"{where}: zip member inflates beyond its declared {info.file_size} bytes")
            return read_frame(io.BytesIO(data), where)
        return read_frame(key, where)

    def where(self, name: str) -> str:
        return f"{self.path}/{Path(self.names[name.lower()]).name}"


def _bias_cols(df: pd.DataFrame) -> list[str] | None:
    out = []
    for a in "xyz":
        cands = [c for c in df.columns if "bias" in str(c).lower() and (str(c).lower().startswith(a)
                 or str(c).lower().endswith(a))]
        if len(cands) != 1:
            return None
        out.append(cands[0])
    return out


def _xyz(src: _Source, name: str, option: str) -> tuple[np.ndarray, np.ndarray, pd.DataFrame]:
    df = src.frame(name)
    where = src.where(name)
    if "time" not in df.columns:
        raise ImuError(f"{where}: no 'time' column (UNIX ns); columns: {', '.join(map(str, df.columns))}")
    return time_ns(df["time"], "ns", where), columns(df, ["x", "y", "z"], where, option), df


def read_sensor_logger(path: str | Path, repair: bool = True, *, gyro_unit: str = "rad/s",
                       accel_unit: str = "m/s^2", mag_unit: str = "uT", check_units: bool = True) -> Recording:
    """Read a Sensor Logger export (folder or zip) -> :class:`Recording` (file choice in the module doc)."""
    p = Path(path)
    if not p.exists():
        raise ImuError(f"{p}: no such file or folder")
    src = _Source(p)
    repairs: list[str] = []
    raw: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    gname = next((n for n in ("GyroscopeUncalibrated.csv", "Gyroscope.csv") if src.has(n)), None)
    if gname is None:
        raise ImuError(f"{p}: no Gyroscope.csv or GyroscopeUncalibrated.csv (files: {', '.join(sorted(src.names))})")
    t, v, df = _xyz(src, gname, "gyro_unit")
    raw["gyro"] = (t, v, src.where(gname))
    extra["gyro_file"] = gname
    bc = _bias_cols(df) if gname.startswith("GyroscopeUncal") else None
    if bc:
        raw["device_bias"] = (t, columns(df, bc, src.where(gname), "gyro_unit"), f"{src.where(gname)}:{','.join(bc)}")
    aname = next((n for n in ("TotalAcceleration.csv", "AccelerometerUncalibrated.csv") if src.has(n)), None)
    if aname is not None:
        t, v, _ = _xyz(src, aname, "accel_unit")
        raw["accel"] = (t, v, src.where(aname))
        extra["accel_file"] = aname
    elif src.has("Accelerometer.csv") and src.has("Gravity.csv"):
        t, v, _ = _xyz(src, "Accelerometer.csv", "accel_unit")
        tg, vg, _ = _xyz(src, "Gravity.csv", "accel_unit")
        o = np.argsort(tg, kind="stable")
        grav = np.column_stack([np.interp(t, tg[o], vg[o, j]) for j in range(3)])
        raw["accel"] = (t, v + grav, src.where("Accelerometer.csv") + "+Gravity.csv")
        extra["accel_file"] = "Accelerometer.csv+Gravity.csv"
        note(repairs, f"{p}: no TotalAcceleration.csv; specific force = Accelerometer.csv (gravity removed by the "
                      "OS) + Gravity.csv interpolated to its times")
    else:
        raise ImuError(f"{p}: no accelerometer with gravity (TotalAcceleration.csv, AccelerometerUncalibrated.csv, "
                       "or Accelerometer.csv + Gravity.csv)")
    mname = next((n for n in ("MagnetometerUncalibrated.csv", "Magnetometer.csv") if src.has(n)), None)
    if mname is not None:
        t, v, df = _xyz(src, mname, "mag_unit")
        raw["mag"] = (t, v, src.where(mname))
        extra["mag_file"] = mname
        bc = _bias_cols(df) if mname.startswith("MagnetometerUncal") else None
        if bc:
            extra["mag_hard_iron_uT"] = np.nanmedian(columns(df, bc, src.where(mname), "mag_unit"), axis=0).tolist()
        extra["mag_calibrated"] = not mname.startswith("MagnetometerUncal")
    device = ""
    if src.has("Metadata.csv"):
        md = src.frame("Metadata.csv")
        row = {str(k): v for k, v in md.iloc[0].items()}
        device = str(row.get("device name", row.get("deviceName", "")))
        for k in ("platform", "appVersion", "version", "recording time", "standardisation"):
            if k in row:
                extra[k.replace(" ", "_")] = str(row[k])
    units = {"gyro": (gyro_unit, "gyro_unit"), "accel": (accel_unit, "accel_unit"), "mag": (mag_unit, "mag_unit"),
             "device_bias": (gyro_unit, "gyro_unit")}
    return build(str(p), "sensor_logger", raw, units, repair, check_units, repairs,
                 {"device": device, "extra": extra})
