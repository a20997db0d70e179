"""Readers and writers: one module per format, and :func:`read`, which recognises the format from the path.

==========================  ==========================================  ============================
format                      recognised by                               reader
==========================  ==========================================  ============================
ROS 2 MCAP                  MCAP magic bytes (any suffix)               :func:`read_mcap`
ROS 1 bag                   ``#ROSBAG V2.0`` magic                      :func:`read_rosbag`
rosbag2 folder              ``metadata.yaml`` in the folder             :func:`read_rosbag`
EuRoC / ASL folder          ``mav0/imu0/data.csv``                      :func:`read_euroc`
Sensor Logger export        ``Gyroscope*.csv`` in a folder or a zip     :func:`read_sensor_logger`
tyrex sequence folder       ``gyroscope.txt(.gz)`` + ``accelerometer``  :func:`read_tyrex`
BROAD trial                 HDF5 magic                                  :func:`read_broad`
CSV (x-io Fusion, generic)  ``.csv`` suffix                             :func:`read_csv`
==========================  ==========================================  ============================

Every reader returns a validated :class:`imu.Recording` with ``meta.source``, ``meta.format`` and
``repairs`` filled; repairs are also warned (:class:`RepairWarning`); bad input raises :class:`imu.ImuError`
naming the file, topic/stream, time and the option to change. Common options: ``repair`` (default True;
False turns every repair into an error) and the unit declarations ``gyro_unit``, ``accel_unit``,
``mag_unit`` where a format's units are not fixed (see :mod:`imu.io._clean` for the plausibility checks).
An option a reader does not take is an error naming the ones it takes. Every decompression (MCAP chunks,
gzip'd text, zip members) is bounded by the file's size (:mod:`imu.io._limits`: ``GYROREF_DECOMPRESS_RATIO``,
``GYROREF_DECOMPRESS_MAX_MB``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from imu.errors import ImuError
from imu.io._clean import RepairWarning
from imu.io.mcap import read_mcap, write_mcap
from imu.io.tyrex import mocap_bias, read_tyrex
from imu.recording import Recording

__all__ = [
    "RepairWarning",
    "detect_format",
    "mocap_bias",
    "read",
    "read_broad",
    "read_csv",
    "read_euroc",
    "read_mcap",
    "read_rosbag",
    "read_sensor_logger",
    "read_tyrex",
    "write_mcap",
]

_MAGICS = ((b"\x89MCAP0\r\n", "mcap"), (b"#ROSBAG V2.0", "rosbag"), (b"\x89HDF\r\n\x1a\n", "broad"),
           (b"PK\x03\x04", "sensor_logger"))


def read_rosbag(path: str | Path, **options: Any) -> Recording:
    """ROS 1 ``.bag`` or rosbag2 folder (see :mod:`imu.io.rosbag`)."""
    from imu.io.rosbag import read_rosbag as _r

    return _r(path, **options)


def read_euroc(path: str | Path, **options: Any) -> Recording:
    """EuRoC/ASL folder (see :mod:`imu.io.euroc`)."""
    from imu.io.euroc import read_euroc as _r

    return _r(path, **options)


def read_sensor_logger(path: str | Path, **options: Any) -> Recording:
    """Android Sensor Logger export, folder or zip (see :mod:`imu.io.sensor_logger`)."""
    from imu.io.sensor_logger import read_sensor_logger as _r

    return _r(path, **options)


def read_csv(path: str | Path, **options: Any) -> Recording:
    """CSV layouts (x-io Fusion, generic with explicit columns/units; see :mod:`imu.io.csv`)."""
    from imu.io.csv import read_csv as _r

    return _r(path, **options)


def read_broad(path: str | Path, **options: Any) -> Recording:
    """BROAD benchmark HDF5 trial (see :mod:`imu.io.broad`)."""
    from imu.io.broad import read_broad as _r

    return _r(path, **options)


def detect_format(path: str | Path) -> str:
    """The format name of ``path`` ('mcap', 'rosbag', 'euroc', 'sensor_logger', 'tyrex', 'broad', 'csv').

    Raises :class:`ImuError` (naming what was found) when nothing matches.
    """
    p = Path(path)
    if not p.exists():
        raise ImuError(f"{p}: no such file or folder")
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return "rosbag"
        if (p / "mav0" / "imu0" / "data.csv").is_file() or (p / "imu0" / "data.csv").is_file():
            return "euroc"
        if any(p.glob("gyroscope.txt*")) and any(p.glob("accelerometer.txt*")):
            return "tyrex"
        if any(p.glob("Gyroscope*.csv")):
            return "sensor_logger"
        listing = ", ".join(sorted(x.name for x in p.iterdir())[:12]) or "empty"
        raise ImuError(f"{p}: folder of unknown layout (contains: {listing}); expected a rosbag2 folder "
                       "(metadata.yaml), EuRoC (mav0/imu0/data.csv), tyrex (gyroscope.txt.gz) or Sensor Logger "
                       "(Gyroscope.csv)")
    with open(p, "rb") as fh:
        head = fh.read(16)
    for magic, fmt in _MAGICS:
        if head.startswith(magic):
            return fmt
    suffix = p.suffix.lower()
    if suffix == ".db3" and (p.parent / "metadata.yaml").is_file():
        return "rosbag"
    if suffix == ".csv":
        return "csv"
    if suffix == ".mcap":
        raise ImuError(f"{p}: not an MCAP file (first bytes {head[:8]!r}, expected the MCAP magic)")
    raise ImuError(f"{p}: unknown format (suffix {suffix or 'none'!r}, first bytes {head[:8]!r}); supported: ROS 2 "
                   "MCAP, ROS 1 bag, rosbag2 folder, EuRoC folder, Sensor Logger folder/zip, tyrex folder, BROAD "
                   "hdf5, CSV (read_csv with layout=)")


def read(path: str | Path, **options: Any) -> Recording:
    """Read any supported log: format from :func:`detect_format`, options forwarded to its reader."""
    fmt = detect_format(path)
    p = Path(path)
    if fmt == "rosbag" and p.suffix.lower() == ".db3":
        path = p.parent  # a rosbag2 storage file: read its folder
    import importlib
    import inspect

    reader = getattr(importlib.import_module(f"imu.io.{fmt}"), f"read_{fmt}")
    takes = list(inspect.signature(reader).parameters)[1:]
    unknown = [k for k in options if k not in takes]
    if unknown:
        given = ", ".join(k + "=" for k in unknown)
        raise ImuError(f"{path}: option not understood by the {fmt} reader: {given} (it takes: "
                       f"{', '.join(t + '=' for t in takes)})")
    return reader(path, **options)
