"""Factor family 5: zero rate — in a quasi-static period (:func:`imu.detect.quasi_static`) the mean gyro over a
keyframe interval is the bias, and the velocity is about zero."""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, V

from smoother.inputs import GraphParts, Prepared

#: Added to the zero-rate factor's gyro sigma (rad/s, 0.0006 deg/s): the mean of many samples is not more
#: certain than the bias tolerance of the solve (``SmootherParams.bias_tol_rad_s``'s default).
ZERO_RATE_SIGMA_FLOOR_RAD_S = 1e-5
#: The accelerometer part of the zero-rate factor is left free (m/s², 1-sigma): a device at rest says nothing
#: about the accelerometer bias that the gravity factors do not.
ZERO_RATE_ACCEL_SIGMA_M_S2 = 100.0
#: 1-sigma of the zero-velocity prior in a quasi-static period (m/s): the residual sway of a device "at rest"
#: in a hand.
ZERO_VELOCITY_SIGMA_M_S = 0.05


def add_zero_rate_factors(parts: GraphParts, prep: Prepared) -> None:
    """A bias prior at the interval's mean gyro (sigma: the per-sample noise over √samples, floored) and a
    zero-velocity prior, per quasi-static keyframe interval."""
    for i in range(parts.K):
        if not prep.static[i]:
            continue
        s_g = np.sqrt(prep.gyro_var_per_sample / max(prep.static_n[i], 1)) + ZERO_RATE_SIGMA_FLOOR_RAD_S
        a = ZERO_RATE_ACCEL_SIGMA_M_S2
        sig6 = np.array([a, a, a, s_g, s_g, s_g])
        parts.graph.add(
            gtsam.PriorFactorConstantBias(
                B(i),
                gtsam.imuBias.ConstantBias(np.zeros(3), prep.static_gyro[i]),
                gtsam.noiseModel.Diagonal.Sigmas(sig6),
            )
        )
        parts.graph.add(
            gtsam.PriorFactorVector(V(i), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, ZERO_VELOCITY_SIGMA_M_S))
        )
        parts.counts["zero_rate"] += 1
        parts.active["zero_rate"][i] = True
