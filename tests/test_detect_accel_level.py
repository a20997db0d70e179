"""Acceleration levels (Δa = | ‖f‖ − g |) and the interval helpers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_detect_support import sim, truth_of, tyrex, tyrex_seq

from imu import ImuError, Recording, Stream
from imu.columns import END_NS, START_NS
from imu.detect import AccelLevel, AccelLevelDetector, AccelLevelParams, accel_level, accel_level_rec
from imu.detect.intervals import close_gaps, drop_short, intervals_to_mask, mask_to_intervals, overlap_ns


def test_levels_by_threshold():
    p = AccelLevelParams(t1_m_s2=0.3, t2_m_s2=1.5, gravity_m_s2=9.8)
    norms = np.array([9.8, 9.6, 10.09, 10.11, 9.0, 11.29, 11.31, 8.2, 20.0])
    f = np.column_stack([np.zeros_like(norms), np.zeros_like(norms), norms])
    got = accel_level(f, p)
    want = [0, 0, 0, 1, 1, 1, 2, 2, 2]
    np.testing.assert_array_equal(got, want)
    assert got.dtype == np.int8
    sat = np.zeros(norms.size, bool)
    sat[0] = True
    assert accel_level(f, p, saturated=sat)[0] == AccelLevel.HIGH


def test_gravity_estimated_from_the_log():
    rng = np.random.default_rng(0)
    # a sensor reading 9.64 at rest (Nexus 5 face up): with g from the log the still samples are NONE
    f = np.tile([0.0, 0.0, 9.64], (500, 1)) + rng.normal(0, 0.02, (500, 3))
    assert (accel_level(f, AccelLevelParams()) == AccelLevel.NONE).mean() > 0.99
    assert (accel_level(f, AccelLevelParams(gravity_m_s2=9.80665, t1_m_s2=0.1)) == AccelLevel.LOW).all()


def test_trailing_window_looks_back_only():
    p = AccelLevelParams(gravity_m_s2=9.81, window_s=0.05)
    f = np.tile([0.0, 0.0, 9.81], (100, 1))
    f[50] = [0.0, 0.0, 14.0]
    lv = accel_level(f, p, rate_hz=100.0)
    assert (lv[:50] == AccelLevel.NONE).all()  # nothing before the spike changes
    assert (lv[50:55] == AccelLevel.HIGH).all() and (lv[55:] == AccelLevel.NONE).all()
    with pytest.raises(ImuError, match="rate_hz"):
        accel_level(f, p)


def test_streaming_detector_matches_array_form():
    rng = np.random.default_rng(1)
    f = np.tile([0.0, 0.0, 9.81], (400, 1)) + rng.normal(0, 1.0, (400, 3))
    p = AccelLevelParams(gravity_m_s2=9.81, window_s=0.03)
    det = AccelLevelDetector(p, rate_hz=100.0)
    stream = np.array([det.update(x) for x in f], dtype=np.int8)
    np.testing.assert_array_equal(stream, accel_level(f, p, rate_hz=100.0))
    assert len(set(stream.tolist())) == 3


def test_walk_levels_are_mixed(tyrex_dir):
    rec = tyrex(tyrex_seq(tyrex_dir, False, "Texting"))
    t, lv = accel_level_rec(rec)
    assert t.shape == lv.shape == (len(rec.accel),)
    frac = np.bincount(lv, minlength=3) / lv.size
    assert frac.min() > 0.1  # walking gives all three levels
    run = tyrex(tyrex_seq(tyrex_dir, False, "RunningHand"))
    _, lr = accel_level_rec(run)
    assert (lr == AccelLevel.HIGH).mean() > frac[AccelLevel.HIGH]  # running is harder
    tg, _ = accel_level_rec(rec, at="gyro")
    assert tg.shape == (len(rec.gyro),)
    with pytest.raises(ImuError, match="at must be"):
        accel_level_rec(rec, at="mag")


def test_simulated_rest_is_none():
    rec = sim("pocket-outdoor", 0)
    t, lv = accel_level_rec(rec)
    still = intervals_to_mask(t, truth_of(rec).intervals["quasi_static"])
    assert (lv[still] == AccelLevel.NONE).mean() > 0.99


def test_params_validated():
    with pytest.raises(ImuError, match="t1_m_s2 < t2_m_s2"):
        AccelLevelParams(t1_m_s2=2.0, t2_m_s2=1.0)
    with pytest.raises(ImuError, match="gravity_m_s2"):
        AccelLevelParams(gravity_m_s2=1.0)
    with pytest.raises(ImuError, match=r"\(N, 3\)"):
        accel_level(np.zeros((5, 2)))


# --- interval helpers --------------------------------------------------------------------------------------

def test_mask_intervals_round_trip():
    t = np.arange(20, dtype=np.int64) * 10
    m = np.zeros(20, bool)
    m[2:5] = m[10:11] = m[18:] = True
    iv = mask_to_intervals(t, m)
    assert iv[START_NS].tolist() == [20, 100, 180] and iv[END_NS].tolist() == [50, 110, 200]
    np.testing.assert_array_equal(intervals_to_mask(t, iv), m)
    assert len(mask_to_intervals(t, np.zeros(20, bool))) == 0


def test_close_gaps_and_drop_short():
    iv = pd.DataFrame({START_NS: np.array([0, 100, 105, 300], np.int64),
                       END_NS: np.array([90, 103, 200, 310], np.int64)})
    closed = close_gaps(iv, 20)
    assert closed[START_NS].tolist() == [0, 300] and closed[END_NS].tolist() == [200, 310]
    assert drop_short(closed, 50)[START_NS].tolist() == [0]
    a = pd.DataFrame({START_NS: np.array([0], np.int64), END_NS: np.array([100], np.int64)})
    b = pd.DataFrame({START_NS: np.array([50, 90], np.int64), END_NS: np.array([60, 200], np.int64)})
    assert overlap_ns(a, b) == 20


def test_saturated_accel_is_high_in_recording():
    n = 300
    t = np.arange(n, dtype=np.int64) * 5_000_000
    f = np.tile([0.0, 0.0, 9.81], (n, 1))
    sat = np.zeros(n, bool)
    sat[100] = True
    rec = Recording(Stream("gyro", t, np.zeros((n, 3))), Stream("accel", t, f, saturated=sat))
    _, lv = accel_level_rec(rec)
    assert lv[100] == AccelLevel.HIGH and (np.delete(lv, 100) == AccelLevel.NONE).all()
