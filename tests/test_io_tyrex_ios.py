"""tyrex iOS (iPhone 4S, Core Motion) sequences: boot-clock times, accelerometer in -g, truth by name without
regard to case, the mocap reference of ``reference_mocap.csv``, and a simulated log written in the iOS layout."""

from __future__ import annotations

import csv
import gzip
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.io as sio
from scipy.spatial.transform import Rotation, Slerp

import imu
import imu.io
from imu.io import mocap_bias, read_tyrex
from imu.io.tyrex import G_M_S2, is_ios, qualisys_file, sequence_info
from imu.rotations import quat_to_dcm

BACKPOCKET = "ios/Jakob_iPhone4S_NoDist_Backpocket"


@pytest.fixture(scope="module")
def backpocket(tyrex_dir):
    return imu.read(tyrex_dir / BACKPOCKET)


def _csv_reference(tyrex_dir: Path) -> dict[str, np.ndarray]:
    with open(tyrex_dir / "reference_mocap.csv") as fh:
        return {r["sequence"]: np.array([float(r[f"bias_{a}_deg_s"]) for a in "xyz"]) for r in csv.DictReader(fh)}


def test_ios_walk_streams_metadata_and_truth(backpocket):
    rec = backpocket
    assert rec.meta.format == "tyrex" and rec.meta.device == "Apple iPhone 4S" and rec.meta.carry_mode == "pocket"
    assert rec.meta.environment == "indoor"
    ex = rec.meta.extra
    assert (ex["walker"], ex["sequence"], ex["tyrex_motion"], ex["tyrex_layout"]) == (
        "Jakob", "Jakob_iPhone4S_NoDist_Backpocket", "BackPocket", "ios")
    # PROVENANCE tranche 2: gyro ≈ 107.5 Hz, magnetometer ≈ 38.5 Hz, about two minutes
    assert 105 < rec.gyro.rate_hz < 110 and 36 < rec.mag.rate_hz < 41 and 80 < rec.accel.rate_hz < 110
    assert 115 < rec.duration_s < 135
    # boot-clock times minus BootTime 132441.0273: the first gyro sample (132441.7476) at 0.7203 s
    assert rec.gyro.t_ns[0] == pytest.approx(0.7203e9, abs=2e3)
    # raw magnetometer kept (z ≈ -585 µT); the OS hard-iron estimate from the calibrated file
    assert np.median(rec.mag.values[:, 2]) < -500 and -560 < ex["mag_hard_iron_uT"][2] < -540
    assert ex["mag_calibration_accuracy"] == 2.0
    assert rec.device_bias is None and rec.repairs == ()
    assert rec.meta.gyro_range_rad_s == pytest.approx(math.radians(2000.0)) and math.isnan(rec.meta.accel_range_m_s2)
    # specific force ≈ +g in magnitude; the truth attitude rotates it to lab-up (sign of the g conversion)
    assert abs(np.median(np.linalg.norm(rec.accel.values, axis=1)) - 9.8) < 0.5
    tr = rec.truth
    assert tr is not None and tr.attitude is not None and tr.gyro_bias is not None
    f_n = np.einsum("kij,kj->ki", quat_to_dcm(tr.attitude.values), rec.accel.interp(tr.attitude.t_ns))
    inside = (tr.attitude.t_ns > rec.t0_ns) & (tr.attitude.t_ns < rec.t1_ns)
    mean = f_n[inside].mean(axis=0)
    assert mean[2] > 9.0 and np.hypot(mean[0], mean[1]) < 0.5


def test_truth_matched_without_regard_to_case(tyrex_dir):
    q = qualisys_file(tyrex_dir / BACKPOCKET)
    assert q is not None and q.name == "Jakob_iPhone4S_NoDist_BackPocket.mat.gz"


def test_still_iphone_reads_plus_g_up(tyrex_dir):
    """calib_gyr_iPhone4S_d2: lying still face up -> the file reads z ≈ -1 g, the specific force ≈ +9.8 m/s² up;
    the mean raw gyro is PROVENANCE's static figure (-0.598, -0.075, 0.404 deg/s, 0.5 s trimmed)."""
    rec = read_tyrex(tyrex_dir / "ios/calib_gyr_iPhone4S_d2")
    assert rec.truth is None and rec.meta.device == "Apple iPhone 4S" and rec.meta.carry_mode == ""
    f = np.median(rec.accel.values, axis=0)
    assert f[2] == pytest.approx(9.8, abs=0.15) and np.hypot(f[0], f[1]) < 0.3
    s = rec.gyro.slice(rec.gyro.t_ns[0] + 500_000_000, rec.gyro.t_ns[-1] - 500_000_000)
    np.testing.assert_allclose(np.rad2deg(s.values.mean(axis=0)), [-0.598, -0.075, 0.404], atol=0.01)


@pytest.mark.parametrize("seq", ["android/Thibaud_Nexus5_NoDist_Texting", "android/Thibaud_Nexus5_Dist_Swinging",
                                 "ios/Guillaume_iPhone4S_NoDist_Texting", "ios/Guillaume_iPhone4S_Dist_Phoning",
                                 BACKPOCKET, "ios/Jakob_iPhone4S_NoDist_RunningPocket"])
def test_mocap_bias_reproduces_reference_csv(tyrex_dir, seq):
    """Our mocap_bias() against the dataset's reference_mocap.csv (same method): within 0.005 deg/s here; over
    all 42 walks 38 agree to 0.001, the largest difference is 0.27 deg/s (Jakob RunningHand, whose refined
    clock offset differs by 2 ms; its half-spread is 0.4–0.5 deg/s)."""
    bias, _ = mocap_bias(tyrex_dir / seq)
    np.testing.assert_allclose(np.degrees(bias), _csv_reference(tyrex_dir)[Path(seq).name], atol=0.005)


def test_sequence_info_from_the_name():
    assert sequence_info("x/Guillaume_iPhone4S_Dist_RunningHand") == {
        "sequence": "Guillaume_iPhone4S_Dist_RunningHand", "device": "Apple iPhone 4S", "model": "iPhone 4S",
        "walker": "Guillaume", "motion": "RunningHand", "carry_mode": "running-hand", "magnetic_disturbance": True,
        "environment": "indoor-disturbed"}
    assert sequence_info("calib_gyr_Nexus5_d1")["device"] == "LGE Nexus 5"
    assert sequence_info("my_walk") == {"sequence": "my_walk"}


def _write_ios(rec: imu.Recording, seq: Path, boot_s: float, t_origin_ns: int) -> None:
    """``rec`` in the iOS layout: boot-clock seconds, accelerometer in -g, raw magnetometer (µT)."""
    seq.mkdir(parents=True)
    (seq / "description.txt").write_text(f"[Time]\nBootTime = {boot_s:.4f}")
    for name, st, scale in (("gyroscope", rec.gyro, 1.0), ("accelerometer", rec.accel, -1.0 / G_M_S2),
                            ("magnetometer", rec.mag, 1.0)):
        assert st is not None
        t = boot_s + (st.t_ns - t_origin_ns) * 1e-9
        with gzip.open(seq / f"{name}.txt.gz", "wt") as fh:
            np.savetxt(fh, np.column_stack([t, scale * st.values]), fmt="%.9f")


def test_ios_layout_round_trip_with_truth(tmp_path):
    """A simulated log written as a tyrex iOS sequence (with a Qualisys file whose name differs in case) reads
    back with the same samples, the truth attitude, and a mocap-derived bias equal to the simulated one."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("handheld-indoor", seed=3, duration_s=30.0, rate_hz=107.5)
    assert rec.truth is not None and rec.truth.attitude is not None and rec.truth.gyro_bias is not None
    att = rec.truth.attitude
    t_org = int(att.t_ns[0])  # mocap frame k at phone time k/60 (offset 0): the truth slerped onto that grid
    t_k = t_org + np.arange(0, int((att.t_ns[-1] - t_org) * 60e-9)) * (1e9 / 60.0)
    q = att.values[:, [1, 2, 3, 0]]  # scipy's scalar-last order
    q_k = Slerp((att.t_ns - t_org) * 1e-9, Rotation.from_quat(q))((t_k - t_org) * 1e-9)
    seq = tmp_path / "ios" / "Ann_iPhone4S_NoDist_Frontpocket"
    _write_ios(rec, seq, 5000.25, t_org)
    (seq / "timeAlignment.txt").write_text("  0.0000000e+00")
    (tmp_path / "qualisys").mkdir()
    R = q_k.as_matrix()
    rb = {"Rotations": R.transpose(0, 2, 1).reshape(-1, 9).T, "Positions": np.zeros((3, len(R)))}
    mat = tmp_path / "qualisys" / "Ann_iPhone4S_NoDist_FrontPocket.mat"
    sio.savemat(mat, {"Ann_iPhone4S_NoDist_FrontPocket": {"RigidBodies": rb, "Frames": len(R), "FrameRate": 60}})
    with open(mat, "rb") as src, gzip.open(f"{mat}.gz", "wb") as dst:
        dst.write(src.read())
    mat.unlink()
    assert is_ios(seq) and imu.io.detect_format(seq) == "tyrex"
    back = imu.read(seq)
    assert back.meta.device == "Apple iPhone 4S" and back.meta.carry_mode == "pocket"
    assert back.meta.extra["walker"] == "Ann"
    assert len(back.gyro) == len(rec.gyro) and back.gyro.rate_hz == pytest.approx(rec.gyro.rate_hz, rel=1e-3)
    np.testing.assert_allclose(back.gyro.values, rec.gyro.values, atol=1e-8)
    np.testing.assert_allclose(back.accel.values, rec.accel.values, atol=1e-7)
    np.testing.assert_allclose(back.mag.values, rec.mag.values, atol=1e-8)  # type: ignore[union-attr]
    np.testing.assert_array_equal(back.gyro.t_ns - back.gyro.t_ns[0], rec.gyro.t_ns - rec.gyro.t_ns[0])
    assert back.truth is not None and back.truth.attitude is not None
    assert abs(back.meta.extra["time_alignment_refined_s"]) <= 0.004
    true_bias = np.degrees(rec.truth.gyro_bias.values.mean(axis=0))
    np.testing.assert_allclose(np.degrees(back.truth.gyro_bias.values[0]), true_bias, atol=0.05)
    # the same export without qualisys/ beside it: no truth
    (tmp_path / "qualisys" / "Ann_iPhone4S_NoDist_FrontPocket.mat.gz").unlink()
    assert imu.read(seq).truth is None
