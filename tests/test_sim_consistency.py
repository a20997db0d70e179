"""Self-consistency of the simulated trajectory: rates, attitude, specific force and position agree."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import angle_between, prefix_products, rk4_increments

from imu.rotations import log_so3, quat_to_dcm
from imu.sim import MODES, get_scenario, simulate_scenario
from imu.sim.jet import Jet, RotJet, smoothstep
from imu.sim.simulate import plan_for
from imu.sim.trajectory import Trajectory


def test_jet_derivatives_match_finite_differences() -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 3.0, 301)
    h = 1e-5

    def signal(tt: np.ndarray) -> Jet:
        x = Jet.time(tt)
        return (x * 2.0 + 0.3).sin() * smoothstep(tt, 0.5, 1.7) + (x * x).cos() * 0.2

    a, ap, am = signal(t), signal(t + h), signal(t - h)
    np.testing.assert_allclose(a.d, (ap.v - am.v) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(a.dd, (ap.d - am.d) / (2 * h), atol=1e-6)
    ang = [Jet(*(rng.normal(size=(3, 4)))) for _ in range(3)]
    R = RotJet.identity(4)
    for ax, th in zip("zxy", ang):
        R2 = R @ RotJet.elementary(ax, th)
        R = R.rotate(ax, th)
        np.testing.assert_allclose(R.R, R2.R, atol=1e-14)
        np.testing.assert_allclose(R.ddR, R2.ddR, atol=1e-13)


@pytest.mark.parametrize("mode", MODES)
def test_trajectory_rate_and_acceleration_are_exact_derivatives(mode: str) -> None:
    """ω_b = vee(Rᵀ Ṙ), v = ṗ and a = v̇ against central differences, for every carry mode (walking, turning)."""
    plan, _ = plan_for(get_scenario(f"{mode}-indoor"), seed=4, duration_s=40.0)
    traj = Trajectory(plan)
    t = np.linspace(1.0, 29.0, 400)
    h = 1e-4
    k, kp, km = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
    w_fd = log_so3(np.swapaxes(km.R_nb, 1, 2) @ kp.R_nb) / (2 * h)
    assert np.abs(k.omega_b).max() > 0.3  # it really moves
    np.testing.assert_allclose(k.omega_b, w_fd, atol=2e-5 * max(1.0, np.abs(k.omega_b).max()))
    np.testing.assert_allclose(k.v_n, (kp.p_n - km.p_n) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(k.a_n, (kp.v_n - km.v_n) / (2 * h), atol=1e-5)


def test_integrated_gyro_reproduces_true_attitude_over_10_minutes() -> None:
    """Noise-free, bias-free gyro (ideal device) integrated by RK4 over 10 min stays within 1e-6 rad."""
    rec = simulate_scenario("handheld-outdoor+ideal+nobias", seed=5, duration_s=600.0)
    w = rec.gyro.values
    np.testing.assert_array_equal(w, rec.truth.rate.values)
    t = rec.seconds(rec.gyro.t_ns)
    q_true = rec.truth.attitude.values
    q = prefix_products(q_true[0], rk4_increments(w, t))
    err = angle_between(q, q_true[::2][: len(q)])
    assert rec.duration_s > 599.0
    assert err.max() < 1e-6, f"max attitude error {err.max():.2e} rad"


def test_double_integrated_specific_force_reproduces_position_to_second_order() -> None:
    """Trapezoidal double integration of R_nb f_b + g_n: error shrinks ~4x when the rate doubles."""
    errs = []
    for rate in (200.0, 400.0):
        rec = simulate_scenario("dangling-indoor+ideal+nobias", seed=6, duration_s=12.0, rate_hz=rate)
        np.testing.assert_array_equal(rec.accel.t_ns, rec.gyro.t_ns)
        dt = np.diff(rec.seconds(rec.gyro.t_ns))[:, None]
        R = quat_to_dcm(rec.truth.attitude.values)
        a = np.einsum("nij,nj->ni", R, rec.accel.values) - np.array([0.0, 0.0, 9.80665])
        v_true, p_true = rec.truth.velocity.values, rec.truth.position.values
        v = v_true[0] + np.vstack([np.zeros((1, 3)), np.cumsum(0.5 * (a[1:] + a[:-1]) * dt, axis=0)])
        p = p_true[0] + np.vstack([np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, axis=0)])
        errs.append(np.abs(p - p_true).max())
    assert errs[1] < 2e-3  # metres after 12 s of swinging-arm walking
    assert 3.3 < errs[0] / errs[1] < 4.7, errs
