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
from gtsam.symbol_shorthand import B, S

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


def _solve_linear(lin: gtsam.GaussianFactorGraph, ordering: gtsam.Ordering) -> tuple[gtsam.VectorValues, bool]:
    try:
        return lin.eliminateSequential(ordering).optimize(), False
    except RuntimeError:
        return lin.eliminateSequential(ordering, gtsam.EliminateQR).optimize(), True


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
) -> Solution:
    """Gauss–Newton with backtracking; stops when no keyframe gyro bias moves by more than ``bias_tol``."""
    err0 = graph.error(values)
    err = err0
    used_qr = False
    times: list[float] = []
    line_steps: list[float] = []
    step_b = float("inf")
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
            delta, qr = _solve_linear(lin, ordering)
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
            cand = values.retract(delta if step == 1.0 else delta.scale(step))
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
    else:
        msg = (
            f"no convergence in max_iterations={max_iterations} (last gyro-bias step {step_b:.2e} rad/s > "
            f"bias_tol_rad_s={bias_tol:.1e}); raise SmootherParams.max_iterations"
        )
    return Solution(
        values, converged, it, float(err0), float(err), float(step_b), used_qr, times, msg, line_steps, split
    )


__all__ = ["Problem", "Solution", "bayes_net_covariances", "bias_marginals", "gauss_newton"]


def bias_marginals(
    graph: Problem,
    values: gtsam.Values,
    ordering: gtsam.Ordering,
    n_kf: int,
    scale_A: np.ndarray | None = None,
    scale_C: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Marginal covariance diagonals (K, 6) [accel, gyro] of every B(i), from a time-ordered elimination at
    ``values``: Cholesky, or QR where Cholesky rejects the system as indeterminate (as gtsam.Marginals can on
    these graphs: weak position, strong rotation).

    With a gyro-matrix variable ``S(0)`` (n_s,) (``scale_A`` (K, 3, n_s), and optionally ``scale_C`` (K, 3, n_s)
    the accelerometer share), the parts are those of the true biases B(i) − [C_i; A_i] S (cross-covariances from
    the recursion) and the second result is Cov(S) (n_s, n_s)."""
    lin = graph.linearize(values)
    try:
        bn = lin.eliminateSequential(ordering)
    except RuntimeError:
        bn = lin.eliminateSequential(ordering, gtsam.EliminateQR)
    blocks = bayes_net_covariances(bn)
    out = np.array([np.diag(blocks[(int(B(i)), int(B(i)))]) for i in range(n_kf)])
    if scale_A is None:
        return out, None
    ks = int(S(0))
    Css = blocks[(ks, ks)]
    n_s = Css.shape[0]
    for i in range(n_kf):
        kb = int(B(i))
        Cbs = blocks[(kb, ks)] if (kb, ks) in blocks else np.zeros((6, n_s))
        Cbb = blocks[(kb, kb)]
        for rows, T in ((slice(3, 6), scale_A[i]), (slice(0, 3), None if scale_C is None else scale_C[i])):
            if T is None:
                continue
            Cxs = Cbs[rows]
            Cxx = Cbb[rows, rows] - Cxs @ T.T - T @ Cxs.T + T @ Css @ T.T
            out[i, rows] = np.diag(Cxx)
    return out, Css
