"""ROS 2 MCAP: :func:`read_mcap` (any ROS 2 IMU log, fast bulk CDR decoding) and :func:`write_mcap` (lossless).

Layout written by :func:`write_mcap` (``profile='ros2'``, zstd chunks, CDR little endian, frame_id ``imu``):

==========================  ====================================  =============================================
topic                       type                                  content
==========================  ====================================  =============================================
``/imu``                    sensor_msgs/msg/Imu                   gyro (rad/s) + accel (m/s²) when both streams
                                                                  share timestamps; otherwise separate gyro-only
                                                                  (``linear_acceleration_covariance[0] = -1``)
                                                                  and accel-only (``angular_velocity_covariance
                                                                  [0] = -1``) messages. Orientation never given
                                                                  (``orientation_covariance[0] = -1``).
``/mag``                    sensor_msgs/msg/MagneticField         field in **tesla** (ROS convention)
``/temperature``            sensor_msgs/msg/Temperature           °C
``/device/gyro_bias``       geometry_msgs/msg/Vector3Stamped      the device's own gyro-bias estimate, rad/s
``/truth/gyro_bias``,       geometry_msgs/msg/Vector3Stamped      truth (rad/s, m/s², rad/s; frame b)
``/truth/accel_bias``,
``/truth/rate``
``/truth/velocity``         geometry_msgs/msg/Vector3Stamped      m/s, frame n (ENU)
``/truth/position``         geometry_msgs/msg/PointStamped        m, frame n (ENU)
``/truth/attitude``         geometry_msgs/msg/QuaternionStamped   q_nb (ROS order x, y, z, w)
==========================  ====================================  =============================================

An MCAP metadata record named ``gyroref`` holds one key ``recording``: JSON with ``meta`` (every
:class:`imu.Metadata` field), ``repairs``, ``saturated`` (per stream: ``n`` and half-open index runs),
``truth`` (``gyro_scale``, ``intervals`` as column/dtype/data tables) and ``mag_exact`` (see below).

**Lossless**: header stamps carry the int64 ns exactly (int32 s + uint32 ns); values are float64. The
µT -> T conversion is not exactly invertible in float64 for ~3 % of values, so the writer stores those few
exact µT values in ``mag_exact`` (flat indices + values) and the reader restores them:
``read_mcap(write_mcap(rec))`` gives bit-identical streams, truth, metadata, repairs and saturation flags
(``Stream.source`` names the file read; ``meta.extra`` values come back as JSON types: lists, not arrays).

**Reading** any ROS 2 MCAP: topics are found by schema (see :mod:`imu.io._assemble` for the choice rules and
options), header stamps are the time base, the fixed CDR layout is decoded in bulk with numpy
(:mod:`imu.io._ros2`); anything else falls back to ``mcap-ros2-support`` per message (``decoder='library'``
forces that path). Channels with ROS 1 encoding (``ros1msg`` schemas, e.g. converted from a ``.bag``) are
decoded per message with ``rosbags`` types built from the schema text. A truncated file (a phone log cut by
a crash) is read up to its last complete chunk with a warning naming where it ended; a corrupt chunk is
skipped with a warning naming its time span (``repair=False`` makes both errors); a file that is not an
MCAP is an error.

**gyroref JSON channels** (``message_encoding='json'``, any topic, e.g. schema name ``gyroref.Sample``,
schema encoding ``jsonschema``): each message is an object with ``t_ns`` (int, ns; the log time if absent)
and any of ``gyro_rad_s`` [x, y, z], ``accel_m_s2`` [x, y, z], ``mag_uT`` [x, y, z], ``temperature_degC``
(number), ``device_bias_rad_s`` [x, y, z] — SI units fixed by the key names (the unit options do not apply).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any, Literal

import numpy as np

from imu.atomic import atomic_path
from imu.errors import ImuError
from imu.io import _ros2 as r2
from imu.io._assemble import (
    DEVICE_BIAS_TOPIC,
    JSON_KEYS,
    JSON_TYPE,
    META_RECORD,
    TRUTH_TOPICS,
    TopicData,
    assemble,
    meta_to_json,
    table_to_json,
)
from imu.io._clean import note, runs_of
from imu.io._mcapscan import ChannelRec, ScanResult, _Scanner, scan
from imu.io._mcapwrite import ChannelData
from imu.io._mcapwrite import write as write_chunks
from imu.recording import Recording, Stream

JSON_SCHEMA = {
    "type": "object",
    "properties": {
        "t_ns": {"type": "integer"},
        **{k: {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
           for k in ("gyro_rad_s", "accel_m_s2", "mag_uT", "device_bias_rad_s")},
        "temperature_degC": {"type": "number"},
    },
}
FRAME_ID = "imu"


# ============================================================================================ writer
def _imu_floats(n: int, gyro: np.ndarray | None, accel: np.ndarray | None) -> np.ndarray:
    f = np.zeros((n, r2.IMU.n_floats))
    f[:, 3] = 1.0  # identity orientation quaternion (not provided: covariance[0] = -1)
    f[:, r2.IMU_ORIENT_COV0] = -1.0
    if gyro is None:
        f[:, r2.IMU_GYRO_COV0] = -1.0
    else:
        f[:, r2.IMU_GYRO] = gyro
    if accel is None:
        f[:, r2.IMU_ACCEL_COV0] = -1.0
    else:
        f[:, r2.IMU_ACCEL] = accel
    return f


def _tesla(mag_uT: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
    """Field in T and the exactness patch for values whose T -> µT product does not give them back."""
    t = mag_uT / 1e6
    bad = np.flatnonzero((t * 1e6 != mag_uT).reshape(-1))
    fix = {"size": int(mag_uT.size), "i": bad.tolist(), "v": mag_uT.reshape(-1)[bad].tolist()}
    return t, fix


def write_mcap(rec: Recording, path: str | Path, overwrite: bool = False, chunk_size: int = 1 << 20) -> Path:
    """Write ``rec`` as a ROS 2 MCAP (layout in the module docstring), atomically; refuses to overwrite.

    Returns the path. Messages are in log-time order (= header stamp; negative stamps get log time 0).
    """
    channels: list[tuple[str, r2.MsgType, np.ndarray, np.ndarray, str]] = []  # topic, type, t, floats, frame
    g, a = rec.gyro, rec.accel
    if len(g) == len(a) and np.array_equal(g.t_ns, a.t_ns):
        channels.append(("/imu", r2.IMU, g.t_ns, _imu_floats(len(g), g.values, a.values), FRAME_ID))
        layout = "combined"
    else:
        t = np.concatenate([g.t_ns, a.t_ns])
        f = np.concatenate([_imu_floats(len(g), g.values, None), _imu_floats(len(a), None, a.values)])
        order = np.argsort(t, kind="stable")
        channels.append(("/imu", r2.IMU, t[order], f[order], FRAME_ID))
        layout = "split"
    stored: dict[str, Any] = {"format_version": 1, "imu_layout": layout, "meta": meta_to_json(rec.meta),
                              "repairs": list(rec.repairs)}
    if rec.mag is not None:
        tesla, fix = _tesla(rec.mag.values)
        channels.append(("/mag", r2.MAG, rec.mag.t_ns, np.hstack([tesla, np.zeros((len(rec.mag), 9))]), FRAME_ID))
        stored["mag_exact"] = fix
    if rec.temperature is not None:
        tv = rec.temperature.values
        channels.append(("/temperature", r2.TEMPERATURE, rec.temperature.t_ns, np.hstack([tv, np.zeros_like(tv)]),
                         FRAME_ID))
    if rec.device_bias is not None:
        channels.append((DEVICE_BIAS_TOPIC, r2.VECTOR3, rec.device_bias.t_ns, rec.device_bias.values, FRAME_ID))
    truth = rec.truth
    if truth is not None:
        for name, (topic, tname) in TRUTH_TOPICS.items():
            s: Stream | None = getattr(truth, name)
            if s is None:
                continue
            vals = s.values[:, [1, 2, 3, 0]] if name == "attitude" else s.values
            frame = "enu" if name in ("attitude", "position", "velocity") else FRAME_ID
            channels.append((topic, r2.TYPES[tname], s.t_ns, vals, frame))
        stored["truth"] = {
            "gyro_scale": None if truth.gyro_scale is None else np.asarray(truth.gyro_scale, np.float64).tolist(),
            "intervals": {k: table_to_json(v) for k, v in truth.intervals.items()},
        }
    stored["saturated"] = {  # runs None = the stream had no flags (the reader then detects none either)
        n: {"n": len(s), "runs": None if s.saturated is None else runs_of(s.saturated)} for n, s in rec.streams.items()
    }
    try:
        md_json = json.dumps(stored, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    except (TypeError, ValueError) as err:
        raise ImuError(f"{path}: metadata of the recording cannot be written as JSON: {err}") from err

    data = []
    for topic, mt, t, floats, frame in channels:
        blob, size = r2.encode(t, floats, frame)
        data.append(ChannelData(topic, mt.name, "ros2msg", mt.definition.encode(), "cdr", np.asarray(t, np.int64),
                                np.frombuffer(blob, np.uint8).reshape(len(t), size)))
    with atomic_path(path, overwrite) as tmp, open(tmp, "wb") as fh:
        write_chunks(fh, data, {META_RECORD: {"recording": md_json}}, chunk_bytes=chunk_size)
    return Path(path)


# ============================================================================================ reader
class _Sink:
    """Collects decoded float blocks per channel (bulk) and raw blobs for the library fallback."""

    def __init__(self, scan_res: ScanResult, force_library: bool) -> None:
        self.res = scan_res
        self.force_library = force_library
        self.decoded: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = defaultdict(list)
        self.blobs: dict[int, list[tuple[int, bytes]]] = defaultdict(list)

    def type_of(self, ch: ChannelRec) -> str:
        sc = self.res.schemas.get(ch.schema_id)
        return r2.normalise_type_name(sc.name) if sc else ""

    def wants(self, ch: ChannelRec) -> bool:
        return ch.message_encoding == "json" or (ch.message_encoding in ("cdr", "ros1")
                                                 and self.type_of(ch) in r2.TYPES)

    def on_rows(self, ch: ChannelRec, log_time: np.ndarray, rows: np.ndarray) -> None:
        if ch.message_encoding == "cdr" and not self.force_library:
            tname = self.type_of(ch)
            out = r2.decode_rows(rows, r2.TYPES[tname].n_floats)
            if out is not None:
                self.decoded[ch.id].append((out[0], r2.compact(tname, out[1]), log_time))
                return
        self.blobs[ch.id].extend(zip(log_time.tolist(), [r.tobytes() for r in rows]))

    def on_records(self, ch: ChannelRec, log_time: np.ndarray, buf: np.ndarray, starts: np.ndarray,
                   size: int) -> bool:
        """Large files: decode the ``size``-byte messages at ``starts`` of the chunk ``buf`` in place (True),
        or decline (False: the scanner hands them to :meth:`on_rows`, which gives the same result)."""
        if ch.message_encoding != "cdr" or self.force_library:
            return False
        tname = self.type_of(ch)
        out = r2.decode_at(buf, starts, size, tname)
        if out is None:
            return False
        self.decoded[ch.id].append((out[0], out[1], log_time))
        return True

    def on_blob(self, ch: ChannelRec, log_time: int, data: bytes) -> None:
        self.blobs[ch.id].append((log_time, data))


def _join(parts: list[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The per-chunk pieces (t (n,), floats (n, k), log time (n,)) of one channel joined into three arrays, each
    piece released as soon as it is copied (``parts`` is emptied): the peak is the joined arrays plus one piece,
    not twice the channel (an hour of 200 Hz IMU is ~115 MB of pieces)."""
    n = sum(len(q[0]) for q in parts)
    t = np.empty(n, np.int64)
    f = np.empty((n, parts[0][1].shape[1]), np.float64)
    lt = np.empty(n, np.int64)
    o = 0
    parts.reverse()  # pop from the end: each piece is dropped as soon as it is copied
    while parts:
        qt, qf, qlt = parts.pop()
        m = len(qt)
        t[o : o + m], f[o : o + m], lt[o : o + m] = qt, qf, qlt
        o += m
        del qt, qf, qlt
    return t, f, lt


def _ros1_decode(sink: _Sink, ch: ChannelRec, items: list[tuple[int, bytes]]) -> tuple[np.ndarray, ...]:
    """ROS 1 encoded channels (``ros1msg`` schema): rosbags types built from the schema text, per message."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    sc = sink.res.schemas[ch.schema_id]
    type_name = sink.type_of(ch)
    try:
        ts = get_typestore(Stores.EMPTY)
        ts.register(get_types_from_msg(sc.data.decode(), type_name))
        ts_t, fs = [], []
        for _, b in items:
            t, f = r2.floats_of_decoded(ts.deserialize_ros1(b, type_name), type_name)
            ts_t.append(t)
            fs.append(f)
    except Exception as err:  # rosbags parse/deserialise errors
        raise ImuError(f"cannot decode ROS 1 topic {ch.topic} ({sc.name}): {type(err).__name__}: {err}") from err
    full = np.array(fs).reshape(len(items), -1)
    return np.array(ts_t, np.int64), r2.compact(type_name, full), np.array([lt for lt, _ in items], np.int64)


def _library_decode(sink: _Sink, ch: ChannelRec, items: list[tuple[int, bytes]]) -> tuple[np.ndarray, ...]:
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    sc = sink.res.schemas[ch.schema_id]
    type_name = sink.type_of(ch)
    if ch.message_encoding == "ros1":
        return _ros1_decode(sink, ch, items)
    if not sink.force_library:
        out = r2.decode_blobs([b for _, b in items], r2.TYPES[type_name].n_floats)
        if out is not None:
            return out[0], r2.compact(type_name, out[1]), np.array([lt for lt, _ in items], np.int64)
    try:
        dec = DecoderFactory().decoder_for("cdr", Schema(id=sc.id, name=sc.name, encoding=sc.encoding, data=sc.data))
    except Exception as err:
        raise ImuError(f"cannot decode topic {ch.topic} ({sc.name}, schema encoding {sc.encoding!r}): {err}") from err
    if dec is None:
        raise ImuError(f"cannot decode topic {ch.topic}: schema encoding {sc.encoding!r} is not ros2msg")
    ts, fs = [], []
    for _, b in items:
        t, f = r2.floats_of_decoded(dec(b), type_name)
        ts.append(t)
        fs.append(f)
    full = np.array(fs).reshape(len(items), -1)
    return np.array(ts, np.int64), r2.compact(type_name, full), np.array([lt for lt, _ in items], np.int64)


def _json_decode(topic: str, items: list[tuple[int, bytes]], where: str) -> TopicData:
    per: dict[str, tuple[list[int], list[Any], list[int]]] = {k: ([], [], []) for k in JSON_KEYS}
    for lt, b in items:
        try:
            d = json.loads(b)
        except ValueError as err:
            raise ImuError(f"{where}:{topic}: message at log time {lt} ns is not valid JSON: {err}") from err
        if not isinstance(d, dict):
            continue
        t = int(d.get("t_ns", lt))
        for kind, key in JSON_KEYS.items():
            if key in d:
                v = d[key]
                v = [v] if kind == "temperature" else v
                if not isinstance(v, list) or len(v) != (1 if kind == "temperature" else 3):
                    raise ImuError(f"{where}:{topic}: '{key}' at t={t} ns must be "
                                   f"{'a number' if kind == 'temperature' else '[x, y, z]'}, got {d[key]!r}")
                per[kind][0].append(t)
                per[kind][1].append([float("nan") if x is None else float(x) for x in v])
                per[kind][2].append(lt)
    kinds = {kind: (np.array(t, np.int64), np.array(v, np.float64), np.array(lt, np.int64))
             for kind, (t, v, lt) in per.items() if t}
    lts = np.array([lt for lt, _ in items], np.int64)
    return TopicData(topic, JSON_TYPE, lts, np.zeros((len(items), 0)), lts, json=kinds)


def read_mcap(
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
    decoder: Literal["auto", "library"] = "auto",
) -> Recording:
    """Read a ROS 2 MCAP IMU log -> validated :class:`Recording` (see the module docstring).

    ``*_topic`` choose topics (default: found by schema); ``repair`` repairs with a warning (False: raise);
    ``*_unit`` declare what the ROS fields really hold (ROS: rad/s, m/s², tesla) when a producer got it
    wrong; ``decoder='library'`` decodes every message with mcap-ros2-support (slow; for checks).
    """
    p = Path(path)
    if not p.is_file():
        raise ImuError(f"{p}: no such file")
    sink = _Sink(ScanResult(), decoder == "library")
    scanner = _Scanner(p, sink, sink.wants)
    sink.res = scanner.res  # the sink needs the schemas as the scan finds them
    res = scanner.run(repair)
    repairs: list[str] = []
    extra_note = ""
    if res.truncated:
        upto = f"{res.last_complete_ns * 1e-9:.3f} s log time" if res.last_complete_ns >= 0 else "no complete message"
        msg = f"{p}: truncated MCAP — {res.truncated}; read the complete part (up to {upto})"
        extra_note = f" (the file is truncated: {res.truncated})"
        if not repair and res.last_complete_ns >= 0:
            raise ImuError(msg + "; read with repair=True to accept the complete part (with a warning)")
        if res.last_complete_ns >= 0:
            note(repairs, msg)
    for s in res.skipped:
        note(repairs, s + " — skipped (a gap in the streams)")
    topics: dict[str, TopicData] = {}
    others: dict[str, tuple[str, int]] = {}
    ids = set(sink.decoded) | set(sink.blobs)
    for cid, ch in res.channels.items():
        type_name = sink.type_of(ch) or ch.message_encoding
        others[ch.topic] = (type_name, res.counts.get(cid, 0))
        if ch.message_encoding == "json":
            topics[ch.topic] = _json_decode(ch.topic, sorted(sink.blobs.get(cid, [])), str(p))
            continue
        if not sink.wants(ch):
            continue
        parts = sink.decoded.pop(cid, [])  # taken out of the sink: the pieces are freed once joined (peak memory)
        if sink.blobs.get(cid):
            parts.append(_library_decode(sink, ch, sink.blobs[cid]))  # type: ignore[arg-type]
        k = r2.width(type_name)
        if cid not in ids or not parts:
            topics[ch.topic] = TopicData(ch.topic, type_name, np.zeros(0, np.int64), np.zeros((0, k)),
                                         np.zeros(0, np.int64))
            continue
        n_parts = len(parts)
        t, f, lt = _join(parts)
        if n_parts > 1 and (np.diff(lt) < 0).any():  # restore file order (bulk and fallback parts interleave)
            o = np.argsort(lt, kind="stable")  # (already in order: the stable sort would change nothing)
            t, f, lt = t[o], f[o], lt[o]
        topics[ch.topic] = TopicData(ch.topic, type_name, t, f, lt)
    return assemble(str(p), topics, others, res.metadata, "mcap", repairs, gyro_topic=gyro_topic,
                    accel_topic=accel_topic, mag_topic=mag_topic, repair=repair, gyro_unit=gyro_unit,
                    accel_unit=accel_unit, mag_unit=mag_unit, check=check_units, extra_note=extra_note)


__all__ = ["read_mcap", "scan", "write_mcap"]
