"""Gauss–Newton driven from Python (a CustomFactor inside gtsam's C++ optimizers gets a copy of the whole
Values on every callback), with time-ordered elimination, a QR fallback and Bayes-tree marginals."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, S
from scipy.linalg.lapack import dtrtri as _dtrtri


@dataclass
class Solution:
    """Result of :func:`gauss_newton` (internal): values, convergence facts, per-iteration timings."""

    values: gtsam.Values
    converged: bool
    iterations: int
    initial_error: float
    final_error: float
    max_bias_step: float
    used_qr: bool
    iter_times_s: list[float] = field(default_factory=list)
    message: str = ""


def _solve_linear(lin: gtsam.GaussianFactorGraph, ordering: gtsam.Ordering) -> tuple[gtsam.VectorValues, bool]:
    try:
        return lin.eliminateSequential(ordering).optimize(), False
    except RuntimeError:
        return lin.eliminateSequential(ordering, gtsam.EliminateQR).optimize(), True


def gyro_bias_step(delta: gtsam.VectorValues, n_kf: int) -> float:
    """Largest gyro-bias change (rad/s) in a Gauss–Newton step."""
    m = 0.0
    for i in range(n_kf):
        m = max(m, float(np.max(np.abs(delta.at(B(i))[3:]))))
    return m


def gauss_newton(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    ordering: gtsam.Ordering,
    n_kf: int,
    max_iterations: int,
    bias_tol: float,
    tick: Callable[[], None] | None = None,
) -> Solution:
    """Gauss–Newton with backtracking; stops when no keyframe gyro bias moves by more than ``bias_tol``."""
    err0 = graph.error(values)
    err = err0
    used_qr = False
    times: list[float] = []
    step_b = float("inf")
    converged = False
    it = 0
    msg = ""
    for it in range(1, max_iterations + 1):
        t0 = time.perf_counter()
        lin = graph.linearize(values)
        try:
            delta, qr = _solve_linear(lin, ordering)
        except RuntimeError as e:
            msg = f"linear solve failed at iteration {it}: {e}"
            times.append(time.perf_counter() - t0)
            break
        used_qr |= qr
        step = 1.0
        accepted = False
        full_b = gyro_bias_step(delta, n_kf)
        for _ in range(10):
            cand = values.retract(delta if step == 1.0 else delta.scale(step))
            e_new = graph.error(cand)
            if np.isfinite(e_new) and e_new <= err * (1 + 1e-12) + 1e-12:
                accepted = True
                break
            step *= 0.5
        times.append(time.perf_counter() - t0)
        if tick is not None:
            tick()
        step_b = full_b * step
        if not accepted:
            # no decrease along the Gauss–Newton direction: at a (local) minimum within numerical precision
            converged = full_b < 10 * bias_tol
            msg = "" if converged else f"no cost decrease at iteration {it} (bias step {full_b:.2e} rad/s)"
            break
        values = cand
        err = e_new
        if step_b < bias_tol:
            converged = True
            break
    else:
        msg = (
            f"no convergence in max_iterations={max_iterations} (last gyro-bias step {step_b:.2e} rad/s > "
            f"bias_tol_rad_s={bias_tol:.1e}); raise SmootherParams.max_iterations"
        )
    return Solution(values, converged, it, float(err0), float(err), float(step_b), used_qr, times, msg)


_UNIT_TOL = 1e-08 + 1e-05 * 1.0  # np.allclose(x, 1.0) tolerance


def _inv_upper(R: np.ndarray) -> np.ndarray:
    """R⁻¹ of a conditional's (n, n) R (upper triangular from the elimination): LAPACK trtri, falling back to a
    general solve if R is not triangular or trtri reports singularity."""
    if R.shape[0] == R.shape[1] and not np.any(np.tril(R, -1)):
        inv, info = _dtrtri(R, lower=0)
        if info == 0:
            return np.asarray(inv)
    return np.linalg.solve(R, np.eye(R.shape[0]))


def bayes_net_covariances(bn: gtsam.GaussianBayesNet) -> dict[tuple[int, int], np.ndarray]:
    """Covariance blocks of a sequential Bayes net (one frontal per conditional) for every pair of variables
    that share a clique (each variable with itself and with its separator), by the sparse-inverse
    (Takahashi) recursion over the elimination order — linear in the number of conditionals.

    Each conditional is R x_f + S x_sep = d (whitened); from the last eliminated variable back,
    Σ_fs = −R⁻¹ S Σ_ss and Σ_ff = R⁻¹ R⁻ᵀ − R⁻¹ S Σ_sf. Returns {(f, f): Σ_ff, (f, s): Σ_fs}.
    """
    blocks: dict[tuple[int, int], np.ndarray] = {}
    dims: dict[int, int] = {}

    def get(a: int, b: int) -> np.ndarray:
        if (a, b) in blocks:
            return blocks[(a, b)]
        return blocks[(b, a)].T

    for ci in range(bn.size() - 1, -1, -1):
        c = bn.at(ci)
        keys = [int(k) for k in c.keys()]
        f = keys[0]
        R = np.asarray(c.R())
        model = c.get_model()
        w = None
        if model is not None:
            sig = np.asarray(model.sigmas())
            # the test of np.allclose(sig, 1.0) without its overhead (this loop is the hot path)
            if not bool(np.all(np.abs(sig - 1.0) <= _UNIT_TOL)):
                w = 1.0 / sig
        if w is not None:
            R = R * w[:, None]
        dims[f] = R.shape[1]
        Rinv = _inv_upper(R)
        sep = keys[1:]
        if sep:
            S = np.asarray(c.S())
            if w is not None:
                S = S * w[:, None]
            offs = np.cumsum([0] + [dims[k] for k in sep])
            n = int(offs[-1])
            Sss = np.empty((n, n))
            for a, ka in enumerate(sep):
                for b in range(a, len(sep)):
                    blk = get(ka, sep[b])
                    Sss[offs[a] : offs[a + 1], offs[b] : offs[b + 1]] = blk
                    if b != a:
                        Sss[offs[b] : offs[b + 1], offs[a] : offs[a + 1]] = blk.T
            G = -Rinv @ S
            Sfs = G @ Sss
            Sff = Rinv @ Rinv.T + Sfs @ G.T
            for j, k in enumerate(sep):
                blocks[(f, k)] = Sfs[:, offs[j] : offs[j + 1]]
        else:
            Sff = Rinv @ Rinv.T
        blocks[(f, f)] = 0.5 * (Sff + Sff.T)
    return blocks


def bias_marginals(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    ordering: gtsam.Ordering,
    n_kf: int,
    scale_A: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Marginal covariance diagonals (K, 6) [accel, gyro] of every B(i), from a time-ordered QR elimination at
    ``values`` (gtsam.Marginals' Cholesky can reject these graphs as indeterminate).

    With a scale variable ``S(0)`` (``scale_A`` (K, 3, 3) given), the gyro part is that of the true bias
    B(i) − A_i S (cross-covariances from the recursion) and the second result is Cov(S) (3, 3)."""
    lin = graph.linearize(values)
    bn = lin.eliminateSequential(ordering, gtsam.EliminateQR)
    blocks = bayes_net_covariances(bn)
    out = np.array([np.diag(blocks[(int(B(i)), int(B(i)))]) for i in range(n_kf)])
    if scale_A is None:
        return out, None
    ks = int(S(0))
    Css = blocks[(ks, ks)]
    for i in range(n_kf):
        kb = int(B(i))
        Cbs = blocks[(kb, ks)][3:] if (kb, ks) in blocks else np.zeros((3, 3))
        A = scale_A[i]
        Cgg = blocks[(kb, kb)][3:, 3:] - Cbs @ A.T - A @ Cbs.T + A @ Css @ A.T
        out[i, 3:] = np.diag(Cgg)
    return out, Css
