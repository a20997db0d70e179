"""Simulated sensors against their own truth: noise density, bias, rest specific force, mag model, clipping."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp
from sim_helpers import allan_deviation

from imu.columns import END_NS, START_NS
from imu.rotations import quat_to_dcm
from imu.sim import MODES, get_profile, get_scenario, simulate, simulate_scenario
from imu.sim.profiles import DEG


@pytest.fixture(scope="module")
def handheld():
    return simulate_scenario("handheld-outdoor", seed=11, duration_s=300.0)


def _gyro_residual(rec):
    M = np.array(rec.meta.extra["gyro_misalignment"]).reshape(3, 3)
    s = rec.truth.gyro_scale
    return rec.gyro.values - (rec.truth.rate.values @ M.T) * (1 + s) - rec.truth.gyro_bias.values


def test_gyro_residual_has_the_configured_noise_density(handheld) -> None:
    rec = handheld
    nd = get_profile("phone").sensor.gyro_noise_density
    res = _gyro_residual(rec)
    adev = allan_deviation(res, rec.gyro.rate_hz, 1.0)
    np.testing.assert_allclose(adev, nd, rtol=0.10)
    # and the residual really is noise: zero mean, no structure left from the motion
    assert np.all(np.abs(res.mean(axis=0)) < 5 * nd / np.sqrt(rec.duration_s))


def test_gyro_bias_truth_and_protocol_extra_bias(handheld) -> None:
    rec = handheld
    prof = get_profile("phone")
    extra = np.array([3.0, -3.0, 3.0]) * DEG
    b = rec.truth.gyro_bias.values
    b0 = b[0] - extra
    assert np.all(np.abs(b0) <= prof.sensor.gyro_bias_max_rad_s + 1e-12)
    drift = np.abs(b - b[0]).max(axis=0)
    assert np.all(drift > 0) and np.all(drift < 0.1 * DEG)  # random walk + temperature: small, nonzero
    s = rec.truth.gyro_scale
    assert np.all((np.abs(s) >= 0.01) & (np.abs(s) <= 0.03))
    # the still period at the end: gyro average = bias (what the paper uses as its reference)
    qs = rec.truth.intervals["quasi_static"]
    assert len(qs) == 1 and abs((qs[END_NS][0] - qs[START_NS][0]) * 1e-9 - 10.0) < 0.01
    still = rec.gyro.slice(int(qs[START_NS][0]), int(qs[END_NS][0]))
    assert np.all(rec.truth.rate.slice(int(qs[START_NS][0]), int(qs[END_NS][0])).values == 0.0)
    mean_b = rec.truth.gyro_bias.slice(int(qs[START_NS][0]), int(qs[END_NS][0])).values.mean(axis=0)
    np.testing.assert_allclose(still.values.mean(axis=0), mean_b, atol=5 * prof.sensor.gyro_noise_density / np.sqrt(10))
    # quantised to the LSB
    q = rec.gyro.values / prof.gyro_lsb
    np.testing.assert_allclose(q, np.round(q), atol=1e-6)


def test_accelerometer_at_rest_reads_g() -> None:
    rec = simulate_scenario("pocket-indoor+ideal", seed=2, duration_s=40.0)
    qs = rec.truth.intervals["quasi_static"]
    a = rec.accel.slice(int(qs[START_NS][0]), int(qs[END_NS][0]))
    np.testing.assert_allclose(np.linalg.norm(a.values, axis=1), 9.80665, atol=1e-9)
    R = quat_to_dcm(rec.truth.attitude.slice(int(qs[START_NS][0]), int(qs[END_NS][0])).values)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, a.values), np.tile([0, 0, 9.80665], (len(a), 1)),
                               atol=1e-9)
    # a real device at rest: |f − b_a| within its scale errors of g
    rec2 = simulate_scenario("pocket-indoor", seed=2, duration_s=40.0)
    qs2 = rec2.truth.intervals["quasi_static"]
    sl = slice(*np.searchsorted(rec2.accel.t_ns, [qs2[START_NS][0], qs2[END_NS][0]]))
    f = rec2.accel.values[sl] - rec2.truth.accel_bias.values[sl]
    assert abs(np.linalg.norm(f, axis=1).mean() - 9.80665) < 0.012 * 9.80665


def test_gyro_rms_ranks_as_the_paper_figure_2() -> None:
    """Dangling and pocket give the strongest rotation rates (paper Fig. 2)."""
    rms = {}
    for mode in MODES:
        rec = simulate_scenario(f"{mode}-outdoor", seed=3, duration_s=40.0, rate_hz=100.0)
        walk = rec.gyro.values[: (25 * 100)]
        rms[mode] = float(np.sqrt(np.mean(np.sum((walk - walk.mean(axis=0)) ** 2, axis=1))))
    ranked = sorted(rms, key=rms.get, reverse=True)
    assert set(ranked[:2]) == {"dangling", "pocket"}, rms
    assert min(rms.values()) > 0.1  # every mode moves (rad/s)


def _mag_world(rec, lag_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Mag stamps and R_nb(t − lag) m̃ (the field in n), attitude slerped from truth."""
    q = rec.truth.attitude.values
    rot = Rotation.from_quat(np.column_stack([q[:, 1:], q[:, :1]]))
    tg = rec.seconds(rec.truth.attitude.t_ns)
    tm = rec.seconds(rec.mag.t_ns) - lag_s
    ok = (tm > tg[0]) & (tm < tg[-1])
    R = Slerp(tg, rot)(tm[ok]).as_matrix()
    return rec.mag.t_ns[ok], np.einsum("nij,nj->ni", R, rec.mag.values[ok])


def test_indoor_field_is_constant_in_qsmf_periods_and_changes_between_them() -> None:
    rec = simulate_scenario("handheld-indoor", seed=8, duration_s=120.0)
    t, m_n = _mag_world(rec, 0.0)
    iv = rec.truth.intervals
    assert len(iv["qsmf"]) >= 3 and len(iv["field_transition"]) >= 2
    means = []
    for a, b in zip(iv["qsmf"][START_NS], iv["qsmf"][END_NS]):
        sel = (t >= a) & (t < b)
        if sel.sum() < 50:
            continue
        assert np.abs(m_n[sel] - m_n[sel].mean(axis=0)).max() < 3.0  # µT: noise + quantisation + slerp only
        means.append(m_n[sel].mean(axis=0))
    jumps = [np.linalg.norm(m2 - m1) for m1, m2 in itertools.pairwise(means)]
    assert min(jumps) > 3.0  # consecutive QSMF periods have different fields
    # no QSMF period overlaps a transition
    for a, b in zip(iv["field_transition"][START_NS], iv["field_transition"][END_NS]):
        q = iv["qsmf"]
        assert not ((q[START_NS] < b) & (q[END_NS] > a)).any()


def test_outdoor_field_constant_and_mag_lag() -> None:
    rec = simulate_scenario("dangling-outdoor+lag", seed=9, duration_s=40.0)
    assert rec.meta.extra["mag_lag_s"] == pytest.approx(0.028)
    field = np.array(rec.meta.extra["field_n_uT"])
    _, m_lagged = _mag_world(rec, 0.028)
    _, m_naive = _mag_world(rec, 0.0)
    err_lag = np.sqrt(np.mean((m_lagged - field) ** 2))
    err_naive = np.sqrt(np.mean((m_naive - field) ** 2))
    assert err_lag < 1.0  # µT: noise and quantisation only
    assert err_naive > 2 * err_lag  # the stamps really lag the true sampling by 28 ms
    assert len(rec.truth.intervals["qsmf"]) == 1 and len(rec.truth.intervals["field_transition"]) == 0


def test_accelerometer_clipping_is_flagged() -> None:
    clip = simulate_scenario("dangling-outdoor+clip", seed=1, duration_s=30.0)
    assert clip.meta.accel_range_m_s2 == pytest.approx(19.553)
    assert np.all(np.abs(clip.accel.values) <= 19.553)
    # a tighter range so that the swinging arm clips often
    sc = dataclasses.replace(get_scenario("dangling-outdoor"), accel_range_m_s2=12.0)
    rec = simulate(sc, seed=1, duration_s=30.0)
    free = simulate(get_scenario("dangling-outdoor"), seed=1, duration_s=30.0)
    sat = rec.accel.saturated
    assert sat is not None and 0.005 < sat.mean() < 0.5
    np.testing.assert_array_equal(sat, (np.abs(free.accel.values) >= 12.0).any(axis=1))
    assert np.all(np.abs(rec.accel.values[sat]).max(axis=1) == 12.0)
    np.testing.assert_array_equal(rec.accel.values[~sat], free.accel.values[~sat])
    assert free.accel.n_saturated == 0


def test_nexus5_noise_matches_the_real_static_recordings(tyrex_dir) -> None:
    """Profile 'nexus5' vs calib_gyr_Nexus5_d1 (phone lying still 21 s): per-sample gyro std and Allan
    deviation at 1 s within 25 % (the real 20 s estimate is itself uncertain by ~15 %)."""
    g = np.loadtxt(tyrex_dir / "android" / "calib_gyr_Nexus5_d1" / "gyroscope.txt.gz")
    t = g[:, 0]
    still = g[(t > t[0] + 0.5) & (t < t[-1] - 0.5), 1:4]
    real_std = still.std(axis=0).mean()
    real_adev = allan_deviation(still - still.mean(axis=0), 198.59, 1.0).mean()
    rec = simulate_scenario("handheld-indoor+nexus5", seed=4, duration_s=120.0)
    res = _gyro_residual(rec)
    sim_std = (res - res.mean(axis=0)).std(axis=0).mean()
    sim_adev = allan_deviation(res, rec.gyro.rate_hz, 1.0).mean()
    assert abs(sim_std / real_std - 1) < 0.25, (sim_std, real_std)
    assert abs(sim_adev / real_adev - 1) < 0.25, (sim_adev, real_adev)
    assert abs(sim_adev / get_profile("nexus5").sensor.gyro_noise_density - 1) < 0.10


def test_residual_hard_iron_is_constant_in_the_body_frame() -> None:
    rec = simulate_scenario("phoning-outdoor+hardiron", seed=5, duration_s=20.0)
    h = np.array(rec.meta.extra["true_hard_iron_uT"])
    assert 0.5 < np.abs(h).max() <= 5.0
    field = np.array(rec.meta.extra["field_n_uT"])
    q = rec.truth.attitude.values
    rot = Rotation.from_quat(np.column_stack([q[:, 1:], q[:, :1]]))
    tg, tm = rec.seconds(rec.truth.attitude.t_ns), rec.seconds(rec.mag.t_ns)
    ok = (tm > tg[0]) & (tm < tg[-1])
    expected_b = Slerp(tg, rot)(tm[ok]).inv().apply(field)
    resid = rec.mag.values[ok] - expected_b
    np.testing.assert_allclose(resid.mean(axis=0), h, atol=0.1)  # µT: noise averages out
    assert resid.std(axis=0).max() < 1.0
