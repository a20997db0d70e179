"""Metrics over bias tables: convergence, error statistics, 2-sigma share, resolution and verdict (synthetic tables
with analytically known answers)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from compare.errors import CompareError
from compare.metrics import (
    DEG,
    MetricParams,
    check_bias_table,
    convergence_index,
    judge,
    score,
    scores_frame,
    truth_table,
)

T0 = 1_700_000_000_000_000_000


def table(t_s: np.ndarray, bias: np.ndarray, sigma: np.ndarray | None = None) -> pd.DataFrame:
    d = {"t_ns": T0 + np.round(t_s * 1e9).astype(np.int64)}
    for j, a in enumerate("xyz"):
        d[f"bias_{a}"] = bias[:, j]
    if sigma is not None:
        for j, a in enumerate("xyz"):
            d[f"sigma_{a}"] = sigma[:, j]
    return pd.DataFrame(d)


def test_exponential_convergence_matches_analytic() -> None:
    tau, a0, T = 10.0, 1.0 * DEG, 120.0
    t = np.arange(0.0, T + 1e-9, 0.01)
    truth_b = np.array([0.05, -0.03, 0.02])
    true = np.tile(truth_b, (t.size, 1))
    est = true + np.column_stack([a0 * np.exp(-t / tau), -2 * a0 * np.exp(-t / tau), 0.5 * a0 * np.exp(-t / tau)])
    s = score(table(t, est), table(t, true), estimator="exp", target_kind="truth", t0_ns=T0)
    assert s.status == "ok"
    thr = 0.1 * DEG
    for ax, amp in zip("xyz", (a0, 2 * a0, 0.5 * a0)):
        row = s.table.set_index("axis").loc[ax]
        tc = tau * math.log(amp / thr)
        assert row["converged"]
        assert row["conv_time_s"] == pytest.approx(tc, abs=0.011)
        mean_after = amp * tau * (math.exp(-tc / tau) - math.exp(-T / tau)) / (T - tc)
        assert abs(row["mean_err_after_rad_s"]) == pytest.approx(mean_after, rel=0.01)
        ms = amp**2 * tau / 2 * (math.exp(-2 * tc / tau) - math.exp(-2 * T / tau)) / (T - tc)
        assert row["rms_err_after_rad_s"] == pytest.approx(math.sqrt(ms), rel=0.01)
        assert row["max_abs_err_after_rad_s"] == pytest.approx(thr, rel=0.01)
        late = amp**2 * tau / 2 * (math.exp(-2 * (T / 2) / tau) - math.exp(-2 * T / tau)) / (T / 2)
        assert row["rms_err_late_rad_s"] == pytest.approx(math.sqrt(late), rel=0.01)
        assert row["max_abs_err_all_rad_s"] == pytest.approx(amp, rel=1e-9)
        assert row["target_sigma_median_rad_s"] == 0.0 and row["resolution_rad_s"] == 0.0
        assert row["judged_at_rad_s"] == thr and row["verdict"] == "pass"  # exact truth, settled error << 0.1
        assert np.isnan(row["share_in_2sigma"])  # no sigma in the estimate


def test_late_excursion_resets_convergence_and_never_converged_is_nan() -> None:
    t = np.arange(0.0, 100.0, 0.1)
    err = np.zeros((t.size, 3))
    err[:, 0][(t > 60) & (t < 61)] = 0.5 * DEG  # excursion: converged only after 61 s
    err[:, 1] = 0.2 * DEG  # never below the threshold
    err[:, 2][-1] = 0.3 * DEG  # above at the very end: not converged
    zero = np.zeros((t.size, 3))
    s = score(table(t, err), table(t, zero), target_kind="truth", t0_ns=T0)
    tab = s.table.set_index("axis")
    assert tab.loc["x", "conv_time_s"] == pytest.approx(61.0, abs=0.11)
    assert not tab.loc["y", "converged"] and np.isnan(tab.loc["y", "conv_time_s"])
    assert np.isnan(tab.loc["y", "rms_err_after_rad_s"])
    assert tab.loc["y", "rms_err_all_rad_s"] == pytest.approx(0.2 * DEG)
    assert not tab.loc["z", "converged"]
    assert tab.loc["z", "final_err_rad_s"] == pytest.approx(0.3 * DEG)


def test_convergence_index_edges() -> None:
    assert convergence_index(np.array([0.0, 0.0]), 1.0) == 0
    assert convergence_index(np.array([2.0, 0.0, 0.0]), 1.0) == 1
    assert convergence_index(np.array([0.0, 2.0]), 1.0) is None
    assert convergence_index(np.array([1.0, 0.5]), 1.0) == 1  # "below" is strict


def test_two_sigma_share_is_gaussian_with_honest_sigma() -> None:
    rng = np.random.default_rng(7)
    n, sig = 20000, 0.02 * DEG
    t = np.arange(n) * 0.1
    true = np.zeros((n, 3))
    est = rng.normal(0.0, sig, (n, 3))
    s = score(table(t, est, np.full((n, 3), sig)), table(t, true), target_kind="truth", t0_ns=T0)
    share = s.table["share_in_2sigma"].to_numpy()
    assert np.all(np.abs(share - 0.9545) < 0.01)
    # overconfident sigma (a quarter of the real spread) -> far fewer epochs inside
    s2 = score(table(t, est, np.full((n, 3), sig / 4)), table(t, true), target_kind="truth", t0_ns=T0)
    assert np.all(s2.table["share_in_2sigma"].to_numpy() < 0.45)


def const_case(err_deg: tuple[float, float, float], sigma_deg: tuple[float, float, float] | None,
               kind: str = "reference", **kw: object):
    """Score a constant error (deg/s per axis) over 60 s against a zero target with constant sigma (deg/s)."""
    t = np.arange(0.0, 60.01, 0.5)
    zero = np.zeros((t.size, 3))
    sig = None if sigma_deg is None else np.tile(np.radians(sigma_deg), (t.size, 1))
    return score(table(t, np.tile(np.radians(err_deg), (t.size, 1))), table(t, zero, sig), estimator="e",
                 target_kind=kind, **kw)


def test_verdict_pass_fail_undecided_at_the_users_threshold() -> None:
    # a precise reference (sigma 0.01 deg/s): resolution 0.02 < threshold 0.1, undecided band 0.1 ± 0.01
    s = const_case((0.05, 0.2, 0.095), (0.01, 0.01, 0.01))
    t = s.table.set_index("axis")
    assert list(t["verdict"]) == ["pass", "fail", "undecided"] and s.verdict == "fail"
    np.testing.assert_allclose(t["resolution_rad_s"], 0.02 * DEG, rtol=1e-9)
    np.testing.assert_allclose(t["judged_at_rad_s"], 0.1 * DEG, rtol=1e-9)
    assert s.status == "ok" and s.message == ""  # judged at the user's threshold: nothing to explain
    assert const_case((0.05, 0.05, 0.05), (0.01, 0.01, 0.01)).verdict == "pass"
    assert const_case((0.05, 0.05, 0.095), (0.01, 0.01, 0.01)).verdict == "undecided"


def test_verdict_at_a_coarse_resolution_says_why() -> None:
    # reference sigma 0.16 deg/s: resolution 0.32 deg/s > threshold 0.1 -> judged at 0.32, band ± 0.16
    s = const_case((0.1, 0.6, 0.3), (0.16, 0.16, 0.16))
    t = s.table.set_index("axis")
    assert list(t["verdict"]) == ["pass", "fail", "undecided"]
    np.testing.assert_allclose(t["resolution_rad_s"], 0.32 * DEG, rtol=1e-9)
    np.testing.assert_allclose(t["judged_at_rad_s"], 0.32 * DEG, rtol=1e-9)
    assert s.message == ("reference σ 0.16/0.16/0.16 deg/s over this 1.0-min log: judged at 0.32/0.32/0.32 deg/s, "
                         "not 0.10")
    # coarse on one axis only: the others are judged at the threshold
    s1 = const_case((0.0, 0.0, 0.0), (0.01, 0.08, 0.02))
    np.testing.assert_allclose(s1.table["judged_at_rad_s"], np.radians([0.1, 0.16, 0.1]), rtol=1e-9)
    assert s1.verdict == "pass" and "judged at 0.10/0.16/0.10" in s1.message
    # a looser threshold than the resolution: judged at the threshold, no reason line
    s2 = const_case((0.1, 0.6, 0.3), (0.16, 0.16, 0.16), params=MetricParams(threshold_rad_s=0.5 * DEG))
    assert list(s2.table["verdict"]) == ["pass", "undecided", "pass"] and s2.message == ""


def test_measured_truth_sigma_and_unknown_sigma() -> None:
    # a measured truth with a stated 1-sigma (the mocap half-spread) of 0.2/0.02/0.02 deg/s
    h = np.radians([0.2, 0.02, 0.02])
    s = const_case((0.15, 0.15, 0.05), None, kind="truth", target_sigma_rad_s=h)
    t = s.table.set_index("axis")
    np.testing.assert_allclose(t["target_sigma_median_rad_s"], h, rtol=1e-9)
    np.testing.assert_allclose(t["judged_at_rad_s"], np.radians([0.4, 0.1, 0.1]), rtol=1e-9)
    assert list(t["verdict"]) == ["pass", "fail", "pass"] and "truth σ 0.20/0.02/0.02" in s.message
    # sigma columns and a stated sigma combine in quadrature
    q = const_case((0.0, 0.0, 0.0), (0.03, 0.03, 0.03), kind="truth", target_sigma_rad_s=np.radians([0.04] * 3))
    np.testing.assert_allclose(q.table["resolution_rad_s"], 0.1 * DEG, rtol=1e-9)
    # a reference without sigma resolves nothing: undecided, and the message says so; truth without is exact
    n = const_case((0.0, 0.0, 0.0), None)
    assert set(n.table["verdict"]) == {"undecided"} and "has no sigma" in n.message
    assert n.table["resolution_rad_s"].isna().all()
    assert const_case((0.0, 0.0, 0.0), None, kind="truth").verdict == "pass"


def test_judge_edges() -> None:
    p = MetricParams()
    thr = p.threshold_rad_s
    assert judge(0.0, 0.0, p) == (0.0, thr, "pass")
    assert judge(thr, 0.0, p)[2] == "pass" and judge(thr * 1.001, 0.0, p)[2] == "fail"  # exact truth: no band
    assert judge(float("nan"), 0.01 * DEG, p)[2] == "undecided"
    res, at, v = judge(0.0, float("nan"), p)
    assert math.isnan(res) and math.isnan(at) and v == "undecided"
    with pytest.raises(CompareError, match="resolution_k"):
        MetricParams(resolution_k=0.0)


def test_target_interpolated_and_not_extrapolated() -> None:
    # reference at 2 Hz on a linear drift over 10..50 s; the estimate at 10 Hz equals the drift everywhere
    tr = np.arange(10.0, 50.01, 0.5)
    te = np.arange(0.0, 60.0, 0.1)
    slope = np.array([1e-4, -2e-4, 3e-4])
    ref = table(tr, tr[:, None] * slope, np.full((tr.size, 3), 1e-5))
    est = table(te, te[:, None] * slope)
    s = score(est, ref, target_kind="reference", t0_ns=T0)
    assert s.table["n_epochs"].iloc[0] == np.count_nonzero((te >= 10.0 - 1e-9) & (te <= 50.0 + 1e-9))
    assert np.all(s.table["max_abs_err_all_rad_s"] < 1e-12)
    assert s.table["conv_time_s"].iloc[0] == pytest.approx(10.0, abs=1e-6)
    assert s.curve["t_s"].iloc[0] == pytest.approx(10.0, abs=1e-6)
    assert len(s.curve) == pytest.approx(41, abs=1)


def test_no_overlap_is_a_status_not_an_exception() -> None:
    a = table(np.arange(0.0, 10.0, 1.0), np.zeros((10, 3)))
    b = table(np.arange(20.0, 30.0, 1.0), np.zeros((10, 3)))
    s = score(a, b, estimator="late", target_kind="truth")
    assert s.status == "no_overlap" and "late" in s.message and s.table.empty
    f = scores_frame([s], log="L")
    assert list(f["axis"]) == ["x", "y", "z"] and set(f["status"]) == {"no_overlap"}


def test_inputs_not_mutated_and_bad_tables_rejected() -> None:
    t = np.arange(0.0, 10.0, 1.0)[::-1]  # reversed order: sorted inside, caller's frame untouched
    est = table(t, np.ones((10, 3)) * 1e-3)
    est.loc[3, "bias_y"] = np.nan
    before = est.copy()
    s = score(est, table(np.sort(t), np.zeros((10, 3))), target_kind="truth")
    pd.testing.assert_frame_equal(est, before)
    assert s.table["n_epochs"].iloc[0] == 9
    with pytest.raises(CompareError, match="bias_z"):
        check_bias_table(est.drop(columns="bias_z"), "mine")
    with pytest.raises(CompareError, match="integer nanoseconds"):
        check_bias_table(est.assign(t_ns=est["t_ns"] * 1e-9), "mine")
    with pytest.raises(CompareError, match="threshold_rad_s"):
        MetricParams(threshold_rad_s=-1.0)


def test_truth_table_thinning_keeps_ends() -> None:
    t = T0 + np.arange(0, 2000) * 5_000_000  # 200 Hz, 10 s
    b = np.column_stack([np.linspace(0, 1, 2000)] * 3)
    tt = truth_table(t, b, hz=10.0)
    assert tt["t_ns"].iloc[0] == t[0] and tt["t_ns"].iloc[-1] == t[-1]
    assert 100 <= len(tt) <= 102
