"""What the factor families share: the prepared sample-rate data of a window (:class:`Prepared`) and the graph
being assembled (:class:`GraphParts`). Internal to the smoother."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gtsam
import numpy as np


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


#: Factor kinds counted in :attr:`GraphParts.counts`.
COUNT_KINDS = ("imu", "bias_between", "prior", "gravity", "mag", "zero_rate", "velocity", "pseudo_position")
#: Kinds whose per-keyframe activity is reported as constraint intervals.
ACTIVE_KINDS = ("gravity", "mag", "zero_rate", "pseudo_position")


@dataclass
class GraphParts:
    """The graph of one window while the factor families add to it (internal): the gtsam factors in the order
    added, the custom factors' bulk inputs (:class:`smoother.batch.CustomBatch` keywords), factor counts by kind
    and per-keyframe activity by kind."""

    K: int
    graph: gtsam.NonlinearFactorGraph = field(default_factory=gtsam.NonlinearFactorGraph)
    batch: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    active: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.counts = dict.fromkeys(COUNT_KINDS, 0)
        self.active = {k: np.zeros(self.K, bool) for k in ACTIVE_KINDS}


@dataclass(frozen=True)
class Mode:
    """How one solve of the smoother runs, decided by the smoother itself (internal, not a setting).

    - ``misalignment``: 'auto' (the log decides whether the symmetric gyro misalignment is in it,
      :func:`smoother.gyro_matrix.misalignment_test`), or the model decided on the whole log / the first window:
      'off' (scale only) or 'symmetric';
    - ``unit_weight``: the bias sigma × √(χ²/dof) (off in the misalignment test's halves, which measure the
      model's own over-confidence);
    - ``residual_correlation``: the bias sigma × √c of the residuals' time correlation (off in the halves);
    - ``rw_unscaled``: the unit weight does not shrink the bias random walk (:mod:`smoother.unit_weight`):
      where the log's sigma gets no split-half check (logs longer than ``window_s`` or too short to split).
    """

    misalignment: str = "auto"
    unit_weight: bool = True
    residual_correlation: bool = True
    rw_unscaled: bool = False
