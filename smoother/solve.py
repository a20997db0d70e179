"""Gauss–Newton driven from Python (a CustomFactor inside gtsam's C++ optimizers gets a copy of the whole
Values on every callback), with time-ordered elimination, a QR fallback and Bayes-net marginals
(:func:`smoother.covariance.bayes_net_covariances`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, S, X

from smoother.covariance import bayes_net_covariances


class Problem(Protocol):
    """What the solver needs of a graph: a ``gtsam.NonlinearFactorGraph`` or :class:`smoother.graph.Built`."""

    def linearize(self, values: gtsam.Values) -> gtsam.GaussianFactorGraph: ...

    def error(self, values: gtsam.Values) -> float: ...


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
    line_steps: list[float] = field(default_factory=list)  # accepted fraction of each Gauss–Newton step
    split_s: dict[str, float] = field(default_factory=dict)  # linearize / eliminate / line_search seconds
    # the Bayes net of the last elimination (at the values before the last step; for the marginals at
    # convergence, where that step is below the tolerance): saves one linearisation and elimination
    bayes_net: gtsam.GaussianBayesNet | None = None
    linear: gtsam.GaussianFactorGraph | None = None  # the linear system ``bayes_net`` eliminated


def _eliminate(lin: gtsam.GaussianFactorGraph, ordering: gtsam.Ordering) -> tuple[gtsam.GaussianBayesNet, bool]:
    """Cholesky elimination, QR where Cholesky rejects the system as indeterminate. Returns (net, used QR)."""
    try:
        return lin.eliminateSequential(ordering), False
    except RuntimeError:
        return lin.eliminateSequential(ordering, gtsam.EliminateQR), True


def _expmap_V(w: np.ndarray) -> np.ndarray:
    """SO(3)'s left Jacobian V(ω) (n, 3, 3) for rotation vectors ω (n, 3): Pose3's Expmap translation is V(ω) ρ."""
    th2 = np.einsum("ni,ni->n", w, w)
    th = np.sqrt(th2)
    small = th2 < 1e-12
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ths)) / np.where(small, 1.0, th2))
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ths - np.sin(ths)) / (ths * np.where(small, 1.0, th2)))
    W = np.zeros((len(w), 3, 3))
    W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    W[:, 1, 0], W[:, 2, 0], W[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)


def retract(values: gtsam.Values, delta: gtsam.VectorValues, step: float, n_kf: int) -> gtsam.Values:
    """``values`` moved by ``step`` × ``delta``, with the pose steps X(0..n_kf−1) taken as R Exp(ω), t + R ρ.

    gtsam's Pose3 retraction is the exponential map, t + R V(ω) ρ: it couples the translation step to the
    rotation step, and on these graphs the positions are weak (the whole track can shift by metres in one
    Gauss–Newton step) while Δp between keyframes is known to millimetres, so the second-order term
    ½ R [ω×] ρ (centimetres for a 1° step on a 6 m shift, and ω differs between neighbouring keyframes) made the
    line search accept only 1/8–1/4 of the steps after the gyro-matrix variable enters. Both retractions agree
    to first order, so the Gauss–Newton step (from gtsam's Jacobians) is the same; only the curve it is applied
    along differs: here the n-frame shift is linear in ρ, ρ is fed to gtsam as V(ω)⁻¹ ρ."""
    d = delta.scale(step)
    if n_kf == 0:
        return values.retract(d)
    keys = [X(i) for i in range(n_kf)]
    xi = np.asarray(d.vector(keys)).reshape(n_kf, 6)
    rho = np.linalg.solve(_expmap_V(xi[:, :3]), xi[:, 3:, None])[:, :, 0]
    xi[:, 3:] = rho
    fix = gtsam.VectorValues()
    insert = fix.insert
    for k, row in zip(keys, xi):
        insert(k, row)
    d.update(fix)
    return values.retract(d)


def gyro_bias_step(delta: gtsam.VectorValues, n_kf: int) -> float:
    """Largest gyro-bias change (rad/s) in a Gauss–Newton step."""
    if n_kf == 0:
        return 0.0
    d = np.asarray(delta.vector([B(i) for i in range(n_kf)])).reshape(n_kf, 6)
    return float(np.max(np.abs(d[:, 3:])))


def gauss_newton(
    graph: Problem,
    values: gtsam.Values,
    ordering: gtsam.Ordering,
    n_kf: int,
    max_iterations: int,
    bias_tol: float,
    tick: Callable[[], None] | None = None,
    predictive_stop: bool = True,
) -> Solution:
    """Gauss–Newton with backtracking; stops when no keyframe gyro bias moves by more than ``bias_tol``.

    ``predictive_stop``: also stop after a full step whose successor, predicted at the last contraction rate
    (step_k² / step_{k−1}, two full steps in a row), is below ``bias_tol`` — it saves the iteration that only
    confirms convergence (Gauss–Newton contracts at least that fast here: measured 4.5e-2, 2.4e-4, 9.8e-7 rad/s)."""
    err0 = graph.error(values)
    err = err0
    bn: gtsam.GaussianBayesNet | None = None
    used_qr = False
    times: list[float] = []
    line_steps: list[float] = []
    step_b = float("inf")
    prev_full: float | None = None  # the previous iteration's bias step, if it was a full one
    converged = False
    it = 0
    msg = ""
    split = {"linearize": 0.0, "eliminate": 0.0, "line_search": 0.0}
    for it in range(1, max_iterations + 1):
        t0 = time.perf_counter()
        lin = graph.linearize(values)
        t1 = time.perf_counter()
        split["linearize"] += t1 - t0
        try:
            bn, qr = _eliminate(lin, ordering)
            delta = bn.optimize()
        except RuntimeError as e:
            msg = f"linear solve failed at iteration {it}: {e}"
            times.append(time.perf_counter() - t0)
            break
        used_qr |= qr
        t2 = time.perf_counter()
        split["eliminate"] += t2 - t1
        step = 1.0
        accepted = False
        full_b = gyro_bias_step(delta, n_kf)
        for _ in range(10):
            cand = retract(values, delta, step, n_kf)
            e_new = graph.error(cand)
            if np.isfinite(e_new) and e_new <= err * (1 + 1e-12) + 1e-12:
                accepted = True
                break
            step *= 0.5
        times.append(time.perf_counter() - t0)
        split["line_search"] += time.perf_counter() - t2
        line_steps.append(step if accepted else 0.0)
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
        if predictive_stop and step == 1.0 and prev_full is not None and step_b < prev_full:
            if step_b * step_b / prev_full < bias_tol:
                converged = True
                break
        prev_full = step_b if step == 1.0 else None
    else:
        msg = (
            f"no convergence in max_iterations={max_iterations} (last gyro-bias step {step_b:.2e} rad/s > "
            f"bias_tol_rad_s={bias_tol:.1e}); raise SmootherParams.max_iterations"
        )
    return Solution(
        values, converged, it, float(err0), float(err), float(step_b), used_qr, times, msg, line_steps, split, bn, lin
    )


__all__ = ["Problem", "Solution", "bayes_net_covariances", "bias_marginals", "gauss_newton", "retract"]


def bias_marginals(
    graph: Problem,
    values: gtsam.Values,
    ordering: gtsam.Ordering,
    n_kf: int,
    scale_A: np.ndarray | None = None,
    scale_C: np.ndarray | None = None,
    bayes_net: gtsam.GaussianBayesNet | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Marginal covariance diagonals (K, 6) [accel, gyro] of every B(i), from a time-ordered elimination at
    ``values``: Cholesky, or QR where Cholesky rejects the system as indeterminate (as gtsam.Marginals can on
    these graphs: weak position, strong rotation).

    With a gyro-matrix variable ``S(0)`` (n_s,) (``scale_A`` (K, 3, n_s), and optionally ``scale_C`` (K, 3, n_s)
    the accelerometer share), the parts are those of the true biases B(i) − [C_i; A_i] S (cross-covariances from
    the recursion) and the second result is Cov(S) (n_s, n_s).

    ``bayes_net``: an elimination to reuse (:attr:`Solution.bayes_net` of a converged solve) instead of
    linearising and eliminating at ``values``."""
    bn = bayes_net if bayes_net is not None else _eliminate(graph.linearize(values), ordering)[0]
    blocks = bayes_net_covariances(bn)
    kbs = [int(B(i)) for i in range(n_kf)]
    Cbb = blocks.stack(kbs, kbs, 6, 6)
    out = np.diagonal(Cbb, axis1=1, axis2=2).copy()
    if scale_A is None:
        return out, None
    ks = int(S(0))
    Css = blocks[(ks, ks)]
    n_s = Css.shape[0]
    Cbs = blocks.stack(kbs, [ks] * n_kf, 6, n_s)  # zero where B(i) and S share no clique
    # diag(Cxx − Cxs Tᵀ − T Cxsᵀ + T Css Tᵀ) per keyframe, for the gyro rows (T = A) and the accelerometer rows
    for rows, T in ((slice(3, 6), scale_A), (slice(0, 3), scale_C)):
        if T is None:
            continue
        T = np.asarray(T, dtype=np.float64)
        Cxs = Cbs[:, rows]
        out[:, rows] += -2.0 * np.sum(Cxs * T, axis=2) + np.sum((T @ Css) * T, axis=2)
    return out, Css
