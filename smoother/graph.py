"""Building the factor graph of one log (window) from prepared sample-rate data.

Variables: ``X(i)`` Pose3 (R_nb, p_n), ``V(i)`` velocity n (m/s), ``B(i)`` imuBias.ConstantBias ([accel m/s²,
gyro rad/s], frame b) per keyframe; ``M(k)`` field µT (n) per QSMF period; ``H(0)`` hard iron µT (b);
``S(0)`` (when the gyro scale is estimated) the gyro-matrix correction δ (n_s,: scale, + misalignment) about
the current linearisation matrix (then ``B(i)`` is the effective bias of interval i, see
:func:`smoother.factors.scale_bias_between_error_func`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, H, M, S, V, W, X

from smoother.batch import CustomBatch, linear_scale_bias_links
from smoother.factors import gravity_error_func
from smoother.params import SmootherParams
from smoother.preintegrate import collapse_blocks

__all__ = ["Built", "Prepared", "build_graph", "gravity_error_func", "preintegrate", "time_ordering"]


@dataclass
class Prepared:
    """Sample-rate data of one window (internal).

    t_s (N,) s since the window's t0; dt_s (N,) sample hold times (0 at gaps and the end); gyro (N,3) rad/s;
    accel (N,3) m/s²; kf (K,) sample index of each keyframe; seg (K,) segment id (segments split at gaps);
    grav_f (K,3) stride-mean specific force in keyframe body frame (NaN = none); grav_level (K,) accel level
    (0,1,2; 2 or -1 = no factor); static (K,) bool keyframe interval inside a quasi-static period with
    static_gyro (K,3) its mean gyro; mag_z (L,3) µT readings with mag_kf (L,) keyframe, mag_dR (L,3,3),
    mag_period (L,) period id; hard_iron0 (3,) µT.
    """

    t_s: np.ndarray
    dt_s: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    kf: np.ndarray
    seg: np.ndarray
    grav_f: np.ndarray
    grav_level: np.ndarray
    static: np.ndarray
    static_gyro: np.ndarray
    static_n: np.ndarray
    mag_z: np.ndarray
    mag_kf: np.ndarray
    mag_dR: np.ndarray
    mag_period: np.ndarray
    hard_iron0: np.ndarray
    gyro_var_per_sample: float
    info: dict[str, Any] = field(default_factory=dict)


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


def preintegration_params(p: SmootherParams, rate_hz: float) -> Any:
    """gtsam PreintegrationParams (ENU, gravity −z) from the noise densities."""
    pp = gtsam.PreintegrationParams.MakeSharedU(p.gravity_m_s2)
    pp.setGyroscopeCovariance(np.eye(3) * p.gyro_noise_density**2)
    pp.setAccelerometerCovariance(np.eye(3) * p.accel_noise_density**2)
    pp.setIntegrationCovariance(np.eye(3) * 1e-8)
    del rate_hz
    return pp


def preintegrate(
    prep: Prepared, p: SmootherParams, bias_hat: np.ndarray, tick: Callable[[int], None] | None = None
) -> list[Any]:
    """One PreintegratedImuMeasurements per keyframe interval (None where the interval crosses a gap).

    ``bias_hat`` (K, 6) [accel, gyro] linearisation point per keyframe. Samples are collapsed into blocks of
    ``p.preintegration_block_s`` first (:func:`smoother.preintegrate.collapse_blocks`).
    """
    dt_med = max(float(np.median(prep.dt_s[prep.dt_s > 0])), 1e-9) if np.any(prep.dt_s > 0) else 1e-2
    pp = preintegration_params(p, 1.0 / dt_med)
    n_block = max(1, round(p.preintegration_block_s / dt_med)) if p.preintegration_block_s > 0 else 1
    kf = prep.kf
    K = len(kf)
    ok = prep.seg[:-1] == prep.seg[1:]
    a_eq, w_eq, t_eq, first = collapse_blocks(
        prep.accel, prep.gyro, prep.dt_s, kf[:-1], kf[1:], bias_hat[: max(K - 1, 0)], n_block
    )
    out: list[Any] = []
    rows = list(zip(list(a_eq), list(w_eq), t_eq.tolist()))  # the per-call indexing, once
    fl = first.tolist()
    okl = ok.tolist()
    for i in range(K - 1):
        if not okl[i]:
            out.append(None)
            continue
        b = bias_hat[i]
        pim = gtsam.PreintegratedImuMeasurements(pp, gtsam.imuBias.ConstantBias(b[:3], b[3:]))
        integ = pim.integrateMeasurement
        for a, w, dt in rows[fl[i] : fl[i + 1]]:
            integ(a, w, dt)
        out.append(pim)
        if tick is not None and i % 200 == 0:
            tick(min(200, K - 1 - i))
    return out


def build_graph(
    prep: Prepared,
    p: SmootherParams,
    pims: list[Any],
    *,
    stage: int,
    sigma_v: float,
    speed_pp: float,
    values: gtsam.Values,
    extent_m: float = float("inf"),
    scale: tuple[np.ndarray, np.ndarray, np.ndarray | float, np.ndarray | None] | None = None,
    velocity_h_factor: float | None = None,
    velocity_gm: tuple[float, float, float] | None = None,
    velocity_prior: bool = True,
    mag_rotation: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Built:
    """The whole factor graph of a window (stage 1: Huber on mag; stage 2: ``p.mag_loss``).

    ``scale`` = (A (K, 3, n_s), prior mean (n_s,), prior sigma (scalar or (n_s,)), C (K, 3, n_s) or None): add
    the gyro-matrix correction ``S(0)`` (scale, n_s = 3, or scale + misalignment, 6 or 9) with that prior, the
    scale-aware bias links and gravity factors (A from :func:`smoother.kinematics.scale_to_bias`, C from
    :func:`smoother.preintegrate.accel_scale_map`). ``velocity_h_factor``: the stage-2 horizontal factor of the
    velocity prior (None: ``p.velocity_horizontal_factor``, 1 when that is 'auto' — the caller resolves 'auto'
    from the log, :mod:`smoother.velocity`). ``velocity_gm`` = (τ s, σ_w m/s, σ_osc m/s), stage 2: instead of
    the horizontal zero-mean prior, a Gauss–Markov walking velocity W(i) (2, east/north; inserted in ``values``
    when missing) with W(i+1) − φ W(i) ~ N(0, σ_w² (1 − φ²)), φ = exp(−Δt/τ), W(0) ~ N(0, σ_w²), and
    V(i) − [W(i); 0] ~ N(0, diag(σ_osc, σ_osc, sigma_v)) (the stride oscillation around it, white).
    ``velocity_prior`` False: no velocity prior in this graph (whatever ``p.velocity_prior``).
    ``mag_rotation`` = (J_b (L, 3, 3), J_S (L, 3, n_s), b_g0 (L, 3)), with ``scale``: each magnetometer reading's
    rotation from its keyframe follows that keyframe's gyro bias and S(0) to first order
    (:func:`smoother.factors.mag_scale_error_func`; keys B(i), S(0) added to the magnetometer factors)."""
    g = p.gravity_m_s2
    graph = gtsam.NonlinearFactorGraph()
    K = len(prep.kf)
    counts = dict.fromkeys(
        ("imu", "bias_between", "prior", "gravity", "mag", "zero_rate", "velocity", "pseudo_position"), 0
    )
    active = {k: np.zeros(K, bool) for k in ("gravity", "mag", "zero_rate", "pseudo_position")}
    t_kf = prep.t_s[prep.kf]

    # gauge priors on the first keyframe of every segment: weak rotation (fixes heading), position
    pose_sig = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    first = np.flatnonzero(np.r_[True, prep.seg[1:] != prep.seg[:-1]])
    for i_first in first.tolist():
        graph.add(
            gtsam.PriorFactorPose3(X(i_first), values.atPose3(X(i_first)), gtsam.noiseModel.Diagonal.Sigmas(pose_sig))
        )
        counts["prior"] += 1
    bsig = np.r_[np.full(3, p.accel_bias_prior_m_s2), np.full(3, p.gyro_bias_prior_rad_s)]
    graph.add(gtsam.PriorFactorConstantBias(B(0), gtsam.imuBias.ConstantBias(), gtsam.noiseModel.Diagonal.Sigmas(bsig)))
    counts["prior"] += 1

    rw_base = np.array([p.accel_bias_rw] * 3 + [p.gyro_bias_rw] * 3)
    # the bias random walk over each interval (K − 1, 6), at once (the same arithmetic as per interval)
    link_rw = rw_base[None, :] * np.sqrt(np.maximum(np.diff(t_kf), 1e-3))[:, None]
    kx = [int(X(i)) for i in range(K)]
    kv = [int(V(i)) for i in range(K)]
    kb = [int(B(i)) for i in range(K)]
    add = graph.add
    for i in range(K - 1):
        pim = pims[i]
        if pim is not None:
            add(gtsam.ImuFactor(kx[i], kv[i], kx[i + 1], kv[i + 1], kb[i], pim))
            counts["imu"] += 1
        if scale is None:
            add(
                gtsam.BetweenFactorConstantBias(
                    kb[i], kb[i + 1], gtsam.imuBias.ConstantBias(), gtsam.noiseModel.Diagonal.Sigmas(link_rw[i])
                )
            )
    counts["bias_between"] += max(K - 1, 0)
    if scale is not None and K > 1:
        AC = scale[0] if scale[3] is None else np.concatenate([scale[3], scale[0]], axis=1)
        for f in linear_scale_bias_links(AC[1:] - AC[:-1], link_rw, values):
            add(f)
    if scale is not None:
        n_s = len(scale[1])
        graph.add(
            gtsam.PriorFactorVector(
                S(0), scale[1], gtsam.noiseModel.Diagonal.Sigmas(np.broadcast_to(scale[2], (n_s,)).astype(float))
            )
        )
        counts["prior"] += 1

    use_gm = False
    if p.velocity_prior and velocity_prior and velocity_gm is not None and stage >= 2:
        use_gm = True
        tau, s_w, s_osc = velocity_gm
        counts["velocity_gm"] = 0
        for i in range(K):
            if not values.exists(W(i)):
                values.insert(W(i), np.zeros(2))
        E = np.zeros((3, 2))
        E[0, 0] = E[1, 1] = 1.0
        wl = 1.0 / np.array([s_osc, s_osc, sigma_v])
        u2, u3 = gtsam.noiseModel.Unit.Create(2), gtsam.noiseModel.Unit.Create(3)
        for i in range(K):
            if prep.static[i]:
                continue
            err = values.atVector(V(i)) - E @ values.atVector(W(i))
            jf = gtsam.JacobianFactor(V(i), np.diag(wl), W(i), -E * wl[:, None], -err * wl, u3)
            graph.add(gtsam.LinearContainerFactor(jf, values))
            counts["velocity"] += 1
        for i in range(K - 1):
            phi = float(np.exp(-(t_kf[i + 1] - t_kf[i]) / tau))
            sg = s_w * np.sqrt(max(1.0 - phi**2, 1e-12))
            err = values.atVector(W(i + 1)) - phi * values.atVector(W(i))
            jf = gtsam.JacobianFactor(W(i), -phi * np.eye(2) / sg, W(i + 1), np.eye(2) / sg, -err / sg, u2)
            graph.add(gtsam.LinearContainerFactor(jf, values))
            counts["velocity_gm"] += 1
        graph.add(gtsam.PriorFactorVector(W(0), np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, s_w)))
        counts["velocity_gm"] += 1
    elif p.velocity_prior and velocity_prior:
        # stage 1 (cold start) keeps the isotropic prior: its basin; stage 2 (warm) the horizontal factor
        if velocity_h_factor is None:
            vh = p.velocity_horizontal_factor
            velocity_h_factor = 1.0 if isinstance(vh, str) else float(vh)
        h = sigma_v * (velocity_h_factor if stage >= 2 else 1.0)
        vn = gtsam.noiseModel.Diagonal.Sigmas(np.array([h, h, sigma_v]))
        z3 = np.zeros(3)
        for i in np.flatnonzero(~prep.static).tolist():
            graph.add(gtsam.PriorFactorVector(V(i), z3, vn))
            counts["velocity"] += 1

    batch: dict[str, Any] = {"g": g}
    if p.gravity:
        gsig = np.asarray(p.gravity_sigma_rad, dtype=np.float64)
        lv = prep.grav_level.astype(np.int64)
        sel = np.flatnonzero(((lv == 0) | (lv == 1)) & np.isfinite(prep.grav_f).all(axis=1))
        batch.update(
            grav_kf=sel, grav_f=prep.grav_f[sel], grav_sigma=g * gsig[lv[sel]], grav_k=float(p.gravity_huber_k)
        )
        if scale is not None and scale[3] is not None:
            batch.update(grav_C=np.ascontiguousarray(scale[3][sel]))
        counts["gravity"] += len(sel)
        active["gravity"][sel] = True

    if p.zero_rate:
        for i in range(K):
            if not prep.static[i]:
                continue
            s_g = np.sqrt(prep.gyro_var_per_sample / max(prep.static_n[i], 1)) + 1e-5
            sig6 = np.array([100.0, 100.0, 100.0, s_g, s_g, s_g])
            graph.add(
                gtsam.PriorFactorConstantBias(
                    B(i),
                    gtsam.imuBias.ConstantBias(np.zeros(3), prep.static_gyro[i]),
                    gtsam.noiseModel.Diagonal.Sigmas(sig6),
                )
            )
            graph.add(gtsam.PriorFactorVector(V(i), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 0.05)))
            counts["zero_rate"] += 1
            active["zero_rate"][i] = True

    d_i: list[int] = []
    d_j: list[int] = []
    d_s: list[float] = []
    if p.pseudo_position and speed_pp > 0:
        # displacement bounds at several baselines, sigma = min(speed × T, extent): the constraint follows the
        # actual extent of motion (a walker looping in a room vs a long walk); anchors every T keep it banded
        for baseline_s in p.pseudo_position_baselines_s:
            step = max(1, round(baseline_s * p.keyframe_hz))
            for i in range(0, K - step, step):
                j = i + step
                if prep.seg[i] != prep.seg[j]:
                    continue
                T = t_kf[j] - t_kf[i]
                dsig = max(min(speed_pp * T, extent_m), 0.5)
                d_i.append(i)
                d_j.append(j)
                d_s.append(dsig)
                counts["pseudo_position"] += 1
                active["pseudo_position"][i:j] = True

    periods: list[int] = []
    if p.mag and len(prep.mag_z):
        with_h = p.hard_iron == "estimate"
        periods = sorted(int(k) for k in np.unique(prep.mag_period))
        batch.update(
            mag_kf=prep.mag_kf.astype(np.int64),
            mag_period=prep.mag_period.astype(np.int64),
            mag_z=np.asarray(prep.mag_z, dtype=np.float64),
            mag_dRt=np.ascontiguousarray(np.swapaxes(prep.mag_dR, 1, 2)),
            mag_sigma=float(p.mag_sigma_uT),
            mag_loss="huber" if stage == 1 else p.mag_loss,
            mag_k=float(p.mag_loss_k),
            with_h=with_h,
        )
        if mag_rotation is not None and scale is not None:
            batch.update(mag_JB=mag_rotation[0], mag_JS=mag_rotation[1], mag_B0=mag_rotation[2])
        counts["mag"] += len(prep.mag_z)
        active["mag"][prep.mag_kf.astype(np.int64)] = True
        if with_h:
            graph.add(
                gtsam.PriorFactorPoint3(
                    H(0), prep.hard_iron0, gtsam.noiseModel.Isotropic.Sigma(3, p.hard_iron_prior_uT)
                )
            )
            counts["prior"] += 1

    if d_i:
        batch.update(disp_i=np.array(d_i, np.int64), disp_j=np.array(d_j, np.int64), disp_sigma=np.array(d_s))
    ordering = time_ordering(
        K,
        prep,
        periods,
        p.mag and p.hard_iron == "estimate" and len(prep.mag_z) > 0,
        with_s=scale is not None,
        with_w=use_gm,
    )
    return Built(graph, ordering, counts, active, periods, CustomBatch(**batch))


def time_ordering(
    K: int, prep: Prepared, periods: list[int], with_h: bool, with_s: bool = False, with_w: bool = False
) -> gtsam.Ordering:
    """Eliminate in time order (X, V, [W,] B per keyframe; each field after its period's last keyframe; H, then S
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
        keys += [X(i), V(i), W(i), B(i)] if with_w else [X(i), V(i), B(i)]
        for k in by_kf.get(i, []):
            keys.append(M(k))
    if with_h:
        keys.append(H(0))
    if with_s:
        keys.append(S(0))
    return gtsam.Ordering(keys)
