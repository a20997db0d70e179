"""The reference smoother's entry point :func:`smooth`: the pipeline, and long logs in overlapping windows.

Pipeline of one window (:func:`_smooth_window`)
------------------------------------------------
1. Prepare (:mod:`smoother.prepare`): time offsets (mag/accel onto the gyro clock, once for the log), gyro-timed
   IMU samples, keyframes, detectors, hard-iron sphere fit, initial attitude, stride period.
2. Factor families, one module each, assembled by :func:`smoother.graph.build_graph`: IMU and bias
   (:mod:`smoother.imu_factors`), pedestrian velocity / displacement (:mod:`smoother.pedestrian`), gravity
   direction (:mod:`smoother.gravity`), magnetometer fields (:mod:`smoother.magnetometer`), zero rate
   (:mod:`smoother.zero_rate`).
3. Solve (:mod:`smoother.stages`, :mod:`smoother.solve`): stage 1 from bias 0 (cold: Huber, generous
   pedestrian scales); the QSMF periods whose stage-1 fields agree joined; stage 2 warm-started, the
   pedestrian scales from stage 1's trajectory, Cauchy on the magnetometer, with the gyro matrix in an outer
   loop and the misalignment model decided from the log (:mod:`smoother.gyro_model`); the fields joined once
   more with stage 2's attitude (and stage 2 solved again when the grouping changes).
4. Sigma (:mod:`smoother.sigma`): marginals, unit weight, residual correlation; for the whole log (not
   windowed) the split-half check and the model-error term of the constraint families' agreement
   (:mod:`smoother.model_error`).

Where the time goes and why it is laid out so (``bench/RESULTS.md``): the custom factors are linearised in
bulk (:mod:`smoother.batch`), the samples reach gtsam's preintegration in exact blocks
(:mod:`smoother.preintegrate`), long logs are cut into the fewest equal windows, each window's gyro-matrix
estimate starts from the previous one's.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Any

import numpy as np
import pandas as pd
from gtsam.symbol_shorthand import H, S
from tqdm.auto import tqdm

from imu.columns import SIGMA, T_NS
from imu.errors import ImuError
from imu.recording import Recording
from smoother.errors import SmootherError
from smoother.gyro_model import (
    N_PARAMS,
    SCALE_OUTER,
    SCALE_TOL,
    SCALE_WARM_TOL,
    absorbed,
    gyro_matrix_loop,
    initial_gyro_matrix,
    misalignment_test,
)
from smoother.inputs import Mode, Prepared
from smoother.kinematics import gyro_matrix
from smoother.magnetometer import join_fields, readings_per_keyframe, rejoin
from smoother.model_error import FAMILIES, with_family_sensitivity
from smoother.params import SmootherParams
from smoother.pedestrian import PedestrianTuning, stage2_tuning
from smoother.prepare import biases, initial_values, prepare, travel_direction
from smoother.reference import Reference, empty_constraints
from smoother.residual_correlation import residual_correlation
from smoother.sigma import (
    RESIDUAL_CORRELATION_BLOCK_S,
    SPLIT_MIN_S,
    bias_table,
    constraint_rows,
    marginals,
    sigma_factors,
    split_halves,
)
from smoother.stages import Stage, chi2_per_dof, solve_stage, stage_info, with_bias

#: Shortest log the smoother accepts (s): a few keyframes are not a reference.
MIN_DURATION_S = 5.0
#: Time offsets are estimated on at most this many seconds from the start of the log (the offset is a
#: property of the device: the first minutes are enough, at bounded cost).
TIME_OFFSET_SPAN_S = 300.0
#: Consecutive windows of a long log overlap by this fraction of ``SmootherParams.window_s``; each keeps the
#: keyframes nearest its own centre, so every kept keyframe has at least half the overlap of data either side.
WINDOW_OVERLAP_FRACTION = 0.1
#: The default settings (frozen, so one shared instance is safe).
DEFAULT_PARAMS = SmootherParams()


def smooth(rec: Recording, params: SmootherParams = DEFAULT_PARAMS, progress: bool = False) -> Reference:
    """Offline reference gyro bias of ``rec`` with marginal sigma at every keyframe (see module docstring).

    Raises :class:`SmootherError` for unusable input; a solve that does not converge returns
    ``status='not_converged'`` with diagnostics.
    """
    if not isinstance(params, SmootherParams):
        raise SmootherError(f"params must be a SmootherParams, got {type(params).__name__}")
    if rec.duration_s < MIN_DURATION_S:
        raise SmootherError(
            f"{rec.meta.source or 'recording'}: {rec.duration_s:.2f} s is too short for a "
            f"reference (need >= {MIN_DURATION_S} s of gyro and accelerometer)"
        )
    if rec.duration_s * params.keyframe_hz < 4:
        raise SmootherError(
            f"SmootherParams.keyframe_hz={params.keyframe_hz} gives fewer than 4 keyframes "
            f"over {rec.duration_s:.1f} s; raise it"
        )
    t_all = time.perf_counter()
    diag: dict[str, Any] = {"params": params.as_dict()}
    rec = _apply_time_offsets(rec, params, diag)
    windowed = rec.duration_s > params.window_s
    # where the sigma gets no split-half check, the bias random walk keeps the model's value (smoother.unit_weight)
    mode = Mode(rw_unscaled=windowed or rec.duration_s < 2 * SPLIT_MIN_S)
    if not windowed:
        ref = _smooth_window(rec, params, mode, progress, diag)
        ref = _split_check(rec, params, mode, ref)
        ref = _family_check(rec, params, mode, ref)
    else:
        ref = _smooth_windows(rec, params, mode, progress, diag)
        ref.diagnostics["sigma_split"] = {"applied": False, "reason": "windowed log (longer than window_s)"}
        ref.diagnostics["sigma_model_error"] = {"applied": False, "reason": "windowed log (longer than window_s)"}
    ref.diagnostics.setdefault("timings_s", {})["total"] = time.perf_counter() - t_all
    return ref


def _apply_time_offsets(rec: Recording, p: SmootherParams, diag: dict[str, Any]) -> Recording:
    """The log with its mag/accel time offsets against the gyro estimated and applied (``diag`` gets them)."""
    offsets = {"mag_ns": 0, "accel_ns": 0}
    if p.uses("time_offsets") and rec.mag is not None:
        from imu.detect import apply_time_offsets, estimate_time_offsets

        t0 = time.perf_counter()
        try:
            span = min(rec.t1_ns, rec.t0_ns + int(TIME_OFFSET_SPAN_S * 1e9))
            off = estimate_time_offsets(rec.slice(rec.t0_ns, span + 1))
            rec = apply_time_offsets(rec, off)
            offsets = {"mag_ns": int(off.mag_ns), "accel_ns": int(off.accel_ns)}
        except ImuError as e:
            warnings.warn(f"smoother: time offsets not estimated ({e}); using 0", stacklevel=3)
        diag["time_offsets_s"] = time.perf_counter() - t0
    diag["time_offsets_applied_ns"] = offsets
    return rec


def _split_check(rec: Recording, p: SmootherParams, mode: Mode, ref: Reference) -> Reference:
    """Split-half consistency of the model (:func:`smoother.sigma.split_halves`, the halves in the factors' own
    sigma, with the misalignment model chosen on the whole log): inflate every gyro-bias sigma of ``ref`` by
    f = max(1, rms(z)). Returns a new Reference (``diagnostics['sigma_split']``: z, factor, or why not)."""
    if ref.status == "failed":
        return dataclasses.replace(
            ref, diagnostics={**ref.diagnostics, "sigma_split": {"applied": False, "reason": "failed solve"}}
        )
    ts = time.perf_counter()
    chosen = ref.diagnostics.get("gyro_misalignment_test", {}).get("chosen")
    if mode.misalignment == "auto" and chosen in N_PARAMS:
        mode = dataclasses.replace(mode, misalignment=chosen)
    half_mode = dataclasses.replace(mode, residual_correlation=False)
    res = split_halves(rec, lambda half: _smooth_window(half, p, half_mode, False, {}))
    if isinstance(res, str):
        return dataclasses.replace(
            ref, diagnostics={**ref.diagnostics, "sigma_split": {"applied": False, "reason": res}}
        )
    z, f, statuses = res
    table = ref.table.copy()
    for c in SIGMA:
        table[c] = table[c] * f
    info = {"applied": True, "z": z.tolist(), "factor": f, "half_status": statuses}
    diag = {**ref.diagnostics, "sigma_split": info}
    diag["timings_s"] = {**diag.get("timings_s", {}), "sigma_split": time.perf_counter() - ts}
    return dataclasses.replace(ref, table=table, diagnostics=diag)


def _family_check(rec: Recording, p: SmootherParams, mode: Mode, ref: Reference) -> Reference:
    """The model-error term of the sigma (:mod:`smoother.model_error`): ``rec`` solved once more without each
    constraint family of :data:`smoother.model_error.FAMILIES` that the model has (the magnetometer only where
    the full solve had magnetometer factors), with the misalignment model chosen on the whole log. Returns a new
    Reference (``diagnostics['sigma_model_error']``)."""
    ts = time.perf_counter()
    chosen = ref.diagnostics.get("gyro_misalignment_test", {}).get("chosen")
    if mode.misalignment == "auto" and chosen in N_PARAMS:
        mode = dataclasses.replace(mode, misalignment=chosen)
    has = {"mag": ref.diagnostics.get("factor_counts", {}).get("mag", 0) > 0, "velocity": True}
    fams = tuple(f for f in FAMILIES if p.uses(f) and has.get(f, True))

    def without(f: str) -> Reference:
        return _smooth_window(rec, dataclasses.replace(p, model_parts=p.model_parts - {f}), mode, False, {})

    split = ref.diagnostics.get("sigma_split", {})
    out = with_family_sensitivity(ref, fams, without, float(split["factor"]) if split.get("applied") else 1.0)
    out.diagnostics["timings_s"] = {**out.diagnostics.get("timings_s", {}),
                                    "sigma_model_error": time.perf_counter() - ts}  # fmt: skip
    return out


def _misalignment_split_factor(rec: Recording, p: SmootherParams, mode: Mode) -> float | None:
    """The misalignment test's over-confidence factor f of the symmetric model on ``rec`` (in the model's own
    sigma units: no unit weight, no residual correlation); None when the halves cannot say."""
    half_mode = dataclasses.replace(mode, misalignment="symmetric", unit_weight=False, residual_correlation=False)
    res = split_halves(rec, lambda half: _smooth_window(half, p, half_mode, False, {}))
    return None if isinstance(res, str) else res[1]


# --------------------------------------------------------------------------------------------------------
def _smooth_windows(
    rec: Recording, p: SmootherParams, mode: Mode, progress: bool, diag: dict[str, Any]
) -> Reference:
    """Overlapping windows of at most ``window_s``, as few as cover the log, of equal length (overlap
    :data:`WINDOW_OVERLAP_FRACTION` of it); each keeps the keyframes nearest its own centre (bounded memory)."""
    t0, t1 = rec.t0_ns, rec.t1_ns
    overlap_s = p.window_s * WINDOW_OVERLAP_FRACTION
    ov = int(overlap_s * 1e9)
    n_win = max(2, int(np.ceil((t1 - t0 - ov) / ((p.window_s - overlap_s) * 1e9))))
    W = -(-(t1 - t0 + (n_win - 1) * ov) // n_win)  # ceil: n_win windows of W overlapping by ov cover [t0, t1]
    starts = [t0 + n * (W - ov) for n in range(n_win)]
    parts: list[pd.DataFrame] = []
    cons: list[pd.DataFrame] = []
    statuses: list[str] = []
    msgs: list[str] = []
    wdiag: list[dict[str, Any]] = []
    scales: list[np.ndarray] = []
    mis: list[np.ndarray] = []
    m_prev: Any = None
    for n, s in enumerate(starts):
        sub = rec.slice(s, s + W + 1)
        r = _smooth_window(sub, p, mode, progress, {"window": n}, gyro_matrix0=m_prev)
        m_prev = r.diagnostics.get("gyro_matrix") if r.status == "ok" else None
        if n == 0 and mode.misalignment == "auto" and r.status == "ok":
            # the misalignment is the device's: decided once, on the first window (a whole window_s of data),
            # and the later windows solve that model (each test costs a symmetric loop and two half solves)
            chosen = r.diagnostics.get("gyro_misalignment_test", {}).get("chosen")
            if chosen in N_PARAMS:
                mode = dataclasses.replace(mode, misalignment=chosen)
                diag["gyro_misalignment_decided"] = {"window": 0, "chosen": chosen}
        lo = t0 if n == 0 else (s + (starts[n - 1] + W)) // 2
        hi = t1 + 1 if n == len(starts) - 1 else (starts[n + 1] + s + W) // 2
        tk = r.table[T_NS]
        parts.append(r.table[(tk >= lo) & (tk < hi)])
        cons.append(r.constraints)
        statuses.append(r.status)
        if r.message:
            msgs.append(f"window {n}: {r.message}")
        wdiag.append(r.diagnostics)
        if r.gyro_scale is not None:
            scales.append(r.gyro_scale)
        if r.gyro_misalignment is not None:
            mis.append(r.gyro_misalignment)
    table = pd.concat(parts, ignore_index=True)
    # one scale per window (each window estimates its own); the log's is their mean, the spread in diagnostics
    gyro_scale = np.mean(scales, axis=0) if len(scales) == len(starts) else None
    gyro_mis = np.mean(mis, axis=0) if mis and len(mis) == len(starts) else None
    if scales:
        diag["gyro_scale_windows"] = [sc.tolist() for sc in scales]
    if mis:
        diag["gyro_misalignment_windows"] = [m.tolist() for m in mis]
    status = "failed" if "failed" in statuses else "not_converged" if "not_converged" in statuses else "ok"
    diag["windows"] = wdiag
    diag["iterations"] = int(sum(d.get("iterations", 0) for d in wdiag))
    diag["factor_counts"] = {
        k: int(sum(d.get("factor_counts", {}).get(k, 0) for d in wdiag)) for k in wdiag[0].get("factor_counts", {})
    }
    timings: dict[str, float] = {}
    for d in wdiag:
        for k, v in d.get("timings_s", {}).items():
            if isinstance(v, float):
                timings[k] = timings.get(k, 0.0) + v
    diag["timings_s"] = timings
    constraints = pd.concat(cons, ignore_index=True) if cons else empty_constraints()
    return Reference(
        table=table,
        status=status,
        message="; ".join(msgs),
        gyro_scale=gyro_scale,
        constraints=constraints,
        diagnostics=diag,
        gyro_misalignment=gyro_mis,
    )


# --------------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class _Solved:
    """A window's final solve (internal): the solution, its graph and values (S(0) not yet absorbed), the gyro
    matrix it was linearised about, the scale-to-bias maps (None without the gyro matrix), the stage records."""

    sol: Any
    built: Any
    values: Any
    Mg: np.ndarray
    scale_A: np.ndarray | None
    scale_C: np.ndarray | None
    stage_info: list[dict[str, Any]]
    iterations: int


def _smooth_window(
    rec: Recording,
    p: SmootherParams,
    mode: Mode,
    progress: bool,
    diag: dict[str, Any],
    gyro_matrix0: np.ndarray | None = None,
) -> Reference:
    """One window: prepare, stage 1, stage 2, sigma. ``gyro_matrix0`` (3, 3): where the joint gyro-matrix estimate
    starts (the previous window's estimate: the outer loop then needs fewer re-preintegrations; identity when
    None)."""
    timings: dict[str, Any] = {}
    t0 = time.perf_counter()
    prep, q_init, cons = prepare(rec, p)
    K = len(prep.kf)
    prep.info["_gyro_raw"] = prep.gyro
    prep.info["_static_gyro_raw"] = prep.static_gyro.copy()
    timings["prepare"] = time.perf_counter() - t0
    n_solves = 1 + (SCALE_OUTER if p.uses("gyro_scale") else 1)
    bar = tqdm(
        total=n_solves * (K + p.max_iterations) + K, disable=not progress, desc="smoother", unit="step", leave=False
    )
    bar.set_description("smoother stage 1")
    st = Stage(1, PedestrianTuning())
    sol, _, _, _ = solve_stage(prep, p, initial_values(prep, q_init), np.zeros((K, 6)), st, timings, "1", bar)
    first = stage_info(sol, st)
    values = sol.values
    ts = time.perf_counter()
    travel = travel_direction(prep, values, K)
    diag["travel_direction"] = travel.as_dict()
    with_mag = p.uses("mag") and len(prep.mag_z) > 0
    if with_mag:
        join_fields(prep, values, diag)
    timings["travel_direction"] = time.perf_counter() - ts
    # stage 2: the pedestrian pseudo-observations from the stage-1 trajectory, warm start
    clip_frac = float(prep.info["_sat_cs"][-1]) / max(len(prep.t_s), 1)
    tune, hz_speed = stage2_tuning(values, K, clip_frac, travel, p.keyframe_hz)
    diag["velocity_speed_axes"] = {"horizontal": hz_speed, "clipped_fraction": clip_frac}
    diag["velocity_horizontal_factor"] = tune.h_factor
    st = Stage(2, tune)
    bar.set_description("smoother stage 2")
    if p.uses("gyro_scale"):
        res = _stage2_gyro_matrix(rec, prep, p, mode, values, st, gyro_matrix0, with_mag, timings, bar, diag)
    else:
        res = _stage2(prep, p, values, st, with_mag, timings, bar, diag)
    res.stage_info.insert(0, first)
    res.iterations += sol.iterations
    return _finish(prep, p, mode, res, cons, timings, bar, diag)


def _stage2(
    prep: Prepared, p: SmootherParams, values: Any, st: Stage, with_mag: bool, timings: dict[str, Any], bar: Any,
    diag: dict[str, Any],
) -> _Solved:  # fmt: skip
    """Stage 2 without the gyro matrix, the fields joined once more with its attitude."""
    K = len(prep.kf)
    sol, built, _, _ = solve_stage(prep, p, values, biases(values, K), st, timings, "2", bar)
    infos = [stage_info(sol, st)]
    iterations = sol.iterations
    if with_mag and "_period_group" in prep.info and rejoin(prep, sol.values, diag):
        values = sol.values
        sol, built, _, _ = solve_stage(prep, p, values, biases(values, K), st, timings, "2j1", bar)
        infos.append(stage_info(sol, st))
        iterations += sol.iterations
    return _Solved(sol, built, sol.values, np.eye(3), None, None, infos, iterations)


def _stage2_gyro_matrix(
    rec: Recording, prep: Prepared, p: SmootherParams, mode: Mode, values: Any, st: Stage,
    gyro_matrix0: np.ndarray | None, with_mag: bool, timings: dict[str, Any], bar: Any, diag: dict[str, Any],
) -> _Solved:  # fmt: skip
    """Stage 2 with the gyro matrix (:mod:`smoother.gyro_model`): the outer loop (from ``gyro_matrix0``), the
    misalignment test where the model is not yet decided, the fields joined once more."""
    K = len(prep.kf)
    # current gyro matrix I + E (measured = (I + E) ω + b); the test starts from the scale-only model
    Mg = initial_gyro_matrix(p, gyro_matrix0, mode.misalignment == "auto")
    E0, sig0 = p.gyro_matrix_prior(6)
    diag["gyro_matrix_prior"] = {
        "source": "SmootherParams: 0 ± gyro_scale_prior / gyro_misalignment_prior" if p.device is None
        else f"device profile '{p.device.name}' ({p.device.n_logs} logs)",
        "mean": E0.tolist(),
        "sigma": sig0.tolist(),
    }
    first = "off" if mode.misalignment == "auto" else mode.misalignment
    # a window that starts from the previous window's converged matrix may stop at the looser warm tolerance
    warm_tol = SCALE_WARM_TOL if gyro_matrix0 is not None else 0.0
    res = gyro_matrix_loop(prep, p, values, biases(values, K), st, Mg, N_PARAMS[first], timings, bar, "", warm_tol)
    if mode.misalignment == "auto":
        with_h = bool(with_mag)
        res = misalignment_test(
            prep, p, res, st, timings, bar, with_h, diag, lambda: _misalignment_split_factor(rec, p, mode)
        )
    if with_mag and "_period_group" in prep.info and rejoin(prep, res.values, diag):
        v_j, b_j, M_j = absorbed(res, K)
        n_s = len(res.values.atVector(S(0)))
        more = gyro_matrix_loop(prep, p, v_j, b_j, st, M_j, n_s, timings, bar, "j1")
        res = dataclasses.replace(
            more, stage_info=res.stage_info + more.stage_info, iterations=res.iterations + more.iterations
        )
    prep.info["_scale_C"] = res.scale_C
    diag["gyro_scale_steps"] = res.steps
    # the outer loop can end on its iteration cap with δ still large; say so rather than hide it
    diag["gyro_scale_converged"] = bool(res.steps) and float(np.max(np.abs(res.steps[-1]))) < SCALE_TOL
    return _Solved(res.sol, res.built, res.values, res.Mg, res.scale_A, res.scale_C, res.stage_info, res.iterations)


def _finish(
    prep: Prepared, p: SmootherParams, mode: Mode, res: _Solved, cons: pd.DataFrame, timings: dict[str, Any],
    bar: Any, diag: dict[str, Any],
) -> Reference:  # fmt: skip
    """Step 4 (:mod:`smoother.sigma`) and the window's Reference: bias table, constraints, diagnostics."""
    K = len(prep.kf)
    with_mag = p.uses("mag") and len(prep.mag_z) > 0
    sol, built, values, Mg, scale_A = res.sol, res.built, res.values, res.Mg, res.scale_A
    diag["chi2_per_dof"] = chi2_per_dof(
        built, values, sol.final_error, 0 if scale_A is None else scale_A.shape[2], with_mag
    )
    # the residuals' time correlation, at the solution the marginals linearise at
    diag["residual_correlation"] = residual_correlation(
        built.batch,
        values,
        RESIDUAL_CORRELATION_BLOCK_S,
        p.keyframe_hz * readings_per_keyframe(p.keyframe_hz),
        p.keyframe_hz,
    )
    ts = time.perf_counter()
    bar.set_description("smoother: marginals")
    status = "ok" if sol.converged else "not_converged"
    message = "" if sol.converged else sol.message
    gyro_scale = gyro_mis = None
    try:
        cov, cov_s = marginals(
            built, values, K, sol, scale_A, res.scale_C, biases(values, K), float(diag["chi2_per_dof"]), mode, diag
        )
    except RuntimeError as e:
        cov, cov_s = np.full((K, 6), np.nan), None
        status = "failed"
        message = f"marginal covariance failed: {e}"
    if scale_A is not None:
        d = values.atVector(S(0))
        est_b = biases(values, K)
        est_b[:, 3:] -= np.einsum("kij,j->ki", scale_A, d)
        if res.scale_C is not None:
            est_b[:, :3] -= np.einsum("kij,j->ki", res.scale_C, d)
        values = with_bias(values, est_b)
        # report b = M b' with M = M0 (I + D(δ))
        Mg = Mg @ (np.eye(3) + gyro_matrix(d))
        gyro_scale = np.diag(Mg) - 1.0
        diag["gyro_matrix"] = Mg.tolist()
        if len(d) > 3:
            gyro_mis = Mg - np.diag(np.diag(Mg))
        if cov_s is not None:
            sd = np.sqrt(np.diag(cov_s))
            diag["gyro_scale_sigma"] = (sd[:3] * np.diag(Mg)).tolist()
            if len(d) > 3:
                diag["gyro_misalignment_sigma"] = sd[3:].tolist()
    timings["marginals"] = time.perf_counter() - ts
    bar.update(K)
    bar.close()
    t_kf = prep.info["_t_ns"][prep.kf]
    vuw, rcf = sigma_factors(diag, mode)
    table = bias_table(t_kf, biases(values, K), cov, Mg, vuw, rcf)
    info = {k: v for k, v in prep.info.items() if not k.startswith("_")}
    if with_mag:
        info["hard_iron_uT"] = values.atPoint3(H(0)).tolist()
    diag.update(
        {
            "iterations": res.iterations,
            "stages": res.stage_info,
            "initial_error": res.stage_info[0]["initial_error"],
            "final_error": res.stage_info[-1]["final_error"],
            "factor_counts": built.counts,
            "n_keyframes": K,
            "n_qsmf_periods": len(built.periods),
            "timings_s": timings,
            "inputs": info,
            "n_gravity_levels": np.bincount(prep.grav_level[prep.grav_level >= 0].astype(int), minlength=3).tolist(),
        }
    )
    if status == "ok" and not np.isfinite(table[list(SIGMA)].to_numpy()).all():
        status, message = "failed", "non-finite marginal sigma"
    return Reference(
        table=table,
        status=status,
        message=message,
        gyro_scale=gyro_scale,
        constraints=constraint_rows(cons, t_kf, built),
        diagnostics=diag,
        gyro_misalignment=gyro_mis,
    )
