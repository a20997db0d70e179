"""The reported gyro-bias σ from the magnetometer innovations' block NIS (``filter.coeffs.SIGMA_CORR_BLOCK``)."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pandas as pd
import pytest

from filter import Detections, FilterParams, run
from filter.coeffs import coefficients
from filter.model import block_nis, correlation_sigma_factor, innovation_correlation_factor
from filter.synthetic import rotating_log


def no_detections(rec) -> Detections:
    return Detections(np.zeros(len(rec.gyro), bool), np.zeros(len(rec.mag), np.int64))


def cf(**overrides):
    """The default coefficient record with some values replaced."""
    return coefficients(FilterParams())._replace(**overrides)


def ar1(n: int, rho: float, seed: int) -> np.ndarray:
    """(n, 3) AR(1) rows with unit variance per axis (seeded)."""
    rng = np.random.default_rng(seed)
    w = rng.normal(0.0, math.sqrt(1.0 - rho * rho), (n, 3))
    e = np.zeros_like(w)
    e[0] = rng.normal(0.0, 1.0, 3)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + w[k]
    return e


def test_block_nis_and_sigma_factor() -> None:
    """White unit innovations: block NIS ≈ 1; AR(1) ρ 0.8 over blocks of 20: the variance of a block sum / B,
    9 − 2ρ(1 − ρ^B)/((1 − ρ)² B) = 7.02; unlike the correlation factor it scales with the innovations' size
    (normalised by the filter's S, not by their own scatter). The factor: 1 at w = 1, √k at w = 0, never < 1."""
    rng = np.random.default_rng(3)
    white = rng.normal(0.0, 1.0, (20000, 3))
    assert block_nis(white, 20, 3) == pytest.approx(1.0, abs=0.06)
    e = ar1(20000, 0.8, seed=4)
    expect = 9.0 - 2 * 0.8 * (1 - 0.8**20) / (0.2**2 * 20)
    assert block_nis(e, 20, 3) == pytest.approx(expect, rel=0.1)
    assert block_nis(0.5 * e, 20, 3) == pytest.approx(0.25 * block_nis(e, 20, 3), rel=1e-12)
    assert innovation_correlation_factor(0.5 * e, 20) == pytest.approx(innovation_correlation_factor(e, 20), rel=1e-12)
    assert block_nis(e[:10], 20, 3) == 1.0  # shorter than a block
    assert correlation_sigma_factor(9.0, 1.0) == 1.0
    assert correlation_sigma_factor(9.0, 0.0) == pytest.approx(3.0, rel=1e-15)
    assert correlation_sigma_factor(9.0, 0.5) == pytest.approx(math.sqrt(3.0), rel=1e-15)
    assert correlation_sigma_factor(0.3, 0.0) == 1.0


def with_correlated_mag_error(rec, sd_uT: float = 1.0, tau_s: float = 3.0):
    """``rec`` with an AR(1) field error on its magnetometer (``sd_uT``, ``tau_s`` at 50 Hz; seeded)."""
    rng = np.random.default_rng(11)
    a = math.exp(-1.0 / (50 * tau_s))
    w = rng.normal(0.0, sd_uT * math.sqrt(1 - a * a), (len(rec.mag), 3))
    e = np.zeros_like(w)
    for k in range(1, len(e)):
        e[k] = a * e[k - 1] + w[k]
    return dataclasses.replace(rec, mag=dataclasses.replace(rec.mag, values=rec.mag.values + e))


def test_sigma_factor_on_correlated_and_white_field() -> None:
    """A hand-turned log with a slow field error (AR(1) 1 µT, τ 3 s; long window 100 updates, blocks of 20): the
    innovations are correlated (w = 0), the block NIS above 1, so the reported bias σ is the filter's √P × the
    factor (> 1.2) — the bias itself bit-identical to the option off, the numpy reference equal to the kernel
    (1e-9, on 20 s of it); on the clean log (white noise) the factor stays ≈ 1 (< 1.05)."""
    base = rotating_log(60.0, seed=0)
    rc = with_correlated_mag_error(base)
    det = no_detections(rc)
    p, c = FilterParams(), cf(mag_shrink_window=100, sigma_corr_block=20)
    on = run(rc, p, det, coeffs=c)
    off = run(rc, p, det, coeffs=c._replace(sigma_corr_block=0))
    f = on.diagnostics["sigma_correlation_factor"]
    assert on.diagnostics["mag_whiteness"] < 0.5 and f > 1.2, (on.diagnostics["mag_whiteness"], f)
    assert off.diagnostics["sigma_correlation_factor"] == 1.0
    cols = [c for c in on.table.columns if not c.startswith("sigma_")]
    pd.testing.assert_frame_equal(on.table[cols], off.table[cols])  # the estimate is untouched
    np.testing.assert_allclose(on.final_sigma, f * off.final_sigma, rtol=1e-12)
    clean = run(base, p, no_detections(base), coeffs=c)
    assert 1.0 <= clean.diagnostics["sigma_correlation_factor"] < 1.05
    short = with_correlated_mag_error(rotating_log(20.0, seed=0))  # the numpy reference is slow: 20 s of it
    det = no_detections(short)
    nb = run(short, p, det, coeffs=c)
    py = run(short, dataclasses.replace(p, kernel="python"), det, coeffs=c)
    assert nb.diagnostics["sigma_correlation_factor"] > 1.2  # measured 2.0
    pd.testing.assert_frame_equal(py.table, nb.table, check_exact=False, atol=1e-9, rtol=0)
    assert py.diagnostics["sigma_correlation_factor"] == pytest.approx(
        nb.diagnostics["sigma_correlation_factor"], rel=1e-9
    )


@pytest.mark.slow
def test_sigma_factor_covers_a_real_nexus5_walk(tyrex_dir) -> None:
    """tyrex NoDist_AR (innovations correlated over seconds, w = 0): with the default factor every axis of the final
    bias is within 2σ of the mocap-derived bias (measured x 1.4σ), without it x is not (2.7σ); the bias is the
    same either way."""
    from imu import io
    from imu.io.tyrex import mocap_bias

    path = tyrex_dir / "android" / "Thibaud_Nexus5_NoDist_AR"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = io.read_tyrex(path)
    ref, _ = mocap_bias(path)
    on = run(rec)
    off = run(rec, coeffs=cf(sigma_corr_block=0))
    np.testing.assert_array_equal(on.final_bias, off.final_bias)
    assert on.diagnostics["mag_whiteness"] == 0.0 and on.diagnostics["sigma_correlation_factor"] > 1.5
    assert np.all(np.abs(on.final_bias - ref) < 2 * on.final_sigma), (on.final_bias - ref, on.final_sigma)
    assert np.abs(off.final_bias - ref)[0] > 2 * off.final_sigma[0]


def test_sigma_factor_from_the_partial_window() -> None:
    """With the default 300-update window, a 20-s log (~190 magnetometer updates) never fills it: the factor starts
    once ``mag_shrink_min_fill`` (60) updates are in, from the window so far (measured 2.0 at the end on the
    correlated field error), as in the numpy reference (1e-9); with the fill equal to the window it stays 1 there.
    On the clean log it stays ≈ 1."""
    short = with_correlated_mag_error(rotating_log(20.0, seed=0))
    det = no_detections(short)
    nb = run(short, FilterParams(), det)
    assert nb.diagnostics["updates"]["mag"] < 300
    f = nb.diagnostics["sigma_correlation_factor"]
    assert f > 1.2, f
    full = run(short, FilterParams(), det, coeffs=cf(mag_shrink_min_fill=300))
    assert full.diagnostics["sigma_correlation_factor"] == 1.0
    py = run(short, FilterParams(kernel="python"), det)
    pd.testing.assert_frame_equal(py.table, nb.table, check_exact=False, atol=1e-9, rtol=0)
    clean = rotating_log(20.0, seed=0)
    assert 1.0 <= run(clean, FilterParams(), no_detections(clean)).diagnostics["sigma_correlation_factor"] < 1.05
