"""Accuracy of the reference smoother against simulated truth and real mocap-derived references.

Tolerances are what the smoother achieves with margin (full tables in bench/RESULTS.md, "Smoother"):
- simulated paper-protocol walks (160 s, seed 0, 1–3 % gyro scale error): handheld and belt outdoors meet the
  0.02 deg/s per-axis RMS target; pocket outdoors (the scale error on the turning axis made it 0.18 deg/s before
  the joint scale estimate) and backpack indoors (QSMF periods) within 0.03; the estimated scale within 0.6 % of
  the truth on every axis of the pocket walk; at least 90 % of the keyframes within 2 sigma on every axis (the
  sigma is conservative now, see RESULTS.md);
- real Nexus 5 walks (tyrex; mocap-derived bias good to about ±0.2 deg/s): mean bias within 0.3 deg/s per axis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from smoother import SmootherParams, smooth

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("scenario", "tol_deg"),
    [("handheld-outdoor", 0.02), ("belt-outdoor", 0.02), ("pocket-outdoor", 0.03), ("backpack-indoor", 0.03)],
)
def test_simulated_walk_bias_rms(scenario: str, tol_deg: float) -> None:
    from imu.sim import simulate_scenario

    rec = simulate_scenario(scenario, seed=0)
    ref = smooth(rec, SmootherParams())
    assert ref.status == "ok", ref.message
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)
    rms_deg = np.degrees(np.sqrt(np.mean(err**2, axis=0)))
    assert rms_deg.max() <= tol_deg, f"{scenario}: RMS error {rms_deg} deg/s"
    if scenario == "pocket-outdoor":
        assert ref.gyro_scale is not None and rec.truth.gyro_scale is not None
        np.testing.assert_allclose(ref.gyro_scale, rec.truth.gyro_scale, atol=0.006)
    # sigma is of the right order and no longer over-confident (with the scale's uncertainty in it; before the
    # joint scale 0.49-0.71 of the keyframes were within 2 sigma on some axis here; now 1.0, see RESULTS.md)
    z = np.abs(err) / ref.sigma
    assert np.sqrt(np.mean(z**2)) < 4.0
    cover = np.mean(z <= 2.0, axis=0)
    assert cover.min() >= 0.9, f"{scenario}: fraction within 2 sigma {cover}"
    # the extra +3, -3, +3 deg/s of the protocol are found (the sensor's own bias is within ±2 deg/s)
    mean_deg = np.degrees(ref.bias.mean(axis=0))
    assert mean_deg[0] > 0.5 and mean_deg[1] < -0.5 and mean_deg[2] > 0.5


@pytest.mark.parametrize(
    "seq", ["Thibaud_Nexus5_NoDist_AR", "Thibaud_Nexus5_NoDist_Phoning", "Thibaud_Nexus5_NoDist_Texting"]
)
def test_tyrex_walk_matches_mocap_bias(tyrex_dir: Path, seq: str) -> None:
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    d = tyrex_dir / "android" / seq
    rec = read_tyrex(d)
    b_ref, _half = mocap_bias(d)
    ref = smooth(rec, SmootherParams())
    assert ref.status == "ok", ref.message
    err_deg = np.degrees(ref.bias.mean(axis=0) - b_ref)
    assert np.abs(err_deg).max() <= 0.3, f"{seq}: bias error {err_deg} deg/s vs mocap"
    # the magnetometer lag of the Nexus 5 (~28 ms) was found and applied
    lag_ms = -ref.diagnostics["time_offsets_applied_ns"]["mag_ns"] * 1e-6
    assert 15 < lag_ms < 45
