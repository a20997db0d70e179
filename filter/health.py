"""The filter's health: whether its updates still agree with its noise model, per output epoch, from the
innovations alone (causal: a device running the filter can compute it as it goes).

The event loop (:func:`filter.kernel.run_numba`, compiled or uncompiled) records at every output epoch the
running sums of :data:`CUM_COLUMNS`: Σ NIS of the accepted updates per kind (every update is 3-D), Σ of the
NIS-adaptive R factor α of the accelerometer and magnetometer updates, and the update counts
(:data:`filter.kernel.COUNT_NAMES`). Their increments over each output interval are averaged exponentially with
the time constant :data:`filter.coeffs.HEALTH_TAU_S`; from those averages:

- ``health_nis`` = the largest NIS per degree of freedom over the kinds (≈ 1 when the innovations are what the
  filter's S says; a χ²₃ mean over the ~100 magnetometer updates of 10 s scatters by ±0.1);
- ``health_alpha`` = the largest mean α (how many times the nominal R the filter had to take to agree with its
  innovations; 1: the noise model as configured);
- ``health_reject`` = the fraction of magnetometer updates refused by the NIS gate;
- ``health_guard`` = the exponentially averaged count of the drift guard's actions (:data:`filter.coeffs.GUARD_NIS`:
  the bias moved further than its model allows — the divergence the innovations do not see; the filter then
  took the two hypotheses' moments and held the magnetometer for the rest of the QSMF period).

``health`` (str) is then ``'inconsistent'`` when ``health_nis`` > :data:`filter.coeffs.HEALTH_NIS_MAX` or
``health_reject`` > :data:`filter.coeffs.HEALTH_REJECT_MAX` (the updates disagree with the model even after its
adaptation: the reported σ is not to be trusted), else ``'drifting'`` when ``health_guard`` >=
:data:`filter.coeffs.HEALTH_GUARD_MIN` (the guard acted within about the last HEALTH_TAU_S: the bias was being
pulled away; the estimate is held and its σ widened — do not take it as calibrated yet), else ``'inflated'``
when ``health_alpha`` > :data:`filter.coeffs.HEALTH_ALPHA_MAX` (the filter agrees with its updates only with R
inflated that much: the device's motion or field carries errors the model leaves out; estimate and σ are the
adapted ones), else ``'ok'``. Epochs before any update has been averaged are ``'ok'`` with nan figures.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.signal import lfilter

from filter.coeffs import HEALTH_ALPHA_MAX, HEALTH_GUARD_MIN, HEALTH_NIS_MAX, HEALTH_REJECT_MAX, HEALTH_TAU_S

UPDATE_KINDS = ("pos", "vel", "accel", "mag", "zero_rate")
ADAPTIVE_KINDS = ("accel", "mag")
COUNT_KEYS = ("pos", "vel", "accel", "mag", "zero_rate", "gate_rejected", "nis_rejected", "mag_recaptures",
              "mag_joins", "mag_guard")
#: the running sums recorded at each output epoch (``KernelOutput.cum`` columns)
CUM_COLUMNS: tuple[str, ...] = (*(f"nis_{k}" for k in UPDATE_KINDS), *(f"alpha_{k}" for k in ADAPTIVE_KINDS),
                                *(f"n_{k}" for k in COUNT_KEYS))
#: the update dimension (degrees of freedom of each NIS)
DOF = 3
HEALTH_OK = "ok"
HEALTH_INFLATED = "inflated"
HEALTH_INCONSISTENT = "inconsistent"
HEALTH_DRIFTING = "drifting"
HEALTH_LABELS = (HEALTH_OK, HEALTH_INFLATED, HEALTH_DRIFTING, HEALTH_INCONSISTENT)
#: the Track columns this module adds
HEALTH_COLUMNS = ("health", "health_nis", "health_alpha", "health_reject", "health_guard")


def _col(cum: np.ndarray, name: str) -> np.ndarray:
    return cum[:, CUM_COLUMNS.index(name)]


def _increments(cum: np.ndarray) -> np.ndarray:
    return np.diff(cum, axis=0, prepend=np.zeros((1, cum.shape[1])))


def _ew(x: np.ndarray, a: float) -> np.ndarray:
    """Causal exponential sum y_k = a y_{k-1} + x_k."""
    return lfilter([1.0], [1.0, -a], x)


def health_table(cum: np.ndarray, output_hz: float) -> dict[str, np.ndarray]:
    """The :data:`HEALTH_COLUMNS` for output epochs with running sums ``cum`` (K, 17) at ``output_hz`` (Hz)."""
    k = len(cum)
    if k == 0:
        return {"health": np.zeros(0, object), **{c: np.zeros(0) for c in HEALTH_COLUMNS[1:]}}
    a = float(np.exp(-1.0 / (HEALTH_TAU_S * output_hz)))
    d = _increments(cum)
    nis = np.full(k, np.nan)
    alpha = np.full(k, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        for kind in UPDATE_KINDS:
            n = _ew(d[:, CUM_COLUMNS.index(f"n_{kind}")], a)
            r = np.where(n > 0, _ew(d[:, CUM_COLUMNS.index(f"nis_{kind}")], a) / (DOF * n), np.nan)
            nis = np.fmax(nis, r)
            if kind in ADAPTIVE_KINDS:
                ra = np.where(n > 0, _ew(d[:, CUM_COLUMNS.index(f"alpha_{kind}")], a) / n, np.nan)
                alpha = np.fmax(alpha, ra)
        guard = _ew(d[:, CUM_COLUMNS.index("n_mag_guard")], a)
        n_mag = _ew(d[:, CUM_COLUMNS.index("n_mag")], a)
        n_rej = _ew(d[:, CUM_COLUMNS.index("n_nis_rejected")], a)
        tot = n_mag + n_rej
        rej = np.where(tot > 0, n_rej / tot, np.nan)
    label = np.full(k, HEALTH_OK, dtype=object)
    label[alpha > HEALTH_ALPHA_MAX] = HEALTH_INFLATED
    label[guard >= HEALTH_GUARD_MIN] = HEALTH_DRIFTING
    label[(nis > HEALTH_NIS_MAX) | (rej > HEALTH_REJECT_MAX)] = HEALTH_INCONSISTENT
    return {"health": label, "health_nis": nis, "health_alpha": alpha, "health_reject": rej, "health_guard": guard}


def innovation_summary(cum: np.ndarray, t_s: np.ndarray | None = None, after_s: float = 0.0) -> dict[str, Any]:
    """Per update kind over the whole run (or the epochs at ``t_s`` >= ``after_s``): accepted updates, mean NIS per
    degree of freedom, and for the adaptive kinds the mean α; ``mag_rejected`` the NIS-gate refusals."""
    if len(cum) == 0:
        return {}
    d = _increments(cum)
    if t_s is not None:
        d = d[np.asarray(t_s) >= after_s]
    s = d.sum(axis=0)
    out: dict[str, Any] = {}
    for kind in UPDATE_KINDS:
        n = s[CUM_COLUMNS.index(f"n_{kind}")]
        row: dict[str, float] = {"updates": float(n),
                                 "nis_per_dof": float(s[CUM_COLUMNS.index(f"nis_{kind}")] / (DOF * n)) if n else
                                 float("nan")}
        if kind in ADAPTIVE_KINDS:
            row["mean_alpha"] = float(s[CUM_COLUMNS.index(f"alpha_{kind}")] / n) if n else float("nan")
        out[kind] = row
    out["mag_rejected"] = float(s[CUM_COLUMNS.index("n_nis_rejected")])
    out["mag_recaptures"] = float(s[CUM_COLUMNS.index("n_mag_recaptures")])
    out["mag_guard"] = float(s[CUM_COLUMNS.index("n_mag_guard")])
    return out


def health_summary(labels: np.ndarray, t_s: np.ndarray) -> dict[str, Any]:
    """Fraction of the output epochs per label, the first time (s) the health left 'ok' (nan: never) and the last
    label."""
    if len(labels) == 0:
        return {"fraction": {}, "first_not_ok_s": float("nan"), "final": HEALTH_OK}
    frac = {h: float(np.mean(labels == h)) for h in HEALTH_LABELS}
    bad = np.flatnonzero(labels != HEALTH_OK)
    return {"fraction": frac, "first_not_ok_s": float(t_s[bad[0]]) if bad.size else float("nan"),
            "final": str(labels[-1])}
