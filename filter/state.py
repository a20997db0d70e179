"""State layout of the EKF: the nominal (navigation) state and the 21-element error state (27 with the optional
gyro misalignment states).

Nominal state ``x`` (22,) float64, frame n = ENU, b = body:
``p_n_m[0:3], v_n_m_s[3:6], q_nb[6:10] (w,x,y,z), bias_g_b[10:13] rad/s, bias_a_b[13:16] m/s²,
scale_g[16:19], scale_a[19:22]`` (dimensionless; measured = (1 + s) ⊙ true + bias). With the misalignment
states (the filter's: always) the state is (28,) and also holds ``mis_g[22:28]``: the six off-diagonal
terms of the gyro's axis matrix, gyro = (diag(1 + s_g) + N) ω + b_g with N = [[0, n0, n1], [n2, 0, n3],
[n4, n5, 0]] (dimensionless; non-orthogonality and misalignment of the sensing axes, :data:`MIS_PAIRS`).

Error state ``dx`` (21,) = estimate − truth: ``δr[0:3], δv[3:6], ψ[6:9], δb_g[9:12], δb_a[12:15], δs_g[15:18],
δs_a[18:21]`` (+ ``δn_g[21:27]`` with the misalignment states). ψ is the psi-angle: the computed DCM is
``C̃_nb = (I − [ψ×]) C_nb``, i.e. the truth is ``C_nb = exp([ψ×]) C̃_nb``. Feedback after an update is
:func:`filter.kernel_linalg._retract` (truth = retract(estimate, dx)). The filter always carries the
misalignment states (28 / 27); the 22 / 21 sizes are those of the paper's model. With the magnetometer the
compiled state adds the relative update's extra states after these (:mod:`filter.kstate`).
"""

from __future__ import annotations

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
