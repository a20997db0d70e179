"""ROS 1 ``.bag`` files and rosbag2 folders (sqlite3 or mcap storage) via ``rosbags``.

Messages of the supported types (``sensor_msgs/Imu``, ``MagneticField``, ``Temperature``,
``geometry_msgs/Vector3Stamped`` / ``PointStamped`` / ``QuaternionStamped``) are collected per topic; ROS 1
payloads are converted to CDR (``rosbags`` ``ros1_to_cdr``) and every topic is decoded in bulk by the same
numpy decoder as MCAP. Topic choice, units and repairs are those of :func:`imu.io.read_mcap` (see
:mod:`imu.io._assemble`). A rosbag2 folder written from a gyroref MCAP is not lossless (no gyroref
metadata record); use MCAP for that.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from imu.errors import ImuError
from imu.io import _ros2 as r2
from imu.io._assemble import TopicData, assemble
from imu.recording import Recording


def read_rosbag(
    path: str | Path,
    gyro_topic: str | None = None,
    accel_topic: str | None = None,
    mag_topic: str | None = None,
    repair: bool = True,
    *,
    gyro_unit: str = "rad/s",
    accel_unit: str = "m/s^2",
    mag_unit: str = "T",
    check_units: bool = True,
) -> Recording:
    """Read a ROS 1 bag or rosbag2 folder -> :class:`Recording` (options as :func:`imu.io.read_mcap`)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise ImuError(f"{p}: no such file or folder")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    blobs: dict[str, list[bytes]] = {}
    logs: dict[str, list[int]] = {}
    types: dict[str, str] = {}
    others: dict[str, tuple[str, int]] = {}
    decoded: dict[str, list[tuple[int, np.ndarray]]] = {}
    try:
        with AnyReader([p], default_typestore=ts) as reader:
            is2 = reader.is2
            wanted = []
            for c in reader.connections:
                tname = r2.normalise_type_name(c.msgtype)
                others[c.topic] = (tname, others.get(c.topic, (tname, 0))[1] + int(c.msgcount))
                if tname in r2.TYPES:
                    wanted.append(c)
                    types[c.topic] = tname
                    blobs.setdefault(c.topic, [])
                    logs.setdefault(c.topic, [])
            for conn, t, raw in reader.messages(connections=wanted):
                if is2:
                    blobs[conn.topic].append(bytes(raw))
                else:  # ROS 1 (its Header has a seq field): decode each message with the bag's own types
                    decoded.setdefault(conn.topic, []).append(
                        r2.floats_of_decoded(reader.deserialize(raw, conn.msgtype), types[conn.topic]))
                logs[conn.topic].append(int(t))
    except ImuError:
        raise
    except Exception as err:  # rosbags raises its own types for unreadable bags
        raise ImuError(f"{p}: cannot read as a ROS 1 bag / rosbag2 folder: {type(err).__name__}: {err}") from err
    topics: dict[str, TopicData] = {}
    for topic, items in blobs.items():
        tname = types[topic]
        k = r2.TYPES[tname].n_floats
        lt = np.asarray(logs[topic], np.int64)
        if topic in decoded:
            dd = decoded[topic]
            out: tuple[np.ndarray, np.ndarray] | None = (
                np.array([d[0] for d in dd], np.int64), np.array([d[1] for d in dd]).reshape(len(dd), k))
        else:
            out = r2.decode_blobs(items, k) if items else (np.zeros(0, np.int64), np.zeros((0, k)))
        if out is None:  # unusual layout: per-message decoding with rosbags
            tt, ff = [], []
            for b in items:
                t1, f1 = r2.floats_of_decoded(ts.deserialize_cdr(b, tname), tname)
                tt.append(t1)
                ff.append(f1)
            out = (np.asarray(tt, np.int64), np.asarray(ff).reshape(len(items), k))
        o = np.argsort(lt, kind="stable")
        topics[topic] = TopicData(topic, tname, out[0][o], r2.compact(tname, out[1][o]), lt[o])
    fmt = "rosbag2" if p.is_dir() else "rosbag1"
    repairs: list[str] = []
    opts: dict[str, Any] = dict(gyro_topic=gyro_topic, accel_topic=accel_topic, mag_topic=mag_topic,
                                repair=repair, gyro_unit=gyro_unit, accel_unit=accel_unit, mag_unit=mag_unit,
                                check=check_units)
    return assemble(str(p), topics, others, {}, fmt, repairs, **opts)
