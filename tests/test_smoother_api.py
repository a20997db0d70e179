"""The smoother's public API: parameters, errors, Reference (write, describe, bias_at), gaps."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from imu.columns import ACCEL_BIAS, ACCEL_SIGMA, BIAS, SIGMA, T_NS
from imu.recording import Recording, Stream
from smoother import Reference, SmootherError, SmootherParams, smooth
from smoother.inputs import Mode
from smoother.params import MODEL_PARTS
from smoother.reference import TABLE_COLUMNS, empty_table
from smoother.smooth import _smooth_window

# a cheap configuration for API tests (accuracy is tested in test_smoother_accuracy.py)
FAST = SmootherParams(max_iterations=8, model_parts=MODEL_PARTS - {"gyro_scale"})
# the same with the gyro matrix (scale, misalignment decided from the log)
FAST_SCALE = SmootherParams(max_iterations=8)


def _true_bias(rec: Recording, t_ns: np.ndarray) -> np.ndarray:
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    return rec.truth.gyro_bias.interp(t_ns)


@pytest.fixture(scope="module")
def short_rec() -> Recording:
    from imu.sim import simulate_scenario

    return simulate_scenario("belt-outdoor", seed=11, duration_s=40.0)


@pytest.fixture(scope="module")
def short_ref(short_rec: Recording) -> Reference:
    return smooth(short_rec, FAST)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("keyframe_hz", 0.0),
        ("keyframe_hz", 100.0),
        ("motion_gyro_noise", -1.0),
        ("motion_accel_noise", float("nan")),
        ("gyro_bias_drift", -1e-5),
        ("mag_disturbance_uT", float("inf")),
        ("gravity_m_s2", 0.0),
        ("gyro_scale_prior", 0.0),
        ("max_iterations", 0),
        ("max_iterations", 2.5),
        ("window_s", -1.0),
        ("bias_tol_rad_s", 0.0),
        ("model_parts", frozenset({"gravity", "kalman"})),
        ("model_parts", {"gravity"}),
        ("sensor", "phone"),
    ],
)
def test_bad_params_name_the_setting(field: str, value: Any) -> None:
    changes: dict[str, Any] = {field: value}
    with pytest.raises(SmootherError, match=field):
        dataclasses.replace(SmootherParams(), **changes)


def test_the_model_noise_is_the_sensor_and_the_estimator_term_in_quadrature() -> None:
    """One value per physical quantity: the sensor's (imu.sensor) and the smoother's own term on top, combined in
    quadrature; the defaults add up to the totals the model was validated with (2e-4 rad/s/√Hz, 2e-3 m/s²/√Hz,
    5e-5 rad/s/√s, 1e-3 m/s²/√s, 1 µT) exactly, and a user's sensor moves only the sensor share."""
    from imu.sensor import DEFAULT_SENSOR

    p = SmootherParams()
    assert p.sensor is DEFAULT_SENSOR
    assert (p.gyro_noise_density, p.accel_noise_density, p.gyro_bias_rw, p.accel_bias_rw, p.mag_sigma_uT) == (
        2e-4, 2e-3, 5e-5, 1e-3, 1.0
    )
    assert 1.5e-4 < p.motion_gyro_noise < 1.7e-4  # the walking-motion share is larger than the sensor's 1.22e-4
    quiet = dataclasses.replace(p, sensor=dataclasses.replace(DEFAULT_SENSOR, gyro_noise_density=0.0))
    assert quiet.gyro_noise_density == p.motion_gyro_noise
    noisy = dataclasses.replace(p, sensor=dataclasses.replace(DEFAULT_SENSOR, mag_noise_uT=3.0))
    np.testing.assert_allclose(noisy.mag_sigma_uT, np.hypot(3.0, p.mag_disturbance_uT), rtol=1e-15)
    with pytest.raises(SmootherError, match="gyro_noise_density"):
        dataclasses.replace(quiet, motion_gyro_noise=0.0)
    assert len(dataclasses.fields(SmootherParams)) <= 20


def test_too_short_recording_is_an_error(short_rec: Recording) -> None:
    sub = short_rec.slice(short_rec.t0_ns, short_rec.t0_ns + 2_000_000_000)
    with pytest.raises(SmootherError, match="too short"):
        smooth(sub, FAST)


def test_reference_table_and_status(short_rec: Recording, short_ref: Reference) -> None:
    ref = short_ref
    assert ref.status == "ok", ref.message
    assert list(ref.table.columns) == list(TABLE_COLUMNS)
    assert ref.table[T_NS].dtype == np.int64
    dt = np.diff(ref.t_ns) * 1e-9
    assert np.all(dt > 0) and abs(np.median(dt) - 1.0 / FAST.keyframe_hz) < 0.02
    assert short_rec.t0_ns <= ref.t_ns[0] and ref.t_ns[-1] <= short_rec.t1_ns
    assert np.isfinite(ref.table[list(SIGMA) + list(ACCEL_SIGMA)].to_numpy()).all()
    assert (ref.sigma > 0).all()
    d = ref.diagnostics
    assert d["iterations"] >= 2 and d["factor_counts"]["imu"] == len(ref.table) - 1
    for key in ("prepare", "preintegration_1", "graph_build_1", "iterations_1", "marginals", "total"):
        assert key in d["timings_s"]
    kinds = set(ref.constraints["kind"])
    assert {"gravity", "mag", "zero_rate"} <= kinds  # belt walk outdoors ending with a still period
    # the truth bias is within a few sigma of the estimate even on this short log
    err = ref.bias - _true_bias(short_rec, ref.t_ns)
    assert np.degrees(np.sqrt((err**2).mean(axis=0))).max() < 0.1


def test_bias_at_interpolates(short_ref: Reference) -> None:
    t = short_ref.t_ns
    mid = (t[:-1] + t[1:]) // 2
    got = short_ref.bias_at(mid)
    want = 0.5 * (short_ref.bias[:-1] + short_ref.bias[1:])
    np.testing.assert_allclose(got, want, atol=1e-9)
    np.testing.assert_allclose(short_ref.bias_at(np.array([t[0] - 10**9]))[0], short_ref.bias[0])


def test_describe_mentions_status_and_degrees(short_ref: Reference) -> None:
    s = short_ref.describe()
    assert "ok" in s and "deg/s" in s and "iterations" in s
    mean_x = np.degrees(short_ref.bias[:, 0].mean())
    assert f"{mean_x:+.3f}" in s


def test_write_refuses_overwrite(short_ref: Reference, tmp_path: Path) -> None:
    from imu.errors import ImuError

    out = tmp_path / "ref.parquet"
    short_ref.write(out)
    back = pd.read_parquet(out)
    np.testing.assert_array_equal(back[T_NS].to_numpy(), short_ref.t_ns)
    np.testing.assert_allclose(back[list(BIAS)].to_numpy(), short_ref.bias)
    with pytest.raises(ImuError, match="exists"):
        short_ref.write(out)
    short_ref.write(out, overwrite=True)
    csv = tmp_path / "ref.csv"
    short_ref.write(csv)
    assert list(pd.read_csv(csv).columns) == list(TABLE_COLUMNS)


def test_reference_rejects_bad_status() -> None:
    with pytest.raises(ValueError, match="status"):
        Reference(table=empty_table(), status="fine")
    with pytest.raises(ValueError, match="columns"):
        Reference(table=pd.DataFrame({T_NS: []}), status="ok")


def test_gap_splits_the_imu_chain(short_rec: Recording) -> None:
    """A 3 s dropout in the middle: no IMU factor across it, the bias link spans it, estimate still good."""
    t = short_rec.gyro.t_ns
    t_mid = int(t[len(t) // 2])

    def cut(s: Stream | None) -> Stream | None:
        if s is None:
            return None
        keep = (s.t_ns < t_mid) | (s.t_ns >= t_mid + 3_000_000_000)
        sat = None if s.saturated is None else s.saturated[keep]
        return Stream(s.name, s.t_ns[keep], s.values[keep], s.source, sat)

    rec = short_rec.replace(gyro=cut(short_rec.gyro), accel=cut(short_rec.accel), mag=cut(short_rec.mag))
    ref = smooth(rec, FAST)
    assert ref.status == "ok", ref.message
    assert ref.diagnostics["factor_counts"]["imu"] == len(ref.table) - 2
    assert "gap" in set(ref.constraints["kind"])
    assert not ((ref.t_ns > t_mid) & (ref.t_ns < t_mid + 3_000_000_000)).any()
    err = ref.bias - _true_bias(short_rec, ref.t_ns)
    assert np.degrees(np.sqrt((err**2).mean(axis=0))).max() < 0.15
    assert ACCEL_BIAS[0] in ref.table


def test_cli_smooth_writes_reference(short_rec: Recording, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``gyroref smooth LOG -o OUT`` (in-process) writes the table and prints the summary; refuses to overwrite."""
    from compare.cli import main
    from imu.io import write_mcap

    log = tmp_path / "walk.mcap"
    write_mcap(short_rec, log)
    out = tmp_path / "ref.csv"
    assert main(["smooth", str(log), "-o", str(out)]) == 0
    assert "gyro bias" in capsys.readouterr().out
    df = pd.read_csv(out)
    # one row per keyframe: the log's duration × SmootherParams().keyframe_hz, + 1
    want = round(short_rec.duration_s * SmootherParams().keyframe_hz) + 1
    assert list(df.columns) == list(TABLE_COLUMNS) and abs(len(df) - want) <= 1, (len(df), want)
    assert main(["smooth", str(log), "-o", str(out)]) == 1
    assert "exists" in capsys.readouterr().err


def test_without_magnetometer(short_rec: Recording) -> None:
    """No magnetometer: no mag factors, heading held by the gauge prior; the bias is still found."""
    rec = short_rec.replace(mag=None)
    ref = smooth(rec, FAST)
    assert ref.status == "ok", ref.message
    assert ref.diagnostics["factor_counts"]["mag"] == 0
    assert "mag" not in set(ref.constraints["kind"])
    err = ref.bias - _true_bias(short_rec, ref.t_ns)
    assert np.degrees(np.sqrt((err**2).mean(axis=0))).max() < 0.15


def test_windows_with_gyro_scale(short_rec: Recording) -> None:
    """A log longer than window_s is solved in overlapping windows; each estimates its own scale, the
    Reference carries their mean; keyframe times stay strictly increasing across the seams."""
    p = dataclasses.replace(FAST_SCALE, window_s=25.0)
    ref = smooth(short_rec, p)
    assert len(ref.diagnostics["windows"]) == 2
    t = ref.table[T_NS].to_numpy()
    assert np.all(np.diff(t) > 0)
    assert t[0] <= short_rec.t0_ns + 1e9 and t[-1] >= short_rec.t1_ns - 1e9
    assert ref.gyro_scale is not None and ref.gyro_scale.shape == (3,)
    np.testing.assert_allclose(ref.gyro_scale, np.mean(ref.diagnostics["gyro_scale_windows"], axis=0))
    assert np.abs(ref.gyro_scale).max() < 0.1
    assert np.isfinite(ref.table[list(SIGMA)].to_numpy()).all()


def test_warm_window_ends_the_outer_loop_at_the_warm_tolerance(short_rec: Recording) -> None:
    """A later window, whose gyro matrix starts from the previous window's, ends its outer loop at the first solve
    whose δ is below ``SCALE_WARM_TOL``; the first window (from I) only below ``SCALE_TOL``; the windows' biases
    agree across the seam's overlap."""
    from smoother.gyro_model import SCALE_TOL, SCALE_WARM_TOL

    ref = smooth(short_rec, dataclasses.replace(FAST_SCALE, window_s=25.0))
    w = ref.diagnostics["windows"]
    assert len(w) == 2
    for n, tol in ((0, SCALE_TOL), (1, SCALE_WARM_TOL)):
        steps = np.abs(np.asarray(w[n]["gyro_scale_steps"])).max(axis=1)
        assert steps[-1] < tol, (n, steps)
        assert (steps[:-1] >= tol).all(), (n, steps)  # the loop stops at the first step below its tolerance
    assert np.abs(np.asarray(w[1]["gyro_scale_steps"][0])).max() < 0.05  # warm: the first δ is already small


def test_auto_misalignment_on_a_log_too_short_to_split(short_rec: Recording) -> None:
    """The misalignment model decided from a 40 s log (shorter than 2 × ``SPLIT_MIN_S``, so a significant
    symmetric term cannot be checked on split halves): the scale-only solution is kept, bit for bit the same as
    the scale-only model solved directly, and the test's numbers are reported."""
    from smoother.gyro_model import WALD_SCREEN, WALD_THRESHOLD

    p = FAST_SCALE
    auto = _smooth_window(short_rec, p, Mode(rw_unscaled=True), False, {})
    off = _smooth_window(short_rec, p, Mode(misalignment="off", rw_unscaled=True), False, {})
    t = auto.diagnostics["gyro_misalignment_test"]
    assert t["chosen"] == "off" and auto.gyro_misalignment is None
    np.testing.assert_array_equal(auto.bias, off.bias)
    np.testing.assert_array_equal(auto.sigma, off.sigma)
    assert len(t["misalignment"]) == 3
    if np.isfinite(t["wald"]):  # the symmetric loop ran
        assert t["wald"] >= 0
        if t["wald"] > WALD_THRESHOLD:
            assert "too short" in t["reason"]
        alt = np.asarray(t["unchosen_bias_rad_s"])
        assert alt.shape == auto.bias.shape and np.isfinite(alt).all()
        assert np.abs(np.degrees(alt - auto.bias)).max() < 0.5  # the other model, same log: close, not equal
    else:  # screened by the one-step statistic
        assert 0 <= t["wald_one_step"] < WALD_SCREEN * WALD_THRESHOLD


def test_windowed_auto_misalignment_is_decided_on_the_first_window(short_rec: Recording) -> None:
    """A log longer than window_s: the first window runs the test, the later
    windows solve the model it chose (no second test), and the decision is in the diagnostics."""
    ref = smooth(short_rec, dataclasses.replace(FAST_SCALE, window_s=25.0))
    w = ref.diagnostics["windows"]
    assert len(w) == 2
    chosen = w[0]["gyro_misalignment_test"]["chosen"]
    assert chosen in ("off", "symmetric")
    assert "gyro_misalignment_test" not in w[1]
    assert ref.diagnostics["gyro_misalignment_decided"] == {"window": 0, "chosen": chosen}


def test_sigma_unit_weight_rescales_sigma_by_the_residuals(short_rec: Recording) -> None:
    """The unit weight: every bias sigma × √(χ²/dof) of the same solution, the bias untouched; on the simulator
    the model's noise is ~3× the simulated one, so the factor is well below 1 (measured χ²/dof ≈ 0.1). (Compared
    with the model's own sigma, and the walk scaled too, so that every sigma moves by the same factor.)"""
    plain = _smooth_window(short_rec, FAST, Mode(unit_weight=False), False, {})
    scaled = _smooth_window(short_rec, FAST, Mode(unit_weight=True), False, {})
    np.testing.assert_array_equal(scaled.bias, plain.bias)
    c2 = plain.diagnostics["chi2_per_dof"]
    f = scaled.diagnostics["sigma_unit_weight_factor"]
    assert plain.diagnostics["sigma_unit_weight_factor"] == 1.0
    np.testing.assert_allclose(f**2, c2, rtol=1e-12)
    assert 0.01 < f**2 < 0.5
    np.testing.assert_allclose(scaled.sigma, plain.sigma * f, rtol=1e-12)
    np.testing.assert_allclose(
        scaled.table[list(ACCEL_SIGMA)].to_numpy(), plain.table[list(ACCEL_SIGMA)].to_numpy() * f, rtol=1e-12
    )


# --- the travel-direction correlation time (smoother.velocity) ---------------------------------------------
def _walk_attitude(t_s: np.ndarray, heading_rad: np.ndarray, stride_s: float = 1.1) -> np.ndarray:
    """R_nb (N, 3, 3) of a device carried at a fixed 30° yaw offset to the walking direction, swinging ±40° in
    yaw and ±20° in pitch once per stride."""
    ph = 2 * np.pi * t_s / stride_s
    yaw = heading_rad + np.radians(30.0) + np.radians(40.0) * np.sin(ph)
    pitch = np.radians(20.0) * np.cos(ph)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    Rz = np.zeros((len(t_s), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cy, -sy, sy, cy, 1.0
    Ry = np.zeros((len(t_s), 3, 3))
    Ry[:, 0, 0], Ry[:, 0, 2], Ry[:, 2, 0], Ry[:, 2, 2], Ry[:, 1, 1] = cp, sp, -sp, cp, 1.0
    return np.einsum("nij,njk->nik", Rz, Ry)


def test_travel_direction_correlation_time_of_known_walks() -> None:
    """Straight walk: the full lag range (60 s); walking a circle of period P: the direction's autocorrelation is
    cos(2πτ/P), integral to its first zero P/(2π); 90° turns every 12 s: in between (above the 4.5 s 'auto'
    threshold that separates the tyrex mocap-room walks, ≤ 2.7 s, from the simulated legs, ≥ 7 s)."""
    from smoother.velocity import auto_horizontal_factor, travel_direction_correlation

    t = np.arange(0.0, 150.0, 0.02)
    straight = travel_direction_correlation(t, _walk_attitude(t, np.zeros_like(t)), 1.1)
    assert straight.status == "ok" and straight.max_lag_s == 60.0
    assert straight.integral_s > 0.98 * 60.0 and straight.efold_s == 60.0
    assert straight.straightness > 0.5
    for period in (6.0, 10.0):
        loop = travel_direction_correlation(t, _walk_attitude(t, 2 * np.pi * t / period), 1.1)
        # the stride mean attenuates the swing, not the (slow) direction: within 10 % of P/(2π)
        assert abs(loop.integral_s - period / (2 * np.pi)) < 0.1 * period / (2 * np.pi), (period, loop)
        assert auto_horizontal_factor(loop.integral_s, 4.5, 5.0) == 1.0
    legs = travel_direction_correlation(t, _walk_attitude(t, np.radians(90.0) * np.floor(t / 12.0)), 1.1)
    assert 4.5 < legs.integral_s < 20.0, legs
    assert auto_horizontal_factor(legs.integral_s, 4.5, 5.0) == 5.0
    assert auto_horizontal_factor(float("nan"), 4.5, 5.0) == 1.0  # not measured: the tight (validated) prior
    short = travel_direction_correlation(t[:50], _walk_attitude(t[:50], np.zeros(50)), 1.1)
    assert short.status == "too_short"


def test_autocorrelation_times_of_a_gauss_markov_velocity() -> None:
    """A 2-D Gauss–Markov velocity with τ = 5 s (autocorrelation exp(−|lag|/τ)): integral time and 1/e time
    ≈ τ; NaN rows are skipped."""
    from smoother.velocity import autocorrelation_times

    rng = np.random.default_rng(4)
    step, tau, n = 0.5, 5.0, 40000
    phi = np.exp(-step / tau)
    e = rng.normal(size=(n, 2)) * np.sqrt(1 - phi**2)
    v = np.empty((n, 2))
    v[0] = rng.normal(size=2)
    for k in range(1, n):
        v[k] = phi * v[k - 1] + e[k]
    v[rng.random(n) < 0.05] = np.nan
    r = autocorrelation_times(v, step, max_lag_s=60.0)
    assert r.status == "ok"
    assert abs(r.integral_s - tau) < 0.15 * tau, r
    assert abs(r.efold_s - tau) < 0.15 * tau, r


def test_magnetometer_readings_a_second_do_not_follow_the_keyframe_rate(short_rec: Recording) -> None:
    """``MAG_PER_S`` factors a second at any keyframe rate, so halving the rate halves the keyframes but not the
    magnetometer factors."""
    from smoother.magnetometer import readings_per_keyframe

    assert readings_per_keyframe(2.0) == 2
    assert readings_per_keyframe(1.0) == 4
    assert readings_per_keyframe(20.0) == 1
    cheap = dataclasses.replace(FAST, max_iterations=2)
    n: dict[str, tuple[int, int]] = {}
    for hz in (2.0, 1.0):
        ref = smooth(short_rec, dataclasses.replace(cheap, keyframe_hz=hz))
        n[f"{hz:g} Hz"] = (len(ref.t_ns), ref.diagnostics["factor_counts"]["mag"])
    assert n["1 Hz"][0] < 0.55 * n["2 Hz"][0]
    assert n["2 Hz"][1] > 100
    assert abs(n["1 Hz"][1] / n["2 Hz"][1] - 1.0) < 0.1


def test_samples_at_the_sensors_full_scale_count_as_clipped() -> None:
    """A log whose reader does not flag clipping: a sample with an axis at the sensor's range is clipped (gyro or
    accelerometer, either sign); an unknown range (nan) or one that never clips (inf) flags nothing."""
    from imu.sensor import DEFAULT_SENSOR
    from smoother.prepare import at_full_scale

    g_max, a_max = DEFAULT_SENSOR.gyro_range_rad_s, DEFAULT_SENSOR.accel_range_m_s2
    gyro = np.zeros((4, 3))
    acc = np.tile([0.0, 0.0, 9.8], (4, 1))
    gyro[1, 2] = -g_max
    acc[2, 0] = a_max
    acc[3, 1] = 0.999 * a_max
    assert at_full_scale(gyro, acc, SmootherParams()).tolist() == [False, True, True, False]
    for r in (float("nan"), float("inf")):
        unknown = dataclasses.replace(
            SmootherParams(), sensor=dataclasses.replace(DEFAULT_SENSOR, gyro_range_rad_s=r, accel_range_m_s2=r)
        )
        assert not at_full_scale(gyro, acc, unknown).any()
