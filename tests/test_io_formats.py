"""Other formats, each written to tmp_path and read back: rosbag2, ROS 1 bag, EuRoC, Sensor Logger (folder and zip)
from a short simulated walk (runs anywhere); x-io CSV, generic CSV and BROAD from the real recordings. The values
must come back as written."""

from __future__ import annotations

import zipfile

import numpy as np
import pandas as pd
import pytest
from io_helpers import START_UNIX_NS, simulated_walk, write_euroc, write_ros1_bag, write_rosbag2, write_sensor_logger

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
    n = 600
    p = write_ros1_bag(walk, tmp_path / "walk.bag", n)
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


def test_broad_rest_phase_truth_has_its_sigma(tmp_path, capsys):
    """A synthetic BROAD trial (100 Hz, 60 s, rest 0-20 s and 40-60 s, white gyro noise 0.01 rad/s on a
    constant bias): the truth's 1-sigma is the noise over the trimmed rest length, 0.01 / sqrt(2 x 1900), and
    compare scores against a measured truth instead of an exact one."""
    import h5py

    from compare.cli import main
    from compare.reference import truth_target

    rate, n, noise = 100.0, 6000, 0.01
    rng = np.random.default_rng(18)
    bias = np.array([0.004, -0.002, 0.003])
    gyr = bias + noise * rng.standard_normal((n, 3))
    acc = np.array([0.0, 0.0, 9.81]) + 0.02 * rng.standard_normal((n, 3))
    move = np.zeros(n, bool)
    move[2000:4000] = True
    p = tmp_path / "trial.hdf5"
    with h5py.File(p, "w") as h:
        h.attrs["sampling_rate"] = rate
        h.create_dataset("imu_gyr", data=gyr, compression="gzip")
        h.create_dataset("imu_acc", data=acc, compression="gzip")
        h.create_dataset("movement", data=move)
    rec = imu.read(str(p))
    sel = np.r_[50:1950, 4050:5950]
    np.testing.assert_allclose(rec.truth.gyro_bias.values[0], gyr[sel].mean(axis=0), rtol=0, atol=1e-15)
    sig = np.asarray(rec.meta.extra["truth_gyro_bias_sigma_rad_s"])
    np.testing.assert_allclose(sig, noise / np.sqrt(3800), rtol=0.1)  # 1.62e-4 rad/s = 0.0093 deg/s
    assert truth_target(rec).description == ("truth: measured, its 1-sigma "
                                             f"{'/'.join(f'{v:.1g}' for v in np.degrees(sig))} deg/s from the reader "
                                             "(truth_gyro_bias_sigma_rad_s)")
    assert main(["compare", str(p), "--reference", "none", "-o", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "target truth: measured, its 1-sigma 0.009/0.009/0.009 deg/s" in out and "taken as exact" not in out
