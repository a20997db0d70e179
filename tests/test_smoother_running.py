"""Running walks: the velocity prior's sigma from stage 1's horizontal speed where the log clips
(:data:`smoother.pedestrian.CLIP_FRACTION`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import V
from smoother_helpers import solve

from smoother.pedestrian import CLIP_FRACTION, rms_speed

ALWAYS_3D = 2.0  # a clipped fraction no log reaches: the 3-D speed everywhere
ALWAYS_HORIZONTAL = 0.0  # the horizontal speed everywhere


def test_horizontal_speed_only_where_the_log_clips(monkeypatch: pytest.MonkeyPatch) -> None:
    """A log without clipped samples takes the 3-D speed (bit for bit the 3-D run); with 5 % of the
    accelerometer samples flagged clipped (values unchanged) the horizontal one (bit for bit)."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("belt-outdoor", seed=11, duration_s=40.0)
    assert rec.accel.n_saturated == 0
    sat = np.zeros(len(rec.accel.t_ns), bool)
    sat[::20] = True
    clipped = rec.replace(accel=dataclasses.replace(rec.accel, saturated=sat))
    auto, auto_c = solve(rec), solve(clipped)
    monkeypatch.setattr("smoother.pedestrian.CLIP_FRACTION", ALWAYS_3D)
    d3 = solve(rec)
    monkeypatch.setattr("smoother.pedestrian.CLIP_FRACTION", ALWAYS_HORIZONTAL)
    hz_c = solve(clipped)
    assert auto.diagnostics["velocity_speed_axes"] == {"horizontal": False, "clipped_fraction": 0.0}
    assert np.array_equal(auto.bias, d3.bias) and np.array_equal(auto.sigma, d3.sigma)
    vs = auto_c.diagnostics["velocity_speed_axes"]
    assert vs["horizontal"] and vs["clipped_fraction"] >= CLIP_FRACTION, vs
    assert np.array_equal(auto_c.bias, hz_c.bias)


def test_horizontal_rms_speed_ignores_the_vertical_velocity() -> None:
    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3)) * np.array([1.0, 2.0, 5.0])
    values = gtsam.Values()
    for i, vi in enumerate(v):
        values.insert(V(i), vi)
    got_h = rms_speed(values, len(v), True)
    got_3 = rms_speed(values, len(v))
    assert got_h == pytest.approx(float(np.sqrt(np.mean(v[:, 0] ** 2 + v[:, 1] ** 2))), rel=1e-12)
    assert got_3 == pytest.approx(float(np.sqrt(np.mean(np.sum(v**2, axis=1)))), rel=1e-12)


def test_running_pocket_within_limit_with_the_horizontal_speed_by_default(
    tyrex_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """NoDist_RunningPocket (the Nexus 5 accelerometer clips at ±2 g on 12 % of the samples): stage 1's vertical
    velocity is integration error (2.0 m/s RMS against 0.4 from the mocap), so the 3-D RMS speed (2.95 m/s)
    overstates the runner's (mocap 1.91 m/s) and loosens the velocity prior; the horizontal one (measured 2.2)
    does not. Measured: z error 0.633 ('3d') → 0.561 deg/s vs the mocap bias (limit 0.6 on running walks)."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    d = tyrex_dir / "android" / "Thibaud_Nexus5_NoDist_RunningPocket"
    rec = read_tyrex(d)
    b_ref, _ = mocap_bias(d)
    out = {}
    for axes in ("auto", "3d"):
        if axes == "3d":
            monkeypatch.setattr("smoother.pedestrian.CLIP_FRACTION", ALWAYS_3D)
        ref = solve(rec)
        assert ref.status == "ok", ref.message
        sig_v = ref.diagnostics["stages"][1]["sigma_v_m_s"]
        out[axes] = (np.degrees(ref.bias.mean(axis=0) - b_ref), sig_v)
        if axes == "auto":
            assert ref.diagnostics["velocity_speed_axes"]["horizontal"], ref.diagnostics["velocity_speed_axes"]
    err_h, sv_h = out["auto"]
    err_3, sv_3 = out["3d"]
    assert sv_h < 0.8 * sv_3, (sv_h, sv_3)
    assert abs(sv_h - 1.91) < 0.5, sv_h  # the mocap's RMS speed at the keyframes
    assert np.abs(err_h).max() <= 0.6, f"bias error {err_h} deg/s vs mocap"
    assert abs(err_h[2]) < abs(err_3[2]) - 0.04, (err_h, err_3)
