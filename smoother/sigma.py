"""Step 4 of the pipeline, the sigma: marginal covariance of every keyframe bias, scaled to the log.

1. Marginals from the time-ordered Bayes net of the last solve (:func:`smoother.solve.bias_marginals`: Cholesky,
   QR fallback, the compiled sparse-inverse recursion of :mod:`smoother.covariance`); with the gyro matrix, of
   the reported bias b = M b' (:func:`smoother.kinematics.measured_bias_map`: the matrix's share goes with the
   true rate, not with the bias), so the scale's uncertainty is in the bias sigma.
2. Unit weight: × √(χ²/dof) of the solution (the factor by which the model's noise is over- or under-stated on
   this log). Where the log gets no split-half check, the bias random walk keeps the model's value
   (:mod:`smoother.unit_weight`).
3. Residual correlation: × √c, c ≥ 1 the larger batch-means factor of the magnetometer and gravity residuals in
   time order over :data:`RESIDUAL_CORRELATION_BLOCK_S` (:mod:`smoother.residual_correlation`).
4. Split halves (:func:`split_halves`, applied by :func:`smoother.smooth`): each half of the log solved alone;
   the bias sigma × f = max(1, rms over axes of the halves' mean-bias difference in their own sigmas) — a model
   error the residuals do not show makes the halves disagree.
5. Model error (:mod:`smoother.model_error`, applied by :func:`smoother.smooth` last): in quadrature, the
   shift of the bias when the magnetometer or the velocity prior is left out, beyond twice that solution's own
   sigma — a wrong constraint that the residuals and the halves do not show still makes the families disagree.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gtsam
import numpy as np
import pandas as pd
from gtsam.symbol_shorthand import S

from imu.columns import ACCEL_BIAS, ACCEL_SIGMA, BIAS, END_NS, SIGMA, START_NS, T_NS
from imu.recording import Recording
from smoother.errors import SmootherError
from smoother.inputs import Mode
from smoother.kinematics import measured_bias_map
from smoother.reference import Reference, empty_constraints, empty_table
from smoother.solve import bias_marginals
from smoother.unit_weight import rw_unscaled_bayes_net

#: Block length (s) of the residuals' batch-means factor: a few strides, longer than the magnetometer error's
#: correlation along a walk; the factor grows with the block until the block exceeds the error's correlation.
RESIDUAL_CORRELATION_BLOCK_S = 5.0
#: Logs shorter than twice this (s) are not split: each half must hold several strides and field periods.
SPLIT_MIN_S = 30.0


def marginals(
    built: Any, values: gtsam.Values, K: int, sol: Any, scale_A: np.ndarray | None, scale_C: np.ndarray | None,
    est_b: np.ndarray, chi2: float, mode: Mode, diag: dict[str, Any],
) -> tuple[np.ndarray, np.ndarray | None]:  # fmt: skip
    """The (K, 6) marginal variances [accel, gyro] of the keyframe biases (see the module docstring, 1–2) and
    Cov(S(0)) (or None); with the gyro matrix, ``est_b`` (K, 6) is the solution's effective biases. Raises
    RuntimeError when the covariance fails."""
    scale_T = scale_A
    if scale_A is not None:
        # the sigma of the reported bias (measured units): its gyro-matrix share is the rate's, not the bias's
        b_true = est_b[:, 3:] - np.einsum("kij,j->ki", scale_A, values.atVector(S(0)))
        scale_T = measured_bias_map(scale_A, b_true, scale_A.shape[2])
    v_rw = float(np.sqrt(chi2)) if mode.unit_weight and mode.rw_unscaled and 0 < chi2 < 1 else 1.0
    bn = sol.bayes_net if sol.converged else None  # the last elimination: one fewer
    if v_rw < 1.0:  # the unit weight rescales the readings, not the bias random walk (smoother.unit_weight)
        bn = rw_unscaled_bayes_net(built, values, K, v_rw, built.ordering, sol.linear if sol.converged else None)
    diag["sigma_unit_weight_rw_links"] = v_rw
    return bias_marginals(built, values, built.ordering, K, scale_T, scale_C, bayes_net=bn)


def sigma_factors(diag: dict[str, Any], mode: Mode) -> tuple[float, float]:
    """(√(χ²/dof) or 1, √c of the residual correlation or 1) — steps 2 and 3; recorded in ``diag``."""
    c2 = float(diag["chi2_per_dof"])
    vuw = float(np.sqrt(c2)) if mode.unit_weight and np.isfinite(c2) and c2 > 0 else 1.0
    diag["sigma_unit_weight_factor"] = vuw
    rc = diag["residual_correlation"]
    rcf = float(np.sqrt(max(rc["mag"], rc["gravity"]))) if mode.residual_correlation else 1.0
    rc["applied_factor"] = rcf
    return vuw, rcf


def bias_table(
    t_kf: np.ndarray, est: np.ndarray, cov: np.ndarray, Mg: np.ndarray, vuw: float, rcf: float
) -> pd.DataFrame:
    """The :attr:`Reference.table` of a window: the bias in the measured gyro's units b = M b' (``est`` (K, 6) the
    true biases [accel, gyro], ``Mg`` the gyro matrix, I without a scale estimate), its sigma from the marginal
    variances ``cov`` (K, 6) × the diagonal of M × ``vuw`` × ``rcf`` (the off-diagonals' share is ~0.2 % of it)."""
    data: dict[str, Any] = {T_NS: t_kf.astype(np.int64)}
    b_meas = est[:, 3:] @ Mg.T
    unit = np.diag(Mg)
    for j, c in enumerate(BIAS):
        data[c] = b_meas[:, j]
    with np.errstate(invalid="ignore"):
        for j, c in enumerate(SIGMA):
            data[c] = np.sqrt(cov[:, 3 + j]) * unit[j] * vuw * rcf
        for j, c in enumerate(ACCEL_BIAS):
            data[c] = est[:, j]
        for j, c in enumerate(ACCEL_SIGMA):
            data[c] = np.sqrt(cov[:, j]) * vuw
    return pd.DataFrame(data, columns=list(empty_table().columns))


def _intervals_from_mask(t_ns_kf: np.ndarray, mask: np.ndarray, kind: str) -> list[tuple[int, int, str]]:
    rows = []
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    for a, b in zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()):
        end = int(t_ns_kf[b]) if b < len(t_ns_kf) else int(t_ns_kf[-1]) + 1
        rows.append((int(t_ns_kf[a]), end, kind))
    return rows


def constraint_rows(cons: pd.DataFrame, t_kf: np.ndarray, built: Any) -> pd.DataFrame:
    """:attr:`Reference.constraints`: the detectors' rows (gaps, zero rate, clipping) and the keyframes where the
    gravity, pseudo-position and magnetometer factors were active."""
    rows = [r for r in cons.itertuples(index=False, name=None) if r[2] != "mag"]
    for kind in ("gravity", "pseudo_position", "mag"):
        rows += _intervals_from_mask(t_kf, built.kinds_active[kind], kind)
    if not rows:
        return empty_constraints()
    return pd.DataFrame(rows, columns=[START_NS, END_NS, "kind"]).sort_values([START_NS, "kind"], ignore_index=True)


def split_halves(
    rec: Recording, solve: Callable[[Recording], Reference]
) -> tuple[np.ndarray, float, list[str]] | str:
    """Split-half consistency of a model on ``rec`` (time offsets already applied): each half solved alone by
    ``solve``; returns (z (3,), f, the halves' statuses) with z = (b̄₁ − b̄₂) / √(σ̄₁² + σ̄₂²) per axis (mean bias
    and mean sigma of each half) and f = max(1, rms(z)), or why not (too short, a half could not be solved or
    failed; a half that did not converge still counts: its bias is an estimate)."""
    if rec.duration_s < 2 * SPLIT_MIN_S:
        return f"shorter than 2 × {SPLIT_MIN_S:g} s"
    mid = (rec.t0_ns + rec.t1_ns) // 2
    halves = []
    try:
        for a, b in ((rec.t0_ns, mid), (mid, rec.t1_ns + 1)):
            halves.append(solve(rec.slice(a, b)))
    except SmootherError as e:
        return f"a half could not be solved: {e}"
    if any(h.status == "failed" for h in halves):
        return "a half failed"
    d = halves[0].bias.mean(axis=0) - halves[1].bias.mean(axis=0)
    sd = np.sqrt(np.nanmean(halves[0].sigma, axis=0) ** 2 + np.nanmean(halves[1].sigma, axis=0) ** 2)
    z = d / sd
    return z, max(1.0, float(np.sqrt(np.mean(z**2)))), [h.status for h in halves]
