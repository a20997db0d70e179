"""The sigma's model-error term (:mod:`smoother.model_error`): the bias shift when one constraint family is left
out, beyond K of that solution's own sigma, in quadrature on every gyro-bias sigma."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from imu.columns import BIAS, SIGMA, T_NS
from imu.recording import Recording, Stream
from imu.rotations import quat_to_dcm
from smoother.errors import SmootherError
from smoother.model_error import EXCESS_SIGMAS, family_excess, with_family_sensitivity
from smoother.reference import TABLE_COLUMNS, Reference


def _ref(bias: np.ndarray, sigma: np.ndarray, status: str = "ok", k: int = 4) -> Reference:
    """A Reference of ``k`` keyframes with the constant gyro ``bias`` (3,) and ``sigma`` (3,) (rad/s)."""
    data: dict[str, object] = {T_NS: np.arange(k, dtype=np.int64) * 10**9}
    for c in TABLE_COLUMNS[1:]:
        data[c] = np.zeros(k)
    for j in range(3):
        data[BIAS[j]] = np.full(k, bias[j])
        data[SIGMA[j]] = np.full(k, sigma[j])
    return Reference(table=pd.DataFrame(data), status=status)


def test_family_excess_is_the_shift_beyond_k_sigmas() -> None:
    shift, sig = np.array([0.5, -0.3, 0.1]), np.array([0.1, 0.2, 0.1])
    np.testing.assert_allclose(family_excess(shift, sig, 2.0), np.array([0.3, 0.0, 0.0]), atol=1e-15)
    np.testing.assert_allclose(family_excess(-shift, sig, 0.0), np.array([0.5, 0.3, 0.1]), atol=1e-15)
    assert EXCESS_SIGMAS == 2.0  # the docstring's figures are at K = 2


def test_the_term_is_the_largest_excess_in_quadrature_and_a_failed_family_is_skipped() -> None:
    """Full solution b = 0.01/0.02/0.03, σ = 0.001 on every axis; without 'mag' the bias moves by 0.005/0/−0.004
    with σ 0.001 (excess 0.003/0/0.002), without 'velocity' by 0.001/0.006/0 with σ 0.002 (excess 0/0.002/0),
    and the solves without two more families fail or do not converge (skipped): the term is the per-axis
    maximum 0.003/0.002/0.002, the estimate is unchanged, every sigma is √(0.001² + term²)."""
    b, s = np.array([0.01, 0.02, 0.03]), np.full(3, 0.001)
    ref = _ref(b, s)
    reduced = {
        "mag": _ref(b + np.array([0.005, 0.0, -0.004]), np.full(3, 0.001)),
        "velocity": _ref(b + np.array([0.001, 0.006, 0.0]), np.full(3, 0.002)),
        "gravity": _ref(b + 1.0, np.full(3, 1e-6), status="failed"),
        "pseudo_position": _ref(b + 1.0, np.full(3, 1e-6), status="not_converged"),
    }
    out = with_family_sensitivity(ref, ("mag", "velocity", "gravity", "pseudo_position"), reduced.__getitem__)
    info = out.diagnostics["sigma_model_error"]
    assert info["applied"]
    np.testing.assert_allclose(info["sigma_rad_s"], [0.003, 0.002, 0.002], atol=1e-15)
    assert not info["families"]["gravity"]["used"] and not info["families"]["pseudo_position"]["used"]
    np.testing.assert_array_equal(out.bias, ref.bias)
    np.testing.assert_allclose(out.sigma, np.broadcast_to(np.hypot(s, [0.003, 0.002, 0.002]), (4, 3)), rtol=1e-12)
    np.testing.assert_allclose(info["sigma_before_rad_s"], s, rtol=1e-12)
    np.testing.assert_array_equal(ref.sigma, np.broadcast_to(s, (4, 3)))  # the input is not changed
    # the reduced sigmas × 2 (a split-half factor of 2): the mag excess 0.001/0/0, the velocity one 0
    scaled = with_family_sensitivity(ref, ("mag", "velocity"), reduced.__getitem__, sigma_scale=2.0)
    np.testing.assert_allclose(scaled.diagnostics["sigma_model_error"]["sigma_rad_s"], [0.001, 0.0, 0.0], atol=1e-15)


def test_families_that_agree_leave_the_sigma_alone_and_a_raising_solve_is_reported() -> None:
    b, s = np.array([0.01, 0.02, 0.03]), np.full(3, 0.001)
    ref = _ref(b, s)

    def without(f: str) -> Reference:
        if f == "velocity":
            raise SmootherError("no keyframes left")
        return _ref(b + np.array([0.0019, -0.0019, 0.0]), np.full(3, 0.001))  # within 2σ of its own sigma

    out = with_family_sensitivity(ref, ("mag", "velocity"), without)
    info = out.diagnostics["sigma_model_error"]
    np.testing.assert_array_equal(info["sigma_rad_s"], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(out.sigma, ref.sigma)
    assert info["families"]["velocity"] == {"used": False, "reason": "no keyframes left"}


def test_a_failed_solve_gets_no_term() -> None:
    ref = _ref(np.zeros(3), np.full(3, 0.001), status="failed")
    out = with_family_sensitivity(ref, ("mag",), lambda f: pytest.fail("no reduced solve of a failed one"))
    assert out.diagnostics["sigma_model_error"] == {"applied": False, "reason": "failed solve"}


def _field_turning(rec: Recording, rate_deg_s: float) -> Recording:
    """``rec`` with its magnetometer readings as if the field turned at ``rate_deg_s`` about the navigation
    frame's east axis (x of ENU) from the first reading on: one QSMF field that is not constant, a wrong
    constraint of the magnetometer family (the readings rotated in b by R_bn R_x(θ(t)) R_nb, truth attitude)."""
    assert rec.mag is not None and rec.truth is not None and rec.truth.attitude is not None
    m = rec.mag
    q = rec.truth.attitude.interp(m.t_ns)
    R = quat_to_dcm(q / np.linalg.norm(q, axis=1, keepdims=True))  # R_nb (N, 3, 3)
    th = np.radians(rate_deg_s) * (m.t_ns - m.t_ns[0]) * 1e-9
    Rx = np.tile(np.eye(3), (len(th), 1, 1))
    Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = np.cos(th), -np.sin(th), np.sin(th), np.cos(th)
    v = np.einsum("nji,njk,nkl,nl->ni", R, Rx, R, m.values)
    return rec.replace(mag=Stream(m.name, m.t_ns, v, m.source, m.saturated))


def test_the_term_covers_a_turning_field_and_is_zero_on_the_clean_log() -> None:
    """A simulated 50-s hand-held walk (too short for the split-half check, so the term is the only sigma step
    that can see a constant model error). Clean: the families agree, the term is 0 on every axis and the sigma
    is the one before it. With the field turning 0.5 deg/s about east (a wrong magnetometer constraint): the
    mean bias is off by −0.117 deg/s on x, 2.2 σ of the sigma before the term (0.053 deg/s); with the term
    (0.096 deg/s on x, ≈ |error|: the solve without the magnetometer is near the truth) every axis is within 2σ
    (x measured 1.05σ)."""
    from imu.sim import simulate_scenario
    from smoother import smooth

    clean = simulate_scenario("handheld-outdoor", seed=0, duration_s=50.0)
    for rec, turning in ((clean, False), (_field_turning(clean, 0.5), True)):
        ref = smooth(rec)
        assert ref.status == "ok"
        info = ref.diagnostics["sigma_model_error"]
        assert info["applied"] and info["families"]["mag"]["used"] and info["families"]["velocity"]["used"]
        assert not ref.diagnostics["sigma_split"]["applied"]
        assert rec.truth is not None and rec.truth.gyro_bias is not None
        err = np.degrees(ref.bias.mean(axis=0) - rec.truth.gyro_bias.interp(ref.t_ns).mean(axis=0))
        sig = np.degrees(ref.sigma.mean(axis=0))
        before = np.degrees(info["sigma_before_rad_s"])
        term = np.degrees(info["sigma_rad_s"])
        if not turning:
            np.testing.assert_array_equal(term, 0.0)
            assert "model error" not in ref.describe()
            np.testing.assert_allclose(sig, before, rtol=1e-12)
            assert np.all(np.abs(err) <= 2 * sig), (err, sig)
            continue
        assert abs(err[0]) > 2 * before[0], (err, before)  # the sigma without the term misses it
        assert 0.05 <= term[0] <= 0.2, term
        assert "model error: the constraint families disagree" in ref.describe()
        assert np.all(np.abs(err) <= 2 * sig), (err, sig)
