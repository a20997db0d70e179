"""The compiled event loop against the same source run uncompiled (filter.plain), and the streaming class against
the batch loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from filter import FilterError, FilterParams, GyroCalibrationEKF, Sample
from filter.coeffs import ATT_SIGMA0_RAD, INIT_S, Coefficients, coefficients
from filter.health import CUM_COLUMNS
from filter.kernel import run_numba, run_python
from filter.kernel_adapt import _join_field, _spread_ok
from filter.model import sustained_clipping
from filter.run import Detections, FilterInputs, KernelOutput, prepare
from filter.synthetic import rotating_log
from imu.rotations import quat_to_dcm


def synthetic_detections(rec) -> Detections:
    """Flags that exercise every branch: a fake quasi-static stretch (gate rejections on a rotating device), a
    QSMF gap and a second period."""
    qs = np.zeros(len(rec.gyro), bool)
    qs[1000:1600] = True
    pid = np.zeros(len(rec.mag), np.int64)
    pid[200:260] = -1
    pid[260:] = 1
    return Detections(qs, pid)


def cf(**overrides) -> Coefficients:
    """The default coefficient record with some values replaced (windows short enough for a 20-s log)."""
    return coefficients(FilterParams())._replace(**overrides)


INF = float("inf")


@pytest.mark.parametrize("overrides", [
    {},
    {"cov_every": 1},
    {"cov_every": 3, "accel_window_s": 0.45},
    {"mag_nis_window": 10, "accel_nis_window": 3, "nis_adapt_max": 5.0},
    {"mag_capture_samples": 2, "mag_nis_window": 10, "cov_every": 3},
    {"mag_rel_gate_nis": 6.0},
    {"mag_nis_window": 12, "nis_corr_block": 4, "accel_nis_window": 4},
    {"mag_nis_window": 8, "mag_shrink_window": 30, "mag_shrink_min_fill": 30, "mag_shrink_min": 0.05,
     "mag_shrink_white_max": 3.0, "nis_corr_block": 4},
    {"mag_nis_window": 8, "mag_shrink_window": 25, "mag_shrink_min_fill": 25, "mag_shrink_white_max": INF,
     "sigma_corr_block": 5, "cov_every": 3},
    {"mag_nis_window": 8, "mag_shrink_window": 30, "mag_shrink_min_fill": 30, "mag_shrink_white_max": 3.0,
     "gyro_bias_drive_white": 2e-5, "gyro_bias_drive": 3e-4, "nis_corr_block": 4},
    {"mag_nis_window": 8, "mag_shrink_window": 30, "mag_shrink_min_fill": 30, "mag_shrink_white_max": INF,
     "gyro_bias_drive_white": 2e-5, "mag_sync_sigma_white_s": 0.0, "mag_sync_sigma_s": 0.1},
    {"mag_shrink_window": 30, "mag_shrink_min_fill": 12, "mag_shrink_white_max": INF},
    {"mag_nis_window": 8, "mag_shrink_window": 20, "mag_shrink_min_fill": 20, "sigma_corr_block": 4,
     "mag_shrink_white_max": INF, "mag_update_hz": 4.0, "cov_every": 3},
])
def test_numba_matches_reference_synthetic(overrides: dict) -> None:
    rec = rotating_log(20.0, seed=1)
    params = FilterParams()
    c = cf(**overrides)
    inp = prepare(rec, params, synthetic_detections(rec))
    fast = run_numba(inp, params, c)
    ref = run_python(inp, params, c)
    assert fast.counts == ref.counts
    assert ref.counts["accel"] > 0 and ref.counts["mag"] > 0 and ref.counts["pos"] > 0
    np.testing.assert_array_equal(fast.t_ns, ref.t_ns)
    np.testing.assert_array_equal(fast.flags, ref.flags)
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.sig, ref.sig, rtol=0, atol=1e-9)
    assert fast.nis_sum.keys() == ref.nis_sum.keys()
    for k, v in ref.nis_sum.items():
        assert fast.nis_sum[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    # the running innovation sums of every output epoch (the health column's input), including Σ α
    assert fast.cum is not None and ref.cum is not None
    assert fast.cum.shape == ref.cum.shape == (len(ref.t_ns), len(CUM_COLUMNS))
    np.testing.assert_allclose(fast.cum, ref.cum, rtol=1e-9, atol=1e-9)
    assert ref.cum[-1, CUM_COLUMNS.index("alpha_mag")] >= ref.counts["mag"] * 0.05  # α summed (>= its 0.1-ish floor)
    assert fast.bias_drive == pytest.approx(ref.bias_drive, rel=1e-9)
    assert np.isnan(fast.whiteness) == np.isnan(ref.whiteness)
    if not np.isnan(ref.whiteness):
        assert fast.whiteness == pytest.approx(ref.whiteness, rel=1e-9, abs=1e-12)
    if ref.whiteness > 0:
        assert ref.bias_drive != c.gyro_bias_drive  # the drive moved with the whiteness
    if c.mag_shrink_white_max == INF and c.mag_shrink_min_fill < 100:
        assert ref.bias_drive == pytest.approx(c.gyro_bias_drive_white)  # no gate: w = 1 → drive_white
    assert fast.x.shape[1] == 28 and fast.sig.shape[1] == 27
    assert np.abs(fast.x[-1, 22:28]).max() > 0  # the misalignment states were updated


def clipped_inputs(seed: int, params: FilterParams) -> FilterInputs:
    """The prepared 20-s rotating log (``seed``) with the synthetic detections and clipped accelerometer samples:
    a sustained block (samples 500–800) and sporadic ones (1 in 40 over 1500–2600: 2.5 % < 5 %)."""
    rec = rotating_log(20.0, seed=seed)
    inp = prepare(rec, params, synthetic_detections(rec))
    sat = np.zeros(len(inp.accel_saturated), bool)
    sat[500:800] = True
    sat[1500:2600:40] = True
    return dataclasses.replace(inp, accel_saturated=sat)


@pytest.mark.parametrize("min_fraction", [0.05, 0.0])
def test_numba_matches_reference_with_clipped_accelerometer(min_fraction: float) -> None:
    """Clipped accelerometer stretches (FilterParams.accel_sat_vel_noise / accel_sat_min_fraction): a sustained
    block and sporadic clipped samples (1 in 40 = 2.5 % < 5 %). Both paths add the same velocity variance (to
    1e-9), and it is really added in the sustained block (velocity σ larger than without the noise)."""
    params = FilterParams()
    c = cf(sat_vel_noise=5.0, accel_sat_min_fraction=min_fraction)
    inp = clipped_inputs(2, params)
    fast = run_numba(inp, params, c)
    ref = run_python(inp, params, c)
    assert fast.counts == ref.counts
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.sig, ref.sig, rtol=0, atol=1e-9)
    off = run_numba(inp, params, c._replace(sat_vel_noise=0.0))
    k = np.searchsorted(fast.t_ns, inp.t_accel_ns[790])
    assert fast.sig[k, 3:6].min() > 1.5 * off.sig[k, 3:6].max(), (fast.sig[k, 3:6], off.sig[k, 3:6])


def test_sporadic_clipping_adds_no_velocity_noise() -> None:
    """Sporadic clipped samples (2.5 % of every 2 s, below ACCEL_SAT_MIN_FRACTION 0.05) leave the filter exactly
    as without the noise; with a minimum fraction 0 (every clipped sample) they change it."""
    rec = rotating_log(20.0, seed=2)
    params = FilterParams()
    inp = prepare(rec, params, synthetic_detections(rec))
    sat = np.zeros(len(inp.accel_saturated), bool)
    sat[300:3000:40] = True
    inp = dataclasses.replace(inp, accel_saturated=sat)
    on = run_numba(inp, params)
    off = run_numba(inp, params, cf(sat_vel_noise=0.0))
    every = run_numba(inp, params, cf(accel_sat_min_fraction=0.0))
    np.testing.assert_array_equal(on.sig, off.sig)
    np.testing.assert_array_equal(on.x, off.x)
    assert np.abs(every.sig[:, 3:6] - off.sig[:, 3:6]).max() > 0.1


def test_sustained_clipping_rule_against_brute_force() -> None:
    """filter.model.sustained_clipping (vectorised, used by the numba path) against a direct count over
    (t_k − window, t_k] on irregular timestamps, and the streaming EKF's own rule on the same samples."""
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.integers(3_000_000, 7_000_000, 3000)).astype(np.int64)
    sat = rng.random(3000) < np.where(np.arange(3000) % 1000 < 400, 0.2, 0.01)
    got = sustained_clipping(t, sat, 0.5, 0.05)
    want = np.array([sat[k] and sat[(t > t[k] - 500_000_000) & (t <= t[k])].sum()
                     >= 0.05 * ((t > t[k] - 500_000_000) & (t <= t[k])).sum() for k in range(len(t))])
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() < sat.sum()  # both kinds present
    ekf = GyroCalibrationEKF(FilterParams(), int(t[0]),
                             coeffs=cf(accel_sat_min_fraction=0.05, accel_sat_window_s=0.5))
    stream = np.array([ekf._sustained_clipping(int(tk), bool(sk)) for tk, sk in zip(t, sat)])
    np.testing.assert_array_equal(stream, want)
    assert not sustained_clipping(t, sat, 0.5, 1.0)[~sat].any()


def test_numba_matches_reference_on_simulated_walk() -> None:
    from imu import sim

    rec = sim.simulate_scenario("pocket-indoor", seed=2)
    rec = rec.slice(rec.t0_ns, rec.t0_ns + 15_000_000_000)
    params = FilterParams()
    inp = prepare(rec, params)  # the real causal detectors, fitted hard iron, time offsets
    fast = run_numba(inp, params)
    ref = run_python(inp, params)
    assert fast.counts == ref.counts
    np.testing.assert_array_equal(fast.flags, ref.flags)
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.sig, ref.sig, rtol=0, atol=1e-9)



def stream(ekf: GyroCalibrationEKF, inp: FilterInputs) -> KernelOutput:
    """Feed the prepared events to the streaming class one sample at a time (flags given) and take its snapshots
    at the batch loop's output epochs (every 1/output_hz s from the first sample after start-up)."""
    period = 1.0 / ekf.c.output_hz
    next_out = float("nan")
    ts, xs, ss, fs = [], [], [], []
    for k, i in zip(inp.kind.tolist(), inp.index.tolist()):
        if k == 0:
            ekf.step(Sample("gyro", int(inp.t_gyro_ns[i]), inp.gyro[i], flag=int(inp.quasi_static[i])))
            t = inp.t_gyro[i]
            if ekf.initialised:
                next_out = t if np.isnan(next_out) else next_out
                if t >= next_out:
                    snap = ekf.snapshot()
                    assert snap.t_ns == inp.t_gyro_ns[i]
                    sig = np.sqrt(np.diag(snap.P))
                    sig[9:12] = snap.sigma_g
                    ts.append(snap.t_ns)
                    xs.append(snap.x)
                    ss.append(sig)
                    fs.append(snap.flags)
                    while next_out <= t:
                        next_out += period
        elif k == 1:
            ekf.step(Sample("accel", int(inp.t_accel_ns[i]), inp.accel[i], saturated=bool(inp.accel_saturated[i])))
        else:
            ekf.step(Sample("mag", int(inp.t_mag_ns[i]), inp.mag[i], flag=int(inp.qsmf_id[i])))
    return KernelOutput(np.array(ts), np.array(xs), np.array(ss), np.array(fs), ekf.counts, ekf.nis_sum,
                        ekf.bias_drive, ekf.whiteness, ekf.sigma_factor)


@pytest.mark.parametrize("overrides", [
    {},
    {"cov_every": 3, "accel_window_s": 0.45, "mag_capture_samples": 2, "sat_vel_noise": 5.0},
    {"mag_nis_window": 8, "mag_shrink_window": 20, "mag_shrink_min_fill": 20, "sigma_corr_block": 4,
     "mag_shrink_white_max": INF, "mag_update_hz": 4.0, "cov_every": 3},
])
def test_streaming_class_is_the_batch_loop(overrides: dict) -> None:
    """The streaming class fed the prepared samples one by one (with the detectors' flags, clipped accelerometer
    samples) calls the batch loop's compiled event functions: the same epochs, states, sigmas, flags, counts and
    NIS sums, bit for bit; its rates and gravity as given."""
    params = FilterParams()
    c = cf(**overrides)
    inp = clipped_inputs(1, params)
    batch = run_numba(inp, params, c)
    ekf = GyroCalibrationEKF(params, inp.t0_ns, gravity=inp.gravity, gyro_rate_hz=inp.gyro_rate_hz, coeffs=c)
    s = stream(ekf, inp)
    assert s.counts == batch.counts and batch.counts["accel"] > 0 and batch.counts["mag"] > 0
    assert batch.counts["zero_rate"] + batch.counts["gate_rejected"] > 0  # the quasi-static stretch acted
    np.testing.assert_array_equal(s.t_ns, batch.t_ns)
    np.testing.assert_array_equal(s.flags, batch.flags)
    np.testing.assert_array_equal(s.x, batch.x)
    np.testing.assert_array_equal(s.sig, batch.sig)
    assert s.nis_sum == batch.nis_sum
    assert (s.bias_drive, s.sigma_factor) == (batch.bias_drive, batch.sigma_factor)
    assert np.isnan(s.whiteness) == np.isnan(batch.whiteness)
    assert ekf.alpha_sum["mag"] == pytest.approx(batch.cum[-1, CUM_COLUMNS.index("alpha_mag")], rel=0, abs=0)
    assert ekf.x.shape == (28,) and ekf.P.shape == (27, 27) and ekf.ne == 27


def test_streaming_class_measures_its_rates() -> None:
    """Without given rates the streaming class measures them from the samples: its zero-rate noise uses the gyro
    rate over the start-up window, so on a log at 107.5 Hz it equals a run given that rate (and differs from
    one given 200 Hz), and its own detectors start at the second sample."""
    rec = rotating_log(8.0, rate_hz=107.5, seed=3, amp_rad=(0.0, 0.0, 0.0))  # still: the zero-rate updates pass
    params = FilterParams()
    qs = np.zeros(len(rec.gyro), bool)
    qs[200:700] = True
    inp = prepare(rec, params, Detections(qs, np.zeros(len(rec.mag), np.int64)))
    runs = {}
    for rate in (None, 107.5, 200.0):
        ekf = GyroCalibrationEKF(params, inp.t0_ns, gravity=inp.gravity, gyro_rate_hz=rate)
        runs[rate] = stream(ekf, inp)
        assert runs[rate].counts["zero_rate"] > 0
    # the measured rate is the mean spacing of ns-rounded stamps: 107.5 Hz to ~1e-7
    np.testing.assert_allclose(runs[None].sig, runs[107.5].sig, rtol=1e-6, atol=0)
    assert np.abs(runs[200.0].sig[:, 9:12] - runs[107.5].sig[:, 9:12]).max() > 1e-6
    with pytest.raises(FilterError, match=r"sample rate 0\.0 Hz"):
        GyroCalibrationEKF(params, 0, gyro_rate_hz=0.0)


def test_streaming_class_with_its_own_detectors_runs() -> None:
    """Sample by sample with its own causal detectors, 6 s of the rotating log (true bias ±0.05 rad/s): it
    initialises, applies accelerometer and magnetometer updates, and its bias sigma falls from the 5 deg/s prior
    to below 1 deg/s on every axis (measured 0.67 / 0.43 / 0.83) with the bias within 2 sigma of the truth
    (measured errors -0.19 / -0.05 / +0.05 deg/s, at most 0.3 sigma)."""
    rec = rotating_log(6.0, seed=5)
    ekf = GyroCalibrationEKF(FilterParams(), rec.t0_ns)
    assert rec.mag is not None
    events = sorted([(int(t), 0, k) for k, t in enumerate(rec.gyro.t_ns)]
                    + [(int(t), 1, k) for k, t in enumerate(rec.accel.t_ns)]
                    + [(int(t), 2, k) for k, t in enumerate(rec.mag.t_ns)])
    for t, kind, k in events:
        if kind == 0:
            ekf.step(Sample("gyro", t, rec.gyro.values[k]))
        elif kind == 1:
            ekf.step(Sample("accel", t, rec.accel.values[k]))
        else:
            ekf.step(Sample("mag", t, rec.mag.values[k]))
    assert ekf.initialised and ekf.counts["accel"] >= 3 and ekf.counts["mag"] >= 20  # measured 4 and 29
    sigma_deg_s = np.degrees(ekf.sigma_g)
    err_deg_s = np.degrees(ekf.bias_g - np.array([0.05, -0.05, 0.05]))
    assert np.all(sigma_deg_s < 1.0), sigma_deg_s
    assert np.all(np.abs(err_deg_s) < 2.0 * sigma_deg_s), (err_deg_s, sigma_deg_s)


def test_time_order_is_enforced() -> None:
    ekf = GyroCalibrationEKF(FilterParams(), 0)
    ekf.step_gyro(10_000_000, np.zeros(3), False)
    with pytest.raises(FilterError, match="time order"):
        ekf.step_gyro(5_000_000, np.zeros(3), False)


@pytest.mark.parametrize("bias", [0.0, 0.05])
def test_initial_attitude_is_level_from_gravity(bias: float) -> None:
    rec = rotating_log(2.0, seed=6, amp_rad=(0.0, 0.0, 0.0), bias_g=(bias, -bias, bias))
    params = dataclasses.replace(FilterParams(), use_mag=False)
    inp = prepare(rec, params, synthetic_detections(rec))
    out = run_python(inp, params)
    q = out.x[0, 6:10]
    R = quat_to_dcm(q)
    tilt = np.arccos(np.clip(R[2, 2], -1, 1))  # angle between body z (lying flat) and up
    # the start-up window integrates the gyro with its bias unknown: about bias * INIT_S / 2 of tilt, plus the
    # accelerometer bias (0.06 m/s^2 here, ~0.35 deg); P0 must cover it
    assert tilt < np.hypot(bias, 0.05) * INIT_S / 2 * 1.5 + np.radians(0.4)
    assert tilt < 3 * ATT_SIGMA0_RAD
    assert q[0] > 0 and np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)


def split_detections(rec, period_s: float = 3.0, gap_s: float = 0.3) -> Detections:
    """QSMF periods of ``period_s`` separated by ``gap_s`` gaps in one uniform field (a forced false split, as
    the causal detector makes on the real walks); no quasi-static or accelerometer flags."""
    t = (rec.mag.t_ns - rec.mag.t_ns[0]) * 1e-9
    k = np.floor(t / period_s).astype(np.int64)
    pid = np.where(t - k * period_s < period_s - gap_s, k, -1)
    return Detections(np.zeros(len(rec.gyro), bool), pid)


def test_join_of_falsely_split_periods_keeps_one_clone() -> None:
    """The period join on a 60 s walk in one uniform field split every 3 s: every split after the
    first capture is joined (one clone for the whole walk), the bias information grows with the longer relative
    span (σ_z −25 % or more) and the bias error over three seeds drops; a real change of the field (the reading
    ×1.4 from 30 s on: ~19 µT in magnitude) is not joined; numba and numpy agree to 1e-9 with joins."""
    truth = np.array([0.01, -0.01, 0.01])
    err: dict[bool, list[np.ndarray]] = {False: [], True: []}
    for seed in (0, 1, 2):
        rec = rotating_log(60.0, seed=seed, bias_g=tuple(truth))
        det = split_detections(rec)
        n_splits = len(np.unique(det.qsmf_id[det.qsmf_id >= 0])) - 1
        out = {}
        p = FilterParams()
        for join in (False, True):
            # no join: a gap that is never short enough
            out[join] = run_numba(prepare(rec, p, det), p, cf() if join else cf(mag_join_gap_s=-1.0))
            err[join].append(np.abs(out[join].x[-1, 10:13] - truth))
        assert out[False].counts["mag_joins"] == 0
        assert out[True].counts["mag_joins"] == n_splits
        assert out[True].sig[-1, 11] < 0.75 * out[False].sig[-1, 11]
    e_off, e_on = np.degrees(np.mean(err[False])), np.degrees(np.mean(err[True]))
    assert e_on < 0.7 * e_off, (e_on, e_off)
    rec = rotating_log(60.0, seed=0, bias_g=tuple(truth))
    assert rec.mag is not None
    t = (rec.mag.t_ns - rec.mag.t_ns[0]) * 1e-9
    mag = rec.mag.values.copy()
    mag[t >= 29.9] *= 1.4
    rec2 = dataclasses.replace(rec, mag=dataclasses.replace(rec.mag, values=mag))
    # the vector/magnitude rule alone: the |m| spread gate (MAG_JOIN_SPREAD_MAX_UT) would also hold off the joins
    # for a few time constants after the step (tested below); no hard iron removed
    rec2 = no_hard_iron(rec2)
    c = cf(mag_join_spread_max_uT=INF)
    det = split_detections(rec2)
    n_splits = len(np.unique(det.qsmf_id[det.qsmf_id >= 0])) - 1
    assert run_numba(prepare(rec2, p, det), p, c).counts["mag_joins"] == n_splits - 1
    short = rotating_log(16.0, seed=1, bias_g=tuple(truth))
    inp = prepare(short, p, split_detections(short))
    fast, ref = run_numba(inp, p, c), run_python(inp, p, c)
    assert fast.counts == ref.counts and ref.counts["mag_joins"] >= 3
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.sig, ref.sig, rtol=0, atol=1e-9)


def test_join_spread_gate_blocks_joins_in_a_disturbed_field() -> None:
    """The |m| spread gate of the period join (MAG_JOIN_SPREAD_MAX_UT): the 60 s split walk of the join test, with
    0.2-s bursts of +40 µT
    along the field inside every gap (a magnetically disturbed place; outside the periods, so no capture or update
    sees them). Without the gate every split is joined; with it (the default 6 µT / 5 s) none after the first burst
    is; on the clean walk the gate changes nothing (bit-identical); numba and numpy agree to 1e-9 with the gate."""
    rec = no_hard_iron(rotating_log(60.0, seed=0, bias_g=(0.01, -0.01, 0.01)))
    det = split_detections(rec)
    n_splits = len(np.unique(det.qsmf_id[det.qsmf_id >= 0])) - 1
    dist = with_gap_bursts(rec, det)
    p = FilterParams()
    gate, off = cf(), cf(mag_join_spread_max_uT=INF)
    assert gate.mag_join_spread_max_uT == 6.0 and gate.mag_join_spread_tau_s == 5.0
    assert run_numba(prepare(dist, p, det), p, off).counts["mag_joins"] == n_splits
    assert run_numba(prepare(dist, p, det), p, gate).counts["mag_joins"] <= 1
    a, b = run_numba(prepare(rec, p, det), p, gate), run_numba(prepare(rec, p, det), p, off)
    assert a.counts["mag_joins"] == n_splits
    np.testing.assert_array_equal(a.x, b.x)
    short = no_hard_iron(rotating_log(16.0, seed=1, bias_g=(0.01, -0.01, 0.01)))
    sdet = split_detections(short)
    inp = prepare(with_gap_bursts(short, sdet, every=2), p, sdet)
    fast, ref = run_numba(inp, p, gate), run_python(inp, p, gate)
    assert fast.counts == ref.counts
    assert 1 <= ref.counts["mag_joins"] < len(np.unique(sdet.qsmf_id[sdet.qsmf_id >= 0])) - 1  # the gate acts
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.sig, ref.sig, rtol=0, atol=1e-9)


def no_hard_iron(rec):
    """``rec`` with a zero device hard-iron estimate in its metadata: the filter removes none."""
    return dataclasses.replace(rec, meta=dataclasses.replace(rec.meta, extra={**rec.meta.extra,
                                                                             "hard_iron_uT": [0.0, 0.0, 0.0]}))


def with_gap_bursts(rec, det: Detections, every: int = 1):
    """``rec`` with 0.2-s bursts of +40 µT along the field in every ``every``-th 0.3-s gap of ``det``'s periods."""
    assert rec.mag is not None
    t = (rec.mag.t_ns - rec.mag.t_ns[0]) * 1e-9
    k = np.floor(t / 3.0).astype(np.int64)
    burst = (det.qsmf_id < 0) & (np.mod(t, 3.0) >= 2.75) & (np.mod(t, 3.0) < 2.95) & (k % every == every - 1)
    assert burst.sum() > 10
    mag = rec.mag.values.copy()
    mag[burst] += 40.0 * mag[burst] / np.linalg.norm(mag[burst], axis=1, keepdims=True)
    return dataclasses.replace(rec, mag=dataclasses.replace(rec.mag, values=mag))


def test_spread_ok() -> None:
    """The spread rule (filter.kernel_adapt._spread_ok): start-up-corrected EW SD of |m| below the limit; no join
    at age 0; inf = no test."""
    assert _spread_ok(1e6, 0.0, 5.0, INF)
    assert not _spread_ok(0.0, 0.0, 5.0, 6.0)  # nothing measured yet
    c = 1.0 - np.exp(-1.0)
    assert _spread_ok(4.0, 5.0, 5.0, 2.01 / np.sqrt(c))  # SD 2 / √c after one time constant
    assert not _spread_ok(4.0, 5.0, 5.0, 1.99 / np.sqrt(c))
    assert _spread_ok(4.0, 1e3, 5.0, 2.01) and not _spread_ok(4.0, 1e3, 5.0, 1.99)  # long: the EW SD


def test_join_field() -> None:
    """The join test (filter.kernel_adapt._join_field): vector and magnitude within max(tol, k √mean ν²), capped
    at tol_max (never below tol)."""
    m = np.array([0.0, 22.0, -42.0])
    dx = np.array([1.0, 0.0, 0.0])
    assert _join_field(m + 2 * dx, m, 3.0, 2.0, 0.0, INF)
    assert not _join_field(m + 4 * dx, m, 3.0, 2.0, 0.0, INF)
    assert _join_field(m + 4 * dx, m, 3.0, 2.0, 2.5**2, INF)  # tolerance 5 µT from the scatter
    assert not _join_field(m + 4 * dx, m, 3.0, 2.0, 2.5**2, 3.5)  # capped
    assert _join_field(m + 2 * dx, m, 3.0, 2.0, 0.0, 1.0)  # the cap never goes below tol_uT
    assert not _join_field(m * 1.2, m, 3.0, 2.0, 2.5**2, INF)  # magnitude 9.5 µT apart


# --- the structured propagation and the sparse update sums (F14: bit-identical speed-ups) -------------------
@pytest.mark.parametrize("ne, ntot, decays, clipped", [
    (27, 34, False, False), (27, 34, True, True), (27, 27, False, True), (27, 30, True, False),
    (21, 21, False, False), (21, 28, True, True), (21, 24, False, True),
])
def test_propagate_is_the_plain_two_pass_form_bit_for_bit(ne: int, ntot: int, decays: bool, clipped: bool) -> None:
    """kernel._propagate (rows 0..8 formed, the diagonal rows' block done in place, no full transpose) gives
    exactly the numbers of the plain Φ P Φᵀ form kernel._propagate_rows, over repeated steps."""
    from filter.kernel_linalg import _propagate, _propagate_rows

    rng = np.random.default_rng(ne * 100 + ntot + 7 * decays + clipped)
    L = rng.normal(size=(ntot, ntot))
    P0 = 1e-3 * (L @ L.T)
    P0 = 0.5 * (P0 + P0.T)  # exactly symmetric, as every write of the kernel's P is
    tau_inv = np.zeros(ntot)
    if decays:
        tau_inv[9:ne] = rng.uniform(0.0, 0.05, ne - 9) * (rng.uniform(size=ne - 9) < 0.6)
    qd = rng.uniform(0.0, 1e-6, ntot)
    Pa, Pb = P0.copy(), P0.copy()
    for _ in range(5):
        acc = 1e-2 * rng.normal(size=(6, 3, 3))
        acc[0, 0, 0] = 0.04
        acc[0, 0, 2] = 1e-4 if clipped else 0.0
        accm = 1e-3 * rng.normal(size=(3, 6 if ne == 27 else 0))
        acc_a, accm_a, acc_b, accm_b = acc.copy(), accm.copy(), acc.copy(), accm.copy()
        _propagate_rows(Pa, acc_a, accm_a, tau_inv, qd, np.zeros((ne, ne)), np.zeros((ne, ne)))
        _propagate(Pb, acc_b, accm_b, tau_inv, qd, np.zeros((ne, ne)), np.zeros((ne, ne)))
        assert np.array_equal(Pa, Pb)
        assert not acc_b.any() and not accm_b.any()  # the accumulators are reset
    assert np.array_equal(Pb, Pb.T)
    assert not np.array_equal(Pb, P0)


def test_nonzero_runs_cover_exactly_the_nonzero_columns() -> None:
    from filter.kernel_linalg import _nonzero_runs

    rng = np.random.default_rng(5)
    for ne in (21, 34):
        for density in (0.0, 0.2, 0.6, 1.0):
            H = rng.normal(size=(3, ne)) * (rng.uniform(size=(3, ne)) < density)
            H[0, -1] = 1.0  # a run that reaches the last column
            for m in (1, 2, 3):
                run = np.full((3, ne + 1), -1, np.int64)
                nrun = _nonzero_runs(H, m, ne, run)
                for k in range(m):
                    assert nrun[k] % 2 == 0
                    cols = [j for r in range(0, nrun[k], 2) for j in range(run[k, r], run[k, r + 1])]
                    assert cols == np.flatnonzero(H[k]).tolist()


def test_kernel_inputs_reach_numba_as_one_type_whatever_the_caller_made() -> None:
    """:func:`filter.kernel._readonly`: a read-only C-contiguous view of the kernel's dtype, so writable, strided
    or int32 inputs do not compile another specialisation; no copy when the array already is one."""
    from filter.kernel import _readonly

    a = np.arange(12, dtype=np.int32).reshape(4, 3)[:, :2]  # strided, int32, writable
    v = _readonly(a, np.int64)
    assert v.dtype == np.int64 and v.flags.c_contiguous and not v.flags.writeable
    np.testing.assert_array_equal(v, a)
    assert a.flags.writeable  # the caller's array is untouched
    b = np.zeros((5, 3))
    w = _readonly(b, np.float64)
    assert np.shares_memory(w, b) and not w.flags.writeable and b.flags.writeable
