"""Sensor error models: drawn constants (bias, scale, misalignment, hard-iron) and time-varying parts.

Gyro:  ω̃ = Q[(1 + s_g) ⊙ (M_g ω) + b_g(t) + n_g],  b_g(t) = b_g0 + rw_g(t) + k_g ⊙ (T(t) − T(0))
Accel: f̃ = clip(Q[(1 + s_a) ⊙ (M_a f) + b_a(t) + n_a], ±range),  b_a likewise
Mag:   m̃ = Q[R_nbᵀ m_n(p) + h + n_m]
Q[x] = lsb · round(x / lsb) (none when lsb = 0). M = I + off-diagonal N(0, misalignment²) (non-orthogonality and
misalignment of the sensing axes). rw(t): random walk with the profile's density, drawn on a 10 Hz grid and
linearly interpolated. n: white noise of the profile's density × √(rate) (the gyro's optionally low-passed,
unit DC gain).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imu.sim.profiles import DeviceProfile

_RW_STEP_S = 0.1


@dataclass(frozen=True, eq=False)
class SensorErrors:
    """Drawn constants of one simulated device (units of the measured quantity)."""

    gyro_bias0: np.ndarray
    gyro_scale: np.ndarray
    gyro_M: np.ndarray
    gyro_temp_coeff: np.ndarray
    accel_bias0: np.ndarray
    accel_scale: np.ndarray
    accel_M: np.ndarray
    accel_temp_coeff: np.ndarray
    hard_iron_uT: np.ndarray
    temp_start_c: float


def _misalignment(sigma: float, rng: np.random.Generator) -> np.ndarray:
    M = np.eye(3)
    off = ~np.eye(3, dtype=bool)
    M[off] = rng.normal(0.0, sigma, 6) if sigma > 0 else 0.0
    return M


def _scale(lo_hi: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    return rng.choice([-1.0, 1.0], 3) * rng.uniform(lo_hi[0], lo_hi[1], 3)


def draw_errors(profile: DeviceProfile, rng: np.random.Generator, extra_gyro_bias: np.ndarray,
                hard_iron_uT: float | None = None) -> SensorErrors:
    """Draw the device's constants; ``extra_gyro_bias`` (3,) rad/s is added to the drawn initial bias."""
    hi = profile.mag_hard_iron if hard_iron_uT is None else hard_iron_uT
    return SensorErrors(
        gyro_bias0=rng.uniform(-1, 1, 3) * profile.sensor.gyro_bias_max_rad_s + extra_gyro_bias,
        gyro_scale=_scale(profile.gyro_scale_range, rng),
        gyro_M=_misalignment(profile.gyro_misalignment, rng),
        gyro_temp_coeff=rng.uniform(-1, 1, 3) * profile.gyro_temp_coeff_max,
        accel_bias0=rng.uniform(-1, 1, 3) * profile.sensor.accel_bias_max_m_s2,
        accel_scale=_scale(profile.accel_scale_range, rng),
        accel_M=_misalignment(profile.accel_misalignment, rng),
        accel_temp_coeff=rng.uniform(-1, 1, 3) * profile.accel_temp_coeff_max,
        hard_iron_uT=rng.uniform(-1, 1, 3) * hi,
        temp_start_c=profile.temp_start_c + rng.uniform(-1, 1) * profile.temp_start_spread_c,
    )


def temperature_c(t_s: np.ndarray, profile: DeviceProfile, start_c: float) -> np.ndarray:
    """True device temperature (°C): warming by ``temp_rise_c`` with time constant ``temp_tau_s``."""
    return start_c + profile.temp_rise_c * (1.0 - np.exp(-np.maximum(t_s, 0.0) / profile.temp_tau_s))


def random_walk(t_s: np.ndarray, density: float, t_end_s: float, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) random walk (density per √s) at ``t_s``, 0 at t = 0; drawn on a 10 Hz grid, interpolated."""
    n = math.ceil(max(t_end_s, 0.0) / _RW_STEP_S) + 2
    steps = rng.normal(0.0, density * math.sqrt(_RW_STEP_S), (n, 3)) if density > 0 else np.zeros((n, 3))
    steps[0] = 0.0
    walk = np.cumsum(steps, axis=0)
    grid = np.arange(n) * _RW_STEP_S
    return np.column_stack([np.interp(t_s, grid, walk[:, j]) for j in range(3)])


def white(n: int, density: float, rate_hz: float, rng: np.random.Generator, dim: int = 3) -> np.ndarray:
    """(n, dim) white noise of ``density`` (per √Hz) sampled at ``rate_hz``."""
    if density <= 0:
        return np.zeros((n, dim))
    return rng.normal(0.0, density * math.sqrt(rate_hz), (n, dim))


def lowpass(x: np.ndarray, alpha: float) -> np.ndarray:
    """First-order low-pass y_k = α y_k-1 + (1 − α) x_k along axis 0 (unit DC gain; x unchanged for α = 0)."""
    if alpha <= 0:
        return x
    from scipy.signal import lfilter

    return lfilter([1.0 - alpha], [1.0, -alpha], x, axis=0)


def quantise(x: np.ndarray, lsb: float) -> np.ndarray:
    """lsb · round(x / lsb) (x unchanged when lsb <= 0)."""
    return x if lsb <= 0 else np.round(x / lsb) * lsb


def apply_sensor(true: np.ndarray, scale: np.ndarray, M: np.ndarray, bias: np.ndarray, noise: np.ndarray,
                 lsb: float, full_range: float) -> tuple[np.ndarray, np.ndarray]:
    """(1 + s) ⊙ (M x) + b + n, quantised, clipped to ±range; returns (values, saturated (N,) bool)."""
    raw = quantise((true @ M.T) * (1.0 + scale) + bias + noise, lsb)
    sat = np.abs(raw) >= full_range
    return np.clip(raw, -full_range, full_range), sat.any(axis=1)
