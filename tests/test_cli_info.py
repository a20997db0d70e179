"""`gyroref info` in-process: text and JSON on the formats users have; errors are one line and exit 1."""

from __future__ import annotations

import json

import pytest
from io_helpers import simulated_walk, synthetic_recording

from compare.cli import main
from imu.io import write_mcap


def _info(capsys, *args):
    rc = main(["info", *map(str, args)])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_info_on_mcap_text_and_json(tmp_path, capsys):
    rec = synthetic_recording(seed=21, duration_s=20.0)
    p = write_mcap(rec, tmp_path / "walk.mcap")
    rc, out, _ = _info(capsys, p)
    assert rc == 0
    assert "[mcap]" in out and "recorded as: sim" in out
    assert "gyro" in out and "4000 samples" in out and "mag" in out and "temperature" in out
    assert "10 saturated" in out  # the accelerometer plateau of the synthetic log
    # the detectors ran (no "error" entry) and found nothing: the synthetic gyro is white noise of 1 rad/s and its
    # field is noise of 3 µT, so no sample is quasi-static and no field period is quasi-static
    assert "quasi-static: 0 periods, 0.0 s" in out and "QSMF: 0 periods, 0.0 s" in out
    rc, out, _ = _info(capsys, p, "--json")
    d = json.loads(out)
    assert rc == 0 and d["format"] == "mcap" and d["streams"]["gyro"]["samples"] == 4000
    assert abs(d["streams"]["gyro"]["rate_hz"] - 200.0) < 1.0
    assert d["streams"]["accel"]["saturated"] == 10
    assert d["repairs"] == ["an earlier repair"]
    for detector in ("quasi_static", "qsmf"):
        assert d[detector] == {"count": 0, "total_s": 0.0, "fraction": 0.0, "periods": []}


def test_info_on_tyrex_reports_device_bias_truth_and_qsmf(tyrex_dir, capsys):
    rc, out, _ = _info(capsys, tyrex_dir / "android/Thibaud_Nexus5_NoDist_Texting", "--json")
    d = json.loads(out)
    assert rc == 0 and d["format"] == "tyrex" and d["device"] == "LGE Nexus 5"
    assert d["gaps"]["count"] == 0
    assert abs(d["device_bias_mean_deg_s"][2] - 3.94) < 0.02  # Android's estimate, 0.0688 rad/s
    assert d["truth"]["attitude"] > 7000
    assert "error" not in d["qsmf"]
    assert d["qsmf"]["fraction"] > 0.5  # NoDist texting: the field is quasi-static most of the time


def test_info_reports_gaps_and_repairs(tmp_path, capsys):
    from io_helpers import imu_floats, raw_mcap, walk_arrays

    from imu.io import _ros2 as r2

    t, g, a, _, _ = walk_arrays(n=3000)
    t = t.copy()
    t[2000:] += 2_000_000_000
    t[[10, 11]] = t[[11, 10]]
    p = raw_mcap(tmp_path / "gappy.mcap", {"/imu": (r2.IMU, t, imu_floats(g, a))})
    rc, out, _ = _info(capsys, p)
    assert rc == 0
    assert "gaps: 2 (total 4.01 s, longest 2.0" in out  # one 2.005 s gap in gyro, one in accel
    assert "repairs: 2" in out and "not strictly increasing" in out
    assert "gyro   at      9.99 s for 2.005 s" in out


@pytest.mark.parametrize("content", [b"", b"garbage bytes, not a log\n"])
def test_info_errors_are_one_line(tmp_path, capsys, content):
    p = tmp_path / "bad.mcap"
    p.write_bytes(content)
    rc, out, err = _info(capsys, p)
    assert rc == 1 and out == ""
    assert err.startswith("gyroref: error: ") and err.count("\n") == 1 and "bad.mcap" in err
    rc, _, err = _info(capsys, tmp_path / "missing.mcap")
    assert rc == 1 and "missing.mcap" in err and err.count("\n") == 1


@pytest.fixture(scope="module")
def walk():
    """15 s of a simulated phoning walk (runs anywhere)."""
    return simulated_walk("phoning-indoor", seed=5, duration_s=15.0)


@pytest.mark.parametrize("fmt", ["rosbag2", "euroc", "sensor_logger"])
def test_info_on_other_formats(walk, tmp_path, capsys, fmt):
    from io_helpers import write_euroc, write_rosbag2, write_sensor_logger

    if fmt == "rosbag2":
        path = write_rosbag2(walk, tmp_path / "bag")
    elif fmt == "euroc":
        write_euroc(walk, tmp_path / "euroc")
        path = tmp_path / "euroc"
    else:
        write_sensor_logger(walk, tmp_path / "sl")
        path = tmp_path / "sl"
    rc, out, _ = _info(capsys, path, "--json")
    d = json.loads(out)
    assert rc == 0
    assert d["format"] == ("rosbag" if fmt == "rosbag2" else fmt)
    assert d["streams"]["gyro"]["samples"] == len(walk.gyro)
    assert abs(d["streams"]["gyro"]["rate_hz"] - walk.gyro.rate_hz) < 0.5
    assert abs(d["duration_s"] - 15.0) < 0.1
