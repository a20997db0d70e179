"""Stage 2 with the gyro matrix: measured = (I + E) ω + b, E = diag(s) (+ the symmetric misalignment).

An outer loop of stage-2 solves (:func:`gyro_matrix_loop`): the gyro corrected by the current matrix M0 = I + E0
(M0⁻¹ g), re-preintegrated; the correction S(0) = δ with I + E = M0 (I + D(δ)) linearised like the bias
(:func:`smoother.kinematics.scale_to_bias`; B(i) is the effective bias b + A_i δ); δ absorbed into M after
each solve, until it moves by less than :data:`SCALE_TOL` (at most :data:`SCALE_OUTER` solves). Weak priors:
``SmootherParams.gyro_scale_prior`` / ``gyro_misalignment_prior`` around 0, or a device profile's mean and 1σ
(``SmootherParams.device``, :meth:`smoother.params.SmootherParams.gyro_matrix_prior`).

Whether the symmetric misalignment is in the log is decided from the log (:func:`misalignment_test`): after the
scale-only loop, a warm-started symmetric one; its Wald statistic W, deflated by the split halves'
over-confidence factor, is compared with the χ²₃ quantile :data:`WALD_THRESHOLD`. The antisymmetric part of E
(a rotation of the gyro frame against the accelerometer/magnetometer frame) is not estimated: the IMU factors
are met by the rotated trajectory, so it barely changes the bias.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import S

from smoother.inputs import Prepared
from smoother.kinematics import GYRO_MATRIX_PARAMS, gyro_matrix, gyro_matrix_params
from smoother.params import SmootherParams
from smoother.prepare import biases
from smoother.stages import Stage, chi2_per_dof, corrected, solve_stage, stage_info, with_bias

#: Most outer (re-preintegration) solves of the gyro-matrix loop; it contracts about quadratically, so two or
#: three usually do (``diagnostics['gyro_scale_converged']`` says when the cap ended it).
SCALE_OUTER = 6
#: Gauss–Newton iterations of each outer solve but the last: each re-linearises the scale map, so the early
#: ones need not converge; the last, and any that ends the loop, runs to ``SmootherParams.max_iterations``.
SCALE_INNER_ITERATIONS = 15
#: Outer-loop tolerance on the correction δ (dimensionless, 0.1 %: the last δ is still applied to first order
#: through the scale-to-bias map, so a tighter tolerance moves the bias by a fraction of ``bias_tol_rad_s``).
SCALE_TOL = 1.0e-3
#: A later window of a long log starts from the previous window's converged matrix; its loop also ends after
#: a solve whose δ is below this (2 %: the contraction is about quadratic, so the next δ is below SCALE_TOL).
SCALE_WARM_TOL = 0.02
#: Critical value of the Wald statistic of the three symmetric terms: the χ²₃ quantile at 0.999.
WALD_THRESHOLD = 16.27
#: Screen before the symmetric loop: when one Gauss–Newton step of the symmetric model from the scale-only
#: solution is a full step and its Wald statistic is below this fraction of the threshold, the scale-only model
#: is kept without the loop (the one-step statistic is close to the loop's where the first step is full).
WALD_SCREEN = 0.5
#: Number of gyro-matrix parameters of each model the smoother solves: the scale only, or with the symmetric
#: misalignment (:data:`smoother.kinematics.GYRO_MATRIX_PARAMS`).
N_PARAMS = {k: GYRO_MATRIX_PARAMS[k] for k in ("off", "symmetric")}


@dataclass
class Loop:
    """The result of one gyro-matrix outer loop (internal): the last solve, its graph and values (S(0) = the
    last δ, not yet absorbed), the gyro matrix it was linearised about, the scale-to-bias maps A, C, the δ of
    every outer solve, and the stage records / iterations it spent."""

    sol: Any
    built: Any
    values: gtsam.Values
    Mg: np.ndarray
    scale_A: np.ndarray | None
    scale_C: np.ndarray | None
    steps: list[list[float]]
    stage_info: list[dict[str, Any]]
    iterations: int


def gyro_matrix_loop(
    prep: Prepared,
    p: SmootherParams,
    values: gtsam.Values,
    bias: np.ndarray,
    st: Stage,
    Mg: np.ndarray,
    n_s: int,
    timings: dict[str, Any],
    bar: Any,
    tag: str,
    warm_tol: float = 0.0,
) -> Loop:
    """Stage 2's outer loop with an n_s-parameter gyro-matrix correction (3 scale, 6 symmetric) from the
    gyro matrix ``Mg`` (3, 3) and ``values`` / ``bias`` (K, 6): re-preintegrate the gyro corrected by M⁻¹, solve,
    absorb δ into M, until |δ| < :data:`SCALE_TOL` (at most :data:`SCALE_OUTER` solves), or < ``warm_tol``
    (> 0: ``Mg`` is the previous window's converged estimate, :data:`SCALE_WARM_TOL`)."""
    K = len(prep.kf)
    raw = prep.info["_gyro_raw"]
    static_raw = prep.info["_static_gyro_raw"]
    steps: list[list[float]] = []
    infos: list[dict[str, Any]] = []
    iterations = 0
    sig_s = p.gyro_matrix_prior(n_s)[1]
    sol = built = scale_A = None
    for n_out in range(SCALE_OUTER):
        prep.gyro = corrected(raw, Mg)
        prep.static_gyro = corrected(static_raw, Mg)
        last = n_out == SCALE_OUTER - 1
        n_it = p.max_iterations if last else min(p.max_iterations, SCALE_INNER_ITERATIONS)
        sol, built, _, scale_A = solve_stage(
            prep, p, values, bias, st, timings, f"2{tag}s{n_out}", bar, scale=(Mg, sig_s), max_iterations=n_it
        )
        d = sol.values.atVector(S(0))
        capped = not sol.converged and sol.iterations >= n_it < p.max_iterations
        ends = last or scale_A is None or (np.max(np.abs(d)) < max(SCALE_TOL, warm_tol) and not capped)
        infos.append(stage_info(sol, st))
        iterations += sol.iterations
        values = sol.values
        d = values.atVector(S(0))
        steps.append(d.tolist())
        if ends or scale_A is None:
            break
        # absorb δ into the matrix: true bias b' = B − A δ (b' = M⁻¹ b to first order, unchanged)
        bias = biases(values, K)
        bias[:, 3:] -= np.einsum("kij,j->ki", scale_A, d)
        bias[:, :3] -= np.einsum("kij,j->ki", prep.info["_scale_C"], d)
        Mg = Mg @ (np.eye(3) + gyro_matrix(d))
        values = with_bias(values, bias)
    return Loop(sol, built, values, Mg, scale_A, prep.info.get("_scale_C"), steps, infos, iterations)


def absorbed(res: Loop, K: int) -> tuple[gtsam.Values, np.ndarray, np.ndarray]:
    """The loop's last δ absorbed: (values with the true biases B − [C; A] δ, those biases (K, 6), the gyro matrix
    M (I + D(δ)))."""
    d = res.values.atVector(S(0))
    b = biases(res.values, K)
    if res.scale_A is not None:
        b[:, 3:] -= np.einsum("kij,j->ki", res.scale_A, d)
    if res.scale_C is not None:
        b[:, :3] -= np.einsum("kij,j->ki", res.scale_C, d)
    return with_bias(res.values, b), b, res.Mg @ (np.eye(3) + gyro_matrix(d))


def prior_misalignment(p: SmootherParams) -> np.ndarray:
    """The misalignment [xy, xz, yz] the test measures the log's against: the device profile's (0 without one)."""
    return gyro_matrix_params(p.gyro_matrix_prior(3)[0], 6)[3:]


def initial_gyro_matrix(p: SmootherParams, gyro_matrix0: np.ndarray | None, auto: bool) -> np.ndarray:
    """Where the gyro-matrix loop starts: ``gyro_matrix0`` (3, 3) (the previous window's estimate) or the prior's
    mean I + E0 (the identity without a device profile); with the misalignment model still to be decided
    (``auto``) its off-diagonals are the prior's (the scale-only model keeps them fixed)."""
    E0 = p.gyro_matrix_prior(3)[0]
    Mg = np.eye(3) + E0 if gyro_matrix0 is None else np.array(gyro_matrix0, dtype=np.float64)
    if auto:
        Mg = np.diag(np.diag(Mg))
        if p.device is not None:
            Mg = Mg + (E0 - np.diag(np.diag(E0)))
    return Mg


def s_covariance(sol: Any) -> np.ndarray | None:
    """Cov(S(0)) (n_s, n_s) from the last elimination (S is eliminated last: its conditional is R S = d, so the
    marginal is (RᵀR)⁻¹), or None without one."""
    bn = sol.bayes_net
    if bn is None or bn.size() == 0:
        return None
    R = np.asarray(bn.at(bn.size() - 1).R())
    return np.linalg.inv(R.T @ R)


def misalignment_test(
    prep: Prepared,
    p: SmootherParams,
    res_off: Loop,
    st: Stage,
    timings: dict[str, Any],
    bar: Any,
    with_h: bool,
    diag: dict[str, Any],
    split_factor: Callable[[], float | None],
) -> Loop:
    """Is the symmetric misalignment m (xy, xz, yz) in this log? From the converged scale-only loop
    ``res_off``, warm-started, the symmetric loop (n_s = 6); its Wald statistic W = m̂ᵀ Cov(m̂)⁻¹ m̂ / c
    (c = χ²/dof, the variance of unit weight) is χ²₃ if the symmetric model is right and m = 0. A model that is
    wrong elsewhere makes W large too (the fitted m soaks up other errors); that shows as over-confidence, which
    the split halves measure: when W exceeds :data:`WALD_THRESHOLD`, ``split_factor()`` (each half of the log
    solved alone with the symmetric model: f = max(1, rms of the halves' mean-bias difference in their sigmas),
    None when the halves cannot say) deflates W by f². The symmetric solution is kept when W / f² still exceeds
    the threshold, else the scale-only one; ``diagnostics['gyro_misalignment_test']`` has the numbers and the
    unchosen model's keyframe biases. With a device profile (``SmootherParams.device``) m̂ is measured against the
    profile's misalignment (:func:`prior_misalignment`), the scale-only model's fixed off-diagonals."""
    ts = time.perf_counter()
    K = len(prep.kf)
    info: dict[str, Any] = {"threshold": WALD_THRESHOLD}
    if not res_off.sol.converged:
        info.update({"chosen": "off", "reason": "the scale-only solve did not converge"})
        diag["gyro_misalignment_test"] = info
        return res_off
    values, bias, Mg = absorbed(res_off, K)
    screened = _screen(prep, p, res_off, values, bias, Mg, st, timings, bar, with_h, info)
    if screened is not None:
        diag["gyro_misalignment_test"] = info
        timings["misalignment_test"] = time.perf_counter() - ts
        return screened
    res_sym = gyro_matrix_loop(prep, p, values, bias, st, Mg, 6, timings, bar, "m")
    c_off = chi2_per_dof(res_off.built, res_off.values, res_off.sol.final_error, 3, with_h)
    c_sym = chi2_per_dof(res_sym.built, res_sym.values, res_sym.sol.final_error, 6, with_h)
    _, _, M_sym = absorbed(res_sym, K)
    m = gyro_matrix_params(M_sym - np.diag(np.diag(M_sym)), 6)[3:]
    cov = s_covariance(res_sym.sol)
    wald = float("nan")
    sig_m = [float("nan")] * 3
    if cov is not None and np.isfinite(c_sym) and c_sym > 0:
        cm = cov[3:, 3:]
        sig_m = np.sqrt(np.diag(cm)).tolist()
        dm = m - prior_misalignment(p)
        wald = float(dm @ np.linalg.solve(cm, dm)) / c_sym
    f = float("nan")
    reason = ""
    take = bool(res_sym.sol.converged and np.isfinite(wald) and wald > WALD_THRESHOLD)
    if not res_sym.sol.converged:
        reason = "the symmetric solve did not converge"
    elif take:
        split = split_factor()
        if split is None:
            take, reason = False, "too short to split or a half failed"
        else:
            f = split
            take = wald / f**2 > WALD_THRESHOLD
    chosen, other = (res_sym, res_off) if take else (res_off, res_sym)
    _, b_other, M_other = absorbed(other, K)
    b_other_meas = b_other[:, 3:] @ M_other.T  # in the measured gyro's units, as Reference.bias
    info.update(
        {
            "chosen": "symmetric" if take else "off",
            "reason": reason,
            "wald": wald,
            "split_factor": f,
            "statistic": wald / f**2 if np.isfinite(f) else wald,
            "misalignment": m.tolist(),
            "misalignment_sigma": sig_m,
            "chi2_per_dof_off": c_off,
            "chi2_per_dof_symmetric": c_sym,
            # the two loops' final costs; not a likelihood ratio: each outer solve re-preintegrates, so the cost
            # is not one function (measured: the symmetric cost exceeds the scale-only one on 5 of 36 sims)
            "final_error_off": float(res_off.sol.final_error),
            "final_error_symmetric": float(res_sym.sol.final_error),
            "unchosen_mean_bias_rad_s": b_other_meas.mean(axis=0).tolist(),
            "unchosen_bias_rad_s": b_other_meas.tolist(),
        }
    )
    diag["gyro_misalignment_test"] = info
    timings["misalignment_test"] = time.perf_counter() - ts
    return replace(
        chosen,
        stage_info=res_off.stage_info + res_sym.stage_info,
        iterations=res_off.iterations + res_sym.iterations,
    )


def _screen(
    prep: Prepared,
    p: SmootherParams,
    res_off: Loop,
    values: gtsam.Values,
    bias: np.ndarray,
    Mg: np.ndarray,
    st: Stage,
    timings: dict[str, Any],
    bar: Any,
    with_h: bool,
    info: dict[str, Any],
) -> Loop | None:
    """One Gauss–Newton step of the symmetric model from the converged scale-only solution (``values``, ``bias``,
    ``Mg`` absorbed): m̂ and Cov(m̂) to first order (the step's elimination). Clearly below the threshold
    (:data:`WALD_SCREEN`): the scale-only loop with that step's record (``info`` filled), else None."""
    sig6 = p.gyro_matrix_prior(6)[1]
    prep.gyro = corrected(prep.info["_gyro_raw"], Mg)
    prep.static_gyro = corrected(prep.info["_static_gyro_raw"], Mg)
    sol1, built1, _, _ = solve_stage(
        prep, p, gtsam.Values(values), bias, st, timings, "2m1", bar, scale=(Mg, sig6), max_iterations=1
    )
    c1 = chi2_per_dof(built1, sol1.values, sol1.final_error, 6, with_h)
    M1 = Mg @ (np.eye(3) + gyro_matrix(sol1.values.atVector(S(0))))
    m1 = gyro_matrix_params(M1 - np.diag(np.diag(M1)), 6)[3:]
    dm1 = m1 - prior_misalignment(p)
    cov1 = s_covariance(sol1)
    w1 = float("nan")
    if cov1 is not None and np.isfinite(c1) and c1 > 0:
        w1 = float(dm1 @ np.linalg.solve(cov1[3:, 3:], dm1)) / c1
    info["wald_one_step"] = w1
    full_step = bool(sol1.line_steps) and sol1.line_steps[-1] == 1.0
    if not (full_step and np.isfinite(w1) and w1 < WALD_SCREEN * WALD_THRESHOLD):
        return None
    info.update(
        {
            "chosen": "off",
            "reason": f"one-step Wald {w1:.2f} below the screen ({WALD_SCREEN} × threshold)",
            "wald": float("nan"),
            "split_factor": float("nan"),
            "statistic": w1,
            "misalignment": m1.tolist(),
            "chi2_per_dof_off": chi2_per_dof(res_off.built, res_off.values, res_off.sol.final_error, 3, with_h),
            "final_error_off": float(res_off.sol.final_error),
        }
    )
    # the loop's gyro input (prep.gyro) must be the scale-only model's again for the marginals' C/A
    prep.gyro = corrected(prep.info["_gyro_raw"], res_off.Mg)
    prep.static_gyro = corrected(prep.info["_static_gyro_raw"], res_off.Mg)
    return replace(
        res_off, stage_info=[*res_off.stage_info, stage_info(sol1, st)], iterations=res_off.iterations + sol1.iterations
    )
