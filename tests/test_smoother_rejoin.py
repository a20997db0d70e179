"""The second QSMF-period join after stage 2 (:func:`smoother.magnetometer.rejoin`)."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest
from smoother_helpers import solve


def test_second_join_that_changes_nothing_leaves_the_result_bit_identical(monkeypatch: pytest.MonkeyPatch) -> None:
    """A simulated outdoor walk: one QSMF period, so the re-join after stage 2 finds the same grouping and must
    leave the solution exactly as one pass does (it works on a copy of the prepared inputs)."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("handheld-outdoor", seed=0)
    two = solve(rec)
    monkeypatch.setattr(importlib.import_module("smoother.smooth"), "rejoin", lambda *args: False)  # one pass only
    one = solve(rec)
    assert two.diagnostics["mag_period_rejoin"], "the second join did not run"
    assert two.diagnostics["mag_period_rejoin"][0]["n_after"] == one.diagnostics["mag_period_join"]["n_after"]
    np.testing.assert_array_equal(two.bias, one.bias)
    np.testing.assert_array_equal(two.sigma, one.sigma)


def test_second_join_on_the_back_pocket_walk(tyrex_dir: Path) -> None:
    """NoDist_BackPocket: after stage 1 its 22 detector periods join into 4 fields; with stage 2's attitude they
    join into fewer (measured 2), and the re-solved bias moves (measured y −0.089 → +0.008 deg/s vs mocap) and
    stays within 0.3 deg/s of the mocap bias on every axis."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    d = tyrex_dir / "android" / "Thibaud_Nexus5_NoDist_BackPocket"
    rec = read_tyrex(d)
    b_ref, _ = mocap_bias(d)
    ref = solve(rec)
    assert ref.status == "ok", ref.message
    first = ref.diagnostics["mag_period_join"]["n_after"]
    second = ref.diagnostics["mag_period_rejoin"][0]["n_after"]
    assert second < first, (first, second)
    err = np.degrees(ref.bias.mean(axis=0) - b_ref)
    assert np.abs(err).max() <= 0.3, f"bias error {err} deg/s vs mocap"
    assert abs(err[1]) < 0.06, err  # one pass: −0.089
