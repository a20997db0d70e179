"""Step 3 of the pipeline, one solve: refresh the bias-dependent inputs, preintegrate, build the factor graph
(:func:`smoother.graph.build_graph`) and run Gauss–Newton (:func:`smoother.solve.gauss_newton`); with the gyro
matrix, the maps that linearise its correction S(0) like the bias. Also the solution's χ² per degree of freedom.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, S

from smoother.graph import build_graph
from smoother.imu_factors import preintegrate
from smoother.inputs import Prepared
from smoother.kinematics import gyro_matrix_params, rate_jacobian, scale_to_bias
from smoother.magnetometer import add_mag_values
from smoother.params import SmootherParams
from smoother.pedestrian import PedestrianTuning
from smoother.preintegrate import accel_scale_map, reading_rotation_jacobians
from smoother.prepare import biases, refresh
from smoother.solve import gauss_newton


@dataclass(frozen=True)
class Stage:
    """Settings shared by the solves of one stage (internal): its number (1 cold, 2 warm) and the pedestrian
    pseudo-observations' scales."""

    stage: int
    tune: PedestrianTuning


def stage_info(sol: Any, st: Stage) -> dict[str, Any]:
    """A solve's record for ``diagnostics['stages']``."""
    return {
        "stage": st.stage,
        "iterations": sol.iterations,
        "initial_error": sol.initial_error,
        "final_error": sol.final_error,
        "converged": sol.converged,
        "used_qr": sol.used_qr,
        "last_bias_step_rad_s": sol.max_bias_step,
        "line_steps": list(sol.line_steps),  # accepted fraction of each Gauss–Newton step (1 = full step)
        "message": sol.message,
        "sigma_v_m_s": st.tune.sigma_v,
        "pseudo_position_speed_m_s": st.tune.speed_pp,
        "extent_m": st.tune.extent,
    }


def solve_stage(
    prep: Prepared,
    p: SmootherParams,
    values: gtsam.Values,
    bias: np.ndarray,
    st: Stage,
    timings: dict[str, Any],
    label: str,
    bar: Any,
    scale: tuple[np.ndarray, np.ndarray] | None = None,
    max_iterations: int | None = None,
) -> tuple[Any, Any, float, np.ndarray | None]:
    """Refresh the bias-dependent inputs at ``bias`` (K, 6), preintegrate, build and solve one stage from
    ``values``. ``scale`` = (current gyro matrix I + E0 (3, 3), prior sigmas (n_s,)): add the gyro-matrix
    correction S(0) (n_s = 3 scale, 6 with the symmetric misalignment; inserted at 0 in ``values``);
    ``max_iterations`` overrides ``p.max_iterations``. Returns (solution, built graph,
    preintegration + build seconds, A (K, 3, n_s) or None)."""
    ts = time.perf_counter()
    refresh(prep, p, bias[:, 3:])
    pims = preintegrate(prep, p, bias, tick=bar.update)
    scale_arg = None
    A = None
    mag_rot = None
    if scale is not None:
        M0, sig = scale
        n_s = len(sig)
        K = len(prep.kf)
        idx = np.clip(np.searchsorted(prep.kf, np.arange(len(prep.t_s)), side="right") - 1, 0, K - 1)
        ok = np.array([pim is not None for pim in pims], bool)
        A = scale_to_bias(
            prep.gyro - bias[idx, 3:], prep.gyro, prep.dt_s, prep.kf, ok, n_params=n_s, q_nb=prep.info["_q_refresh"]
        )
        # prior E ~ N(0, sig) with I + E = M0 (I + D(δ)): the mean is the δ that brings E to 0, D = M0⁻¹ − I
        # (for a diagonal M0 = 1 + s0 exactly −s0 / (1 + s0)); with a device profile E ~ N(E0, sig):
        # D = M0⁻¹ (I + E0) − I
        if p.device is None:
            mean = gyro_matrix_params(np.linalg.inv(M0) - np.eye(3), n_s)
        else:
            E0 = p.gyro_matrix_prior(n_s)[0]
            mean = gyro_matrix_params(np.linalg.inv(M0) @ (np.eye(3) + E0) - np.eye(3), n_s)
        # the accelerometer share C of δ's effect on Δv (without it the linearised δ bends Δv like a constant
        # gyro bias, and the outer loop's fixed point is off on weakly excited axes)
        src, row, col = np.nonzero(rate_jacobian(np.eye(3), n_s))
        w_b, f_b = prep.gyro - bias[idx, 3:], prep.accel - bias[idx, :3]
        C = accel_scale_map(w_b, f_b, prep.gyro, prep.dt_s, prep.kf, ok, (row, col, src), n_s)
        prep.info["_scale_C"] = C
        scale_arg = (A, mean, np.asarray(sig, dtype=np.float64) / float(np.min(np.diag(M0))), C)
        if p.uses("mag") and len(prep.mag_z):
            # the readings' intra-interval rotations follow b and δ too (without this the outer loop sees their
            # δ-dependence only through the re-preintegration: a linear fixed-point iteration)
            mk = prep.mag_kf
            JB, JQ = reading_rotation_jacobians(
                prep.info["_q_refresh"],
                w_b,
                prep.gyro,
                prep.dt_s,
                prep.kf[mk],
                prep.info["_mag_ks"],
                (row, col, src),
                n_s,
            )
            # B(i) is the effective bias b + A_i δ: φ = J_b (b − b0) + J_Q δ = J_b (B − b0) + (J_Q − J_b A_i) δ
            mag_rot = (JB, JQ - JB @ A[mk], np.ascontiguousarray(bias[mk, 3:]))
        if values.exists(S(0)):
            values.update(S(0), np.zeros(n_s))
        else:
            values.insert(S(0), np.zeros(n_s))
    if p.uses("mag") and len(prep.mag_z):
        add_mag_values(values, prep)
    t_pre = time.perf_counter() - ts
    built = build_graph(
        prep,
        p,
        pims,
        stage=st.stage,
        tune=st.tune,
        values=values,
        scale=scale_arg,
        mag_rotation=mag_rot,
    )
    timings[f"preintegration_{label}"] = t_pre
    timings[f"graph_build_{label}"] = time.perf_counter() - ts - t_pre
    sol = gauss_newton(
        built,
        values,
        built.ordering,
        len(prep.kf),
        p.max_iterations if max_iterations is None else max_iterations,
        p.bias_tol_rad_s,
        tick=lambda: bar.update(1),
        predictive_stop=True,
    )
    timings[f"iterations_{label}"] = sol.iter_times_s
    for part, sec in sol.split_s.items():
        timings[f"gn_{part}_{label}"] = sec
    return sol, built, time.perf_counter() - ts, A


def chi2_per_dof(built: Any, values: gtsam.Values, final_error: float, n_s: int, with_h: bool) -> float:
    """χ² per degree of freedom of a solution, 2 × final error / (residual rows − variable dimensions) (the
    variance of unit weight: ~1 when every sigma of the model matches its residuals)."""
    c = built.counts
    rows = 9 * c["imu"] + 6 * c["bias_between"] + 9 * c["zero_rate"]
    rows += 3 * (c["gravity"] + c["mag"] + c["velocity"] + c["pseudo_position"])
    n_other = int(n_s > 0) + int(with_h) + 1  # the scale prior, the hard-iron prior, the first-bias prior
    rows += 6 * (c["prior"] - n_other) + n_s + 3 * int(with_h) + 6
    dof = rows - int(values.dim())
    return float(2.0 * final_error / dof) if dof > 0 else float("nan")


def corrected(raw: np.ndarray, Mg: np.ndarray) -> np.ndarray:
    """Rates (N, 3) corrected by the gyro matrix: M⁻¹ g per row (a plain division while M is diagonal)."""
    if not np.any(Mg - np.diag(np.diag(Mg))):
        return raw / np.diag(Mg)
    return np.linalg.solve(Mg, raw.T).T


def with_bias(values: gtsam.Values, bias: np.ndarray) -> gtsam.Values:
    """``values`` with B(i) = ``bias[i]`` (K, 6): one retract (ConstantBias is additive; ``Values.update`` costs
    ~90 µs a call in pybind11 overload resolution)."""
    cur = biases(values, len(bias))
    d = gtsam.VectorValues()
    for i in range(len(bias)):
        d.insert(B(i), bias[i] - cur[i])
    return values.retract(d)
