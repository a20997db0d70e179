"""The unit-weight factor on the readings, not on the gyro-bias random walk (:mod:`smoother.sigma`, step 2).

The unit weight multiplies every bias sigma by v = √(χ²/dof): it treats every noise model as mis-scaled by
the same factor. χ²/dof is set by the readings (magnetometer, gravity, preintegrated IMU: ≈ 0.1 on the simulated
walks, whose noise the models overstate ~3×); the gyro-bias random walk is a process the residuals hardly measure.
Scaling it too (v ≈ 0.33) makes the model's walk 5e-5 rad/s/√s an effective 1.6e-5, below the simulator's own
2e-5 plus its warm-up drift: where the sigma is set by the walk — in the middle of a long log — it is then
over-confident (the simulated hour's z, bench/RESULTS.md smoother "Session 6").

:func:`rw_unscaled_bayes_net` eliminates the solution's linear system with the gyro rows of every bias link
B(i)–B(i+1) whitened by v < 1 more loosely, so that after the sigma's × v the walk keeps the model's
``gyro_bias_rw`` (the readings are still rescaled by v). v ≥ 1 is left alone (the walk is then inflated with the
rest, as before). The estimate is not changed: only the marginals see the looser links.
"""

from __future__ import annotations

from typing import Protocol

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, S

__all__ = ["bias_link_indices", "rw_unscaled_bayes_net"]


def bias_link_indices(graph: gtsam.NonlinearFactorGraph, n_kf: int) -> list[int]:
    """Indices in ``graph`` of the bias links: the 6-row factors on B(i), B(i+1) (and S(0) with the gyro matrix)."""
    kb = {int(B(i)): i for i in range(n_kf)}
    ks = int(S(0))
    out: list[int] = []
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None or f.dim() != 6:
            continue
        keys = list(f.keys())
        if len(keys) not in (2, 3) or keys[0] not in kb or kb.get(keys[1]) != kb[keys[0]] + 1:
            continue
        if len(keys) == 3 and keys[2] != ks:
            continue
        out.append(i)
    return out


def _loosened(f: gtsam.JacobianFactor, row_scale: np.ndarray) -> gtsam.JacobianFactor:
    """The whitened factor ``f`` with its rows multiplied by ``row_scale`` (6,)."""
    A, b = f.jacobian()
    keys = list(f.keys())
    A = A * row_scale[:, None]
    b = b * row_scale
    unit = gtsam.noiseModel.Unit.Create(6)
    if len(keys) == 2:
        return gtsam.JacobianFactor(keys[0], A[:, :6], keys[1], A[:, 6:12], b, unit)
    return gtsam.JacobianFactor(keys[0], A[:, :6], keys[1], A[:, 6:12], keys[2], A[:, 12:], b, unit)


class Linearizable(Protocol):
    """What :func:`rw_unscaled_bayes_net` needs of a graph (:class:`smoother.graph.Built`)."""

    graph: gtsam.NonlinearFactorGraph

    def linearize(self, values: gtsam.Values) -> gtsam.GaussianFactorGraph: ...


def rw_unscaled_bayes_net(
    built: Linearizable,
    values: gtsam.Values,
    n_kf: int,
    v: float,
    ordering: gtsam.Ordering,
    linear: gtsam.GaussianFactorGraph | None = None,
) -> gtsam.GaussianBayesNet:
    """Time-ordered elimination at ``values`` of ``built`` (:class:`smoother.graph.Built`) with the gyro rows
    (3:6 of [accel, gyro]) of every bias link multiplied by ``v`` (0 < v < 1: the link's sigma ÷ v), for the
    marginals (:func:`smoother.solve.bias_marginals` ``bayes_net``). ``linear``: ``built`` already linearised
    (the solve's last system, :attr:`smoother.solve.Solution.linear`) instead of at ``values``."""
    from smoother.solve import _eliminate

    lin = linear if linear is not None else built.linearize(values)
    links = set(bias_link_indices(built.graph, n_kf))
    scale = np.r_[np.ones(3), np.full(3, float(v))]
    out = gtsam.GaussianFactorGraph()
    for i in range(lin.size()):
        f = lin.at(i)
        if i in links:
            f = _loosened(f if isinstance(f, gtsam.JacobianFactor) else gtsam.JacobianFactor(f), scale)
        out.push_back(f)
    return _eliminate(out, ordering)[0]
