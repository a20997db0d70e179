"""Quasi-static magnetic field detector on real Nexus 5 walks and simulated indoor/outdoor fields."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_detect_support import DIST, NODIST, aligned, precision, recall, sim, truth_of, tyrex, tyrex_seq

from imu import ImuError, Recording, Stream
from imu.columns import END_NS, START_NS
from imu.detect import (
    QsmfDetector,
    QsmfParams,
    apply_time_offsets,
    estimate_time_offsets,
    mag_step_gyro,
    qsmf,
    qsmf_causal,
)
from imu.detect.qsmf import coverage, hard_iron_and_bias
from imu.rotations import quat_to_dcm

DEG = np.pi / 180.0


def _true_field_change(rec: Recording, a: int, b: int, h: np.ndarray, pad_ns: int = 500_000_000) -> float:
    """|mean field in n over [a - pad, a) − over [b, b + pad)| (µT), the field rotated by the TRUE attitude."""
    assert rec.mag is not None and rec.truth is not None and rec.truth.attitude is not None
    tm = rec.mag.t_ns
    R = quat_to_dcm(rec.truth.attitude.interp(tm))
    m_n = np.einsum("kij,kj->ki", R, rec.mag.values - h)
    before = m_n[(tm >= a - pad_ns) & (tm < a)]
    after = m_n[(tm >= b) & (tm < b + pad_ns)]
    if len(before) == 0 or len(after) == 0:
        return 0.0
    return float(np.linalg.norm(after.mean(axis=0) - before.mean(axis=0)))


def _real_transitions(rec: Recording, min_change_uT: float = 2.0) -> pd.DataFrame:
    """The simulator's field transitions across which the field in n really changes (> min_change_uT)."""
    assert rec.truth is not None
    tt = rec.truth.intervals["field_transition"]
    h, _ = hard_iron_and_bias(rec)
    keep = [(_true_field_change(rec, int(a), int(b), h) > min_change_uT) for a, b in zip(tt[START_NS], tt[END_NS])]
    return tt[np.array(keep, bool)].reset_index(drop=True) if len(tt) else tt


def _spanning(periods: pd.DataFrame, transitions: pd.DataFrame) -> int:
    """Number of (period, transition) pairs where a period has samples before AND after a transition."""
    n = 0
    for s0, e0 in zip(periods[START_NS], periods[END_NS]):
        n += int(((transitions[START_NS] >= s0) & (transitions[END_NS] <= e0)).sum())
    return n


# --- real walks ----------------------------------------------------------------------------------------------

def test_texting_coverage_high(tyrex_dir):
    rec = aligned(tyrex_seq(tyrex_dir, False, "Texting"))
    assert coverage(rec, qsmf(rec)) > 0.9


def _synthetic(disturb_at_s: float, step_at_s: float, seed: int = 0) -> Recording:
    """60 s: a rotating device (200 Hz gyro) in a constant field (50 Hz mag) with a transient disturbance
    of 0.3 s at ``disturb_at_s`` (the field returns) and a field step in n at ``step_at_s``."""
    from imu.detect.field import integrate_gyro, rotate

    rng = np.random.default_rng(seed)
    t = np.arange(0, 60.0, 0.005)
    t_ns = np.round(t * 1e9).astype(np.int64)
    w = np.column_stack([0.8 * np.sin(2 * np.pi * 0.9 * t), 0.6 * np.sin(2 * np.pi * 0.55 * t + 1.0),
                         0.5 * np.cos(2 * np.pi * 0.3 * t)])
    q = integrate_gyro(t_ns, w)  # q_0k: body k -> body 0 (= n)
    m_n = np.tile([20.0, 0.0, -40.0], (t.size, 1))
    m_n[t >= step_at_s] = [12.0, 10.0, -38.0]
    qc = q * np.array([1, -1, -1, -1])
    m_b = rotate(qc, m_n)
    pulse = (t >= disturb_at_s) & (t < disturb_at_s + 0.3)
    m_b[pulse] += [15.0, -10.0, 5.0]
    k = slice(None, None, 4)
    accel = np.tile([0.0, 0.0, 9.81], (t.size, 1))
    return Recording(Stream("gyro", t_ns, w + rng.normal(0, 0.002, w.shape)), Stream("accel", t_ns, accel),
                     mag=Stream("mag", t_ns[k], m_b[k] + rng.normal(0, 0.3, m_b[k].shape)))


def test_gap_closing_joins_transients_not_steps():
    rec = _synthetic(disturb_at_s=20.0, step_at_s=40.0)
    periods = qsmf(rec)
    s = (periods[[START_NS, END_NS]].to_numpy() - rec.t0_ns) * 1e-9
    # one period across the transient at 20 s, cut at the step at 40 s
    assert len(periods) == 2, s
    assert s[0, 0] < 1.0 and 39.0 < s[0, 1] <= 40.0 and 40.0 <= s[1, 0] < 41.5 and s[1, 1] > 59.0
    # without gap closing the transient splits the first period
    raw = qsmf(rec, QsmfParams(close_gap_s=0.0))
    assert len(raw) == 3
    # the causal form: a new period after the step, none running across it
    _, ids = qsmf_causal(rec)
    assert rec.mag is not None
    tm = (rec.mag.t_ns - rec.t0_ns) * 1e-9
    assert not (set(ids[(tm > 35) & (tm < 40)]) & set(ids[(tm > 40.5) & (tm < 45)]) - {-1})


@pytest.mark.parametrize("motion", NODIST)
def test_nodist_walks_mostly_quasi_static(tyrex_dir, motion):
    rec = aligned(tyrex_seq(tyrex_dir, False, motion))
    periods = qsmf(rec)
    assert coverage(rec, periods) >= 0.75
    assert (periods["field_norm_uT"].between(30, 60)).all()  # the room's field is ~40–45 µT
    assert (periods[END_NS] - periods[START_NS] >= QsmfParams().min_duration_s * 1e9).all()


@pytest.mark.parametrize("motion", DIST)
def test_disturbed_walks_lower_coverage(tyrex_dir, motion):
    dist = aligned(tyrex_seq(tyrex_dir, True, motion))
    nodist = aligned(tyrex_seq(tyrex_dir, False, motion))
    c_dist, c_nodist = coverage(dist, qsmf(dist)), coverage(nodist, qsmf(nodist))
    assert c_dist < 0.7
    assert c_dist < c_nodist - 0.2


def test_time_alignment_rescues_running(tyrex_dir):
    raw = tyrex(tyrex_seq(tyrex_dir, False, "RunningHand"))
    aligned = apply_time_offsets(raw, estimate_time_offsets(raw))
    assert coverage(raw, qsmf(raw)) < 0.5 < coverage(aligned, qsmf(aligned))


@pytest.mark.parametrize("motion", ["Texting", "FrontPocket", "RunningPocket"])
def test_hard_iron_fit_matches_android_estimate(tyrex_dir, motion):
    rec = aligned(tyrex_seq(tyrex_dir, False, motion))
    h, b = hard_iron_and_bias(rec)
    # Android's own hard-iron estimate is not ground truth either; both find the ~400 µT z offset
    np.testing.assert_allclose(h, rec.meta.extra["mag_hard_iron_uT"], atol=10.0)
    assert np.linalg.norm(b) < 0.2


def test_causal_vectorised_equals_streaming(tyrex_dir):
    rec = aligned(tyrex_seq(tyrex_dir, False, "Swinging"))
    params = QsmfParams()
    h, b = hard_iron_and_bias(rec)
    in_p, ids = qsmf_causal(rec, params, hard_iron_uT=h, gyro_bias_rad_s=b)
    w, dt = mag_step_gyro(rec, b)
    assert rec.mag is not None
    det = QsmfDetector(params, rec.mag.rate_hz, hard_iron_uT=h)
    stream = np.array([det.update(m, g, d) for m, g, d in zip(rec.mag.values, w, dt)])
    np.testing.assert_array_equal(ids, stream)
    np.testing.assert_array_equal(in_p, stream >= 0)
    assert 0.3 < in_p.mean() < 0.99 and ids.max() >= 2  # several periods: not a trivial comparison
    # ids are consecutive from 0 and each id is one run (a period never resumes after another began)
    assert set(np.unique(ids[ids >= 0])) == set(range(ids.max() + 1))
    first = np.array([np.argmax(ids == k) for k in range(ids.max() + 1)])
    assert (np.diff(first) > 0).all()


def test_causal_texting_coverage(tyrex_dir):
    rec = aligned(tyrex_seq(tyrex_dir, False, "Texting"))
    in_p, _ = qsmf_causal(rec)
    assert in_p.mean() > 0.8


# --- simulated -----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, seed", [("handheld-indoor", 0), ("dangling-indoor", 1), ("pocket-indoor", 2)])
def test_simulated_indoor_periods(name, seed):
    rec = sim(name, seed)
    truth = truth_of(rec).intervals["qsmf"]
    periods = qsmf(rec)
    assert recall(periods, truth) >= 0.9
    assert precision(periods, truth) >= 0.9
    trans = _real_transitions(rec)
    assert len(trans) >= 3  # the test has transitions to cross
    assert _spanning(periods, trans) == 0
    # the causal ids: no id has samples on both sides of a real transition. The rates are corrected by a bias
    # good to ~0.3 deg/s, as a converged filter would pass them (without one, slow transitions cannot be told
    # from gyro drift: see QsmfParams.ref_allow_raw_rad_s)
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    b = rec.truth.gyro_bias.values.mean(axis=0) + 0.3 * DEG
    _, ids = qsmf_causal(rec, gyro_bias_rad_s=b)
    assert rec.mag is not None
    t = rec.mag.t_ns
    for k in range(ids.max() + 1):
        tk = t[ids == k]
        assert not ((trans[START_NS] >= tk[0]) & (trans[END_NS] <= tk[-1])).any(), f"causal period {k}"


def test_simulated_outdoor_is_one_period():
    rec = sim("pocket-outdoor", 0)
    periods = qsmf(rec)
    assert coverage(rec, periods) >= 0.95
    assert len(periods) <= 2
    in_p, _ = qsmf_causal(rec)
    assert in_p.mean() >= 0.95


def test_robust_to_gyro_bias_and_hard_iron():
    rec = sim("handheld-indoor", 0)
    base = qsmf(rec)
    assert rec.mag is not None
    offset = np.array([60.0, -75.0, 410.0])  # a Nexus-5-like uncalibrated magnetometer
    extra = np.array([3.0, -3.0, 3.0]) * DEG
    bad = rec.replace(mag=Stream("mag", rec.mag.t_ns, rec.mag.values + offset),
                      gyro=Stream("gyro", rec.gyro.t_ns, rec.gyro.values + extra))
    h, b = hard_iron_and_bias(bad)
    h0, b0 = hard_iron_and_bias(rec)
    np.testing.assert_allclose(h - h0, offset, atol=1.0)
    np.testing.assert_allclose(b - b0, extra, atol=0.3 * DEG)
    periods = qsmf(bad)
    assert recall(periods, base) >= 0.95 and precision(periods, base) >= 0.95
    # the causal form with the hard-iron given and the raw (biased) gyro still follows the field
    in_p, _ = qsmf_causal(bad, hard_iron_uT=h)
    assert in_p.mean() > 0.8


# --- input checks --------------------------------------------------------------------------------------------

def test_no_magnetometer_is_an_error():
    t = np.arange(1000, dtype=np.int64) * 5_000_000
    rec = Recording(Stream("gyro", t, np.zeros((1000, 3))), Stream("accel", t, np.tile([0, 0, 9.8], (1000, 1))))
    with pytest.raises(ImuError, match="no magnetometer"):
        qsmf(rec)
    with pytest.raises(ImuError, match="no magnetometer"):
        qsmf_causal(rec)


def test_params_validated():
    with pytest.raises(ImuError, match="hard_iron"):
        QsmfParams(hard_iron="guess")
    with pytest.raises(ImuError, match="hard_iron"):
        QsmfParams(hard_iron=(1.0, 2.0))  # type: ignore[arg-type]
    with pytest.raises(ImuError, match="alpha"):
        QsmfParams(alpha=0.0)
    with pytest.raises(ImuError, match="close_gap_s"):
        QsmfParams(close_gap_s=-1.0)
    with pytest.raises(ImuError, match="rate_hz"):
        QsmfDetector(QsmfParams(), rate_hz=0.0)


def test_no_period_spans_a_magnetometer_dropout():
    rec = _synthetic(disturb_at_s=100.0, step_at_s=100.0)
    assert rec.mag is not None
    keep = (rec.mag.t_ns < 25_000_000_000) | (rec.mag.t_ns > 28_000_000_000)
    cut = rec.replace(mag=Stream("mag", rec.mag.t_ns[keep], rec.mag.values[keep]))
    periods = qsmf(cut)
    assert len(periods) == 2
    assert periods[END_NS].iloc[0] <= 25_100_000_000 and periods[START_NS].iloc[1] >= 28_000_000_000
