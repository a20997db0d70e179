"""The bulk linearisation of the smoother's custom factors (smoother.batch) against the same factors as
``gtsam.CustomFactor`` s: same whitened normal equations and the same error, robust losses included."""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import B, H, M, S, X

from smoother.batch import CustomBatch, linear_scale_bias_links, robust_weights
from smoother.factors import scale_bias_between_factor


def _values(rng: np.random.Generator, K: int, P: int, with_h: bool) -> gtsam.Values:
    v = gtsam.Values()
    for i in range(K):
        v.insert(X(i), gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3)), rng.normal(size=3) * 5))
        v.insert(B(i), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.01))
    for k in range(P):
        v.insert(M(k), rng.normal(size=3) * 30)
    if with_h:
        v.insert(H(0), rng.normal(size=3) * 10)
    return v


def _batch(rng: np.random.Generator, K: int, P: int, with_h: bool, loss: str) -> CustomBatch:
    L = 2 * K
    kf = np.repeat(np.arange(K), 2)
    period = np.minimum(kf // 3, P - 1)
    period[5] = (period[5] + 1) % P  # a keyframe whose two readings fall in different periods
    dRt = np.array([gtsam.Rot3.Expmap(rng.normal(size=3) * 0.2).matrix().T for _ in range(L)])
    G = np.array([0, 2, 3, 5, 7])
    return CustomBatch(
        g=9.80665,
        grav_kf=G,
        grav_f=rng.normal(size=(len(G), 3)) * 3 + [0, 0, 9.8],
        grav_sigma=rng.uniform(0.5, 3.0, len(G)),
        grav_k=1.345,
        mag_kf=kf,
        mag_period=period,
        mag_z=rng.normal(size=(L, 3)) * 30,
        mag_dRt=dRt,
        mag_sigma=8.0,  # residuals of a few sigma: both branches of Huber, Cauchy far from quadratic
        mag_loss=loss,
        mag_k=3.0,
        with_h=with_h,
        disp_i=np.array([0, 2, 4]),
        disp_j=np.array([3, 5, 7]),
        disp_sigma=np.array([2.0, 5.0, 0.5]),
    )


def _ordering(K: int, P: int, with_h: bool) -> gtsam.Ordering:
    keys = [X(i) for i in range(K)] + [B(i) for i in range(K)] + [M(k) for k in range(P)]
    return gtsam.Ordering(keys + ([H(0)] if with_h else []))


@pytest.mark.parametrize("loss", ["huber", "cauchy", "none"])
@pytest.mark.parametrize("with_h", [True, False])
def test_batch_matches_custom_factors(loss: str, with_h: bool) -> None:
    rng = np.random.default_rng(7)
    K, P = 8, 3
    v = _values(rng, K, P, with_h)
    batch = _batch(rng, K, P, with_h, loss)
    ref = gtsam.NonlinearFactorGraph()
    for f in batch.factors():
        ref.add(f)
    assert ref.size() == len(batch.grav_kf) + len(batch.mag_kf) + len(batch.disp_i)
    lin = gtsam.GaussianFactorGraph()
    batch.linearize_into(v, lin)
    assert lin.size() < ref.size()  # readings of one keyframe and period are stacked
    order = _ordering(K, P, with_h)
    Hb = lin.augmentedHessian(order)
    Hr = ref.linearize(v).augmentedHessian(order)
    np.testing.assert_allclose(Hb, Hr, rtol=1e-10, atol=1e-10 * np.abs(Hr).max())
    # the robust weights are active: the Gaussian form of the same factors differs
    e_ref = ref.error(v)
    assert batch.error(v) == pytest.approx(e_ref, rel=1e-12)
    if loss != "none":
        gauss = dataclasses.replace(batch, mag_loss="none")
        assert abs(gauss.error(v) - e_ref) > 0.01 * e_ref


@pytest.mark.parametrize("loss", ["cauchy", "none"])
@pytest.mark.parametrize("with_h", [True, False])
def test_batch_with_scale_coupled_mag_matches_custom_factors(loss: str, with_h: bool) -> None:
    """Magnetometer readings whose rotations follow B(i) and S(0) (five keys per stacked factor): the bulk
    linearisation and error equal the CustomFactors' (:func:`smoother.factors.mag_scale_error_func`)."""
    rng = np.random.default_rng(8)
    K, P, n_s = 8, 3, 6
    v = _values(rng, K, P, with_h)
    v.insert(S(0), rng.normal(size=n_s) * 0.02)
    base = _batch(rng, K, P, with_h, loss)
    L = len(base.mag_kf)
    batch = dataclasses.replace(
        base,
        mag_JB=rng.normal(size=(L, 3, 3)) * 0.2,
        mag_JS=rng.normal(size=(L, 3, n_s)) * 0.5,
        mag_B0=np.array([v.atConstantBias(B(int(k))).gyroscope() for k in base.mag_kf])
        + rng.normal(size=(L, 3)) * 0.01,
    )
    ref = gtsam.NonlinearFactorGraph()
    for f in batch.factors():
        ref.add(f)
    lin = gtsam.GaussianFactorGraph()
    batch.linearize_into(v, lin)
    order = _ordering(K, P, with_h)
    order.push_back(S(0))
    Hb = lin.augmentedHessian(order)
    Hr = ref.linearize(v).augmentedHessian(order)
    np.testing.assert_allclose(Hb, Hr, rtol=1e-10, atol=1e-10 * np.abs(Hr).max())
    assert batch.error(v) == pytest.approx(ref.error(v), rel=1e-12)
    # the five-key factors (GaussianConditionals without a noise model) eliminate alike by Cholesky and QR
    reg = gtsam.GaussianFactorGraph()
    reg.push_back(lin)
    for i in range(order.size()):
        k = order.at(i)
        dim = int(v.zeroVectors().at(k).shape[0])
        reg.add(k, np.eye(dim), np.zeros(dim), gtsam.noiseModel.Isotropic.Sigma(dim, 10.0))  # weak: full rank
    x_chol = reg.eliminateSequential(order).optimize()
    x_qr = reg.eliminateSequential(order, gtsam.EliminateQR).optimize()
    for i in range(order.size()):
        k = order.at(i)
        np.testing.assert_allclose(x_chol.at(k), x_qr.at(k), rtol=1e-8, atol=1e-10)
    # the coupling is active: S(0) (the last block) has information, and without it the error differs
    assert np.abs(Hb[-1 - n_s : -1, -1 - n_s : -1]).max() > 1e-3 * np.abs(Hb[:-1, :-1]).max()
    assert base.error(v) != pytest.approx(ref.error(v), rel=1e-6)


def test_batch_keyframe_meeting_one_period_twice() -> None:
    """A keyframe whose readings run through periods 0, 1, 0 (periods joined across a third): the bulk path
    splits its runs into separate factors (one key per factor) and still equals the CustomFactors."""
    rng = np.random.default_rng(9)
    K, P = 4, 2
    v = _values(rng, K, P, True)
    kf = np.array([0, 0, 1, 1, 1, 2, 3, 3])
    per = np.array([0, 0, 0, 1, 0, 1, 1, 1])
    L = len(kf)
    batch = CustomBatch(
        g=9.80665,
        grav_kf=np.array([0, 1, 3]),
        grav_f=rng.normal(size=(3, 3)) * 3 + [0, 0, 9.8],
        grav_sigma=np.full(3, 1.0),
        mag_kf=kf,
        mag_period=per,
        mag_z=rng.normal(size=(L, 3)) * 30,
        mag_dRt=np.array([gtsam.Rot3.Expmap(rng.normal(size=3) * 0.2).matrix().T for _ in range(L)]),
        mag_sigma=8.0,
        mag_loss="cauchy",
        mag_k=3.0,
        with_h=True,
    )
    ref = gtsam.NonlinearFactorGraph()
    for f in batch.factors():
        ref.add(f)
    lin = gtsam.GaussianFactorGraph()
    batch.linearize_into(v, lin)
    for i in range(lin.size()):
        keys = list(lin.at(i).keys())
        assert len(keys) == len(set(keys))
    order = _ordering(K, P, True)
    Hb = lin.augmentedHessian(order)
    Hr = ref.linearize(v).augmentedHessian(order)
    np.testing.assert_allclose(Hb, Hr, rtol=1e-10, atol=1e-10 * np.abs(Hr).max())


@pytest.mark.parametrize("n_params", [3, 6, 9])
def test_reading_rotation_jacobians_match_the_integrated_rotation(n_params: int) -> None:
    """J_b, J_δ of :func:`smoother.preintegrate.reading_rotation_jacobians` against central differences of the
    gyro-integrated rotation R(q[start])ᵀ R(q[stop]) under rate = g − b − D(δ) g (first-order J_r: rtol 1e-3)."""
    from imu.rotations import quat_to_dcm
    from smoother.kinematics import gyro_matrix, integrate_gyro, rate_jacobian
    from smoother.preintegrate import reading_rotation_jacobians

    n = 120
    dt = np.full(n, 0.005)
    t = np.arange(n) * 0.005
    g = np.stack(
        [3 * np.sin(2 * np.pi * 1.3 * t), 2 * np.cos(2 * np.pi * 0.9 * t + 0.3), 1.5 * np.sin(2 * np.pi * 2.1 * t + 1)],
        axis=1,
    )
    b = np.array([0.02, -0.01, 0.03])
    w = g - b
    src, row, col = np.nonzero(rate_jacobian(np.eye(3), n_params))
    start, stop = np.array([0, 10, 30]), np.array([50, 110, 30])
    JB, JS = reading_rotation_jacobians(integrate_gyro(w, dt), w, g, dt, start, stop, (row, col, src), n_params)

    def rel(bb: np.ndarray, d: np.ndarray) -> list[np.ndarray]:
        R = quat_to_dcm(integrate_gyro(g - bb - g @ gyro_matrix(d).T, dt))
        return [R[a].T @ R[c] for a, c in zip(start.tolist(), stop.tolist())]

    eps = 1e-6
    for m in range(len(start)):
        num_b = np.zeros((3, 3))
        num_s = np.zeros((3, n_params))
        for j in range(3):
            db = np.zeros(3)
            db[j] = eps
            lo, hi = rel(b - db, np.zeros(n_params))[m], rel(b + db, np.zeros(n_params))[m]
            num_b[:, j] = gtsam.Rot3.Logmap(gtsam.Rot3(lo.T @ hi)) / (2 * eps)
        for j in range(n_params):
            d = np.zeros(n_params)
            d[j] = eps
            lo, hi = rel(b, -d)[m], rel(b, d)[m]
            num_s[:, j] = gtsam.Rot3.Logmap(gtsam.Rot3(lo.T @ hi)) / (2 * eps)
        scale = max(np.abs(num_s).max(), np.abs(num_b).max(), 1e-12)
        np.testing.assert_allclose(JB[m], num_b, atol=1e-4 * scale)
        np.testing.assert_allclose(JS[m], num_s, atol=1e-4 * scale)
    assert np.abs(JB[2]).max() == 0.0 and np.abs(JS[2]).max() == 0.0  # start == stop: no rotation
    assert np.abs(JS[1]).max() > 0.1  # the sums are not trivially zero


def test_robust_weights_match_gtsam() -> None:
    r = np.array([0.0, 0.5, 1.0, 2.9, 3.1, 10.0, 100.0])
    for kind, est in (
        ("huber", gtsam.noiseModel.mEstimator.Huber.Create(3.0)),
        ("cauchy", gtsam.noiseModel.mEstimator.Cauchy.Create(3.0)),
    ):
        sw, rho = robust_weights(r, kind, 3.0)
        np.testing.assert_allclose(sw**2, [est.weight(x) for x in r], rtol=1e-12)
        np.testing.assert_allclose(rho, [est.loss(x) for x in r], rtol=1e-12)


@pytest.mark.parametrize("n_s", [3, 9])
def test_linear_scale_bias_links_match_custom_factors(n_s: int) -> None:
    rng = np.random.default_rng(3)
    K = 4
    A = rng.normal(size=(K, 3, n_s)) * 0.5
    sig = np.array([np.r_[np.full(3, 1e-3), np.full(3, 3e-5)] * (1 + 0.1 * i) for i in range(K - 1)])

    def values() -> gtsam.Values:
        v = gtsam.Values()
        for i in range(K):
            v.insert(B(i), gtsam.imuBias.ConstantBias(rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.01))
        v.insert(S(0), rng.normal(size=n_s) * 0.01)
        return v

    v0 = values()
    links = linear_scale_bias_links(A[1:] - A[:-1], sig, v0)
    refs = [
        scale_bias_between_factor(B(i), B(i + 1), S(0), A[i + 1] - A[i], gtsam.noiseModel.Diagonal.Sigmas(sig[i]))
        for i in range(K - 1)
    ]
    order = gtsam.Ordering([B(i) for i in range(K)] + [S(0)])
    # evaluate away from the linearisation point too: the links are exact because the error is linear
    for v in (v0, values()):
        g1 = gtsam.GaussianFactorGraph()
        g2 = gtsam.GaussianFactorGraph()
        for lf, rf in zip(links, refs):
            g1.push_back(lf.linearize(v))
            g2.push_back(rf.linearize(v))
        np.testing.assert_allclose(g1.augmentedHessian(order), g2.augmentedHessian(order), rtol=1e-9, atol=1e-3)
        e1 = sum(lf.error(v) for lf in links)
        e2 = sum(rf.error(v) for rf in refs)
        assert e1 == pytest.approx(e2, rel=1e-9)
        assert e2 > 1.0  # not a trivially zero residual


def _exact_increments(acc: np.ndarray, gyr: np.ndarray, dt: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
    """ΔR, Δv, Δp of one interval by the per-sample scheme (rotation at the start of each sample)."""
    R = np.eye(3)
    v = np.zeros(3)
    p = np.zeros(3)
    for k in range(len(dt)):
        f = R @ (acc[k] - b[:3])
        p = p + v * dt[k] + 0.5 * f * dt[k] ** 2
        v = v + f * dt[k]
        R = R @ gtsam.Rot3.Expmap((gyr[k] - b[3:]) * dt[k]).matrix()
    return R, v, p


def test_collapsed_blocks_keep_the_interval_increments() -> None:
    """Two equivalent measurements per block give gtsam the sample-rate ΔR, Δv, Δp of each interval, on a fast
    swing (3 rad/s, 200 Hz, 0.5-s intervals) and with a bias."""
    from smoother.preintegrate import collapse_blocks

    rng = np.random.default_rng(11)
    n, dt0 = 300, 0.005
    t = np.arange(n) * dt0
    gyr = np.c_[3.0 * np.sin(2 * np.pi * 1.1 * t), 1.5 * np.cos(2 * np.pi * 0.7 * t), 0.3 + 0 * t]
    gyr += rng.normal(size=(n, 3)) * 0.02
    acc = np.c_[4 * np.sin(2 * np.pi * 2 * t), 2 * np.cos(2 * np.pi * 1.3 * t), 9.8 + np.sin(2 * np.pi * 3 * t)]
    dt = np.full(n, dt0)
    starts = np.array([0, 100, 200])
    ends = np.array([100, 200, 300])
    bias = np.tile(np.r_[0.05, -0.02, 0.1, 0.01, -0.03, 0.02], (3, 1))
    a_eq, w_eq, t_eq, first = collapse_blocks(acc, gyr, dt, starts, ends, bias, 10)
    assert np.all(np.diff(first) == 20)  # 10 blocks of 10 samples, two measurements each
    pp = gtsam.PreintegrationParams.MakeSharedU(9.81)
    pp.setGyroscopeCovariance(np.eye(3) * 1e-6)
    pp.setAccelerometerCovariance(np.eye(3) * 1e-4)
    pp.setIntegrationCovariance(np.eye(3) * 1e-8)
    for i in range(3):
        pim = gtsam.PreintegratedImuMeasurements(pp, gtsam.imuBias.ConstantBias(bias[i, :3], bias[i, 3:]))
        for r in range(first[i], first[i + 1]):
            pim.integrateMeasurement(a_eq[r], w_eq[r], t_eq[r])
        sl = slice(starts[i], ends[i])
        R, v, p = _exact_increments(acc[sl], gyr[sl], dt[sl], bias[i])
        np.testing.assert_allclose(pim.deltaRij().matrix(), R, atol=1e-10)
        np.testing.assert_allclose(pim.deltaVij(), v, atol=1e-10)
        np.testing.assert_allclose(pim.deltaPij(), p, atol=1e-10)
        assert pim.deltaTij() == pytest.approx(0.5)
        # gtsam's own sample-rate integration is close to the same values (its tangent-space steps are 1st order)
        ref = gtsam.PreintegratedImuMeasurements(pp, gtsam.imuBias.ConstantBias(bias[i, :3], bias[i, 3:]))
        for k in range(starts[i], ends[i]):
            ref.integrateMeasurement(acc[k], gyr[k], dt[k])
        assert np.abs(gtsam.Rot3.Logmap(ref.deltaRij().between(pim.deltaRij()))).max() < 1e-3
        np.testing.assert_allclose(ref.deltaVij(), v, atol=2e-3)
    # n_block = 1 hands the samples over unchanged
    a1, w1, t1, f1 = collapse_blocks(acc, gyr, dt, starts, ends, bias, 1)
    np.testing.assert_array_equal(a1, acc)
    np.testing.assert_array_equal(w1, gyr)
    np.testing.assert_array_equal(t1, dt)
    np.testing.assert_array_equal(f1, [0, 100, 200, 300])


@pytest.mark.parametrize("n_params", [3, 6, 9])
def test_scale_to_bias_kernel_matches_numpy(n_params: int) -> None:
    """The compiled scale-to-bias sums equal the plain numpy formula A = (Σ R_{k+1} J_r dt)⁻¹ Σ R_{k+1} J_r G_k dt."""
    from imu.rotations import quat_to_dcm
    from smoother.kinematics import integrate_gyro, rate_jacobian, scale_to_bias

    rng = np.random.default_rng(5)
    n = 400
    dt = np.full(n, 0.005)
    g = np.c_[2.0 * np.sin(np.arange(n) * 0.03), rng.normal(size=n) * 0.5, 0.2 + 0.1 * rng.normal(size=n)]
    w = g - np.array([0.01, -0.02, 0.005])
    kf = np.arange(0, n + 1, 100)[:-1]
    ok = np.array([True, False, True])
    A = scale_to_bias(w, g, dt, kf, ok, n_params=n_params)
    R = quat_to_dcm(integrate_gyro(w, dt))
    Rn = np.r_[R[1:], R[-1:]]
    phi = w * dt[:, None]
    K = np.zeros((n, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -phi[:, 2], phi[:, 1], -phi[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = phi[:, 2], -phi[:, 1], phi[:, 0]
    P = np.einsum("nij,njk->nik", Rn, np.eye(3) - 0.5 * K) * dt[:, None, None]
    Q = np.einsum("nij,njk->nik", P, rate_jacobian(g, n_params))
    for i in range(len(kf)):
        if i == len(kf) - 1 or not ok[i]:
            np.testing.assert_array_equal(A[i], 0.0)
            continue
        sl = slice(kf[i], kf[i + 1])
        np.testing.assert_allclose(A[i], np.linalg.solve(P[sl].sum(0), Q[sl].sum(0)), rtol=1e-9, atol=1e-12)
    assert np.abs(A[0]).max() > 0.01


def _exact_dv(acc: np.ndarray, rates: np.ndarray, dt: float) -> np.ndarray:
    R = np.eye(3)
    v = np.zeros(3)
    for k in range(len(rates)):
        v = v + R @ acc[k] * dt
        R = R @ gtsam.Rot3.Expmap(rates[k] * dt).matrix()
    return v


@pytest.mark.parametrize("n_params", [3, 6])
def test_accel_scale_map_reproduces_the_velocity_effect(n_params: int) -> None:
    """With effective biases [b_a + C δ, b_g + A δ], an interval's Δv matches the Δv of the rate error D(δ) g to
    second order in δ; with the gyro share A alone (C = 0) a first-order error remains (a 3 rad/s swing)."""
    from smoother.kinematics import gyro_matrix, rate_jacobian, scale_to_bias
    from smoother.preintegrate import accel_scale_map

    rng = np.random.default_rng(8)
    n, dt0 = 100, 0.005
    t = np.arange(n) * dt0
    g = np.c_[3.0 * np.sin(2 * np.pi * 1.0 * t), 1.2 * np.cos(2 * np.pi * 0.8 * t), 0.4 + 0 * t]
    acc = np.c_[3 * np.sin(2 * np.pi * 2 * t), 2 * np.cos(2 * np.pi * 1.3 * t), 9.8 + np.sin(2 * np.pi * 3 * t)]
    b = np.array([0.02, -0.01, 0.03])
    dt = np.full(n, dt0)
    kf = np.array([0, n - 1])
    ok = np.array([True])
    A = scale_to_bias(g - b, g, dt, kf, ok, n_params=n_params)[0]
    src, row, col = np.nonzero(rate_jacobian(np.eye(3), n_params))
    C = accel_scale_map(g - b, acc, g, dt, kf, ok, (row, col, src), n_params)[0]
    assert np.abs(C).max() > 0.01
    sl = slice(0, n - 1)
    dv0 = _exact_dv(acc[sl], (g - b)[sl], dt0)
    for scale in (1e-3, 2e-3):
        d = rng.normal(size=n_params) * scale
        true_rates = g - b - g @ gyro_matrix(d).T
        dv_true = _exact_dv(acc[sl], true_rates[sl], dt0)
        dv_eff = _exact_dv(acc[sl] - C @ d, (g - b - A @ d)[sl], dt0)
        dv_gyro_only = _exact_dv(acc[sl], (g - b - A @ d)[sl], dt0)
        effect = np.linalg.norm(dv_true - dv0)
        # measured: 1e-4 of the effect with C (second order), 10-63 % without
        assert np.linalg.norm(dv_eff - dv_true) < 2e-3 * effect
        assert np.linalg.norm(dv_gyro_only - dv_true) > 0.05 * effect


def test_batch_with_scale_coupled_gravity_matches_custom_factors() -> None:
    rng = np.random.default_rng(12)
    K, P, n_s = 8, 3, 6
    v = _values(rng, K, P, True)
    v.insert(S(0), rng.normal(size=n_s) * 0.02)
    base = _batch(rng, K, P, True, "cauchy")
    batch = dataclasses.replace(base, grav_C=rng.normal(size=(len(base.grav_kf), 3, n_s)) * 3.0)
    ref = gtsam.NonlinearFactorGraph()
    for f in batch.factors():
        ref.add(f)
    lin = gtsam.GaussianFactorGraph()
    batch.linearize_into(v, lin)
    keys = [X(i) for i in range(K)] + [B(i) for i in range(K)] + [M(k) for k in range(P)] + [H(0), S(0)]
    order = gtsam.Ordering(keys)
    Hr = ref.linearize(v).augmentedHessian(order)
    np.testing.assert_allclose(lin.augmentedHessian(order), Hr, rtol=1e-10, atol=1e-10 * np.abs(Hr).max())
    assert batch.error(v) == pytest.approx(ref.error(v), rel=1e-12)
    assert abs(batch.error(v) - base.error(v)) > 1e-3 * base.error(v)  # the S coupling is active
