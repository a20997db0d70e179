"""The smoother's Python Gauss–Newton (smoother.solve): the pose retraction it steps along, and the marginals
read from the solve's own last elimination."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import B, V, X

from smoother.solve import bias_marginals, gauss_newton, retract


def _values(rng: np.random.Generator, K: int) -> gtsam.Values:
    v = gtsam.Values()
    for i in range(K):
        v.insert(X(i), gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3)), rng.normal(size=3) * 5))
        v.insert(V(i), rng.normal(size=3))
        v.insert(B(i), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.01))
    return v


def _delta(rng: np.random.Generator, K: int) -> gtsam.VectorValues:
    d = gtsam.VectorValues()
    for i in range(K):
        d.insert(X(i), np.r_[rng.normal(size=3) * 0.3, rng.normal(size=3) * 6.0])
        d.insert(V(i), rng.normal(size=3))
        d.insert(B(i), rng.normal(size=6) * 0.01)
    return d


def test_retract_moves_positions_linearly_in_the_n_frame() -> None:
    rng = np.random.default_rng(3)
    K = 4
    v, d = _values(rng, K), _delta(rng, K)
    for step in (1.0, 0.25):
        out = retract(v, d, step, K)
        ref = v.retract(d.scale(step))  # gtsam's exponential map: same rotations and other variables
        for i in range(K):
            P, Q = v.atPose3(X(i)), out.atPose3(X(i))
            xi = step * d.at(X(i))
            np.testing.assert_allclose(Q.translation(), P.translation() + P.rotation().matrix() @ xi[3:], atol=1e-12)
            np.testing.assert_allclose(Q.rotation().matrix(), ref.atPose3(X(i)).rotation().matrix(), atol=1e-12)
            np.testing.assert_allclose(out.atVector(V(i)), ref.atVector(V(i)), atol=1e-12)
            np.testing.assert_allclose(out.atConstantBias(B(i)).vector(), ref.atConstantBias(B(i)).vector(), atol=1e-12)
        # the exponential map differs by the rotation-translation coupling (centimetres to metres here)
        gap = max(np.linalg.norm(out.atPose3(X(i)).translation() - ref.atPose3(X(i)).translation()) for i in range(K))
        assert gap > 1e-3
    # first order: both retractions agree to O(ε²) for a small step
    eps = 1e-5
    out, ref = retract(v, d, eps, K), v.retract(d.scale(eps))
    for i in range(K):
        assert np.linalg.norm(out.atPose3(X(i)).translation() - ref.atPose3(X(i)).translation()) < 1e-8


def _chain(rng: np.random.Generator, K: int) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """Poses tied by relative-pose factors (tight rotation, loose translation drift), biases by a random walk."""
    g = gtsam.NonlinearFactorGraph()
    truth = [gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3)), rng.normal(size=3) * 3) for _ in range(K)]
    g.add(gtsam.PriorFactorPose3(X(0), truth[0], gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)))
    rel = gtsam.noiseModel.Diagonal.Sigmas(np.r_[np.full(3, 1e-3), np.full(3, 1e-3)])
    for i in range(K - 1):
        g.add(gtsam.BetweenFactorPose3(X(i), X(i + 1), truth[i].between(truth[i + 1]), rel))
    for i in range(K):
        g.add(gtsam.PriorFactorVector(V(i), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
        g.add(
            gtsam.PriorFactorConstantBias(
                B(i),
                gtsam.imuBias.ConstantBias(np.zeros(3), np.full(3, 0.01)),
                gtsam.noiseModel.Isotropic.Sigma(6, 0.5),
            )
        )
    bw = gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)
    for i in range(K - 1):
        g.add(gtsam.BetweenFactorConstantBias(B(i), B(i + 1), gtsam.imuBias.ConstantBias(), bw))
    v = gtsam.Values()
    for i in range(K):
        v.insert(X(i), truth[i].compose(gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3) * 0.05), rng.normal(size=3))))
        v.insert(V(i), rng.normal(size=3))
        v.insert(B(i), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.01))
    return g, v


def test_gauss_newton_converges_and_its_bayes_net_gives_the_marginals() -> None:
    rng = np.random.default_rng(5)
    K = 12
    g, v0 = _chain(rng, K)
    keys = [k for i in range(K) for k in (X(i), V(i), B(i))]
    ordering = gtsam.Ordering(keys)
    sol = gauss_newton(g, v0, ordering, K, 30, 1e-9)
    assert sol.converged and sol.bayes_net is not None
    # the optimum: every relative pose met (the priors and between factors are consistent)
    assert sol.final_error < 1e-6 * sol.initial_error
    fresh, _ = bias_marginals(g, sol.values, ordering, K)
    reused, _ = bias_marginals(g, sol.values, ordering, K, bayes_net=sol.bayes_net)
    np.testing.assert_allclose(reused, fresh, rtol=1e-6)
    # and it is the true marginal (gtsam.Marginals on this well-posed graph)
    m = gtsam.Marginals(g, sol.values)
    np.testing.assert_allclose(fresh[3], np.diag(m.marginalCovariance(B(3))), rtol=1e-6)


def test_predictive_stop_saves_the_confirming_iteration_not_accuracy(monkeypatch: pytest.MonkeyPatch) -> None:
    """The predictive stop of :func:`smoother.solve.gauss_newton` (the smoother's solves use it) on a simulated
    walk: fewer Gauss–Newton iterations, and the biases within the tolerance of the solve that runs until a step
    is below it (the skipped step is predicted below ``bias_tol_rad_s``)."""
    from smoother_helpers import solve

    from imu.sim import simulate_scenario
    from smoother import SmootherParams
    from smoother.inputs import Mode

    rec = simulate_scenario("handheld-outdoor", seed=1)
    p = SmootherParams()
    mode = Mode(misalignment="off", rw_unscaled=True)
    early = solve(rec, mode)
    monkeypatch.setattr(
        "smoother.stages.gauss_newton", lambda *a, **k: gauss_newton(*a, **{**k, "predictive_stop": False})
    )
    full = solve(rec, mode)
    assert full.status == early.status == "ok"
    assert early.diagnostics["iterations"] < full.diagnostics["iterations"]
    assert np.abs(early.bias - full.bias).max() < 2 * p.bias_tol_rad_s
