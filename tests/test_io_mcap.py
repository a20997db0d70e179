"""ROS 2 MCAP: lossless round trip, bulk decoder vs libraries, foreign layouts, JSON channels, sidecar."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from io_helpers import assert_recordings_identical, synthetic_recording

import imu
from imu.io import _ros2 as r2
from imu.io import read_mcap, write_mcap
from imu.io.sidecar import read_bias_mcap, write_bias_mcap


@pytest.mark.parametrize("split", [True, False])
def test_round_trip_is_lossless(tmp_path, split):
    rec = synthetic_recording(seed=1, duration_s=15.0, split=split)
    out = write_mcap(rec, tmp_path / "a.mcap")
    back = read_mcap(out)
    assert_recordings_identical(rec, back)
    assert back.gyro.source == f"{out}:/imu"
    # the dispatcher recognises MCAP by its magic bytes, whatever the suffix
    other = tmp_path / "a.log"
    other.write_bytes(out.read_bytes())
    assert_recordings_identical(rec, imu.read(str(other)))


def test_write_refuses_to_overwrite_and_is_atomic(tmp_path):
    rec = synthetic_recording(seed=2, duration_s=3.0)
    p = write_mcap(rec, tmp_path / "b.mcap")
    before = p.read_bytes()
    with pytest.raises(imu.ImuError, match="exists"):
        write_mcap(rec, p)
    assert p.read_bytes() == before
    write_mcap(rec, p, overwrite=True)
    assert [x.name for x in tmp_path.iterdir()] == ["b.mcap"]  # no temporary left behind


def test_bulk_decoder_agrees_with_mcap_ros2_support(tmp_path):
    rec = synthetic_recording(seed=3, duration_s=5.0)
    p = write_mcap(rec, tmp_path / "c.mcap")
    fast = read_mcap(p)
    lib = read_mcap(p, decoder="library")
    assert_recordings_identical(fast, lib)


def test_rosbags_deserialises_what_we_write(tmp_path):
    """An independent CDR implementation (rosbags) reads our bytes to the same numbers."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    rec = synthetic_recording(seed=4, duration_s=2.0, split=False)
    p = write_mcap(rec, tmp_path / "d.mcap")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    gyro, mag = [], []
    with open(p, "rb") as fh:
        for _s, ch, msg in make_reader(fh).iter_messages(topics=["/imu", "/mag"]):
            m = ts.deserialize_cdr(msg.data, "sensor_msgs/msg/Imu" if ch.topic == "/imu" else
                                   "sensor_msgs/msg/MagneticField")
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            if ch.topic == "/imu":
                gyro.append([stamp, m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z])
            else:
                mag.append([m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z])
    g = np.array(gyro, dtype=object)
    np.testing.assert_array_equal(g[:, 0].astype(np.int64), rec.gyro.t_ns)
    np.testing.assert_array_equal(g[:, 1:].astype(float), rec.gyro.values)
    np.testing.assert_allclose(np.array(mag) * 1e6, rec.mag.values, rtol=1e-15)


def _foreign_mcap(path, n=400, with_mag=True, frame="imu_link_long_name", gyro_only_topic=False):
    """An MCAP as a ROS 2 recorder would write it (mcap_ros2 writer, its own schemas)."""
    from mcap_ros2.writer import Writer

    rng = np.random.default_rng(5)
    t = 10_000_000_000 + np.arange(n, dtype=np.int64) * 5_000_000
    w_vals = rng.normal(0, 0.3, (n, 3))
    a_vals = rng.normal(0, 0.2, (n, 3)) + np.array([0, 0, 9.8])
    m_vals = rng.normal(0, 1e-6, (n // 4, 3)) + np.array([2e-5, 0, -4e-5])
    with open(path, "wb") as fh:
        w = Writer(fh)
        imu_schema = w.register_msgdef(r2.IMU.name, r2.IMU.definition)
        mag_schema = w.register_msgdef(r2.MAG.name, r2.MAG.definition)
        for i in range(n):
            cov_a = [0.0] * 9
            if gyro_only_topic:
                cov_a[0] = -1.0
            msg = {"header": {"stamp": {"sec": int(t[i] // 10**9), "nanosec": int(t[i] % 10**9)}, "frame_id": frame},
                   "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                   "orientation_covariance": [-1.0] + [0.0] * 8,
                   "angular_velocity": dict(zip("xyz", w_vals[i].tolist())), "angular_velocity_covariance": [0.0] * 9,
                   "linear_acceleration": dict(zip("xyz", a_vals[i].tolist())),
                   "linear_acceleration_covariance": cov_a}
            w.write_message("/phone/imu", imu_schema, msg, log_time=int(t[i]) + 123, publish_time=int(t[i]))
            if with_mag and i % 4 == 0:
                mm = {"header": {"stamp": {"sec": int(t[i] // 10**9), "nanosec": int(t[i] % 10**9)}, "frame_id": frame},
                      "magnetic_field": dict(zip("xyz", m_vals[i // 4].tolist())),
                      "magnetic_field_covariance": [0.0] * 9}
                w.write_message("/phone/mag", mag_schema, mm, log_time=int(t[i]) + 200, publish_time=int(t[i]))
        w.finish()
    return t, w_vals, a_vals, m_vals


def test_reads_a_foreign_ros2_mcap(tmp_path):
    p = tmp_path / "foreign.mcap"
    t, w_vals, a_vals, m_vals = _foreign_mcap(p)
    rec = imu.read(str(p))
    np.testing.assert_array_equal(rec.gyro.t_ns, t)
    np.testing.assert_array_equal(rec.gyro.values, w_vals)
    np.testing.assert_array_equal(rec.accel.values, a_vals)
    np.testing.assert_allclose(rec.mag.values, m_vals * 1e6, rtol=1e-15)  # tesla -> µT
    assert rec.meta.format == "mcap" and rec.meta.source == str(p)
    assert rec.repairs == ()


def test_json_channels(tmp_path):
    from mcap.writer import Writer

    p = tmp_path / "json.mcap"
    rng = np.random.default_rng(6)
    t = np.arange(300, dtype=np.int64) * 5_000_000 + 1
    g = rng.normal(0, 0.2, (300, 3))
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("gyroref.Sample", "jsonschema", json.dumps({"type": "object"}).encode())
        cid = w.register_channel("/phone", "json", sid)
        for i in range(300):
            d = {"t_ns": int(t[i]), "gyro_rad_s": g[i].tolist(), "accel_m_s2": [0.0, 0.1, 9.8]}
            if i % 4 == 0:
                d["mag_uT"] = [20.0, 0.0, -40.0]
            w.add_message(cid, int(t[i]), json.dumps(d).encode(), int(t[i]))
        w.finish()
    rec = read_mcap(p)
    np.testing.assert_array_equal(rec.gyro.t_ns, t)
    np.testing.assert_array_equal(rec.gyro.values, g)
    assert len(rec.mag) == 75 and rec.mag.values[0].tolist() == [20.0, 0.0, -40.0]


def test_sidecar_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    n = 50
    df = pd.DataFrame({"t_ns": np.arange(n, dtype=np.int64) * 500_000_000 + 3,
                       **{f"bias_{a}": rng.normal(0, 0.01, n) for a in "xyz"},
                       **{f"sigma_{a}": rng.uniform(1e-4, 1e-3, n) for a in "xyz"},
                       **{f"accel_bias_{a}": rng.normal(0, 0.05, n) for a in "xyz"}})
    p = write_bias_mcap(df, tmp_path / "bias.mcap")
    back = read_bias_mcap(p)
    pd.testing.assert_frame_equal(back, df[list(back.columns)])
    assert set(back.columns) == set(df.columns)
    with pytest.raises(imu.ImuError, match="exists"):
        write_bias_mcap(df, p)
    with pytest.raises(imu.ImuError, match="no bias topic '/other'"):
        read_bias_mcap(p, "/other")
    # write_table dispatches .mcap to the sidecar writer
    from imu.tables import write_table

    p2 = write_table(df[["t_ns", "bias_x", "bias_y", "bias_z"]], tmp_path / "t.mcap")
    pd.testing.assert_frame_equal(read_bias_mcap(p2), df[["t_ns", "bias_x", "bias_y", "bias_z"]])
    with pytest.raises(imu.ImuError, match="missing bias_z"):
        write_bias_mcap(df[["t_ns", "bias_x", "bias_y"]], tmp_path / "bad.mcap")


def test_round_trip_keeps_absent_saturation_flags(tmp_path):
    """A stream written without flags comes back without flags, even if it has a plateau (no re-detection)."""
    from imu.recording import Recording, Stream

    t = np.arange(1000, dtype=np.int64) * 5_000_000
    rng = np.random.default_rng(8)
    acc = rng.normal(0, 0.3, (1000, 3)) + np.array([0, 0, 9.8])
    acc[10:20, 0] = 19.6
    rec = Recording(gyro=Stream("gyro", t, rng.normal(0, 0.1, (1000, 3))), accel=Stream("accel", t, acc))
    back = read_mcap(write_mcap(rec, tmp_path / "f.mcap"))
    assert back.accel.saturated is None and back.gyro.saturated is None
    # a foreign file with the same plateau is flagged by detection
    from io_helpers import imu_floats, raw_mcap

    p = raw_mcap(tmp_path / "g.mcap", {"/imu": (r2.IMU, t, imu_floats(rec.gyro.values, acc))})
    assert read_mcap(p).accel.saturated[10:20].all()


def test_ros1_encoded_mcap(tmp_path):
    """MCAP with ROS 1 encoding (e.g. converted from a .bag): decoded with rosbags types from the schema text."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    Imu, Header, Time = T["sensor_msgs/msg/Imu"], T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Vec, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    text, _md5 = ts.generate_msgdef("sensor_msgs/msg/Imu")
    rng = np.random.default_rng(9)
    g = rng.normal(0, 0.3, (50, 3))
    z = np.zeros(9)
    t = 1_000_000_000 + np.arange(50, dtype=np.int64) * 5_000_000
    p = tmp_path / "ros1.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros1")
        cid = w.register_channel("/imu", "ros1", w.register_schema("sensor_msgs/Imu", "ros1msg", text.encode()))
        for i in range(50):
            ti = int(t[i])
            m = Imu(header=Header(seq=i, stamp=Time(sec=ti // 10**9, nanosec=ti % 10**9), frame_id="imu"),
                    orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=z,
                    angular_velocity=Vec(x=g[i, 0], y=g[i, 1], z=g[i, 2]), angular_velocity_covariance=z,
                    linear_acceleration=Vec(x=0.0, y=0.0, z=9.8), linear_acceleration_covariance=z)
            w.add_message(cid, ti, bytes(ts.serialize_ros1(m, "sensor_msgs/msg/Imu")), ti)
        w.finish()
    rec = read_mcap(p)
    np.testing.assert_array_equal(rec.gyro.t_ns, t)
    np.testing.assert_array_equal(rec.gyro.values, g)


@pytest.mark.parametrize("variant", ["unchunked", "lz4", "uncompressed", "no-index"])
def test_mcap_writer_variants(tmp_path, variant):
    """Files from the reference mcap Writer in its other layouts read to the same values."""
    from mcap.writer import CompressionType, IndexType, Writer

    rng = np.random.default_rng(10)
    n = 3000
    t = 2_000_000_000 + np.arange(n, dtype=np.int64) * 5_000_000
    g, a = rng.normal(0, 0.3, (n, 3)), rng.normal(0, 0.2, (n, 3)) + np.array([0, 0, 9.8])
    from imu.io.mcap import _imu_floats

    blob, size = r2.encode(t, _imu_floats(n, g, a), "imu")
    kw: dict = {"chunk_size": 1 << 14}
    if variant == "unchunked":
        kw["use_chunking"] = False
    elif variant == "lz4":
        kw["compression"] = CompressionType.LZ4
    elif variant == "uncompressed":
        kw["compression"] = CompressionType.NONE
    else:
        kw["index_types"] = IndexType.NONE
    p = tmp_path / f"{variant}.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh, **kw)
        w.start(profile="ros2")
        cid = w.register_channel("/imu", "cdr", w.register_schema(r2.IMU.name, "ros2msg", r2.IMU.definition.encode()))
        for i in range(n):
            w.add_message(cid, int(t[i]), blob[i * size : (i + 1) * size], int(t[i]))
        w.finish()
    rec = read_mcap(p)
    np.testing.assert_array_equal(rec.gyro.t_ns, t)
    np.testing.assert_array_equal(rec.gyro.values, g)
    np.testing.assert_array_equal(rec.accel.values, a)
    assert rec.repairs == ()
