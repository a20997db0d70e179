"""Step 5 of the sigma (:mod:`smoother.sigma`), the model-error term: how far the bias moves when one constraint
family is left out, beyond what that solution's own sigma allows.

The marginals, the unit weight, the residual correlation and the split halves all measure the model against
itself: a constraint that is wrong in the same way over the whole log (a pocket's or a swinging arm's
accelerations the pedestrian velocity prior takes for tilt; a field the magnetometer periods take as constant)
pulls the bias without raising the residuals much and without making the halves disagree. The log can still
say whether its constraint families agree: solve it once more without family f (:data:`FAMILIES`), with the
misalignment model chosen on the whole log. With Δ_f the shift of the log's mean bias and σ_f that solution's
mean sigma × the log's split-half factor (per axis; the reduced solution's sigma on the same footing as the
full one's), the term is

    σ_m = max over f of max(0, |Δ_f| − K σ_f),   K = :data:`EXCESS_SIGMAS`,

added in quadrature to every gyro-bias sigma. Where the families agree, each reduced solution lies within its
own 2σ of the full one and σ_m = 0; where they disagree by more, the bias is not determined to better than
the disagreement. It is a bound on what the log cannot separate, not an error propagation.

Why these families (:data:`FAMILIES`): leaving out the gravity factors or the pseudo-position bounds moves the
bias by less than K of its sigma on real walks, so their solves would cost without adding to the term; leaving
out the magnetometer or the velocity prior is what moves it where the sigma had missed. The measured effect
(coverage, the sigma's width on real and simulated walks) is in ``bench/RESULTS.md`` (``bench/validate.py
smoother``, ``bench/diagnose_sigma.py``, ``bench/ablation.py sweep``).

The full log only: a log longer than ``window_s`` (solved in windows) gets no term (two more solves of every
window would be beyond the smoother's hour budget), nor does a failed solve; ``diagnostics
['sigma_model_error']`` says which, and gives Δ_f, σ_f and σ_m. Cost: two more solves of the log, without
the misalignment test or split halves (the 12 simulated 150-s walks: 0.9–1.4 s of 2.2–5.2 s).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from imu.columns import SIGMA
from smoother.errors import SmootherError
from smoother.reference import Reference

__all__ = ["EXCESS_SIGMAS", "FAMILIES", "family_excess", "with_family_sensitivity"]

#: The constraint families left out in turn (:data:`smoother.params.MODEL_PARTS` names): the two whose absence
#: moves the bias on real walks (module docstring).
FAMILIES: tuple[str, ...] = ("mag", "velocity")
#: A shift counts beyond this many of the reduced solution's own sigma: its 95 % interval, fixed before any
#: figure, not tuned (bench/RESULTS.md gives what other values do).
EXCESS_SIGMAS = 2.0


def family_excess(shift: np.ndarray, sigma_reduced: np.ndarray, k: float = EXCESS_SIGMAS) -> np.ndarray:
    """max(0, |shift| − k σ) per axis: the part of a reduced solution's shift (3,) its own sigma (3,) does not
    explain (same units as the inputs)."""
    return np.maximum(0.0, np.abs(np.asarray(shift, dtype=float)) - k * np.asarray(sigma_reduced, dtype=float))


def with_family_sensitivity(
    ref: Reference, families: tuple[str, ...], solve_without: Callable[[str], Reference], sigma_scale: float = 1.0
) -> Reference:
    """``ref`` with the model-error term (module docstring) in quadrature on every gyro-bias sigma.

    ``families``: the families of :data:`FAMILIES` that are in ``ref``'s model; ``solve_without(f)``: the log
    solved without family f; ``sigma_scale``: the factor on the reduced solutions' sigma (the full log's
    split-half factor, :func:`smoother.sigma.split_halves`: their sigma as over-confident as the full one's, 1
    where the log was not split). A reduced solve that raises, fails or does not converge (no solution of the
    reduced model: a drifting estimate) is skipped, its family gives no term. Returns a new Reference;
    ``diagnostics['sigma_model_error']`` has per family the shift Δ_f and σ_f (rad/s, (3,) each) or why it was
    skipped, the term σ_m (rad/s (3,)) and the mean gyro sigma before it."""
    d = ref.diagnostics
    if ref.status == "failed":
        info: dict[str, Any] = {"applied": False, "reason": "failed solve"}
        return dataclasses.replace(ref, diagnostics={**d, "sigma_model_error": info})
    b = ref.bias.mean(axis=0)
    per: dict[str, Any] = {}
    terms = [np.zeros(3)]
    for f in families:
        try:
            r = solve_without(f)
        except SmootherError as e:
            per[f] = {"used": False, "reason": str(e)}
            continue
        if r.status != "ok":  # a solve that did not converge is no solution of the reduced model
            per[f] = {"used": False, "reason": f"the solve without '{f}' is {r.status}: {r.message}"}
            continue
        shift = r.bias.mean(axis=0) - b
        s_f = np.nanmean(r.sigma, axis=0) * sigma_scale
        ex = family_excess(shift, s_f)
        terms.append(ex)
        per[f] = {"used": True, "shift_rad_s": shift.tolist(), "sigma_rad_s": s_f.tolist(),
                  "excess_rad_s": ex.tolist()}  # fmt: skip
    s_m = np.max(terms, axis=0)
    table = ref.table.copy()
    for j, c in enumerate(SIGMA):
        table[c] = np.hypot(table[c].to_numpy(), s_m[j])
    info = {"applied": True, "k_sigmas": EXCESS_SIGMAS, "sigma_scale": sigma_scale, "sigma_rad_s": s_m.tolist(),
            "sigma_before_rad_s": np.nanmean(ref.sigma, axis=0).tolist(), "families": per}  # fmt: skip
    return dataclasses.replace(ref, table=table, diagnostics={**d, "sigma_model_error": info})
