"""Which QSMF periods share one magnetic field: adjacent periods joined after stage 1.

The QSMF detector (:func:`imu.detect.qsmf`) splits a period where the field's magnitude drifts from its running
mean (``period_norm_tol_uT``) or a step appears. On a phone swung or carried in a pocket through a uniform field
the reading's dynamic errors (timing, bandwidth, hard-iron residual under fast rotation) move the magnitude by a
few µT, and the detector splits one field into many pieces: on real phone walks 15–35 periods in two minutes,
most of them contiguous. Each piece then gets its own field variable, which only constrains the rotation *within*
the piece; the heading across pieces is left to the gyro, and the gyro bias with it (a pocket walk's horizontal
axis off by ~0.6 deg/s).

After stage 1 the smoother knows the attitude far better than the detector's gyro-only pseudo-navigation frame,
so it can re-test the detector's own join criterion with it: two periods close in time (gap ≤
``close_gap_s + window_s + step_window_s`` of the detector, 2.5 s by default) whose fields in ``n`` — the mean of
the readings rotated by the stage-1 attitude, hard iron removed — agree in vector and magnitude within a
tolerance are one field. The tolerance is the detector's ``join_tol_uT`` (3 µT) or, where the readings scatter
more about their own period's field (the log's dynamic errors), twice that median scatter: a difference of
period means below the readings' own error level is no evidence of a different field. Joining is greedy in
time, each period compared with the running mean of the group it would join (so a slow drift does not chain
through). A real change of field (a steel-framed building: tens of µT) is never joined; a log whose periods
are all different keeps them all (the simulated indoor walks, every period 8–59 µT from the next).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from imu.detect.period_join import join_tolerance_uT, same_field
from imu.detect.qsmf import QsmfParams

#: The detector's settings the smoother runs it with (its join tolerance and the longest gap it closes).
DETECTOR = QsmfParams()
#: A difference of period fields below this many times the readings' median RMS scatter is no evidence of a
#: different field (``scatter_k`` of :func:`imu.detect.period_join.join_tolerance_uT`).
SCATTER_K = 2.0


@dataclass(frozen=True)
class PeriodJoin:
    """The result of :func:`join_periods`: ``group`` (P,) int64, the field id of every detector period (ids
    0..G−1 for periods with readings, in time order; periods without readings get ids of their own after those);
    ``tol_uT`` the tolerance used; ``scatter_uT`` the median RMS scatter of the readings about their period's
    field; ``n_before`` / ``n_after`` field variables before / after; ``gaps_uT`` the field difference between
    consecutive periods (µT, for diagnostics)."""

    group: np.ndarray
    tol_uT: float
    scatter_uT: float
    n_before: int
    n_after: int
    gaps_uT: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, object]:
        return {
            "tol_uT": round(self.tol_uT, 3),
            "scatter_uT": round(self.scatter_uT, 3),
            "n_before": self.n_before,
            "n_after": self.n_after,
            "neighbour_difference_uT": [round(v, 2) for v in self.gaps_uT],
        }


def join_periods(
    periods: list[tuple[int, int]],
    mag_period: np.ndarray,
    m_n_uT: np.ndarray,
    tol_uT: float | str = "auto",
    qsmf_params: QsmfParams = DETECTOR,
) -> PeriodJoin:
    """Join time-adjacent QSMF periods whose fields agree (the rule of :mod:`imu.detect.period_join`).

    ``periods`` (P,) detector periods as (start_ns, end_ns) in time order; ``mag_period`` (L,) the period index
    of each magnetometer reading the graph uses; ``m_n_uT`` (L, 3) those readings rotated into n with the
    current attitude, hard iron removed (µT). ``tol_uT``: µT, or 'auto' = max(``qsmf_params.join_tol_uT``,
    2 × the median RMS scatter of the readings about their period's mean). Periods without readings are never
    joined. Returns the field id of every period (:class:`PeriodJoin`).
    """
    P = len(periods)
    ids = np.unique(mag_period)
    fields = {int(k): m_n_uT[mag_period == k].mean(axis=0) for k in ids}
    counts = {int(k): int(np.sum(mag_period == k)) for k in ids}
    scatter = [float(np.sqrt(np.mean(np.sum((m_n_uT[mag_period == k] - fields[int(k)]) ** 2, axis=1)))) for k in ids]
    sc = float(np.median(scatter)) if scatter else 0.0
    tol = join_tolerance_uT(qsmf_params.join_tol_uT, sc, SCATTER_K) if tol_uT == "auto" else float(tol_uT)
    max_gap_ns = qsmf_params.join_gap_s * 1e9
    start = {int(k): periods[int(k)][0] for k in ids}
    end = {int(k): periods[int(k)][1] for k in ids}
    order = sorted(fields, key=lambda k: start[k])
    new_of: dict[int, int] = {}
    gaps: list[float] = []
    g_sum = np.zeros(3)
    g_n = 0
    g_end = 0
    gid = -1
    prev: int | None = None
    for k in order:
        f = fields[k]
        if prev is not None:
            gaps.append(float(np.linalg.norm(f - fields[prev])))
        prev = k
        if gid >= 0:
            gm = g_sum / g_n
            if start[k] - g_end <= max_gap_ns and same_field(f, gm, tol):
                new_of[k] = gid
                g_sum = g_sum + f * counts[k]
                g_n += counts[k]
                g_end = max(g_end, end[k])
                continue
        gid += 1
        new_of[k] = gid
        g_sum, g_n, g_end = f * counts[k], counts[k], end[k]
    group = np.full(P, -1, np.int64)
    for k, g in new_of.items():
        group[k] = g
    nxt = gid + 1
    for i in range(P):
        if group[i] < 0:
            group[i] = nxt
            nxt += 1
    return PeriodJoin(group, float(tol), sc, len(ids), gid + 1, gaps)
