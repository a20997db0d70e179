"""The unit-weight factor on the readings, not on the gyro-bias random walk (``smoother.unit_weight``, applied
where the log's sigma gets no split-half check)."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, S
from smoother_helpers import solve

from smoother import SmootherParams, smooth
from smoother.inputs import Mode
from smoother.params import MODEL_PARTS
from smoother.smooth import _apply_time_offsets, _smooth_windows
from smoother.solve import bias_marginals
from smoother.unit_weight import bias_link_indices, rw_unscaled_bayes_net


class _Chain:
    """A stand-in for smoother.graph.Built: a bias chain B(0..K−1) linked by a random walk, each bias observed."""

    def __init__(self, rw: np.ndarray, obs_sigma: float, K: int, rng: np.random.Generator) -> None:
        self.graph = gtsam.NonlinearFactorGraph()
        zero = gtsam.imuBias.ConstantBias()
        for i in range(K):
            z = gtsam.imuBias.ConstantBias(rng.normal(0, 0.1, 3), rng.normal(0, 0.01, 3))
            self.graph.add(gtsam.PriorFactorConstantBias(B(i), z, gtsam.noiseModel.Isotropic.Sigma(6, obs_sigma)))
            if i:
                self.graph.add(
                    gtsam.BetweenFactorConstantBias(B(i - 1), B(i), zero, gtsam.noiseModel.Diagonal.Sigmas(rw))
                )
        self.ordering = gtsam.Ordering()
        for i in range(K):
            self.ordering.push_back(B(i))
        self.values = gtsam.Values()
        for i in range(K):
            self.values.insert(B(i), zero)

    def linearize(self, values: gtsam.Values) -> gtsam.GaussianFactorGraph:
        return self.graph.linearize(values)

    def error(self, values: gtsam.Values) -> float:
        return float(self.graph.error(values))


def test_links_are_found_and_loosened_exactly() -> None:
    """``bias_link_indices`` finds the links between consecutive biases (not a prior, not a link that skips a
    keyframe, not a vector prior on S); ``rw_unscaled_bayes_net`` with v gives the marginals of the same chain
    built with the gyro walk's sigma ÷ v (the accelerometer rows unchanged), to 1e-10."""
    rng = np.random.default_rng(5)
    K = 12
    rw = np.r_[np.full(3, 1e-2), np.full(3, 5e-4)]
    chain = _Chain(rw, 0.003, K, rng)
    assert bias_link_indices(chain.graph, K) == [2 * i for i in range(1, K)]
    g = gtsam.NonlinearFactorGraph(chain.graph)
    zero = gtsam.imuBias.ConstantBias()
    g.add(gtsam.BetweenFactorConstantBias(B(0), B(2), zero, gtsam.noiseModel.Diagonal.Sigmas(rw)))
    g.add(gtsam.PriorFactorVector(S(0), np.zeros(6), gtsam.noiseModel.Isotropic.Sigma(6, 1.0)))
    assert bias_link_indices(g, K) == [2 * i for i in range(1, K)]

    v = 0.3
    got, _ = bias_marginals(
        chain,
        chain.values,
        chain.ordering,
        K,
        bayes_net=rw_unscaled_bayes_net(chain, chain.values, K, v, chain.ordering),
    )
    loose = _Chain(np.r_[rw[:3], rw[3:] / v], 0.003, K, np.random.default_rng(5))
    want, _ = bias_marginals(loose, loose.values, loose.ordering, K)
    base, _ = bias_marginals(chain, chain.values, chain.ordering, K)
    np.testing.assert_allclose(got, want, rtol=1e-10)
    assert (got[:, 3:] > 1.2 * base[:, 3:]).all()  # the loosening matters on this chain (the test can fail)
    np.testing.assert_allclose(got[:, :3], base[:, :3], rtol=1e-6)  # accelerometer walk: hardly coupled, not loosened


def _windows(rec, p: SmootherParams, mode: Mode):  # type: ignore[no-untyped-def]
    """The windowed smoother on ``rec`` in an internal ``mode`` (time offsets applied as ``smooth`` does)."""
    return _smooth_windows(_apply_time_offsets(rec, p, {}), p, mode, False, {"params": p.as_dict()})


def test_unchecked_logs_keep_the_walk_and_checked_log_is_unchanged() -> None:
    """A simulated walk longer than ``window_s``: each window's marginals keep the model's walk (its χ²/dof ≈ 0.1,
    so √ ≈ 0.33 loosens the links): the bias is the same as with the walk scaled like every other noise, the gyro
    sigma larger everywhere (measured median × 1.4–1.9 on this walk). A 45-s log (too short for the split check)
    gets the same; a 70-s log with the split check scales the walk with the rest (links factor 1), and keeping
    the walk there would grow its sigma too with the same bias."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("handheld-outdoor", seed=0, duration_s=90.0)
    p = SmootherParams(window_s=50.0, model_parts=MODEL_PARTS - {"gyro_scale"})
    on = smooth(rec, p)
    off = _windows(rec, p, Mode(rw_unscaled=False))
    assert len(on.diagnostics["windows"]) == 2
    for w in on.diagnostics["windows"]:
        np.testing.assert_allclose(w["sigma_unit_weight_rw_links"], w["sigma_unit_weight_factor"], rtol=1e-12)
        assert w["sigma_unit_weight_factor"] < 0.6, w["sigma_unit_weight_factor"]
    np.testing.assert_array_equal(on.bias, off.bias)
    ratio = on.sigma / off.sigma
    assert (ratio >= 1.0 - 1e-9).all()
    assert (np.median(ratio, axis=0) > 1.15).all(), np.median(ratio, axis=0)

    short = rec.slice(rec.t0_ns, rec.t0_ns + int(45e9))
    ps = SmootherParams(model_parts=MODEL_PARTS - {"gyro_scale"})  # 45 s < 2 × SPLIT_MIN_S: no split check
    a = smooth(short, ps)
    b = solve(short, Mode(rw_unscaled=False), ps)
    assert not a.diagnostics["sigma_split"]["applied"]
    np.testing.assert_array_equal(a.bias, b.bias)
    assert a.diagnostics["sigma_unit_weight_rw_links"] < 0.6
    assert (np.median(a.sigma / b.sigma, axis=0) > 1.05).all(), np.median(a.sigma / b.sigma, axis=0)

    checked = rec.slice(rec.t0_ns, rec.t0_ns + int(70e9))
    a = smooth(checked, ps)
    b = solve(checked, Mode(rw_unscaled=False), ps)
    assert a.diagnostics["sigma_split"]["applied"]
    np.testing.assert_array_equal(a.bias, b.bias)
    np.testing.assert_allclose(a.sigma, b.sigma * a.diagnostics["sigma_split"]["factor"], rtol=1e-12)
    assert a.diagnostics["sigma_unit_weight_rw_links"] == 1.0
    c = solve(checked, Mode(rw_unscaled=True), ps)
    np.testing.assert_array_equal(c.bias, b.bias)
    assert (np.median(c.sigma / b.sigma, axis=0) > 1.05).all(), np.median(c.sigma / b.sigma, axis=0)


def test_long_walk_sigma_covers_the_true_bias() -> None:
    """A simulated 10-min outdoor walk in 300-s windows, against the simulator's true bias: with the walk scaled
    by √(χ²/dof) ≈ 0.33 the z sigma is over-confident (measured 0.90 of keyframes within 2σ, rms(err/σ) 1.26);
    as the smoother runs it (the walk kept) it covers the error (measured 0.997, 0.67) and x, y stay covered
    (1.00); same bias."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("handheld-outdoor", seed=0, duration_s=600.0, rate_hz=200.0)
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    p = SmootherParams(window_s=300.0)
    on = smooth(rec, p)
    off = _windows(rec, p, Mode(rw_unscaled=False))
    np.testing.assert_array_equal(on.bias, off.bias)
    err = np.abs(on.bias - rec.truth.gyro_bias.interp(on.t_ns))
    cover_on = np.mean(err <= 2 * on.sigma, axis=0)
    cover_off = np.mean(err <= 2 * off.sigma, axis=0)
    assert cover_off[2] < 0.93, cover_off
    assert (cover_on >= 0.95).all(), cover_on
