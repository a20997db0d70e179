"""Quasi-static detector against real static recordings, real walks and simulated truth."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_detect_support import broad, precision, recall, sim, truth_of, tyrex, tyrex_seq, windows, xio

from imu import ImuError, Metadata, Recording, Stream
from imu.columns import END_NS, START_NS
from imu.detect import QuasiStaticDetector, QuasiStaticParams, quasi_static, quasi_static_causal
from imu.detect.intervals import intervals_to_mask
from imu.detect.quasi_static import thresholds

DEG = np.pi / 180.0

# PROVENANCE.md of tyrex: static window (s from the first gyro sample) and mean gyro (deg/s)
CALIB_GYR = {
    "d1": ((0.30, 20.68), (0.667, 0.006, 4.287)),
    "d2": ((0.30, 12.48), (0.883, -0.301, 4.019)),
    "d3": ((0.30, 19.37), (0.676, -0.319, 4.206)),
    "d4": ((1.21, 7.38), (0.880, -0.197, 4.081)),
}
# The means over our periods and the reference windows differ only by which samples are averaged: the gyro
# noise is 0.05 deg/s per sample (0.0008 rad/s), so over >= 1200 samples the standard error is < 0.002 deg/s;
# 0.02 deg/s leaves room for slow drift between slightly different windows and still catches any detector that
# lets motion or a window edge into the mean.
MEAN_TOL_DEG_S = 0.02


def _mean_over(rec: Recording, iv: pd.DataFrame) -> np.ndarray:
    m = intervals_to_mask(rec.gyro.t_ns, iv)
    return rec.gyro.values[m].mean(axis=0)


@pytest.mark.parametrize("day", sorted(CALIB_GYR))
def test_calib_gyr_whole_static_period_found_with_reference_mean(tyrex_dir, day):
    rec = tyrex(str(tyrex_dir / "android" / f"calib_gyr_Nexus5_{day}"))
    (a, b), ref = CALIB_GYR[day]
    ref_win = windows(int(rec.gyro.t_ns[0]), [(a, b)])
    q = quasi_static(rec)
    assert len(q) == 1
    assert recall(q, ref_win) >= 0.97
    # the period's own mean (the column) and the mean over the reference window both match the table
    got = np.array([q.gyro_x[0], q.gyro_y[0], q.gyro_z[0]]) / DEG
    np.testing.assert_allclose(got, ref, atol=MEAN_TOL_DEG_S)
    np.testing.assert_allclose(_mean_over(rec, ref_win) / DEG, ref, atol=MEAN_TOL_DEG_S)


def test_calib_acc_faces_found(tyrex_dir):
    rec = tyrex(str(tyrex_dir / "android" / "calib_acc_Nexus5_d1"))
    ref = windows(int(rec.gyro.t_ns[0]), [(13.08, 15.69), (20.02, 22.08), (24.57, 26.99), (43.17, 46.45),
                                          (50.03, 52.61)])
    q = quasi_static(rec)
    for i in range(len(ref)):
        assert recall(q, ref.iloc[[i]]) >= 0.75, f"face {i}"
    # every detected period is still: gyro std within a few times the noise (0.0008 rad/s; the rotations between
    # faces reach 1 rad/s) and its mean within 0.15 deg/s of the pooled reference (the faces differ by up to
    # 0.16 deg/s among themselves: g-sensitivity; a period holding motion would be off by deg/s)
    for _, row in q.iterrows():
        g = rec.gyro.slice(int(row[START_NS]), int(row[END_NS])).values
        assert g.std(axis=0).max() < 0.005
        np.testing.assert_allclose(g.mean(axis=0) / DEG, (0.725, 0.058, 4.140), atol=0.15)
    pooled = _mean_over(rec, q) / DEG
    np.testing.assert_allclose(pooled, (0.725, 0.058, 4.140), atol=0.06)  # reference pooled over 5 faces only


@pytest.mark.parametrize("trial, ref", [("05_undisturbed_slow_rotation_with_breaks_B.hdf5", (0.197, 0.117, -0.226)),
                                        ("09_undisturbed_fast_rotation_with_breaks_B.hdf5", (0.207, 0.119, -0.233))])
def test_broad_rest_phases(real_dir, trial, ref):
    rec, mov = broad(str(real_dir / "broad" / trial))
    q = quasi_static(rec)
    det = intervals_to_mask(rec.gyro.t_ns, q)
    rest = ~mov
    assert (det & rest).sum() / rest.sum() >= 0.97
    assert (det & mov).sum() / det.sum() <= 0.01
    assert len(q) == 5
    # reference: pooled mean over the rest phases with 0.5 s trimmed; windows agree to 0.02 deg/s among
    # themselves, so the pooled mean over our periods must match to 0.02 deg/s
    np.testing.assert_allclose(_mean_over(rec, q) / DEG, ref, atol=0.02)


def test_broad_detection_is_bias_invariant(real_dir):
    rec, _ = broad(str(real_dir / "broad" / "05_undisturbed_slow_rotation_with_breaks_B.hdf5"))
    extra = np.array([3.0, -3.0, 3.0]) * DEG
    shifted = rec.replace(gyro=Stream("gyro", rec.gyro.t_ns, rec.gyro.values + extra))
    q0, q1 = quasi_static(rec), quasi_static(shifted)
    pd.testing.assert_frame_equal(q0[[START_NS, END_NS]], q1[[START_NS, END_NS]])
    np.testing.assert_allclose(q1[["gyro_x", "gyro_y", "gyro_z"]].to_numpy() - q0[["gyro_x", "gyro_y", "gyro_z"]]
                               .to_numpy(), np.tile(extra, (len(q0), 1)), atol=1e-12)


def test_xio_static_windows(real_dir):
    rec = xio(str(real_dir / "xio-fusion-handheld" / "sensor_data.csv"))
    t0 = int(rec.gyro.t_ns[0])
    ref = windows(t0, [(0.00, 12.98), (59.92, 65.20), (73.44, 80.22), (96.08, 100.86), (101.58, 115.76),
                       (116.50, 135.28)])
    q = quasi_static(rec)
    # the reference windows come from a looser test (|gyro - median| < 1.5 deg/s); ours trims the edges
    for i in range(len(ref)):
        assert recall(q, ref.iloc[[i]]) >= 0.85, f"window {i}"
    assert precision(q, windows(t0, [(0.0, 13.5), (59.5, 65.7), (73.0, 80.7), (95.6, 136.0)])) >= 0.99
    # calibrated IMU: true residual bias < 0.02 deg/s (PROVENANCE), per-window noise of the mean < 0.01
    assert np.abs(q[["gyro_x", "gyro_y", "gyro_z"]].to_numpy() / DEG).max() < 0.04


@pytest.mark.parametrize("motion", ["Texting", "Phoning", "FrontPocket", "BackPocket", "Swinging", "AR",
                                    "RunningHand", "RunningPocket"])
def test_no_quasi_static_in_tyrex_walks(tyrex_dir, motion):
    rec = tyrex(tyrex_seq(tyrex_dir, False, motion))
    assert len(quasi_static(rec)) == 0
    assert quasi_static_causal(rec).mean() < 0.005  # < 0.6 s of 120 s (AR: slow pans)


def test_causal_vectorised_equals_streaming(tyrex_dir):
    full = tyrex(str(tyrex_dir / "android" / "calib_acc_Nexus5_d1"))
    rec = full.slice(full.t0_ns, full.t0_ns + 25_000_000_000)  # still faces and turns between them
    params = QuasiStaticParams()
    vec = quasi_static_causal(rec, params)
    from imu.align import imu_samples

    s = imu_samples(rec)
    det = QuasiStaticDetector(params, rec.gyro.rate_hz)
    stream = np.array([det.update(g, a) for g, a in zip(s.gyro_rad_s, s.accel_m_s2)])
    np.testing.assert_array_equal(vec, stream)
    assert 0.2 < vec.mean() < 0.8  # a mixed log: the comparison is not trivially all-False


def test_causal_flags_lie_in_offline_periods(tyrex_dir):
    rec = tyrex(str(tyrex_dir / "android" / "calib_acc_Nexus5_d1"))
    q = quasi_static(rec)
    off = intervals_to_mask(rec.gyro.t_ns, q)
    # the offline periods are trimmed by trim_s at each edge; the causal flag may run that far past them
    pad = round((QuasiStaticParams().trim_s + 0.05) * 1e9)
    near = intervals_to_mask(rec.gyro.t_ns, q.assign(start_ns=q[START_NS] - pad, end_ns=q[END_NS] + pad))
    c = quasi_static_causal(rec)
    assert (c & near).sum() / c.sum() >= 0.98
    # the causal form loses about one window at the start of each period
    assert (c & off).sum() / off.sum() >= 0.6


def test_causal_flags_mean_no_rotation_in_simulation():
    rec = sim("mixed-indoor", 1)
    c = quasi_static_causal(rec)
    tr = truth_of(rec)
    assert tr.rate is not None
    true_rate = tr.rate.interp(rec.gyro.t_ns)
    rate = np.linalg.norm(true_rate, axis=1)
    assert c.sum() > 0.5 * intervals_to_mask(rec.gyro.t_ns, tr.intervals["quasi_static"]).sum()
    # a zero-rate update on these samples is off by the true rate there: the onset lag lets a few samples of
    # slow motion in (1 % above 0.015 rad/s), but their mean per axis must stay far below the bias accuracy
    # wanted (0.02 deg/s = 0.00035 rad/s) and 95 % must be at rest
    assert np.quantile(rate[c], 0.95) < 0.005
    assert np.abs(true_rate[c].mean(axis=0)).max() < 0.00035


def test_thresholds_follow_the_sensor_noise(tyrex_dir, real_dir):
    nexus = thresholds(tyrex(str(tyrex_dir / "android" / "calib_gyr_Nexus5_d1")))
    rec, _ = broad(str(real_dir / "broad" / "05_undisturbed_slow_rotation_with_breaks_B.hdf5"))
    myon = thresholds(rec)
    assert 0.0005 < nexus["gyro_noise_rad_s"] < 0.0012  # Nexus 5: ~0.0008 rad/s per sample
    assert myon["gyro_noise_rad_s"] > 1.5 * nexus["gyro_noise_rad_s"]
    assert myon["gyro_threshold_rad_s"] > nexus["gyro_threshold_rad_s"]
    walk = thresholds(tyrex(tyrex_seq(tyrex_dir, False, "Texting")))
    assert walk["gyro_threshold_rad_s"] == QuasiStaticParams().gyro_threshold_max_rad_s  # ceiling holds


@pytest.mark.parametrize("name", ["mixed-indoor", "pocket-outdoor", "dangling-indoor"])
def test_simulated_quasi_static_overlap(name):
    rec = sim(name, 1)
    truth = truth_of(rec).intervals["quasi_static"]
    q = quasi_static(rec)
    assert recall(q, truth) >= 0.9
    assert precision(q, truth) >= 0.9
    # the mean gyro over a detected period is the true bias there (still: rate = 0), to noise + scale level
    tb = truth_of(rec).gyro_bias
    assert tb is not None
    for _, row in q.iterrows():
        i0, i1 = np.searchsorted(tb.t_ns, [row[START_NS], row[END_NS]])
        np.testing.assert_allclose([row.gyro_x, row.gyro_y, row.gyro_z], tb.values[i0:i1].mean(axis=0),
                                   atol=0.03 * DEG)


def test_params_validated():
    with pytest.raises(ImuError, match="window_s"):
        QuasiStaticParams(window_s=0)
    with pytest.raises(ImuError, match="gyro_threshold_min"):
        QuasiStaticParams(gyro_threshold_min_rad_s=0.1, gyro_threshold_max_rad_s=0.01)
    with pytest.raises(ImuError, match="noise_quantile"):
        QuasiStaticParams(noise_quantile=1.5)


def test_too_short_log_names_the_setting():
    t = np.arange(50, dtype=np.int64) * 5_000_000
    rec = Recording(Stream("gyro", t, np.zeros((50, 3))), Stream("accel", t, np.tile([0, 0, 9.8], (50, 1))),
                    meta=Metadata(source="tiny.mcap"))
    with pytest.raises(ImuError, match=r"tiny\.mcap.*window_s"):
        quasi_static(rec)


def test_saturated_samples_are_never_static():
    n = 2000
    t = np.arange(n, dtype=np.int64) * 5_000_000
    rng = np.random.default_rng(3)
    g = rng.normal(0, 0.001, (n, 3))
    a = np.tile([0.0, 0.0, 9.81], (n, 1)) + rng.normal(0, 0.02, (n, 3))
    sat = np.zeros(n, bool)
    sat[1000:1010] = True
    rec = Recording(Stream("gyro", t, g), Stream("accel", t, a, saturated=sat))
    q = quasi_static(rec)
    m = intervals_to_mask(t, q)
    assert not m[995:1015].any()
    assert m[100:900].all() and m[1300:1900].all()
    assert not quasi_static_causal(rec)[1000:1010].any()


def test_no_period_spans_a_data_gap():
    rng = np.random.default_rng(5)
    t = np.arange(4000, dtype=np.int64) * 5_000_000
    t[2000:] += 2_000_000_000  # a 2 s dropout of both streams
    g = rng.normal(0, 0.001, (4000, 3))
    a = np.tile([0.0, 0.0, 9.81], (4000, 1)) + rng.normal(0, 0.02, (4000, 3))
    rec = Recording(Stream("gyro", t, g), Stream("accel", t, a))
    q = quasi_static(rec)
    assert len(q) == 2
    assert (q[END_NS] <= t[1999] + 5_000_000).iloc[0] and (q[START_NS] >= t[2000]).iloc[1]
