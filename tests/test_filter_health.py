"""The Track's health column (:mod:`filter.health`): its documented meaning on a clean simulated walk, on a field
disturbed inside a quasi-static-field period, and the labels' rules on constructed innovation sums."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from sim_helpers import bias_errors

from filter import FilterParams, run
from filter.coeffs import HEALTH_ALPHA_MAX, HEALTH_NIS_MAX, HEALTH_TAU_S
from filter.health import CUM_COLUMNS, DOF, health_table, innovation_summary
from imu.columns import T_NS
from imu.rotations import quat_to_dcm
from imu.sim import simulate_scenario

HZ = 10.0


def sums(n: int, per_epoch: dict[str, float]) -> np.ndarray:
    """Running sums (n, 17) whose increments per output epoch are ``per_epoch`` (column name -> value)."""
    d = np.zeros((n, len(CUM_COLUMNS)))
    for name, v in per_epoch.items():
        d[:, CUM_COLUMNS.index(name)] = v
    return np.cumsum(d, axis=0)


def test_health_rules_on_constructed_sums() -> None:
    """One magnetometer update per epoch: NIS per dof 1 and α 1 -> 'ok' (health_nis 1 to 1e-12); NIS per dof 5
    (> HEALTH_NIS_MAX) -> 'inconsistent'; α 20 (> HEALTH_ALPHA_MAX) with NIS per dof 1 -> 'inflated'; 2 of 3
    updates refused by the gate -> 'inconsistent'; no update yet -> 'ok' with nan figures. A step from NIS 1 to
    5 per dof crosses 3 after τ ln 2 (the exponential average's half-way time): 6.9 s at τ = 10 s."""
    n = 300
    ok = health_table(sums(n, {"n_mag": 1, "nis_mag": DOF, "alpha_mag": 1.0}), HZ)
    assert set(ok["health"]) == {"ok"}
    np.testing.assert_allclose(ok["health_nis"], 1.0, atol=1e-12)
    np.testing.assert_allclose(ok["health_alpha"], 1.0, atol=1e-12)
    bad = health_table(sums(n, {"n_mag": 1, "nis_mag": 5 * DOF, "alpha_mag": 1.0}), HZ)
    assert set(bad["health"]) == {"inconsistent"} and 5.0 > HEALTH_NIS_MAX
    infl = health_table(sums(n, {"n_accel": 1, "nis_accel": DOF, "alpha_accel": 20.0}), HZ)
    assert set(infl["health"]) == {"inflated"} and 20.0 > HEALTH_ALPHA_MAX
    rej = health_table(sums(n, {"n_mag": 1, "nis_mag": DOF, "alpha_mag": 1.0, "n_nis_rejected": 2}), HZ)
    assert set(rej["health"]) == {"inconsistent"}
    np.testing.assert_allclose(rej["health_reject"], 2 / 3, atol=1e-12)
    none = health_table(sums(5, {}), HZ)
    assert set(none["health"]) == {"ok"} and np.isnan(none["health_nis"]).all()
    step = np.concatenate([np.full(1000, 1.0), np.full(200, 5.0)])  # 100 s (10 τ) before the step
    d = np.zeros((1200, len(CUM_COLUMNS)))
    d[:, CUM_COLUMNS.index("n_mag")] = 1
    d[:, CUM_COLUMNS.index("nis_mag")] = DOF * step
    h = health_table(np.cumsum(d, axis=0), HZ)
    first = np.flatnonzero(h["health"] == "inconsistent")[0]
    assert (first - 1000) / HZ == pytest.approx(HEALTH_TAU_S * np.log(2.0), abs=0.15)
    s = innovation_summary(np.cumsum(d, axis=0))
    assert s["mag"]["updates"] == 1200 and s["mag"]["nis_per_dof"] == pytest.approx((1000 + 5 * 200) / 1200, rel=1e-12)


@pytest.fixture(scope="module")
def clean():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate_scenario("handheld-outdoor", seed=0, duration_s=120.0)


def test_health_stays_ok_on_a_clean_walk(clean) -> None:
    """Simulated outdoor hand-held walk (seed 0, 120 s): every epoch 'ok'; after 20 s the worst kind's NIS per
    dof is in [0.6, 1.3] (measured 0.80-1.02: the noise model is the simulator's) and the mean α at most 1.5
    (measured 1.0: no inflation needed)."""
    tr = run(clean, FilterParams())
    tb = tr.table
    assert set(tb["health"]) == {"ok"}
    t = (tb[T_NS].to_numpy() - clean.t0_ns) * 1e-9
    late = t >= 20.0
    nis = tb["health_nis"].to_numpy()[late]
    assert 0.6 <= nis.min() and nis.max() <= 1.3, (nis.min(), nis.max())
    assert tb["health_alpha"].to_numpy()[late].max() <= 1.5
    assert tr.diagnostics["health"]["fraction"]["ok"] == 1.0
    assert "health: ok at the end; ok 100 % of the time" in tr.describe()


def with_field_ramp(rec, amp_uT: float = 15.0, knots_s=(60.0, 70.0, 80.0, 90.0)):
    """``rec`` with a disturbance of the field in n inside a quasi-static-field period: ``amp_uT`` east, ramped in
    over knots_s[0..1], held, ramped out over knots_s[2..3] (a slowly approaching object: no step the QSMF
    detector would cut at), seen in b through the true attitude."""
    m = rec.mag
    att = rec.truth.attitude
    tm = (m.t_ns - rec.t0_ns) * 1e-9
    ta = (att.t_ns - rec.t0_ns) * 1e-9
    idx = np.clip(np.searchsorted(ta, tm), 0, len(ta) - 1)
    r = np.interp(tm, knots_s, [0.0, 1.0, 1.0, 0.0])
    vals = m.values.copy()
    for i in np.flatnonzero(r > 0):
        vals[i] += quat_to_dcm(att.values[idx[i]]).T @ np.array([amp_uT * r[i], 0.0, 0.0])
    return dataclasses.replace(rec, mag=dataclasses.replace(m, values=vals))


def test_health_leaves_ok_and_bias_stays_within_2sigma_in_a_disturbed_field(clean) -> None:
    """The clean walk with a 15-µT field disturbance ramped in over 60-70 s inside a QSMF period: the health
    leaves 'ok' within 10 s of the ramp's start (measured 64.7 s: 'inflated', the magnetometer's R had to grow
    > HEALTH_ALPHA_MAX times) and never before it; from then on every axis's bias error is within 2σ of its
    reported σ (measured at most 1.2 σ) and below 0.15 deg/s (measured 0.12: the disturbance moves the bias, the
    σ grows with it, 0.012 -> > 0.03 deg/s at 80 s); between the ramp's start and the detection at most 3σ
    (measured 2.7; the clean run's worst over 60-70 s 2.1).
    """
    tr = run(with_field_ramp(clean), FilterParams())
    h = tr.table["health"].to_numpy()
    t, e, s = bias_errors(clean, tr)
    bad = np.flatnonzero(h != "ok")
    assert bad.size and 60.0 <= t[bad[0]] <= 70.0, t[bad[0]] if bad.size else None
    z = np.abs(e) / s
    after = t >= t[bad[0]]
    assert z[after].max() <= 2.0, z[after].max()
    assert np.abs(e[after]).max() <= 0.15, np.abs(e[after]).max()
    assert z[(t >= 60.0) & ~after].max() <= 3.0
    assert s[np.searchsorted(t, 80.0)].min() > 0.03
    assert "inflated" in tr.describe()
