"""When two QSMF periods hold one magnetic field: the one join rule of the detector, the smoother and the filter.

The QSMF detector (:func:`imu.detect.qsmf`) closes short gaps, and the estimators re-join periods the detector
split, with the same test. Two fields ``m_a``, ``m_b`` (µT, in one frame, hard iron removed) are **the same field**
(:func:`same_field`) when

    ‖m_a − m_b‖ < tol   and   | |m_a| − |m_b| | < tol,

(the magnitudes may be given separately, e.g. the mean of the readings' norms), with

    tol = min(max(tol_uT, scatter_k · scatter_uT), max(tol_max_uT, tol_uT))       (:func:`join_tolerance_uT`)

— a difference below the readings' own scatter about their period's field is no evidence of a different field, and
``tol_max_uT`` caps what a noisy log may join. Offline, the two periods must also be close in time: at most
:attr:`QsmfParams.join_gap_s` apart (``close_gap_s + window_s + step_window_s``, the longest gap a short
disturbance leaves in the detector's windows).

Who uses what:

- the detector (gap closing): ``same_field(after, before, params.join_tol_uT, |after|, |before|)``, magnitudes
  the mean reading norms at the gap's edges, no scatter term;
- the smoother (:func:`smoother.fields.join_periods`, after stage 1): fields = mean readings rotated into n with
  the stage-1 attitude, ``tol = join_tolerance_uT(join_tol_uT, median RMS scatter, 2.0)``, greedy in time
  against the running mean of the group, gap ≤ ``join_gap_s``;
- the filter (causal: a new period's captured field against the held reference): ``same_field(m_new_n, m_ref_n,
  join_tolerance_uT(tol_uT, sqrt(mean |ν|²), scatter_k, tol_max_uT))`` with its own parameters
  (``FilterParams.mag_join_*``).
"""

from __future__ import annotations

import math

import numpy as np


def join_tolerance_uT(tol_uT: float, scatter_uT: float = 0.0, scatter_k: float = 0.0,
                      tol_max_uT: float = math.inf) -> float:
    """The join tolerance (µT): ``min(max(tol_uT, scatter_k · scatter_uT), max(tol_max_uT, tol_uT))``.

    ``tol_uT``: the floor (µT; the detector's ``QsmfParams.join_tol_uT``, 3 µT); ``scatter_uT``: the readings'
    RMS scatter about their period's field (µT); ``scatter_k``: how many scatters a difference must exceed to
    count (0 = no scatter term); ``tol_max_uT``: cap (µT; inf = none; never below ``tol_uT``).
    """
    return min(max(tol_uT, scatter_k * scatter_uT), max(tol_max_uT, tol_uT))


def same_field(m_a_uT: np.ndarray, m_b_uT: np.ndarray, tol_uT: float, norm_a_uT: float | None = None,
               norm_b_uT: float | None = None) -> bool:
    """Whether two fields (3,) µT are one: vector and magnitude differences both below ``tol_uT``.

    ``norm_a_uT`` / ``norm_b_uT``: the magnitudes to compare (µT; default the vectors' norms).
    """
    a = np.asarray(m_a_uT, dtype=np.float64)
    b = np.asarray(m_b_uT, dtype=np.float64)
    na = float(np.linalg.norm(a)) if norm_a_uT is None else float(norm_a_uT)
    nb = float(np.linalg.norm(b)) if norm_b_uT is None else float(norm_b_uT)
    return bool(np.linalg.norm(a - b) < tol_uT and abs(na - nb) < tol_uT)
