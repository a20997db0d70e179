"""A truth of the gyro bias from a log's long still periods: :func:`static_target`.

While the device is at rest the gyro reads its bias plus noise, so the mean gyro over a still period is a truth of
the bias during that period, independent of any estimator's model (as the paper's protocol: each walk ended with
a quasi-static period whose gyro average is the reference bias). Periods come from the offline quasi-static
detector (:func:`imu.detect.quasi_static`, which drops blocks where gravity or the field drift in the body frame,
i.e. slow pans); only periods of at least ``StaticParams.min_duration_s`` count.

The 1-sigma of a period's mean, per axis, is the noise over the length: ``s / sqrt(n_eff)`` with ``s`` the sample
std of the gyro in the period and ``n_eff = n (1 - rho) / (1 + rho)`` the effective number of samples of an AR(1)
sequence with the lag-1 autocorrelation ``rho`` of the readings (clipped to [0, 0.99]; low-pass filtered or
tremor-shaken readings are correlated). A residual slow rotation the detector lets through (its drift limit,
``QuasiStaticParams.max_rotation_rad_s``) is not in this sigma. Estimators that use the still period themselves
(zero-rate updates) are scored there on data they saw; the score still says how close they get to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from compare.errors import CompareError
from compare.reference import Target
from imu.columns import BIAS, END_NS, SIGMA, START_NS, T_NS
from imu.correlation import mean_sigma
from imu.detect import QuasiStaticParams, quasi_static
from imu.recording import Recording


@dataclass(frozen=True)
class StaticParams:
    """Settings of the still-period truth.

    - ``min_duration_s``: shortest still period used, s (5.0: at phone gyro noise of 0.2–0.5 deg/s per sample
      and 100 Hz or more, 5 s gives a mean good to ~0.02 deg/s, well below the 0.1 deg/s threshold).
    - ``quasi_static``: the detector's settings (its documented defaults).
    """

    min_duration_s: float = 5.0
    quasi_static: QuasiStaticParams = field(default_factory=QuasiStaticParams)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_duration_s) and self.min_duration_s > 0):
            raise CompareError(f"StaticParams.min_duration_s must be a positive number of seconds, "
                               f"got {self.min_duration_s}")


def static_periods(rec: Recording, params: StaticParams = StaticParams()) -> pd.DataFrame:
    """The still periods of ``rec`` long enough to be a truth: ``start_ns, end_ns`` (int64, half-open),
    ``bias_x/y/z`` (mean gyro, rad/s, frame b), ``sigma_x/y/z`` (1-sigma of that mean, rad/s), ``n`` (samples)."""
    iv = quasi_static(rec, params.quasi_static)
    min_ns = round(params.min_duration_s * 1e9)
    iv = iv[(iv[END_NS] - iv[START_NS]) >= min_ns].reset_index(drop=True)
    t, g = rec.gyro.t_ns, rec.gyro.values
    rows = []
    for s0, e0 in zip(iv[START_NS].to_numpy(np.int64), iv[END_NS].to_numpy(np.int64)):
        i0, i1 = np.searchsorted(t, [s0, e0])
        x = g[i0:i1]
        sig = [mean_sigma(x[:, j]) for j in range(3)]
        if x.shape[0] < 3 or not np.isfinite(sig).all():
            continue
        rows.append({START_NS: int(s0), END_NS: int(e0), **{c: float(x[:, j].mean()) for j, c in enumerate(BIAS)},
                     **{c: sig[j] for j, c in enumerate(SIGMA)}, "n": int(i1 - i0)})
    cols = [START_NS, END_NS, *BIAS, *SIGMA, "n"]
    return pd.DataFrame(rows, columns=cols).astype({START_NS: np.int64, END_NS: np.int64, "n": np.int64})


def static_target(rec: Recording, params: StaticParams = StaticParams()) -> Target | None:
    """The still-period truth of ``rec`` as a :class:`Target` named 'static' (constant bias and sigma inside each
    period, scored only there), or None when the log has no still period of ``min_duration_s``."""
    p = static_periods(rec, params)
    if p.empty:
        return None
    t = np.column_stack([p[START_NS].to_numpy(np.int64), p[END_NS].to_numpy(np.int64) - 1]).reshape(-1)
    table = pd.DataFrame({T_NS: t, **{c: np.repeat(p[c].to_numpy(np.float64), 2) for c in (*BIAS, *SIGMA)}})
    total = float((p[END_NS] - p[START_NS]).sum()) * 1e-9
    desc = (f"static: mean gyro over {len(p)} still period{'s' if len(p) > 1 else ''} of >= "
            f"{params.min_duration_s:g} s ({total:.0f} s in all)")
    return Target("static", table, None, p[[START_NS, END_NS]].copy(), desc)
