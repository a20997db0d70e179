"""Joining QSMF periods that share one field (smoother.fields) — synthetic cases and a real walk."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest
from smoother_helpers import solve

from smoother.fields import join_periods

S = 1_000_000_000


def _readings(fields: list[np.ndarray], n: int, scatter: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    per = np.repeat(np.arange(len(fields)), n)
    m = np.vstack([f + scatter * rng.standard_normal((n, 3)) for f in fields])
    return per, m


def test_adjacent_equal_fields_join_and_a_real_change_does_not() -> None:
    a = np.array([0.0, 22.0, -35.0])
    b = a + np.array([15.0, -8.0, 5.0])  # a steel-framed building's change of field: tens of µT
    fields = [a, a + 1.0, a, b, b - 0.5]
    periods = [(0, 5 * S), (5 * S, 9 * S), (9 * S, 15 * S), (15 * S, 20 * S), (20 * S, 30 * S)]
    per, m = _readings(fields, 40, 0.5, seed=1)
    res = join_periods(periods, per, m)
    assert res.group.tolist() == [0, 0, 0, 1, 1]
    assert (res.n_before, res.n_after) == (5, 2)
    assert res.tol_uT == 3.0  # the detector's join_tol_uT: the readings scatter by ~0.9 µT (2 × < 3)
    # a gap longer than the detector closes (2.5 s) keeps equal fields apart: the field there is unknown
    gapped = [(0, 5 * S), (9 * S, 15 * S)]
    per2, m2 = _readings([a, a], 40, 0.5, seed=2)
    assert join_periods(gapped, per2, m2).group.tolist() == [0, 1]


def test_join_tolerance_follows_the_readings_scatter_and_does_not_chain_a_drift() -> None:
    a = np.array([0.0, 22.0, -35.0])
    step = np.array([2.2, 0.0, 0.0])
    periods = [(i * 4 * S, (i + 1) * 4 * S) for i in range(4)]
    # a slow drift of 2.2 µT per period: each neighbour is within 3 µT of the last, but the running mean of the
    # group is what a period must match, so the drift does not chain through
    per, m = _readings([a + i * step for i in range(4)], 200, 0.2, seed=3)
    res = join_periods(periods, per, m, tol_uT=3.0)
    assert res.group.tolist() == [0, 0, 1, 1]
    # readings scattering by 3 µT RMS per axis (5.2 µT in 3-D): 'auto' widens the tolerance to 2 × that, and
    # the same drift is then within the readings' own error
    per, m = _readings([a + i * step for i in range(4)], 200, 3.0, seed=4)
    res = join_periods(periods, per, m)
    assert 9.5 < res.tol_uT < 11.5
    assert res.group.tolist() == [0, 0, 0, 0]
    # periods without readings keep ids of their own
    res = join_periods([*periods, (16 * S, 20 * S)], per, m)
    assert res.group.tolist() == [0, 0, 0, 0, 1]


def test_tyrex_back_pocket_walk_is_one_field(tyrex_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """NoDist_BackPocket: a uniform field split by the detector into 22 periods (the phone's dynamic errors move
    the magnitude); per-period fields leave the heading across them to the gyro: y −0.60 deg/s against the mocap
    bias. Joined (22 → 4 fields) it is within 0.3 on every axis (measured 0.04, −0.09, 0.18)."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    d = tyrex_dir / "android" / "Thibaud_Nexus5_NoDist_BackPocket"
    rec = read_tyrex(d)
    b_ref, _ = mocap_bias(d)
    ref = solve(rec)
    assert ref.status == "ok", ref.message
    join = ref.diagnostics["mag_period_join"]
    assert join["n_before"] >= 15 and join["n_after"] <= 6, join
    assert f"{join['n_before']} QSMF periods -> {join['n_after']} field(s)" in ref.describe()
    err = np.degrees(ref.bias.mean(axis=0) - b_ref)
    assert np.abs(err).max() <= 0.3, f"bias error {err} deg/s vs mocap"
    # without the join the same walk misses on y (measured −0.59)
    monkeypatch.setattr(importlib.import_module("smoother.smooth"), "join_fields", lambda *args: None)
    off = solve(rec)
    err_off = np.degrees(off.bias.mean(axis=0) - b_ref)
    assert err_off[1] < -0.45, err_off
