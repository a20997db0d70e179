"""Other formats, each written to tmp_path and read back: rosbag2, ROS 1 bag, EuRoC, Sensor Logger (folder and zip)
from a short simulated walk (runs anywhere); x-io CSV, generic CSV and BROAD from the real recordings. The values
must come back as written."""

from __future__ import annotations

import zipfile

import numpy as np
import pandas as pd
import pytest
from io_helpers import START_UNIX_NS, simulated_walk, write_euroc, write_rosbag2, write_sensor_logger

import imu
from imu.io import detect_format


@pytest.fixture(scope="module")
def walk():
    """12 s of a simulated pocket walk (truth and a device bias included)."""
    return simulated_walk("pocket-indoor", seed=4, duration_s=12.0)


def test_rosbag2_folder(walk, tmp_path):
    out = write_rosbag2(walk, tmp_path / "walk_bag")
    assert detect_format(out) == "rosbag"
    rec = imu.read(str(out))
    assert rec.meta.format == "rosbag2"
    np.testing.assert_array_equal(rec.gyro.t_ns, walk.gyro.t_ns)  # header stamps, not the log times
    np.testing.assert_array_equal(rec.gyro.values, walk.gyro.values)
    np.testing.assert_array_equal(rec.accel.values, walk.accel.values)
    np.testing.assert_allclose(rec.mag.values, walk.mag.values, rtol=1e-14)


def test_ros1_bag(walk, tmp_path):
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
    n = 600
    p = tmp_path / "walk.bag"
    with Writer(p) as w:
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
    assert detect_format(p) == "rosbag"
    rec = imu.read(str(p))
    assert rec.meta.format == "rosbag1"
    np.testing.assert_array_equal(rec.gyro.t_ns, walk.gyro.t_ns[:n])
    np.testing.assert_array_equal(rec.gyro.values, walk.gyro.values[:n])
    np.testing.assert_array_equal(rec.accel.values, walk.accel.values[:n])
    np.testing.assert_allclose(rec.mag.values, walk.mag.values[: n // 4], rtol=1e-14)


def test_euroc_folder(walk, tmp_path):
    acc = write_euroc(walk, tmp_path / "euroc")
    for path in (tmp_path / "euroc", tmp_path / "euroc" / "mav0"):
        assert detect_format(path) == "euroc"
        rec = imu.read(str(path))
        np.testing.assert_array_equal(rec.gyro.t_ns, walk.gyro.t_ns)
        np.testing.assert_array_equal(rec.gyro.values, walk.gyro.values)
        np.testing.assert_array_equal(rec.accel.values, acc)
        np.testing.assert_array_equal(rec.truth.gyro_bias.values[0], walk.truth.gyro_bias.values[0])
        np.testing.assert_allclose(rec.truth.attitude.values, walk.truth.attitude.values, atol=1e-15)
        assert rec.mag is None and rec.meta.format == "euroc"


def test_sensor_logger_folder_and_zip(walk, tmp_path):
    folder = tmp_path / "walk-2016-05-31"
    write_sensor_logger(walk, folder)
    z = tmp_path / "walk.zip"
    with zipfile.ZipFile(z, "w") as zf:
        for f in folder.iterdir():
            zf.write(f, f"walk-2016-05-31/{f.name}")
    for path in (folder, z):
        assert detect_format(path) == "sensor_logger"
        rec = imu.read(str(path))
        assert rec.meta.format == "sensor_logger" and rec.meta.device == "Nexus 5"
        np.testing.assert_array_equal(rec.gyro.t_ns, START_UNIX_NS + walk.gyro.t_ns)
        np.testing.assert_array_equal(rec.gyro.values, walk.gyro.values)  # the uncalibrated file, x,y,z by name
        np.testing.assert_array_equal(rec.device_bias.values, walk.device_bias.values)
        np.testing.assert_array_equal(rec.accel.values, walk.accel.values)
        np.testing.assert_array_equal(rec.mag.values, walk.mag.values)
        assert rec.meta.extra["mag_hard_iron_uT"] == [40.0, -70.0, 400.0]
        assert rec.meta.extra["platform"] == "android"


def test_xio_and_generic_csv(real_dir, tmp_path):
    src = real_dir / "xio-fusion-handheld" / "sensor_data.csv"
    raw = pd.read_csv(src)
    with pytest.warns(imu.io.RepairWarning, match="held between updates"):
        rec = imu.read(str(src))
    assert rec.meta.format == "csv-xio"
    np.testing.assert_allclose(rec.gyro.values[:, 0], np.deg2rad(raw["Gyroscope X (deg/s)"]), rtol=1e-15)
    np.testing.assert_allclose(rec.accel.values[:, 2], raw["Accelerometer Z (g)"] * 9.80665, rtol=1e-15)
    assert 15 < rec.mag.rate_hz < 25 and 95 < rec.gyro.rate_hz < 105  # held mag rows collapsed to ~20 Hz
    # x-io PROVENANCE: calibrated, the static mean is ~0 (< 0.02 deg/s) in the first still second
    still = rec.gyro.slice(rec.t0_ns, rec.t0_ns + 1_000_000_000)
    assert np.abs(np.rad2deg(still.values.mean(axis=0))).max() < 0.1
    # the same file through the generic layout with explicit columns and units
    g = imu.io.read_csv(src, layout="generic", time_column="Time (s)", time_unit="s",
                        gyro_columns=[f"Gyroscope {a} (deg/s)" for a in "XYZ"], gyro_unit="deg/s",
                        accel_columns=[f"Accelerometer {a} (g)" for a in "XYZ"], accel_unit="g")
    np.testing.assert_array_equal(g.gyro.values, rec.gyro.values)
    with pytest.raises(imu.ImuError, match=r"median \|f\| = 0\.99\d* m/s².*accel_unit='g'"):
        imu.io.read_csv(src, layout="generic", time_column="Time (s)",
                        gyro_columns=[f"Gyroscope {a} (deg/s)" for a in "XYZ"], gyro_unit="deg/s",
                        accel_columns=[f"Accelerometer {a} (g)" for a in "XYZ"])
    with pytest.raises(imu.ImuError, match="no column"):
        imu.io.read_csv(src, layout="generic", time_column="t", gyro_columns=["a", "b", "c"],
                        accel_columns=["d", "e", "f"])
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(imu.ImuError, match="layout not recognised"):
        imu.read(str(other))


def test_broad(real_dir):
    rec = imu.read(str(real_dir / "broad" / "05_undisturbed_slow_rotation_with_breaks_B.hdf5"))
    assert rec.meta.format == "broad" and 285 < rec.gyro.rate_hz < 286.5
    # PROVENANCE: pooled rest-phase mean [0.197, 0.117, -0.226] deg/s
    np.testing.assert_allclose(np.rad2deg(rec.truth.gyro_bias.values[0]), [0.197, 0.117, -0.226], atol=0.002)
    assert len(rec.truth.intervals["quasi_static"]) == 5
