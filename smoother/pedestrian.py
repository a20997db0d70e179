"""Factor family 2: pedestrian pseudo-observations (the paper's limited-range constraint, following the motion's
extent) — a zero-mean prior on every keyframe velocity (a walker's speed is bounded) and bounds on the
displacement over several baselines, sigma min(speed × baseline, extent).

Their scales come from the log: stage 1 runs with the generous :data:`STAGE1_SPEED_M_S`; stage 2 takes the RMS
keyframe speed and the RMS extent of stage 1's trajectory (:func:`stage2_tuning`). Two properties of the log
shape them:

- clipping: where at least :data:`CLIP_FRACTION` of the samples are clipped (a runner's impacts beyond the
  accelerometer's range lose the same one-sided part every stride, so stage 1's vertical velocity is mostly that
  error), the speed is the horizontal (east/north) RMS speed, else the 3-D one;
- straight legs: the zero-mean prior treats the keyframe velocities as independent, which a walk along straight
  legs is not. Where the travel-direction correlation time T (:mod:`smoother.velocity`) is above
  :data:`STRAIGHT_WALK_THRESHOLD_S`, the horizontal sigma of stage 2's prior is loosened by the independent-draw
  equivalent √(2 T keyframe_hz), and the displacement bounds' speed and extent by the same factor (stage 1's
  trajectory, under the tight prior, understates both on a straight walk).
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import V, X

from smoother.inputs import GraphParts, Prepared
from smoother.velocity import DirectionCorrelation, auto_horizontal_factor

#: Stage 1's speed scale (m/s) of the velocity prior and the displacement bounds: above a brisk walk (cold
#: start: the prior must not pull the attitude before the trajectory is known).
STAGE1_SPEED_M_S = 2.0
#: Floor of the stage-2 speed scale (m/s): a slow walk's stage-1 RMS speed can be near 0 (standing).
MIN_SPEED_M_S = 0.5
#: Fraction (0–1) of the window's samples clipped (accelerometer or gyro at its range) from which the
#: horizontal RMS speed sets the scale: an ordinary walk clips no sample or a few per mille (a pocket's
#: impacts), a run a tenth or more.
CLIP_FRACTION = 0.03
#: Travel-direction correlation time (s) above which a walk counts as straight: between a walker turning in a
#: room (a few seconds) and straight legs (tens of seconds).
STRAIGHT_WALK_THRESHOLD_S = 4.5
#: Baselines (s) of the displacement bounds: a stride's multiple up to a minute and a half.
BASELINES_S = (10.0, 30.0, 90.0)
#: The extent bound is this × stage 1's RMS distance from the mean position (a walk's reach about its centre).
EXTENT_FACTOR = 2.0
#: Floor of the extent bound (m): a room.
MIN_EXTENT_M = 3.0
#: Floor of a displacement bound's sigma (m).
MIN_DISPLACEMENT_SIGMA_M = 0.5


@dataclass(frozen=True)
class PedestrianTuning:
    """The pseudo-observations' scales of one stage: velocity-prior sigma (m/s, vertical; horizontal × h_factor
    in stage 2), displacement-bound speed (m/s) and extent (m)."""

    sigma_v: float = STAGE1_SPEED_M_S
    speed_pp: float = STAGE1_SPEED_M_S
    extent: float = float("inf")
    h_factor: float = 1.0


def rms_speed(values: gtsam.Values, K: int, horizontal: bool = False) -> float:
    """RMS keyframe speed (m/s) of a solution; ``horizontal``: of the n-frame east/north components only."""
    v = np.array([values.atVector(V(i)) for i in range(K)])
    if horizontal:
        v = v[:, :2]
    return float(np.sqrt(np.mean(np.sum(v**2, axis=1))))


def rms_extent(values: gtsam.Values, K: int) -> float:
    """RMS distance (m) of the keyframe positions from their mean."""
    pos = np.array([values.atPose3(X(i)).translation() for i in range(K)])
    return float(np.sqrt(np.mean(np.sum((pos - pos.mean(axis=0)) ** 2, axis=1))))


def stage2_tuning(
    values: gtsam.Values, K: int, clipped_fraction: float, travel: DirectionCorrelation, keyframe_hz: float
) -> tuple[PedestrianTuning, bool]:
    """Stage 2's scales from stage 1's solution ``values`` (module docstring); returns (tuning, whether the
    horizontal speed was used)."""
    horizontal = clipped_fraction >= CLIP_FRACTION
    speed1 = max(MIN_SPEED_M_S, rms_speed(values, K, horizontal))
    extent = max(MIN_EXTENT_M, EXTENT_FACTOR * rms_extent(values, K))
    h = auto_horizontal_factor(travel.integral_s, STRAIGHT_WALK_THRESHOLD_S, 0.0, keyframe_hz=keyframe_hz)
    speed_pp = speed1
    if h > 1.0:
        speed_pp, extent = speed_pp * h, extent * h
    return PedestrianTuning(speed1, speed_pp, extent, h), horizontal


def add_velocity_prior(parts: GraphParts, prep: Prepared, tune: PedestrianTuning, stage: int) -> None:
    """A zero-mean prior on every keyframe velocity outside quasi-static periods (stage 1, cold start: isotropic;
    stage 2: the horizontal sigma × ``tune.h_factor``)."""
    h = tune.sigma_v * (tune.h_factor if stage >= 2 else 1.0)
    vn = gtsam.noiseModel.Diagonal.Sigmas(np.array([h, h, tune.sigma_v]))
    z3 = np.zeros(3)
    for i in np.flatnonzero(~prep.static).tolist():
        parts.graph.add(gtsam.PriorFactorVector(V(i), z3, vn))
        parts.counts["velocity"] += 1


def add_displacement_bounds(parts: GraphParts, prep: Prepared, tune: PedestrianTuning, keyframe_hz: float) -> None:
    """Displacement bounds at :data:`BASELINES_S`, sigma = min(speed × T, extent): the constraint follows the
    actual extent of motion (a walker looping in a room vs a long walk); anchors every T keep it banded."""
    if not tune.speed_pp > 0:
        return
    t_kf = prep.t_s[prep.kf]
    K = parts.K
    d_i: list[int] = []
    d_j: list[int] = []
    d_s: list[float] = []
    for baseline_s in BASELINES_S:
        step = max(1, round(baseline_s * keyframe_hz))
        for i in range(0, K - step, step):
            j = i + step
            if prep.seg[i] != prep.seg[j]:
                continue
            T = t_kf[j] - t_kf[i]
            d_i.append(i)
            d_j.append(j)
            d_s.append(max(min(tune.speed_pp * T, tune.extent), MIN_DISPLACEMENT_SIGMA_M))
            parts.counts["pseudo_position"] += 1
            parts.active["pseudo_position"][i:j] = True
    if d_i:
        parts.batch.update(disp_i=np.array(d_i, np.int64), disp_j=np.array(d_j, np.int64), disp_sigma=np.array(d_s))
