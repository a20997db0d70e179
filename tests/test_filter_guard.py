"""The drift guard (:data:`filter.coeffs.GUARD_NIS`): the bias-motion statistic, the action, the health column
saying so, and both paths agreeing when it acts — on a simulated walk whose field rotates slowly inside a
quasi-static-field period (a divergence the magnetometer innovations do not see)."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from sim_helpers import bias_errors

from filter import FilterParams, run
from filter.coeffs import GUARD_NIS, HEALTH_TAU_S, coefficients
from filter.health import CUM_COLUMNS, health_table
from filter.kernel import run_numba, run_python
from filter.model import bias_motion_stat, guard_moments
from filter.run import prepare
from imu.rotations import quat_to_dcm
from imu.sim import simulate_scenario


def with_field_rotation(rec, rate_deg_s: float, t0_s: float, t1_s: float):
    """``rec`` with its field in n turning about the vertical at ``rate_deg_s`` from ``t0_s`` to ``t1_s`` (held
    after), seen in b through the true attitude: slow enough for the causal QSMF detector to keep one period."""
    m = rec.mag
    att = rec.truth.attitude
    tm = (m.t_ns - rec.t0_ns) * 1e-9
    ta = (att.t_ns - rec.t0_ns) * 1e-9
    idx = np.clip(np.searchsorted(ta, tm), 0, len(ta) - 1)
    ang = np.radians(rate_deg_s) * (np.clip(tm, t0_s, t1_s) - t0_s)
    vals = m.values.copy()
    for i in np.flatnonzero(tm > t0_s):
        C = quat_to_dcm(att.values[idx[i]])
        c, s = math.cos(ang[i]), math.sin(ang[i])
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        vals[i] = C.T @ (Rz @ (C @ vals[i]))
    return dataclasses.replace(rec, mag=dataclasses.replace(m, values=vals))


@pytest.fixture(scope="module")
def walk():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate_scenario("handheld-outdoor", seed=0, duration_s=120.0)


def test_bias_motion_stat_is_chi2_for_a_consistent_filter() -> None:
    """A Kalman filter on a random-walk bias (3 axes, drive q = 1e-3 /√s, direct observations σ 0.01 every 0.1 s,
    P0 = 0.1² I; 4000 seeded trials): the motion of its estimate between t = 5 s and 25 s under S = P0 + q² Δt −
    P(t) gives a statistic with mean 3 (χ²₃; measured 3.00, tolerance ±0.15) that exceeds GUARD_NIS in 0.1 % of
    the trials (measured 0.03 %, at most 0.4 %). The guard's moments are those of the two-hypothesis mixture:
    mean b − Δb/2, covariance P + Δb Δbᵀ/4 (exact)."""
    rng = np.random.default_rng(7)
    n, q, r, dt = 4000, 1e-3, 0.01, 0.1
    b = rng.normal(0.0, 0.1, (n, 3))
    xh = np.zeros((n, 3))
    p = 0.1**2
    anchor = None
    for k in range(1, 251):
        b += rng.normal(0.0, q * math.sqrt(dt), (n, 3))
        p += q * q * dt
        y = b + rng.normal(0.0, r, (n, 3))
        gain = p / (p + r * r)
        xh += gain * (y - xh)
        p *= 1.0 - gain
        if k == 50:
            anchor = (xh.copy(), p)
    assert anchor is not None
    x0, p0 = anchor
    d = np.array([bias_motion_stat(xh[i] - x0[i], p0 * np.eye(3), p * np.eye(3), q * q * 20.0) for i in range(n)])
    assert d.mean() == pytest.approx(3.0, abs=0.15)
    assert np.mean(d > GUARD_NIS) <= 0.004
    bb, pp = guard_moments(np.array([1.0, 2.0, 3.0]), np.eye(3), np.array([0.2, 0.0, -0.4]))
    np.testing.assert_allclose(bb, [0.9, 2.0, 3.2], atol=1e-15)
    np.testing.assert_allclose(pp, np.eye(3) + 0.25 * np.outer([0.2, 0.0, -0.4], [0.2, 0.0, -0.4]), atol=1e-15)


def test_guard_holds_the_bias_when_the_field_turns_slowly(walk) -> None:
    """The hand-held walk (seed 0, 120 s) with its field turning 0.3 deg/s about the vertical over 50-110 s,
    inside one QSMF period. Without the guard (guard_nis inf) the bias follows the field: z error 0.29 deg/s at
    110 s (at least 0.2) with σ 0.03, 9.9 σ (at least 5). With the guard: it acts once, at 61.3 s (within
    55-75 s), the Track's ``guard`` column is set there and the health is 'drifting' right after; from 50 s on
    every axis stays within 3.5 σ (measured 2.8) and within 0.1 deg/s after the action (measured 0.06). On the
    same walk without the rotation the guard never acts and the health is never 'drifting'."""
    rec = with_field_rotation(walk, 0.3, 50.0, 110.0)
    p = FilterParams()
    off = run(rec, p, coeffs=coefficients(p)._replace(guard_nis=math.inf))
    t, e, s = bias_errors(walk, off)
    k110 = np.searchsorted(t, 110.0)
    assert abs(e[k110, 2]) >= 0.2 and (np.abs(e) / s)[t > 50.0].max() >= 5.0
    assert off.diagnostics["innovations"]["mag_guard"] == 0
    on = run(rec, p)
    t, e, s = bias_errors(walk, on)
    acted = np.flatnonzero(on.table["guard"].to_numpy())
    assert on.diagnostics["innovations"]["mag_guard"] == 1 and acted.size == 1
    assert 55.0 <= t[acted[0]] <= 75.0, t[acted[0]]
    assert on.table["health"].iloc[acted[0] + 1] == "drifting"
    assert (np.abs(e) / s)[t > 50.0].max() <= 3.5
    assert np.abs(e[acted[0]:]).max() <= 0.1
    clean = run(walk, p)
    assert clean.diagnostics["innovations"]["mag_guard"] == 0
    assert "drifting" not in set(clean.table["health"])


def test_numba_matches_reference_when_the_guard_acts() -> None:
    """An 80-s hand-held walk (seed 0) whose field turns 0.3 deg/s over 40-80 s: the guard acts once on both
    paths, with the same flags, and the two agree to 1e-9 (states, σ, running sums)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = with_field_rotation(simulate_scenario("handheld-outdoor", seed=0, duration_s=80.0), 0.3, 40.0, 80.0)
    p = FilterParams()
    inp = prepare(rec, p)
    fast = run_numba(inp, p)
    ref = run_python(inp, p)
    assert fast.counts == ref.counts and ref.counts["mag_guard"] == 1
    np.testing.assert_array_equal(fast.flags, ref.flags)
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.sig, ref.sig, rtol=0, atol=1e-9)
    assert fast.cum is not None and ref.cum is not None
    np.testing.assert_allclose(fast.cum, ref.cum, rtol=1e-12, atol=1e-9)


def test_health_is_drifting_for_one_time_constant_after_an_action() -> None:
    """One guard action at epoch 100 (10 Hz, magnetometer updates consistent throughout): 'drifting' from that
    epoch while the averaged count is >= e⁻¹, i.e. for HEALTH_TAU_S (100 epochs from 100; the 101st is e⁻¹ up to
    rounding), 'ok' otherwise."""
    n = 400
    d = np.zeros((n, len(CUM_COLUMNS)))
    d[:, CUM_COLUMNS.index("n_mag")] = 1
    d[:, CUM_COLUMNS.index("nis_mag")] = 3.0
    d[:, CUM_COLUMNS.index("alpha_mag")] = 1.0
    d[100, CUM_COLUMNS.index("n_mag_guard")] = 1
    h = health_table(np.cumsum(d, axis=0), 10.0)
    drifting = np.flatnonzero(h["health"] == "drifting")
    assert drifting[0] == 100 and drifting.size in (round(HEALTH_TAU_S * 10.0), round(HEALTH_TAU_S * 10.0) + 1)
    assert drifting.size == drifting[-1] - drifting[0] + 1
    assert set(h["health"][:100]) == {"ok"} and set(h["health"][drifting[-1] + 1:]) == {"ok"}
    assert h["health_guard"][100] == pytest.approx(1.0, abs=1e-12)


def test_compiled_guard_is_the_batch_definition() -> None:
    """The compiled guard (filter.kernel_adapt._guard_anchor/_guard_stat/_guard_inflate, what the event functions
    run) against the batch definitions: the statistic of the motion since the baseline anchor is
    model.bias_motion_stat's and the action model.guard_moments' (to 1e-12 relative)."""
    from filter.kernel_adapt import _guard_anchor, _guard_inflate, _guard_stat

    rng = np.random.default_rng(3)
    x = np.zeros(35)
    x[10:13] = rng.normal(0, 0.01, 3)
    A = rng.normal(size=(34, 34))
    P = A @ A.T * 1e-6 + np.eye(34) * 1e-4
    gd = np.zeros(28)
    _guard_anchor(x, P, gd, 1.0, 20.0)
    b0, P0 = x[10:13].copy(), P[9:12, 9:12].copy()
    x[10:13] += rng.normal(0, 0.02, 3)
    P[9:12, 9:12] *= 0.5
    q2 = 1e-8
    d = _guard_stat(x, P, gd, 15.0, q2, np.zeros((3, 3)), np.zeros((3, 3)))
    want = bias_motion_stat(x[10:13] - b0, P0, P[9:12, 9:12], q2 * 14.0)
    assert d == pytest.approx(want, rel=1e-12) and d > 1.0
    bb, pp = guard_moments(x[10:13], P[9:12, 9:12], x[10:13] - b0)
    _guard_inflate(x, P, gd, np.zeros(3))
    np.testing.assert_allclose(x[10:13], bb, rtol=1e-12)
    np.testing.assert_allclose(P[9:12, 9:12], pp, rtol=1e-12)
