"""Estimators behind one interface (device, file, peers) and compare_log on a small synthetic log."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from compare.comparison import CompareParams, compare_log
from compare.errors import CompareError
from compare.estimators import (
    DeviceEstimator,
    Estimator,
    FileEstimator,
    bias_frame,
    decimate_index,
    get_estimator,
    register_estimator,
)
from compare.metrics import DEG
from compare.peers import FusionEstimator, OfflineVqfEstimator, VqfEstimator, VqfParams
from compare.reference import RefTrack
from imu.recording import Metadata, Recording, Stream, Truth

T0 = 1_600_000_000_000_000_000


def still_log(bias_deg: tuple[float, float, float], seconds: float = 60.0, rate: float = 100.0,
              seed: int = 0, device_bias: bool = False) -> Recording:
    """A phone lying still (z up) with a constant gyro bias, noise, a mag field, and truth."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    t = T0 + np.round(np.arange(n) * 1e9 / rate).astype(np.int64)
    b = np.radians(np.asarray(bias_deg))
    gyr = b + rng.normal(0.0, 0.003, (n, 3))
    acc = np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.02, (n, 3))
    mag = np.array([0.0, 20.0, -40.0]) + rng.normal(0.0, 0.3, (n, 3))
    truth = Truth(gyro_bias=Stream("gyro_bias", t, np.tile(b, (n, 1))))
    dev = Stream("device_bias", t[::50], np.tile(b + np.radians(0.05), (len(t[::50]), 1))) if device_bias else None
    return Recording(Stream("gyro", t, gyr), Stream("accel", t, acc), Stream("mag", t, mag), device_bias=dev,
                     truth=truth, meta=Metadata(source=f"still:{bias_deg}", device="synthetic"))


def final_deg(df: pd.DataFrame) -> np.ndarray:
    return np.degrees(df[["bias_x", "bias_y", "bias_z"]].iloc[-1].to_numpy())


def test_peers_find_a_still_bias_and_bias_clip_is_wide() -> None:
    bias = (4.0, -3.0, 5.0)  # beyond VQF's default biasClip of 2 deg/s
    rec = still_log(bias)
    for est in (VqfEstimator(), OfflineVqfEstimator()):
        df = est.estimate(rec)
        assert isinstance(est, Estimator)
        np.testing.assert_allclose(final_deg(df), bias, atol=0.05)
        assert {"sigma_x", "sigma_y", "sigma_z"} <= set(df.columns)
        assert 9.0 <= len(df) / 60.0 <= 11.0  # thinned to ~10 Hz
    clipped = VqfEstimator(VqfParams(bias_clip_deg_s=2.0)).estimate(rec)
    assert np.all(np.abs(final_deg(clipped)) <= 2.0 + 1e-9)  # the default clip would cap it


def test_fusion_offset_converges_below_its_threshold_and_stays_put_above() -> None:
    small = FusionEstimator().estimate(still_log((1.0, -0.5, 0.8)))
    np.testing.assert_allclose(final_deg(small), (1.0, -0.5, 0.8), atol=0.05)
    assert "sigma_x" not in small.columns
    big = FusionEstimator().estimate(still_log((4.0, -3.0, 5.0)))
    np.testing.assert_allclose(final_deg(big), 0.0, atol=1e-12)  # |gyro| > 3 deg/s: never stationary


def test_device_and_file_estimators(tmp_path) -> None:
    rec = still_log((1.0, 2.0, 3.0), seconds=20.0, device_bias=True)
    dev = DeviceEstimator().estimate(rec)
    np.testing.assert_allclose(final_deg(dev), np.array([1.05, 2.05, 3.05]), atol=1e-9)
    with pytest.raises(CompareError, match="no device bias"):
        DeviceEstimator().estimate(still_log((0.0, 0.0, 0.0), seconds=5.0))
    src = bias_frame(rec.gyro.t_ns[::10], np.tile(np.radians([1.0, 2.0, 3.0]), (len(rec.gyro.t_ns[::10]), 1)))
    for suffix in (".csv", ".parquet"):
        p = tmp_path / f"b{suffix}"
        (src.to_csv(p, index=False) if suffix == ".csv" else src.to_parquet(p, index=False))
        got = FileEstimator(str(p)).estimate(rec)
        pd.testing.assert_frame_equal(got, src, check_dtype=False)
    from imu.tables import write_table

    with_sigma = src.assign(sigma_x=1e-4, sigma_y=2e-4, sigma_z=3e-4)
    write_table(with_sigma, tmp_path / "b.mcap")  # a Vector3Stamped sidecar (+ sigma topic)
    got = FileEstimator(str(tmp_path / "b.mcap")).estimate(rec)
    np.testing.assert_array_equal(got["t_ns"], src["t_ns"])
    np.testing.assert_allclose(got[["bias_x", "bias_y", "bias_z", "sigma_x", "sigma_y", "sigma_z"]],
                               with_sigma[["bias_x", "bias_y", "bias_z", "sigma_x", "sigma_y", "sigma_z"]])
    (tmp_path / "bad.csv").write_text("t_ns,bias_x\n1,0.0\n")
    with pytest.raises(CompareError, match=r"bad\.csv.*bias_y"):
        FileEstimator(str(tmp_path / "bad.csv")).estimate(rec)
    with pytest.raises(CompareError, match="does not exist"):
        FileEstimator(str(tmp_path / "none.csv")).estimate(rec)


def test_registry_lists_builtins_and_accepts_plugins() -> None:
    assert isinstance(get_estimator("vqf"), VqfEstimator)
    with pytest.raises(CompareError, match="known: ekf, device, vqf"):
        get_estimator("nope")

    class Zero:
        name = "zero"

        def estimate(self, rec: Recording) -> pd.DataFrame:
            return bias_frame(rec.gyro.t_ns[::100], np.zeros((len(rec.gyro.t_ns[::100]), 3)))

    register_estimator("zero-test", Zero, replace=True)
    assert get_estimator("zero-test").name == "zero"
    with pytest.raises(CompareError, match="already registered"):
        register_estimator("zero-test", Zero)


def test_decimate_index_rate_and_last_sample() -> None:
    t = T0 + np.arange(0, 2001) * 5_000_000  # 200 Hz, 10 s
    idx = decimate_index(t, 10.0)
    assert idx[0] == 0 and idx[-1] == 2000 and 100 <= idx.size <= 102


class Broken:
    name = "broken"

    def estimate(self, rec: Recording) -> pd.DataFrame:
        raise RuntimeError("kaput at t=3 s")


def test_compare_log_scores_against_reference_and_truth(tmp_path) -> None:
    bias = (2.0, -1.5, 3.0)
    rec = still_log(bias, seconds=60.0, device_bias=True)
    b = np.radians(bias)
    t_ref = rec.gyro.t_ns[::50]
    ref_table = bias_frame(t_ref, np.tile(b + np.radians(0.005), (t_ref.size, 1)),
                           np.full((t_ref.size, 3), np.radians(0.01)))
    cons = pd.DataFrame({"start_ns": [rec.t0_ns], "end_ns": [rec.t1_ns], "kind": ["zero_rate"]})
    ref = RefTrack(ref_table, cons)
    cmp = compare_log(rec, [VqfEstimator(), DeviceEstimator(), Broken()], CompareParams(), log="still",
                      reference=ref)
    tab = cmp.table
    assert set(tab["estimator"]) == {"vqf", "device", "broken", "reference"}
    broken = tab[tab["estimator"] == "broken"]
    assert set(broken["status"]) == {"failed"} and "kaput at t=3 s" in broken["message"].iloc[0]
    dev = tab[(tab["estimator"] == "device") & (tab["target"] == "truth")].set_index("axis")
    np.testing.assert_allclose(dev["rms_err_all_rad_s"], np.radians(0.05), rtol=1e-6)
    dref = tab[(tab["estimator"] == "device") & (tab["target"] == "reference")].set_index("axis")
    np.testing.assert_allclose(dref["rms_err_all_rad_s"], np.radians(0.045), rtol=1e-6)
    vq = tab[(tab["estimator"] == "vqf") & (tab["target"] == "truth")]
    assert vq["converged"].all() and (vq["rms_err_after_rad_s"] < 0.05 * DEG).all()
    rt = tab[(tab["estimator"] == "reference") & (tab["target"] == "truth")]
    assert (rt["status"] == "ok").all()
    text = cmp.format_table()
    assert "vqf" in text and "broken" in text and "kaput" in text
    paths = cmp.write(tmp_path / "out")
    assert sorted(p.name for p in paths) == ["bias.png", "metrics.csv", "metrics.json", "tracks.parquet"]
    js = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert {e["name"]: e["status"] for e in js["estimators"]}["broken"] == "failed"
    assert (tmp_path / "out" / "bias.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    tracks = pd.read_parquet(tmp_path / "out" / "tracks.parquet")
    assert {"reference", "truth", "vqf", "device"} <= set(tracks["estimator"])
    with pytest.raises(Exception, match="--force"):
        cmp.write(tmp_path / "out")
    cmp.write(tmp_path / "out", overwrite=True)


def test_measured_truth_with_uncertainty_is_judged_like_a_reference() -> None:
    rec = still_log((1.0, 2.0, 3.0), seconds=20.0, device_bias=True)
    spread = np.radians([0.2, 0.02, 0.02])  # e.g. the tyrex mocap-derived bias: good to about ±0.2 deg/s
    meta = rec.meta.__class__(**{**{f: getattr(rec.meta, f) for f in ("device", "source")},
                                 "extra": {"mocap_bias_half_spread_rad_s": spread.tolist()}})
    cmp = compare_log(rec.replace(meta=meta), [DeviceEstimator()], CompareParams(reference="none"))
    t = cmp.table[cmp.table["target"] == "truth"].set_index("axis")
    # a half-spread is one draw per axis: the largest (0.2 deg/s) is the truth's 1-sigma on every axis, so every
    # axis is judged at the resolution 2 × 0.2 deg/s instead of the 0.1 threshold
    np.testing.assert_allclose(t["target_sigma_median_rad_s"], spread.max())
    np.testing.assert_allclose(t["judged_at_rad_s"], np.radians([0.4, 0.4, 0.4]), rtol=1e-9)
    assert set(t["status"]) == {"ok"} and "judged at 0.40/0.40/0.40 deg/s" in t["message"].iloc[0]
    assert "largest axis" in cmp.format_table()
    # a stated per-axis sigma is taken per axis: x judged at 0.4, y and z at the threshold
    meta2 = rec.meta.__class__(device=rec.meta.device, source=rec.meta.source,
                               extra={"truth_gyro_bias_sigma_rad_s": spread.tolist()})
    t2 = compare_log(rec.replace(meta=meta2), [DeviceEstimator()], CompareParams(reference="none")).table
    t2 = t2[t2["target"] == "truth"].set_index("axis")
    np.testing.assert_allclose(t2["judged_at_rad_s"], np.radians([0.4, 0.1, 0.1]), rtol=1e-9)
    exact = compare_log(rec, [DeviceEstimator()], CompareParams(reference="none")).table
    ex = exact[exact["target"] == "truth"]
    assert set(ex["status"]) == {"ok"} and (ex["judged_at_rad_s"] == 0.1 * DEG).all() and set(ex["message"]) == {""}


def test_scores_against_an_unconverged_reference_are_undecided() -> None:
    rec = still_log((1.0, 2.0, 3.0), seconds=20.0, device_bias=True)
    t = rec.gyro.t_ns[::50]
    table = bias_frame(t, np.tile(np.radians([1.0, 2.0, 3.0]), (t.size, 1)), np.full((t.size, 3), 1e-5))
    for status, want in (("ok", "pass"), ("not_converged", "undecided")):
        ref = RefTrack(table, pd.DataFrame(), status=status, message="max_iterations reached")
        cmp = compare_log(rec, [DeviceEstimator()], reference=ref)
        got = cmp.table.set_index(["estimator", "target"]).sort_index()
        assert set(got.loc[("device", "reference"), "verdict"]) == {want}
        assert set(got.loc[("device", "truth"), "verdict"]) == {"pass"}  # truth is unaffected
    assert "max_iterations reached" in cmp.reference_message
    failed = compare_log(rec, [DeviceEstimator()], reference=RefTrack(table, pd.DataFrame(), status="failed"))
    assert "reference" not in set(failed.table["target"]) and "skipped" in failed.reference_message


def test_still_periods_are_an_independent_truth() -> None:
    from compare.static import StaticParams, mean_sigma, static_periods

    bias = (1.0, 2.0, 3.0)
    rec = still_log(bias, seconds=20.0, device_bias=True)
    p = static_periods(rec)
    assert len(p) == 1 and 19.0 <= (p["end_ns"].iloc[0] - p["start_ns"].iloc[0]) * 1e-9 <= 20.0
    sig = p[["sigma_x", "sigma_y", "sigma_z"]].to_numpy()[0]
    np.testing.assert_allclose(sig, 0.003 / np.sqrt(p["n"].iloc[0]), rtol=0.1)  # white noise 0.003 rad/s
    err = p[["bias_x", "bias_y", "bias_z"]].to_numpy()[0] - np.radians(bias)
    assert np.all(np.abs(err) < 3.0 * sig)
    assert static_periods(rec, StaticParams(min_duration_s=30.0)).empty  # shorter than asked: no truth
    # compare scores the device estimate (0.05 deg/s off) and the reference against it
    t = rec.gyro.t_ns[::50]
    ref = RefTrack(bias_frame(t, np.tile(np.radians(bias), (t.size, 1)), np.full((t.size, 3), 1e-5)), pd.DataFrame())
    cmp = compare_log(rec, [DeviceEstimator()], reference=ref)
    st = cmp.table[cmp.table["target"] == "static"].set_index(["estimator", "axis"])
    np.testing.assert_allclose(st.loc["device", "rms_err_late_rad_s"], np.radians(0.05), atol=3.0 * sig.max())
    assert set(st.loc["device", "verdict"]) == {"pass"} and set(st.loc["reference", "verdict"]) == {"pass"}
    np.testing.assert_allclose(st.loc["device", "resolution_rad_s"], 2.0 * sig, rtol=1e-6)
    assert "static" in cmp.format_table() and any(tg.name == "static" for tg in cmp.targets)
    assert not any(tg.name == "static" for tg in compare_log(rec, [], CompareParams(static=None)).targets)
    # correlated readings: the AR(1) effective sample size widens the sigma of the mean by sqrt((1+ρ)/(1-ρ))
    rng = np.random.default_rng(3)
    x = np.zeros(20000)
    e = rng.normal(0.0, 1.0, x.size)
    for i in range(1, x.size):
        x[i] = 0.9 * x[i - 1] + e[i]
    white = float(np.std(x)) / np.sqrt(x.size)
    assert mean_sigma(x) == pytest.approx(white * np.sqrt(19.0), rel=0.15)
