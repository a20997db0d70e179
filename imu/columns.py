"""Column names of the DataFrames that are the contract between gyroref's modules (one place for them).

Interval tables: ``START_NS, END_NS`` (int64 ns, half-open) + documented extras.
Bias tracks (smoother Reference, filter Track, any scored estimate): ``T_NS`` + ``BIAS`` (rad/s, frame b)
+ optionally ``SIGMA`` (rad/s, 1-sigma).
"""

from __future__ import annotations

START_NS = "start_ns"
END_NS = "end_ns"

T_NS = "t_ns"
BIAS = ("bias_x", "bias_y", "bias_z")
SIGMA = ("sigma_x", "sigma_y", "sigma_z")
ACCEL_BIAS = ("accel_bias_x", "accel_bias_y", "accel_bias_z")
ACCEL_SIGMA = ("accel_sigma_x", "accel_sigma_y", "accel_sigma_z")
AXES = ("x", "y", "z")
