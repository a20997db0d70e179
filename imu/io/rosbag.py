"""ROS 1 ``.bag`` files and rosbag2 folders (sqlite3 or mcap storage) via ``rosbags``.

Messages of the supported types (``sensor_msgs/Imu``, ``MagneticField``, ``Temperature``,
``geometry_msgs/Vector3Stamped`` / ``PointStamped`` / ``QuaternionStamped``) are collected per topic; ROS 1
payloads are converted to CDR (``rosbags`` ``ros1_to_cdr``) and every topic is decoded in bulk by the same
numpy decoder as MCAP. Topic choice, units and repairs are those of :func:`imu.io.read_mcap` (see
:mod:`imu.io._assemble`). A rosbag2 folder written from a gyroref MCAP is not lossless (no gyroref
metadata record); use MCAP for that.

ROS 1 chunks (bz2, lz4) are bounded like every decompression (:mod:`imu.io._limits`): the uncompressed sizes
the chunk headers declare are summed against the file's budget before any chunk is decompressed, and each
chunk is decompressed to at most its declared size (more is a corrupt chunk).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from imu.errors import ImuError
from imu.io import _ros2 as r2
from imu.io._assemble import TopicData, assemble
from imu.io._limits import Budget
from imu.recording import Recording


def _bounded_decompressor(where: str, pos: int, compression: str, declared: int) -> Callable[[bytes], bytes]:
    """A chunk decompressor that never produces more than the ``declared`` bytes (+1 to tell)."""
    import bz2

    import lz4.frame

    def run(data: bytes) -> bytes:
        if compression == "none":
            return data
        d = bz2.BZ2Decompressor() if compression == "bz2" else lz4.frame.LZ4FrameDecompressor()
        try:
            out = d.decompress(data, max_length=declared + 1)
        except (OSError, RuntimeError, ValueError) as err:  # bz2: OSError; lz4: RuntimeError
            raise ImuError(f"{where}: corrupt {compression} chunk at byte {pos}: {err}") from None
        if len(out) > declared:
            raise ImuError(f"{where}: corrupt chunk at byte {pos}: {compression} data decompresses to more than the "
                           f"chunk header's {declared} bytes")
        return bytes(out)

    return run


def _bound_ros1_chunks(r1: Any, budget: Budget) -> None:
    """Check the declared uncompressed sizes of every chunk of an open ``rosbags.rosbag1.Reader`` against
    ``budget`` (no chunk is decompressed yet) and bound each chunk's decompressor to its declared size."""
    from rosbags.rosbag1.reader import Chunk, Header, ReaderError, RecordType

    for info in r1.chunk_infos:
        r1.bio.seek(info.pos)
        try:
            header = Header.read(r1.bio, RecordType.CHUNK)
            compression, declared = header.get_string("compression"), header.get_uint32("size")
        except ReaderError as err:
            raise ImuError(f"{budget.where}: corrupt chunk header at byte {info.pos}: {err}") from None
        budget.take(declared, f"the {compression} chunk at byte {info.pos} declares")
        ch = r1.chunks[info.pos]
        r1.chunks[info.pos] = Chunk(ch.datasize, ch.datapos,
                                    _bounded_decompressor(budget.where, info.pos, compression, declared))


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
            if not is2:
                for r1 in reader.readers:
                    _bound_ros1_chunks(r1, Budget.for_file(p))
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
