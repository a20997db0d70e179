"""State layout of the EKF: the nominal (navigation) state and the 21-element error state (27 with the optional
gyro misalignment states).

Nominal state ``x`` (22,) float64, frame n = ENU, b = body:
``p_n_m[0:3], v_n_m_s[3:6], q_nb[6:10] (w,x,y,z), bias_g_b[10:13] rad/s, bias_a_b[13:16] m/s²,
scale_g[16:19], scale_a[19:22]`` (dimensionless; measured = (1 + s) ⊙ true + bias). With
``FilterParams.use_gyro_misalignment`` the state is (28,) and also holds ``mis_g[22:28]``: the six off-diagonal
terms of the gyro's axis matrix, gyro = (diag(1 + s_g) + N) ω + b_g with N = [[0, n0, n1], [n2, 0, n3],
[n4, n5, 0]] (dimensionless; non-orthogonality and misalignment of the sensing axes, :data:`MIS_PAIRS`).

Error state ``dx`` (21,) = estimate − truth: ``δr[0:3], δv[3:6], ψ[6:9], δb_g[9:12], δb_a[12:15], δs_g[15:18],
δs_a[18:21]`` (+ ``δn_g[21:27]`` with the misalignment states). ψ is the psi-angle: the computed DCM is
``C̃_nb = (I − [ψ×]) C_nb``, i.e. the truth is ``C_nb = exp([ψ×]) C̃_nb``. Feedback after an update is
:func:`retract` (truth = retract(estimate, dx)). The sizes follow from the nominal vector: ``n_err(x)``.
"""

from __future__ import annotations

import numpy as np

from filter.so3 import dcm2quat as dcm_to_quat
from filter.so3 import exp3 as exp_so3
from filter.so3 import quat2dcm as quat_to_dcm
from imu.rotations import log_so3

NX = 22
NE = 21
#: sizes with the six gyro misalignment states
NX_MIS = 28
NE_MIS = 27
# nominal slices
P, V, Q, BG, BA, SG, SA = (slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 16),
                           slice(16, 19), slice(19, 22))
MG = slice(22, 28)
# error-state slices
DR, DV, PSI, DBG, DBA, DSG, DSA = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15),
                                   slice(15, 18), slice(18, 21))
DMG = slice(21, 27)
#: (row, column) of N for each misalignment parameter n0..n5
MIS_PAIRS = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))


def n_err(x: np.ndarray) -> int:
    """Size of the error state for a nominal state ``x`` (21 or 27)."""
    return int(x.shape[0]) - 1


def make_state(q_nb: np.ndarray, p_n: np.ndarray | None = None, v_n: np.ndarray | None = None,
               bias_g: np.ndarray | None = None, bias_a: np.ndarray | None = None,
               scale_g: np.ndarray | None = None, scale_a: np.ndarray | None = None,
               mis_g: np.ndarray | None = None) -> np.ndarray:
    """A nominal state vector (22,) from its parts (zeros for the ones not given); (28,) when ``mis_g`` (6,)
    is given."""
    x = np.zeros(NX if mis_g is None else NX_MIS)
    x[Q] = np.asarray(q_nb, dtype=np.float64) / np.linalg.norm(q_nb)
    for sl, val in ((P, p_n), (V, v_n), (BG, bias_g), (BA, bias_a), (SG, scale_g), (SA, scale_a), (MG, mis_g)):
        if val is not None:
            x[sl] = val
    return x


def dcm(x: np.ndarray) -> np.ndarray:
    """C_nb (3, 3) of a nominal state."""
    return quat_to_dcm(x[Q])


def retract(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """The state whose error w.r.t. ``x`` is ``dx`` (error = estimate − truth): a new (22,)/(28,) array."""
    out = x.copy()
    out[P] = x[P] - dx[DR]
    out[V] = x[V] - dx[DV]
    out[Q] = dcm_to_quat(exp_so3(dx[PSI]) @ quat_to_dcm(x[Q]))
    out[BG] = x[BG] - dx[DBG]
    out[BA] = x[BA] - dx[DBA]
    out[SG] = x[SG] - dx[DSG]
    out[SA] = x[SA] - dx[DSA]
    if x.shape[0] == NX_MIS:
        out[MG] = x[MG] - dx[DMG]
    return out


def local(x: np.ndarray, x_true: np.ndarray) -> np.ndarray:
    """The error state (21,)/(27,) of estimate ``x`` against ``x_true`` (inverse of :func:`retract`)."""
    dx = np.zeros(n_err(x))
    dx[DR] = x[P] - x_true[P]
    dx[DV] = x[V] - x_true[V]
    dx[PSI] = log_so3(quat_to_dcm(x_true[Q]) @ quat_to_dcm(x[Q]).T)
    dx[DBG] = x[BG] - x_true[BG]
    dx[DBA] = x[BA] - x_true[BA]
    dx[DSG] = x[SG] - x_true[SG]
    dx[DSA] = x[SA] - x_true[SA]
    if x.shape[0] == NX_MIS:
        dx[DMG] = x[MG] - x_true[MG]
    return dx
