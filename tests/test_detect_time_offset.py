"""Stream time offsets (magnetometer vs gyro) on real Nexus 5 walks and simulated logs; saturation intervals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_detect_support import NODIST, sim, tyrex, tyrex_seq

from imu import ImuError, Recording, Stream
from imu.columns import END_NS, START_NS
from imu.detect import TimeOffsets, apply_time_offsets, estimate_time_offsets, saturated_intervals


def test_nexus5_mag_lags_about_28_ms(tyrex_dir):
    lags = {}
    for motion in NODIST:
        off = estimate_time_offsets(tyrex(tyrex_seq(tyrex_dir, False, motion)))
        assert off.diagnostics["mag_reliable"], motion
        assert off.accel_ns == 0
        lags[motion] = off.mag_lag_ms
    # REAL-DATA-NOTES pitfall 1: ~28 ms on most walks (the prototype found it on 9 of 10)
    near = [m for m, v in lags.items() if abs(v - 28.0) <= 3.0]
    assert len(near) >= 6, lags
    assert all(20.0 <= v <= 38.0 for v in lags.values()), lags


@pytest.mark.parametrize("name, lag_ms", [("tyrex-pocket", 28.0), ("handheld-indoor", 0.0)])
def test_simulated_lag_recovered(name, lag_ms):
    rec = sim(name, 0)
    true_lag = 1e3 * float(rec.meta.extra.get("mag_lag_s", lag_ms * 1e-3))
    off = estimate_time_offsets(rec)
    assert off.diagnostics["mag_reliable"]
    assert abs(off.mag_lag_ms - true_lag) < 2.0


def test_known_shift_is_recovered():
    rec = sim("handheld-indoor", 0)
    base = estimate_time_offsets(rec)
    shifted = apply_time_offsets(rec, TimeOffsets(mag_ns=45_000_000))  # mag stamped 45 ms late
    off = estimate_time_offsets(shifted)
    assert abs((off.mag_ns - base.mag_ns) - (-45_000_000)) < 2_000_000
    # and applying the estimate puts it back
    back = apply_time_offsets(shifted, off)
    assert abs(estimate_time_offsets(back).mag_ns) < 2_000_000


def test_static_log_is_unreliable_and_zero(tyrex_dir):
    rec = tyrex(str(tyrex_dir / "android" / "calib_gyr_Nexus5_d1"))
    assert rec.mag is not None  # the calibration recording logs the magnetometer too
    off = estimate_time_offsets(rec)
    assert off.mag_ns == 0
    assert off.diagnostics["mag_reliable"] is False
    assert "unreliable" in off.diagnostics["mag"]


def _still_rec(n: int = 2000, with_mag: bool = False) -> Recording:
    t = np.arange(n, dtype=np.int64) * 5_000_000
    g = Stream("gyro", t, np.zeros((n, 3)))
    a = Stream("accel", t, np.tile([0.0, 0.0, 9.81], (n, 1)))
    mag = Stream("mag", t[::4], np.tile([20.0, 0.0, -40.0], (len(t[::4]), 1))) if with_mag else None
    return Recording(g, a, mag=mag)


def test_no_magnetometer_gives_zero_with_reason():
    off = estimate_time_offsets(_still_rec())
    assert (off.mag_ns, off.accel_ns) == (0, 0)
    assert "no magnetometer" in off.diagnostics["mag"]
    assert "not estimated" in off.diagnostics["accel"]


def test_apply_time_offsets_returns_a_new_recording():
    rec = _still_rec(with_mag=True)
    assert rec.mag is not None
    t_mag = rec.mag.t_ns.copy()
    t_acc = rec.accel.t_ns.copy()
    out = apply_time_offsets(rec, TimeOffsets(mag_ns=-28_000_000, accel_ns=7_000_000))
    assert out is not rec and out.mag is not None
    np.testing.assert_array_equal(out.mag.t_ns, t_mag - 28_000_000)
    np.testing.assert_array_equal(out.accel.t_ns, t_acc + 7_000_000)
    np.testing.assert_array_equal(out.gyro.t_ns, rec.gyro.t_ns)
    np.testing.assert_array_equal(rec.mag.t_ns, t_mag)  # input untouched
    assert len(out.repairs) == len(rec.repairs) + 2
    assert "-28.0 ms" in out.repairs[-2] and "+7.0 ms" in out.repairs[-1]
    assert apply_time_offsets(rec, TimeOffsets()) is rec  # nothing to do


def test_time_offsets_frozen_and_lag_sign():
    off = TimeOffsets(mag_ns=-28_000_000)
    assert off.mag_lag_ms == pytest.approx(28.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        off.mag_ns = 0  # type: ignore[misc]


def test_bad_arguments():
    rec = _still_rec()
    with pytest.raises(ImuError, match="max_offset_s"):
        estimate_time_offsets(rec, max_offset_s=0.0)
    with pytest.raises(ImuError, match="step_s"):
        estimate_time_offsets(rec, max_offset_s=0.1, step_s=0.5)


def test_saturated_intervals_pad_and_merge():
    n = 1000
    t = np.arange(n, dtype=np.int64) * 10_000_000  # 100 Hz
    sat = np.zeros(n, bool)
    sat[[100, 101, 102, 110, 500]] = True
    s = Stream("accel", t, np.zeros((n, 3)), saturated=sat)
    iv = saturated_intervals(s, pad_s=0.05)
    assert len(iv) == 2  # 100-110 merge through their padding, 500 alone
    assert iv[START_NS][0] == t[100] - 50_000_000 and iv[END_NS][0] == t[110] + 50_000_001
    assert list(iv["n_saturated"]) == [4, 1]
    assert len(saturated_intervals(Stream("accel", t, np.zeros((n, 3))), pad_s=0.1)) == 0
    with pytest.raises(ImuError, match="pad_s"):
        saturated_intervals(s, pad_s=-1.0)


# --- the compiled cost and the BLAS field fit against their numpy forms ------------------------------------
def _cost_inputs(rec: Recording, lag: int = 2) -> tuple:
    from imu.detect.field import block_indices, fit_field_model, integrate_gyro

    assert rec.mag is not None
    fit = fit_field_model(rec)
    q = integrate_gyro(rec.gyro.t_ns, rec.gyro.values, fit.gyro_bias_rad_s)
    sel = block_indices(rec.mag.t_ns.size - lag, 3000)
    sel = np.arange(rec.mag.t_ns.size - lag) if sel is None else sel
    return rec.gyro.t_ns, q, rec.mag.t_ns, rec.mag.values - fit.hard_iron_uT, lag, sel


@pytest.mark.parametrize("which", ["sim", "tyrex"])
def test_compiled_cost_is_the_numpy_cost(which, tyrex_dir):
    from imu.detect.time_offset import _CostAt, _pseudo_nav_cost

    if which == "sim":
        rec = sim("tyrex-pocket", 0)
    else:
        rec = tyrex(tyrex_seq(tyrex_dir, False, "Swinging"))
    tg, q, tm, u, lag, sel = _cost_inputs(rec)
    cost = _CostAt(tg, q, tm, u, lag, sel)
    for o_ns in (-100_000_000, -28_123_457, -1, 0, 3_000_001, 99_999_999):
        assert cost(o_ns) == _pseudo_nav_cost(tg, q, tm, u, o_ns, lag, sel)  # bit-identical
    far = int(tg[-1] - tg[0])  # the magnetometer shifted past the gyro: the same error
    with pytest.raises(ImuError, match="only 0 magnetometer samples overlap") as e_new:
        cost(far)
    with pytest.raises(ImuError) as e_old:
        _pseudo_nav_cost(tg, q, tm, u, far, lag, sel)
    assert str(e_new.value) == str(e_old.value)


def test_search_right_is_searchsorted():
    from imu.detect.time_offset import _search_right

    rng = np.random.default_rng(41)
    for n in (1, 2, 9, 500):
        t = np.cumsum(rng.integers(0, 3, n)).astype(np.int64)  # with repeated values
        for v in rng.integers(int(t[0]) - 3, int(t[-1]) + 4, 60):
            want = int(np.searchsorted(t, v, side="right"))
            for hint in (-5, 0, want - 20, want - 1, want, want + 1, want + 9, n, n + 3):
                assert _search_right(t, v, hint) == want


def test_field_fit_blas_sums_match_the_einsum_form():
    """_solve_irls forms its normal equations with BLAS products: the einsum form to rounding (1e-10)."""
    from imu.detect.field import _design, _mag_pairs, _solve_irls

    m, dm, w = _mag_pairs(sim("handheld-indoor", 0), 0)
    A = _design(m, w)
    y = dm + np.cross(w, m)
    wt = np.ones(m.shape[0])
    for _ in range(6):  # the pre-BLAS loop, verbatim
        Aw = A * np.sqrt(wt)[:, None, None]
        yw = y * np.sqrt(wt)[:, None]
        N = np.einsum("kij,kil->jl", Aw, Aw)
        N = N + 1e-9 * np.trace(N) / 9.0 * np.eye(9)
        x_ref = np.linalg.solve(N, np.einsum("kij,ki->j", Aw, yw))
        r_ref = np.linalg.norm(y - np.einsum("kij,j->ki", A, x_ref), axis=1)
        c = 1.5 * (1.4826 * np.median(r_ref) + 1e-12)
        wt = np.where(r_ref <= c, 1.0, c / np.maximum(r_ref, 1e-300))
    x, r, cond = _solve_irls(m, dm, w)
    assert np.linalg.norm(x[0:3] - x_ref[0:3]) <= 1e-10 * np.linalg.norm(x_ref[0:3])  # hard iron
    assert np.linalg.norm(x[3:6] - x_ref[3:6]) <= 1e-10 * np.linalg.norm(x_ref[3:6])  # gyro bias
    np.testing.assert_allclose(r, r_ref, rtol=1e-8, atol=1e-9 * float(np.median(r_ref)))
    assert cond == pytest.approx(float(np.linalg.cond(N)), rel=1e-8)


# --- the one-pass angle integral, the subset field pairs, the reused start fit (F14: bit-identical) ----------
def test_angle_integral_is_the_numpy_cumsum():
    from imu.detect.field import gyro_angle_integral

    rec = sim("handheld-indoor", 0)
    t, th = gyro_angle_integral(rec)
    ts = (rec.gyro.t_ns - rec.gyro.t_ns[0]) * 1e-9
    w = rec.gyro.values
    want = np.cumsum(np.vstack([np.zeros((1, 3)), 0.5 * (w[1:] + w[:-1]) * np.diff(ts)[:, None]]), axis=0)
    np.testing.assert_array_equal(t, rec.gyro.t_ns)  # int64 timestamps: exact
    np.testing.assert_allclose(th, want, rtol=0, atol=1e-12)  # rad; the same running sum, a few ulps of ~10 rad


@pytest.mark.parametrize("max_samples", [None, 20_000, 3_000, 700])
def test_subset_field_pairs_are_the_selected_full_pairs(max_samples):
    """_mag_pairs with max_samples computes only the selected intervals: the same numbers as selecting after."""
    from imu.detect.field import _mag_pairs, block_indices

    rec = sim("tyrex-pocket", 0)
    full = _mag_pairs(rec, -28_000_000)
    sel = None if max_samples is None else block_indices(full[0].shape[0], max_samples)
    want = full if sel is None else tuple(a[sel] for a in full)
    got = _mag_pairs(rec, -28_000_000, max_samples=max_samples)
    assert sel is None or got[0].shape[0] < full[0].shape[0]
    for a, b in zip(got, want):
        assert np.array_equal(a, b)
    with pytest.raises(ImuError, match="usable magnetometer intervals"):
        _mag_pairs(rec, -28_000_000, min_pairs=full[0].shape[0] + 1)


def test_given_start_fit_gives_the_same_offsets(tyrex_dir):
    from imu.detect import fit_field_model

    rec = tyrex(tyrex_seq(tyrex_dir, False, "Swinging"))
    a = estimate_time_offsets(rec)
    b = estimate_time_offsets(rec, fit=fit_field_model(rec))
    assert a.mag_ns == b.mag_ns != 0
    assert a.diagnostics["mag_cost_uT"] == b.diagnostics["mag_cost_uT"]
    assert a.diagnostics["hard_iron_uT"] == b.diagnostics["hard_iron_uT"]
