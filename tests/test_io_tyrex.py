"""tyrex Nexus 5 sequences: streams, device bias, mocap truth and the mocap-derived bias."""

from __future__ import annotations

import numpy as np
import pytest

import imu
from imu.io import mocap_bias, read_tyrex
from imu.rotations import quat_to_dcm

TEXTING = "android/Thibaud_Nexus5_NoDist_Texting"


@pytest.fixture(scope="module")
def texting(tyrex_dir):
    return read_tyrex(tyrex_dir / TEXTING)


def test_streams_units_and_device_bias(texting):
    rec = texting
    assert rec.meta.format == "tyrex" and rec.meta.device == "LGE Nexus 5" and rec.meta.carry_mode == "handheld"
    assert 190 < rec.gyro.rate_hz < 205 and 190 < rec.accel.rate_hz < 205 and 45 < rec.mag.rate_hz < 55
    assert 115 < rec.duration_s < 125
    # specific force: ~ +g on average in magnitude
    assert abs(np.median(np.linalg.norm(rec.accel.values, axis=1)) - 9.8) < 0.5
    # uncalibrated magnetometer keeps the ~400 µT raw z offset; the OS hard-iron estimate is noted
    hi = rec.meta.extra["mag_hard_iron_uT"]
    assert 380 < hi[2] < 420
    assert np.median(rec.mag.values[:, 2]) > 300
    # Android's own estimate (PROVENANCE: NoDist N5d1 [0.0085, -0.0040, 0.0688] rad/s), constant here
    np.testing.assert_allclose(rec.device_bias.values[0], [0.0085, -0.0040, 0.0688], atol=1e-4)
    assert np.ptp(rec.device_bias.values, axis=0).max() == 0.0
    assert rec.repairs == ()


def test_mocap_bias_matches_provenance(tyrex_dir):
    """Mocap reference for N5d1 walks ≈ [0.009, -0.004, 0.069] rad/s; it agrees with Android's estimate to
    ~0.005 rad/s, and its own half-spread is ~0.003 rad/s walking (PROVENANCE.md)."""
    for seq in ("Thibaud_Nexus5_NoDist_Texting", "Thibaud_Nexus5_NoDist_AR", "Thibaud_Nexus5_NoDist_BackPocket"):
        bias, half = mocap_bias(tyrex_dir / "android" / seq)
        np.testing.assert_allclose(bias, [0.009, -0.004, 0.069], atol=0.005)
        np.testing.assert_allclose(bias, [0.0085, -0.0040, 0.0688], atol=0.005)
        assert (half < 0.005).all()


def test_truth_attitude_on_phone_clock(texting):
    rec = texting
    tr = rec.truth
    assert tr is not None and tr.attitude is not None and tr.gyro_bias is not None
    np.testing.assert_array_equal(tr.gyro_bias.t_ns, rec.gyro.t_ns)
    np.testing.assert_allclose(tr.gyro_bias.values[0], rec.meta.extra["mocap_bias_rad_s"])
    # refined offset ≈ file offset - 0.02 s (PROVENANCE)
    d = rec.meta.extra["time_alignment_file_s"] - rec.meta.extra["time_alignment_refined_s"]
    assert 0.005 < d < 0.04
    # the truth attitude rotates the measured specific force to lab-up (lab ≈ ENU, z up)
    R = quat_to_dcm(tr.attitude.values)
    f_b = rec.accel.interp(tr.attitude.t_ns)
    f_n = np.einsum("kij,kj->ki", R, f_b)
    mean = f_n[(tr.attitude.t_ns > rec.t0_ns) & (tr.attitude.t_ns < rec.t1_ns)].mean(axis=0)
    assert mean[2] > 9.0 and np.hypot(mean[0], mean[1]) < 0.5
    # gyro minus bias matches the mocap body rate (attitude propagated over 1 s from truth)
    i0 = np.searchsorted(tr.attitude.t_ns, rec.t0_ns + 20_000_000_000)
    i1 = i0 + 60
    ta, tb = tr.attitude.t_ns[i0], tr.attitude.t_ns[i1]
    sel = (rec.gyro.t_ns >= ta) & (rec.gyro.t_ns < tb)
    from imu.rotations import exp_so3

    Rk = R[i0]
    ts = rec.gyro.t_ns[sel]
    w = rec.gyro.values[sel] - tr.gyro_bias.values[sel]
    dts = np.diff(np.concatenate([[ta], ts, [tb]])) * 1e-9
    ws = np.vstack([w[:1], w])
    for wi, dti in zip(ws, dts):
        Rk = Rk @ exp_so3(wi * dti)
    from imu.rotations import log_so3

    err = np.linalg.norm(log_so3(R[i1].T @ Rk))
    assert err < np.deg2rad(3.0)


def test_running_accelerometer_clipping_flagged(tyrex_dir):
    rec = read_tyrex(tyrex_dir / "android/Thibaud_Nexus5_NoDist_RunningHand", truth=False)
    frac = rec.accel.n_saturated / len(rec.accel)
    assert 0.14 <= frac <= 0.30  # REAL-DATA-NOTES: 14–25 % of samples while running
    sat = rec.accel.values[rec.accel.saturated]
    assert (np.abs(sat).max(axis=1) > 19.4).all()
    calm = read_tyrex(tyrex_dir / TEXTING, truth=False)
    assert calm.accel.n_saturated == 0 and calm.gyro.n_saturated == 0


def test_dispatcher_and_calibration_folder(tyrex_dir):
    rec = imu.read(str(tyrex_dir / "android/calib_gyr_Nexus5_d1"))
    assert rec.truth is None and rec.meta.format == "tyrex"
    # static calibration recording: the mean gyro over the static part is the PROVENANCE figure (deg/s)
    s = rec.gyro.slice(rec.gyro.t_ns[0] + 300_000_000, rec.gyro.t_ns[0] + 20_680_000_000)
    np.testing.assert_allclose(np.rad2deg(s.values.mean(axis=0)), [0.667, 0.006, 4.287], atol=0.01)
    with pytest.raises(imu.ImuError, match="no Qualisys"):
        mocap_bias(tyrex_dir / "android/calib_gyr_Nexus5_d1")
