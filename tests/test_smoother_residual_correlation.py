"""The residuals' time-correlation factor (``smoother.residual_correlation``, applied by ``smoother.sigma``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from smoother_helpers import solve

from smoother import SmootherParams, smooth
from smoother.inputs import Mode
from smoother.residual_correlation import block_factor


def _ar1(n: int, rho: float, rng: np.random.Generator) -> np.ndarray:
    w = rng.standard_normal((n, 3))
    x = np.empty_like(w)
    x[0] = w[0]
    for i in range(1, n):
        x[i] = rho * x[i - 1] + np.sqrt(1.0 - rho * rho) * w[i]
    return x


def test_block_factor_white_and_ar1() -> None:
    """White residuals give ≈ 1; AR(1) with lag-1 correlation ρ gives the batch-means value
    (1 + ρ)/(1 − ρ) − 2ρ(1 − ρ^B) / (B (1 − ρ)²) (7.02 for ρ = 0.8, B = 20); groups are separate sequences."""
    rng = np.random.default_rng(3)
    white = rng.standard_normal((20000, 3))
    c, n = block_factor(white, np.zeros(20000, np.int64), 20)
    assert n == 20000
    assert 1.0 <= c < 1.06, c
    rho, B = 0.8, 20
    expect = (1 + rho) / (1 - rho) - 2 * rho * (1 - rho**B) / (B * (1 - rho) ** 2)
    x = _ar1(20000, rho, rng)
    c, _ = block_factor(x, np.zeros(20000, np.int64), B)
    assert abs(c - expect) < 0.08 * expect, (c, expect)
    # four groups of 5000: same factor; a group shorter than the block is left out
    g = np.repeat(np.arange(4), 5000)
    c4, n4 = block_factor(x, g, B)
    assert n4 == 20000
    assert abs(c4 - expect) < 0.1 * expect, (c4, expect)
    g[:10] = 9
    _, n5 = block_factor(x, g, B)
    assert n5 == 20000 - 10
    assert block_factor(x[:5], np.zeros(5, np.int64), B) == (1.0, 0)


def _with_mag_noise(rec, std_uT: float, tau_s: float, seed: int):  # type: ignore[no-untyped-def]
    """``rec`` with extra magnetometer noise of ``std_uT`` per reading, AR(1) with correlation time ``tau_s``
    (0 = white)."""
    m = rec.mag
    rng = np.random.default_rng(seed)
    n = len(m.t_ns)
    if tau_s > 0:
        dt = float(np.median(np.diff(m.t_ns))) * 1e-9
        w = _ar1(n, float(np.exp(-dt / tau_s)), rng)
    else:
        w = rng.standard_normal((n, 3))
    return dataclasses.replace(rec, mag=dataclasses.replace(m, values=m.values + std_uT * w))


def test_correlated_magnetometer_noise_is_seen_and_white_noise_is_not() -> None:
    """A simulated outdoor walk with 1.5 µT extra magnetometer noise: white, the factor stays ≈ 1 (measured
    1.00); correlated over 1.5 s (the real walks' dynamic error), the factor is large (measured 6.9), the bias is
    the same with and without applying it (reported sigma only) and the sigma grows by √c (the larger of the
    magnetometer's and the gravity factors' c)."""
    from imu.sim import simulate_scenario

    rec0 = simulate_scenario("handheld-outdoor", seed=0)
    off_mode = Mode(residual_correlation=False, rw_unscaled=True)
    white = solve(_with_mag_noise(rec0, 1.5, 0.0, 7), off_mode)
    c_w = white.diagnostics["residual_correlation"]["mag"]
    assert c_w < 1.3, c_w
    assert white.diagnostics["residual_correlation"]["applied_factor"] == 1.0
    rec = _with_mag_noise(rec0, 1.5, 1.5, 7)
    off = solve(rec, off_mode)
    on = solve(rec)
    rc = on.diagnostics["residual_correlation"]
    assert rc["mag"] > 2.0 and rc["mag"] >= rc["gravity"], rc
    np.testing.assert_array_equal(on.bias, off.bias)
    np.testing.assert_allclose(on.sigma, off.sigma * np.sqrt(rc["mag"]), rtol=1e-12)


def test_phoning_walk_sigma_covers_the_mocap_bias(tyrex_dir: Path) -> None:
    """tyrex NoDist_Phoning: the magnetometer residuals are correlated (measured c 4.8 at 5 s blocks); without the
    factor z misses the mocap bias by 3.9σ (a horizontal body axis of a looping walk, RESULTS "Session 5"), with
    it every axis is within 2σ (measured 0.7, 0.2, 1.8). The split halves solve without the factor, so the sigma
    without it is this one / the applied factor, exactly."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    d = tyrex_dir / "android" / "Thibaud_Nexus5_NoDist_Phoning"
    rec = read_tyrex(d)
    b_ref, _ = mocap_bias(d)
    ref = smooth(rec, SmootherParams())
    assert ref.status == "ok", ref.message
    rc = ref.diagnostics["residual_correlation"]
    assert rc["mag"] > 2.0, rc
    np.testing.assert_allclose(rc["applied_factor"], np.sqrt(max(rc["mag"], rc["gravity"])), rtol=1e-12)
    err = np.abs(ref.bias.mean(axis=0) - b_ref)
    sig = ref.sigma.mean(axis=0)
    assert (err <= 2 * sig).all(), (np.degrees(err), np.degrees(sig))
    assert err[2] > 2 * sig[2] / rc["applied_factor"], "z is covered without the factor too (test is moot)"
