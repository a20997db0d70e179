"""Test helpers for the io tests: a small synthetic Recording with every part filled (seeded), and a short simulated
walk for the reader round trips (runs anywhere, no real recordings needed)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from imu.recording import Metadata, Recording, Stream, Truth


def synthetic_recording(seed: int = 0, duration_s: float = 20.0, rate_hz: float = 200.0,
                        split: bool = True) -> Recording:
    """Async gyro/accel (own jittered clocks when ``split``), mag 50 Hz, temperature, device bias, full truth."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * rate_hz)
    t0 = 1_700_000_000_123_456_789
    tg = t0 + np.cumsum(rng.integers(4_900_000, 5_100_000, n)).astype(np.int64)
    ta = tg + rng.integers(-400_000, 400_000, n) if split else tg.copy()
    ta = np.sort(ta)
    ta[1:] = np.maximum(ta[1:], ta[:-1] + 1)
    tm = t0 + np.arange(int(duration_s * 50)) * 20_000_000 + 7
    gyro = rng.normal(0, 1.0, (n, 3)) + np.array([0.01, -0.02, 0.07])
    accel = rng.normal(0, 0.5, (n, 3)) + np.array([0, 0, 9.81])
    accel[100:110, 1] = 19.55  # a clipped plateau
    mag = rng.normal(0, 1.0, (len(tm), 3)) * 3 + np.array([20.0, 5.0, -40.0])
    sat = np.zeros(n, bool)
    sat[100:110] = True
    q = rng.normal(0, 1, (len(tm), 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    truth = Truth(
        gyro_bias=Stream("gyro_bias", tg, np.tile([0.01, -0.02, 0.07], (n, 1)) + rng.normal(0, 1e-4, (n, 3))),
        accel_bias=Stream("accel_bias", tg[::10], rng.normal(0, 0.05, (len(tg[::10]), 3))),
        attitude=Stream("attitude", tm, q),
        position=Stream("position", tm, rng.normal(0, 10, (len(tm), 3))),
        velocity=Stream("velocity", tm, rng.normal(0, 1, (len(tm), 3))),
        rate=Stream("rate", tg, gyro - 0.01),
        gyro_scale=np.array([0.01, -0.02, 0.015]),
        intervals={
            "quasi_static": pd.DataFrame({"start_ns": np.array([tg[0], tg[n // 2]], np.int64),
                                          "end_ns": np.array([tg[n // 4], tg[3 * n // 4]], np.int64)}),
            "carry_mode": pd.DataFrame({"start_ns": np.array([tg[0]], np.int64),
                                        "end_ns": np.array([tg[-1]], np.int64), "mode": ["handheld"]}),
        },
    )
    meta = Metadata(device="synthetic phone", carry_mode="handheld", environment="outdoor",
                    source=f"test:synthetic:seed={seed}", format="sim", gyro_range_rad_s=34.9,
                    accel_range_m_s2=math.nan, extra={"seed": seed, "note": "µ unicode ok", "list": [1, 2.5]})
    return Recording(
        gyro=Stream("gyro", tg, gyro, "synthetic", np.zeros(n, bool)),
        accel=Stream("accel", ta, accel, "synthetic", sat),
        mag=Stream("mag", tm, mag, "synthetic"),
        temperature=Stream("temperature", tm[::50], 25 + rng.normal(0, 0.1, len(tm[::50]))),
        device_bias=Stream("device_bias", tg[::200], np.tile([0.011, -0.019, 0.069], (len(tg[::200]), 1))),
        truth=truth, meta=meta, repairs=("an earlier repair",),
    )


def simulated_walk(scenario: str = "pocket-indoor", seed: int = 4, duration_s: float = 12.0) -> Recording:
    """A short simulated walk with full truth (``imu.sim.simulate_scenario``) plus a slowly drifting device bias on
    the gyro clock (the simulator has none; the Sensor Logger writer needs one): the input of the reader round trips."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario(scenario, seed=seed, duration_s=duration_s)
    t = rec.gyro.t_ns
    bias = np.tile([0.011, -0.019, 0.069], (len(t), 1)) + np.arange(len(t))[:, None] * 1e-7
    return dataclasses.replace(rec, device_bias=Stream("device_bias", t, bias))


def assert_streams_identical(a: Stream | None, b: Stream | None) -> None:
    assert (a is None) == (b is None)
    if a is None or b is None:
        return
    assert a.name == b.name
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    assert a.t_ns.dtype == b.t_ns.dtype == np.int64
    np.testing.assert_array_equal(a.values, b.values)  # bit-identical float64 (NaN-free)
    if a.saturated is None:
        assert b.saturated is None
    else:
        assert b.saturated is not None
        np.testing.assert_array_equal(a.saturated, b.saturated)


def assert_recordings_identical(a: Recording, b: Recording) -> None:
    for name in ("gyro", "accel", "mag", "temperature", "device_bias"):
        assert_streams_identical(getattr(a, name), getattr(b, name))
    assert (a.truth is None) == (b.truth is None)
    if a.truth is not None and b.truth is not None:
        for name in ("gyro_bias", "accel_bias", "attitude", "position", "velocity", "rate"):
            assert_streams_identical(getattr(a.truth, name), getattr(b.truth, name))
        if a.truth.gyro_scale is None:
            assert b.truth.gyro_scale is None
        else:
            np.testing.assert_array_equal(a.truth.gyro_scale, b.truth.gyro_scale)
        assert set(a.truth.intervals) == set(b.truth.intervals)
        for k, df in a.truth.intervals.items():
            pd.testing.assert_frame_equal(df, b.truth.intervals[k], check_dtype=True)
    ma, mb = a.meta, b.meta
    for f in ("device", "sensor_frame", "carry_mode", "environment", "source", "format"):
        assert getattr(ma, f) == getattr(mb, f), f
    for f in ("gyro_range_rad_s", "accel_range_m_s2"):
        x, y = getattr(ma, f), getattr(mb, f)
        assert (math.isnan(x) and math.isnan(y)) or x == y, f
    assert dict(ma.extra) == dict(mb.extra)
    assert a.repairs == b.repairs


def raw_mcap(path, topics: dict, metadata: dict | None = None):
    """Write an MCAP with given topics: topic -> (MsgType, t_ns (N,), floats (N, k)); no repair, no checks."""
    from imu.io import _ros2 as r2
    from imu.io._mcapwrite import ChannelData, write

    chans = []
    for topic, (mt, t, floats) in topics.items():
        t = np.asarray(t, np.int64)
        blob, size = r2.encode(t, np.asarray(floats, np.float64).reshape(len(t), mt.n_floats), "imu")
        chans.append(ChannelData(topic, mt.name, "ros2msg", mt.definition.encode(), "cdr", np.maximum.accumulate(t),
                                 np.frombuffer(blob, np.uint8).reshape(len(t), size)))
    with open(path, "wb") as fh:
        write(fh, chans, metadata or {})
    return path


def imu_floats(gyro=None, accel=None, n=None):
    """Imu float blocks (N, 37) with gyro and/or accel (missing part: covariance[0] = -1)."""
    from imu.io.mcap import _imu_floats

    n = len(gyro if gyro is not None else accel) if n is None else n
    return _imu_floats(n, None if gyro is None else np.asarray(gyro), None if accel is None else np.asarray(accel))


def walk_arrays(n=2000, seed=0, rate_hz=200.0):
    """Plausible IMU arrays: t_ns (N,), gyro rad/s, accel m/s², mag µT (N/4)."""
    rng = np.random.default_rng(seed)
    t = 5_000_000_000 + np.arange(n, dtype=np.int64) * int(1e9 / rate_hz)
    gyro = rng.normal(0, 0.5, (n, 3))
    accel = rng.normal(0, 0.5, (n, 3)) + np.array([0.0, 0.0, 9.81])
    mag = rng.normal(0, 0.5, (n // 4, 3)) + np.array([20.0, 5.0, -40.0])
    return t, gyro, accel, t[::4], mag


START_UNIX_NS = 1_464_686_052_000_000_000


def _ros2_msgs(rec):
    from imu.io import _ros2 as r2

    yield "/imu/gyro", r2.IMU, rec.gyro.t_ns, _imu_floats_raw(len(rec.gyro), rec.gyro.values, None)
    yield "/imu/accel", r2.IMU, rec.accel.t_ns, _imu_floats_raw(len(rec.accel), None, rec.accel.values)
    yield "/mag", r2.MAG, rec.mag.t_ns, np.hstack([rec.mag.values * 1e-6, np.zeros((len(rec.mag), 9))])



def _imu_floats_raw(n, gyro, accel):
    from imu.io.mcap import _imu_floats

    return _imu_floats(n, gyro, accel)


def write_rosbag2(walk, out):
    """A rosbag2 folder (sqlite3) with /imu/gyro, /imu/accel (split Imu messages) and /mag, log time = stamp + 5 µs."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from imu.io import _ros2 as r2

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(out, version=8) as w:
        for topic, mt, t, f in _ros2_msgs(walk):
            c = w.add_connection(topic, mt.name, typestore=ts)
            blob, size = r2.encode(t, f, "imu")
            for i in range(len(t)):
                w.write(c, int(t[i]) + 5000, blob[i * size : (i + 1) * size])
    return out


def write_ros1_bag(walk, p, n, compression: str = "none"):
    """A ROS 1 bag of the first ``n`` gyro/accel samples of ``walk`` on /imu (sensor_msgs/Imu) and ``n // 4`` on
    /mag, its chunks compressed with ``compression`` ('none', 'bz2' or 'lz4')."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    Imu, Header, Time = T["sensor_msgs/msg/Imu"], T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Vec, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Mag = T["sensor_msgs/msg/MagneticField"]

    def hdr(i, t):
        return Header(seq=i, stamp=Time(sec=int(t // 10**9), nanosec=int(t % 10**9)), frame_id="imu")

    z, no = np.zeros(9), np.array([-1.0] + [0.0] * 8)
    w = Writer(p)
    if compression != "none":
        w.set_compression(Writer.CompressionFormat[compression.upper()])
    with w:
        c = w.add_connection("/imu", Imu.__msgtype__, typestore=ts)
        cm = w.add_connection("/mag", Mag.__msgtype__, typestore=ts)
        for i in range(n):
            t, g, a = int(walk.gyro.t_ns[i]), walk.gyro.values[i], walk.accel.values[i]
            m = Imu(header=hdr(i, t), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=no,
                    angular_velocity=Vec(x=g[0], y=g[1], z=g[2]), angular_velocity_covariance=z,
                    linear_acceleration=Vec(x=a[0], y=a[1], z=a[2]), linear_acceleration_covariance=z)
            w.write(c, t, ts.serialize_ros1(m, Imu.__msgtype__))
        for i in range(n // 4):
            t, v = int(walk.mag.t_ns[i]), walk.mag.values[i] * 1e-6
            w.write(cm, t, ts.serialize_ros1(Mag(header=hdr(i, t), magnetic_field=Vec(x=v[0], y=v[1], z=v[2]),
                                                 magnetic_field_covariance=z), Mag.__msgtype__))
    return p


def write_euroc(walk, root):
    imu0 = root / "mav0" / "imu0"
    imu0.mkdir(parents=True)
    acc = walk.accel.interp(walk.gyro.t_ns)
    pd.DataFrame({"#timestamp [ns]": walk.gyro.t_ns,
                  **{f"w_RS_S_{a} [rad s^-1]": walk.gyro.values[:, j] for j, a in enumerate("xyz")},
                  **{f"a_RS_S_{a} [m s^-2]": acc[:, j] for j, a in enumerate("xyz")}}).to_csv(imu0 / "data.csv",
                                                                                               index=False)
    gt = root / "mav0" / "state_groundtruth_estimate0"
    gt.mkdir()
    tr = walk.truth
    n = len(tr.attitude)
    bias = tr.gyro_bias.values[0]
    cols = {"#timestamp": tr.attitude.t_ns}
    for j, a in enumerate("xyz"):
        cols[f" p_RS_R_{a} [m]"] = tr.position.values[:, j]
    for j, a in enumerate("wxyz"):
        cols[f" q_RS_{a} []"] = tr.attitude.values[:, j]
    for a in "xyz":
        cols[f" v_RS_R_{a} [m s^-1]"] = np.zeros(n)
    for j, a in enumerate("xyz"):
        cols[f" b_w_RS_S_{a} [rad s^-1]"] = np.full(n, bias[j])
    for a in "xyz":
        cols[f" b_a_RS_S_{a} [m s^-2]"] = np.zeros(n)
    pd.DataFrame(cols).to_csv(gt / "data.csv", index=False)
    return acc


def write_sensor_logger(walk, folder):
    folder.mkdir()

    def frame(s, extra=None):
        t = START_UNIX_NS + s.t_ns
        d = {"time": t, "seconds_elapsed": (t - START_UNIX_NS) * 1e-9,
             "z": s.values[:, 2], "y": s.values[:, 1], "x": s.values[:, 0]}
        d.update(extra or {})
        return pd.DataFrame(d)

    b = walk.device_bias.values
    frame(walk.gyro, {"zBias": b[:, 2], "yBias": b[:, 1], "xBias": b[:, 0]}).to_csv(
        folder / "GyroscopeUncalibrated.csv", index=False)
    frame(walk.gyro.__class__("gyro", walk.gyro.t_ns, walk.gyro.values - b)).to_csv(folder / "Gyroscope.csv",
                                                                                   index=False)
    frame(walk.accel).to_csv(folder / "TotalAcceleration.csv", index=False)
    frame(walk.mag, {"zBias": 400.0, "yBias": -70.0, "xBias": 40.0}).to_csv(folder / "MagnetometerUncalibrated.csv",
                                                                             index=False)
    pd.DataFrame({"version": [3], "device name": ["Nexus 5"], "recording time": ["2016-05-31"],
                  "platform": ["android"]}).to_csv(folder / "Metadata.csv", index=False)


