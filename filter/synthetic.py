"""A small self-consistent synthetic log for the filter's own tests and bench: a device turned by hand about a
fixed point (no translation), constant field, constant biases. Not a pedestrian simulator (that is
:mod:`imu.sim`); it exists so the filter can be exercised where its assumptions hold exactly.

Attitude ``R_nb(t) = Rz(α) Rx(β) Ry(γ)`` with sinusoidal angles; body rate from their exact derivatives;
``gyro = (diag(1 + s_g) + N) ω_b + b_g + noise`` (N: optional off-diagonal misalignment ``mis_g``, in the order of
:data:`filter.state.MIS_PAIRS`; zero by default), ``accel = C_nbᵀ [0, 0, g] + b_a + noise``,
``mag = C_nbᵀ m_n + noise``.
"""

from __future__ import annotations

import numpy as np

from imu.recording import Metadata, Recording, Stream, Truth
from imu.rotations import dcm_to_quat


def _rot(axis: int, a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def _attitude(t: np.ndarray, amp: tuple[float, float, float], freq: tuple[float, float, float]
              ) -> tuple[np.ndarray, np.ndarray]:
    """R_nb (N, 3, 3) and body rate (N, 3) rad/s."""
    ang = [a * np.sin(2 * np.pi * f * t + k) for k, (a, f) in enumerate(zip(amp, freq))]
    dang = [a * 2 * np.pi * f * np.cos(2 * np.pi * f * t + k) for k, (a, f) in enumerate(zip(amp, freq))]
    Rz, Rx, Ry = _rot(2, ang[0]), _rot(0, ang[1]), _rot(1, ang[2])
    R = Rz @ Rx @ Ry
    ez, ex, ey = np.eye(3)[2], np.eye(3)[0], np.eye(3)[1]
    RyT = np.swapaxes(Ry, -1, -2)
    RxT = np.swapaxes(Rx, -1, -2)
    w = (RyT @ (RxT @ (ez * dang[0][:, None])[..., None]))[..., 0] + (RyT @ (ex * dang[1][:, None])[..., None])[
        ..., 0] + ey * dang[2][:, None]
    return R, w


def rotating_log(duration_s: float = 60.0, rate_hz: float = 200.0, mag_rate_hz: float = 50.0, seed: int = 0,
                 bias_g: tuple[float, float, float] = (0.05, -0.05, 0.05), gyro_noise: float = 3e-4,
                 accel_noise: float = 2e-3, mag_noise_uT: float = 0.3,
                 amp_rad: tuple[float, float, float] = (1.2, 0.7, 0.5),
                 freq_hz: tuple[float, float, float] = (0.05, 0.11, 0.07),
                 mis_g: tuple[float, ...] | None = None) -> Recording:
    """A ``duration_s`` log (gyro+accel at ``rate_hz``, mag at ``mag_rate_hz``) with truth; seeded. ``mis_g``:
    six gyro misalignment terms (dimensionless; truth in ``meta.extra['gyro_mis']``)."""
    rng = np.random.default_rng(seed)
    g = 9.80665
    m_n = np.array([0.0, 22.0, -42.0])
    n = int(duration_s * rate_hz)
    t0 = 1_000_000_000
    tg = t0 + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    ta = tg + 1_000_000  # accelerometer 1 ms after the gyro
    nm = int(duration_s * mag_rate_hz)
    tm = t0 + 3_000_000 + np.round(np.arange(nm) * 1e9 / mag_rate_hz).astype(np.int64)
    sec = lambda t_ns: (t_ns - t0) * 1e-9  # noqa: E731
    Rg, wg = _attitude(sec(tg), amp_rad, freq_hz)
    Ra, _ = _attitude(sec(ta), amp_rad, freq_hz)
    Rm, _ = _attitude(sec(tm), amp_rad, freq_hz)
    b = np.asarray(bias_g)
    sg = np.array([0.01, -0.005, 0.008])
    dt = 1.0 / rate_hz
    gyro = (1 + sg) * wg + b + rng.normal(0, gyro_noise / np.sqrt(dt), (n, 3))
    N = np.zeros((3, 3))
    if mis_g is not None:
        from filter.state import MIS_PAIRS

        for k, (r, c) in enumerate(MIS_PAIRS):
            N[r, c] = mis_g[k]
        gyro = gyro + wg @ N.T
    ba = np.array([0.03, -0.02, 0.05])
    accel = np.einsum("nji,j->ni", Ra, np.array([0.0, 0.0, g])) + ba + rng.normal(0, accel_noise / np.sqrt(dt),
                                                                                    (n, 3))
    mag = np.einsum("nji,j->ni", Rm, m_n) + rng.normal(0, mag_noise_uT, (nm, 3))
    truth = Truth(
        gyro_bias=Stream("gyro_bias", tg, np.tile(b, (n, 1))),
        attitude=Stream("attitude", tg, dcm_to_quat(Rg)),
        rate=Stream("rate", tg, wg),
        gyro_scale=sg,
    )
    meta = Metadata(device="synthetic", source=f"filter.synthetic:rotating:seed={seed}", format="synthetic",
                    extra={} if mis_g is None else {"gyro_mis": [float(v) for v in mis_g]})
    return Recording(gyro=Stream("gyro", tg, gyro), accel=Stream("accel", ta, accel), mag=Stream("mag", tm, mag),
                     truth=truth, meta=meta)
