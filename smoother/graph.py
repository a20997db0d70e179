"""The factor graph of one log (window): the factor families assembled in a fixed order.

Variables: ``X(i)`` Pose3 (R_nb, p_n), ``V(i)`` velocity n (m/s), ``B(i)`` imuBias.ConstantBias ([accel m/s²,
gyro rad/s], frame b) per keyframe; ``M(k)`` field µT (n) per QSMF period; ``H(0)`` hard iron µT (b);
``S(0)`` (when the gyro scale is estimated) the gyro-matrix correction δ (n_s,: scale, + misalignment) about
the current linearisation matrix (then ``B(i)`` is the effective bias of interval i, see
:func:`smoother.factors.scale_bias_between_error_func`).

Families, one module each: IMU and bias (:mod:`smoother.imu_factors`), pedestrian velocity / displacement
(:mod:`smoother.pedestrian`), gravity direction (:mod:`smoother.gravity`), zero rate (:mod:`smoother.zero_rate`),
magnetometer fields (:mod:`smoother.magnetometer`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, H, M, S, V, X

from smoother.batch import CustomBatch
from smoother.factors import gravity_error_func
from smoother.gravity import add_gravity_factors
from smoother.imu_factors import add_imu_factors, preintegrate
from smoother.inputs import GraphParts, Prepared
from smoother.magnetometer import add_mag_factors
from smoother.params import SmootherParams
from smoother.pedestrian import PedestrianTuning, add_displacement_bounds, add_velocity_prior
from smoother.zero_rate import add_zero_rate_factors

__all__ = ["Built", "Prepared", "build_graph", "gravity_error_func", "preintegrate", "time_ordering"]


@dataclass
class Built:
    """A graph with the counts of factors by kind and the elimination ordering (internal)."""

    graph: gtsam.NonlinearFactorGraph  # the factors gtsam linearises in C++
    ordering: gtsam.Ordering
    counts: dict[str, int]
    kinds_active: dict[str, np.ndarray]  # kind -> (K,) bool per keyframe
    periods: list[int]
    batch: CustomBatch | None = None  # the custom factors, linearised in bulk (smoother.batch)

    def linearize(self, values: gtsam.Values) -> gtsam.GaussianFactorGraph:
        """The whole graph linearised at ``values`` (whitened)."""
        lin = self.graph.linearize(values)
        if self.batch is not None:
            self.batch.linearize_into(values, lin)
        return lin

    def error(self, values: gtsam.Values) -> float:
        """The whole graph's error at ``values``."""
        return float(self.graph.error(values)) + (0.0 if self.batch is None else self.batch.error(values))

    def nonlinear(self) -> gtsam.NonlinearFactorGraph:
        """One NonlinearFactorGraph with the custom factors as ``gtsam.CustomFactor`` s (the reference form)."""
        out = gtsam.NonlinearFactorGraph(self.graph)
        if self.batch is not None:
            for f in self.batch.factors():
                out.add(f)
        return out


def build_graph(
    prep: Prepared,
    p: SmootherParams,
    pims: list[Any],
    *,
    stage: int,
    tune: PedestrianTuning,
    values: gtsam.Values,
    scale: tuple[np.ndarray, np.ndarray, np.ndarray | float, np.ndarray | None] | None = None,
    mag_rotation: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Built:
    """The whole factor graph of a window (stage 1: Huber on the magnetometer; stage 2: Cauchy).

    ``tune``: the pedestrian pseudo-observations' scales of this stage (:mod:`smoother.pedestrian`).
    ``scale`` = (A (K, 3, n_s), prior mean (n_s,), prior sigma (scalar or (n_s,)), C (K, 3, n_s) or None): add
    the gyro-matrix correction ``S(0)`` (scale, n_s = 3, or scale + misalignment, 6) with that prior, the
    scale-aware bias links and gravity factors (A from :func:`smoother.kinematics.scale_to_bias`, C from
    :func:`smoother.preintegrate.accel_scale_map`). ``mag_rotation``, with ``scale``: the readings' rotations
    from their keyframes follow B(i) and S(0) to first order (:func:`smoother.magnetometer.add_mag_factors`)."""
    parts = GraphParts(len(prep.kf))
    parts.batch["g"] = p.gravity_m_s2
    add_imu_factors(parts, prep, p, pims, values, scale)
    if p.uses("velocity"):
        add_velocity_prior(parts, prep, tune, stage)
    if p.uses("gravity"):
        add_gravity_factors(parts, prep, p.gravity_m_s2, None if scale is None else scale[3])
    if p.uses("zero_rate"):
        add_zero_rate_factors(parts, prep)
    if p.uses("pseudo_position"):
        add_displacement_bounds(parts, prep, tune, p.keyframe_hz)
    periods: list[int] = []
    with_mag = p.uses("mag") and len(prep.mag_z) > 0
    if with_mag:
        periods = add_mag_factors(parts, prep, p.mag_sigma_uT, stage, mag_rotation if scale is not None else None)
    ordering = time_ordering(parts.K, prep, periods, with_mag, with_s=scale is not None)
    return Built(parts.graph, ordering, parts.counts, parts.active, periods, CustomBatch(**parts.batch))


def time_ordering(K: int, prep: Prepared, periods: list[int], with_h: bool, with_s: bool = False) -> gtsam.Ordering:
    """Eliminate in time order (X, V, B per keyframe; each field after its period's last keyframe; H, then S
    last)."""
    last_kf: dict[int, int] = {}
    for L in range(len(prep.mag_period)):
        k = int(prep.mag_period[L])
        last_kf[k] = max(last_kf.get(k, -1), int(prep.mag_kf[L]))
    by_kf: dict[int, list[int]] = {}
    for k in periods:
        by_kf.setdefault(last_kf[k], []).append(k)
    keys: list[int] = []
    for i in range(K):
        keys += [X(i), V(i), B(i)]
        for k in by_kf.get(i, []):
            keys.append(M(k))
    if with_h:
        keys.append(H(0))
    if with_s:
        keys.append(S(0))
    return gtsam.Ordering(keys)
