"""The EKF measurement update as a pure function, with the sanity gate and error feedback."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from filter.state import BG, DBG, retract

#: Why an update was not applied ('' when it was).
REJECT_NIS = "nis"
REJECT_BIAS_MAX = "bias_max"
REJECT_BIAS_STEP = "bias_step"


@dataclass(frozen=True, eq=False)
class UpdateResult:
    """Outcome of one update: new nominal ``x`` (22,) and covariance ``P`` (21, 21) (the inputs when rejected;
    (28,) / (27, 27) with the misalignment states).

    ``innovation`` (m,) = y − y_pred; ``standardised`` (m,) = innovation / sqrt(diag S); ``nis`` = νᵀ S⁻¹ ν;
    ``dx`` (21,) or (27,) the estimated error fed back; ``accepted``; ``reason`` '' or one of the REJECT_* codes.
    """

    x: np.ndarray
    P: np.ndarray
    dx: np.ndarray
    innovation: np.ndarray
    standardised: np.ndarray
    nis: float
    accepted: bool
    reason: str


def kalman_update(x: np.ndarray, Pm: np.ndarray, innovation: np.ndarray, H: np.ndarray, R: np.ndarray,
                  nis_max: float = np.inf, bias_max: float = np.inf, step_sigma: float = np.inf) -> UpdateResult:
    """Error-state Kalman update ``P ← P − K H P`` (symmetrised) with feedback ``x ← retract(x, K ν)``.

    Gates (rejections leave ``x`` and ``P`` unchanged): the innovation's NIS above ``nis_max``; the sanity
    gate on the gyro bias evaluated before feedback — any axis of the new bias beyond ``bias_max`` (rad/s) or a
    correction larger than ``step_sigma`` × its prior sigma.
    """
    S = H @ Pm @ H.T + R
    S = 0.5 * (S + S.T)
    Sinv = np.linalg.inv(S)
    nis = float(innovation @ Sinv @ innovation)
    std = innovation / np.sqrt(np.diag(S))
    zero = np.zeros(Pm.shape[0])
    if not nis <= nis_max:
        return UpdateResult(x, Pm, zero, innovation, std, nis, False, REJECT_NIS)
    K = Pm @ H.T @ Sinv
    dx = K @ innovation
    new_bias = x[BG] - dx[DBG]
    if np.any(np.abs(new_bias) > bias_max):
        return UpdateResult(x, Pm, zero, innovation, std, nis, False, REJECT_BIAS_MAX)
    prior_sigma = np.sqrt(np.diag(Pm)[DBG])
    if np.any(np.abs(dx[DBG]) > step_sigma * prior_sigma):
        return UpdateResult(x, Pm, zero, innovation, std, nis, False, REJECT_BIAS_STEP)
    Pn = Pm - K @ (H @ Pm)
    Pn = 0.5 * (Pn + Pn.T)
    return UpdateResult(retract(x, dx), Pn, dx, innovation, std, nis, True, "")
