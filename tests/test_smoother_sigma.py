"""The gyro-bias sigma of the reference: the gyro matrix's share of it (the reported bias's map).

The reported bias is in the measured gyro's units, b = M0 (I + D(δ)) (B − A δ); its error's δ-part is −M0 T δ
with T = A − G(b') (:func:`smoother.kinematics.measured_bias_map`): checked against a numerical derivative, and
end to end by a pure bias shift, which must move the bias and leave its sigma alone.
"""

from __future__ import annotations

import numpy as np
import pytest
from smoother_helpers import solve

from smoother.inputs import Mode
from smoother.kinematics import gyro_matrix, measured_bias_map


@pytest.mark.parametrize("n_s", [3, 6, 9])
def test_measured_bias_map_is_the_derivative_of_the_reported_bias(n_s: int) -> None:
    rng = np.random.default_rng(7)
    K = 5
    M0 = np.eye(3) + 0.02 * rng.standard_normal((3, 3))
    B = np.radians(rng.uniform(-5, 5, (K, 3)))  # keyframe biases, rad/s
    A = np.radians(rng.uniform(-60, 60, (K, 3, n_s)))  # scale-to-bias maps (rates), rad/s

    def reported(d: np.ndarray) -> np.ndarray:
        return (M0 @ (np.eye(3) + gyro_matrix(d)) @ (B - A @ d)[:, :, None])[:, :, 0]

    h = 1e-7
    num = np.stack([(reported(h * e) - reported(-h * e)) / (2 * h) for e in np.eye(n_s)], axis=2)
    T = measured_bias_map(A, B, n_s)
    np.testing.assert_allclose(num, -(M0 @ T), rtol=1e-6, atol=1e-12)
    assert np.abs(T - A).max() > 1e-3  # the bias's share is not negligible at these magnitudes


def test_bias_sigma_does_not_grow_with_the_bias() -> None:
    """A constant +4 / −4 / +4 deg/s added to the gyro is found as bias, and its sigma stays (within 15 %): at
    rest the gyro measures the bias itself, whatever the scale. Measured on this 80-s log: ratio 1.01–1.02; the
    sigma of b' scaled by diag(M) (before the reported bias's map, :func:`smoother.kinematics.measured_bias_map`)
    grew 1.8–2.2× (its matrix share is σ_s × |b|)."""
    from imu.recording import Stream
    from imu.sim import simulate_scenario

    rec = simulate_scenario("backpack-indoor", seed=0, duration_s=80.0)
    g = rec.gyro
    shift = np.radians([4.0, -4.0, 4.0])
    moved = rec.replace(gyro=Stream(g.name, g.t_ns, g.values + shift, g.source, g.saturated))
    mode = Mode(rw_unscaled=False)  # the model's sigma alone, every noise scaled alike
    a, b = solve(rec, mode), solve(moved, mode)
    assert a.status == "ok" and b.status == "ok"
    np.testing.assert_allclose(np.degrees((b.bias - a.bias).mean(axis=0)), np.degrees(shift), atol=0.01)
    ratio = np.median(b.sigma, axis=0) / np.median(a.sigma, axis=0)
    assert np.all(np.abs(ratio - 1.0) < 0.15), ratio
    # and that sigma is of the size of the error, not of σ_s × |b| (0.045–0.05 deg/s on x and z before)
    err = a.bias - rec.truth.gyro_bias.interp(a.t_ns)  # type: ignore[union-attr]
    assert np.degrees(np.median(a.sigma, axis=0)).max() < 0.02
    assert np.sqrt(np.mean((err / a.sigma) ** 2, axis=0)).min() > 0.3


def test_default_sigma_carries_the_gravity_factors_time_correlation() -> None:
    """On a simulated walk (white magnetometer noise, c_mag ≈ 1) the stride-mean gravity factors' residuals are
    correlated over seconds (measured c 1.0–1.95 on the 36 protocol walks; 1.6 here), and the gyro-bias sigma is
    √max(c_mag, c_grav) = √c_grav × the sigma without the factor; the estimate is unchanged."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("handheld-indoor", seed=0, duration_s=80.0)
    ref = solve(rec)
    plain = solve(rec, Mode(residual_correlation=False, rw_unscaled=True))
    rc = ref.diagnostics["residual_correlation"]
    assert rc["mag"] < 1.2 < rc["gravity"], rc
    np.testing.assert_allclose(rc["applied_factor"], np.sqrt(rc["gravity"]), rtol=1e-12)
    np.testing.assert_array_equal(ref.bias, plain.bias)
    np.testing.assert_allclose(ref.sigma, plain.sigma * np.sqrt(rc["gravity"]), rtol=1e-12)
