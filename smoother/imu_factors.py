"""Factor family 1: the IMU and its biases — preintegrated IMU factors between keyframes, the bias random walk,
the gauge priors on the first keyframe of every segment, the first bias's prior and the gyro-matrix prior.

Noise: the IMU factors take ``SmootherParams.gyro_noise_density`` / ``accel_noise_density`` (the sensor's white
noise with the motion term in quadrature), the bias links ``gyro_bias_rw`` / ``accel_bias_rw`` × √Δt.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, S, V, X

from smoother.batch import linear_scale_bias_links
from smoother.inputs import GraphParts, Prepared
from smoother.params import SmootherParams
from smoother.preintegrate import collapse_blocks

#: Samples are collapsed into blocks of this duration (s), two equivalent measurements each, before gtsam
#: preintegrates them (the same ΔR, Δv, Δp per keyframe interval, :mod:`smoother.preintegrate`; ~10× fewer
#: gtsam calls at 200 Hz). Chosen well below the stride period (~1 s) and the keyframe interval.
PREINTEGRATION_BLOCK_S = 0.1
#: gtsam's integration covariance (position from velocity), m²/s²·s: a numerical regulariser.
INTEGRATION_COVARIANCE = 1e-8
#: 1-sigma prior on the first gyro bias (rad/s): deliberately uninformative (11 deg/s, twice the ±5 deg/s
#: uncalibrated worst case of METHOD.md Table 1), so the log alone sets the bias.
GYRO_BIAS_PRIOR_RAD_S = 0.2
#: 1-sigma prior on the first accelerometer bias (m/s²; ≈ 60 mg, METHOD.md Table 1's worst case).
ACCEL_BIAS_PRIOR_M_S2 = 0.6
#: Gauge priors on the first pose of every segment: rotation (rad) and position (m), 1-sigma; weak — they fix
#: the heading and position gauge, not the attitude the gravity and magnetometer factors observe.
POSE_GAUGE_SIGMA = 1.0


def preintegration_params(p: SmootherParams) -> Any:
    """gtsam PreintegrationParams (ENU, gravity −z) from the noise densities."""
    pp = gtsam.PreintegrationParams.MakeSharedU(p.gravity_m_s2)
    pp.setGyroscopeCovariance(np.eye(3) * p.gyro_noise_density**2)
    pp.setAccelerometerCovariance(np.eye(3) * p.accel_noise_density**2)
    pp.setIntegrationCovariance(np.eye(3) * INTEGRATION_COVARIANCE)
    return pp


def preintegrate(
    prep: Prepared, p: SmootherParams, bias_hat: np.ndarray, tick: Callable[[int], None] | None = None
) -> list[Any]:
    """One PreintegratedImuMeasurements per keyframe interval (None where the interval crosses a gap).

    ``bias_hat`` (K, 6) [accel, gyro] linearisation point per keyframe. Samples are collapsed into blocks of
    :data:`PREINTEGRATION_BLOCK_S` first (:func:`smoother.preintegrate.collapse_blocks`).
    """
    dt_med = max(float(np.median(prep.dt_s[prep.dt_s > 0])), 1e-9) if np.any(prep.dt_s > 0) else 1e-2
    pp = preintegration_params(p)
    n_block = max(1, round(PREINTEGRATION_BLOCK_S / dt_med))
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


def add_imu_factors(
    parts: GraphParts,
    prep: Prepared,
    p: SmootherParams,
    pims: list[Any],
    values: gtsam.Values,
    scale: tuple[np.ndarray, np.ndarray, np.ndarray | float, np.ndarray | None] | None,
) -> None:
    """Gauge priors, the first bias's prior, the IMU factors, the bias links (scale-aware with ``scale``: the
    effective biases B(i) = b + A_i δ, :func:`smoother.batch.linear_scale_bias_links`) and the prior of S(0)."""
    graph, counts = parts.graph, parts.counts
    K = parts.K
    t_kf = prep.t_s[prep.kf]
    pose_sig = np.full(6, POSE_GAUGE_SIGMA)
    first = np.flatnonzero(np.r_[True, prep.seg[1:] != prep.seg[:-1]])
    for i_first in first.tolist():
        graph.add(
            gtsam.PriorFactorPose3(X(i_first), values.atPose3(X(i_first)), gtsam.noiseModel.Diagonal.Sigmas(pose_sig))
        )
        counts["prior"] += 1
    bsig = np.r_[np.full(3, ACCEL_BIAS_PRIOR_M_S2), np.full(3, GYRO_BIAS_PRIOR_RAD_S)]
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
