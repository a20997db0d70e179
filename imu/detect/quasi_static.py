"""Quasi-static (device at rest) detection from gyro and accelerometer: offline intervals and causal flags.

A window of ``window_s`` is *still* when

- the gyro std (RMS over the three axes of the per-axis std, rad/s) is below ``gyro_threshold``,
- the accelerometer std (same definition, m/s²) is below ``accel_threshold``,
- the window's mean specific-force norm is within ``accel_norm_tol_m_s2`` of gravity.

The thresholds follow the sensor: ``gyro_threshold = clip(k_gyro × σ_g, min, max)`` where ``σ_g`` is the gyro
noise level — given (``gyro_noise_rad_s``), or estimated from the log as a low quantile of the window std over
non-overlapping windows (offline), or as the running minimum of the window std seen so far (causal); the
ceiling keeps walking out of a log that has no rest at all. The mean gyro is not used (the bias is unknown and
may be several deg/s). A slow steady rotation (panning) has a low gyro std but its mean is not the bias: it is
caught by gravity (and, for fast turns, the magnetic field) drifting in b — offline per block of
``drift_block_s``, causally between the two halves of the window (``max_rotation_rad_s``).

Offline (:func:`quasi_static`): a sample is static when a still window covers it, then ``trim_s`` is removed at
both edges, gaps shorter than ``close_gap_s`` are closed, drifting blocks dropped and periods shorter than
``min_duration_s`` dropped. Causal (:func:`quasi_static_causal`, :class:`QuasiStaticDetector`): trailing windows
of the last ``n`` samples plus an immediate motion-onset test (``k_inst``); both causal forms run the same
numba kernel, so they agree exactly. Saturated samples (``Stream.saturated``) are never static.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pandas as pd

from imu._jit import numba
from imu.align import imu_samples
from imu.columns import END_NS, START_NS
from imu.detect.intervals import close_gaps, drop_short, intervals_to_mask, mask_to_intervals
from imu.errors import ImuError
from imu.recording import Recording

G0 = 9.80665


@dataclass(frozen=True)
class QuasiStaticParams:
    """Settings of the quasi-static detector (units in the names; defaults suit phone MEMS at 50–1000 Hz).

    - ``window_s``: window length, s (1.0).
    - ``k_gyro``: gyro std threshold in units of the gyro noise level (4.0).
    - ``gyro_threshold_min_rad_s`` / ``gyro_threshold_max_rad_s``: floor/ceiling of that threshold
      (0.003 ≈ 0.17 deg/s / 0.03 ≈ 1.7 deg/s); the ceiling keeps walking (std ≳ 0.2 rad/s) out even on a log
      with no rest at all.
    - ``gyro_noise_rad_s``: the gyro noise std per sample if known (None: estimated from the log).
    - ``noise_quantile``: quantile of the window std taken as noise level offline (0.05).
    - ``k_accel``, ``accel_threshold_min_m_s2``, ``accel_threshold_max_m_s2``, ``accel_noise_m_s2``: the same
      for the accelerometer std (4.0, 0.03, 0.3, None).
    - ``accel_norm_tol_m_s2``: allowed | mean ‖f‖ − g | (1.0: accelerometer biases up to ±60 mg pass).
    - ``gravity_m_s2``: g as the accelerometer reads it (None: offline the median norm over the quiet windows;
      causal 9.80665).
    - ``min_duration_s`` (1.0), ``close_gap_s`` (0.0), ``trim_s`` (0.25): offline post-processing; the trim
      undoes most of the spread of the union of still windows into the motion on either side (a still window
      may hold a little motion at its ends; 0.25 s balanced recall and precision on simulated stops).
    - ``max_rotation_rad_s`` (0.005 ≈ 0.3 deg/s), ``mag_max_rotation_rad_s`` (0.1 ≈ 6 deg/s),
      ``drift_block_s`` (2.0): offline, each period is cut into blocks and a block is dropped when gravity
      (accelerometer) or the magnetometer drifts in b as a rotation faster than this would make it (a slow
      steady pan has a low gyro std, but its mean is not the bias). Still blocks of real logs show < 0.12 deg/s
      on the accelerometer, but up to 3 deg/s on a magnetometer (field disturbances while still), hence the
      looser magnetometer limit, which only catches a fast turn about the vertical. The causal form applies
      ``max_rotation_rad_s`` to gravity between the two halves of its window. None: no such check.
    - ``k_inst`` (3.0): causal, a sample whose gyro (or accelerometer) deviates from the trailing-window mean
      by more than ``k_inst`` × the std threshold ends the still state at once (motion onset), instead of
      after the window fills with motion.
    """

    window_s: float = 1.0
    k_gyro: float = 4.0
    gyro_threshold_min_rad_s: float = 0.003
    gyro_threshold_max_rad_s: float = 0.03
    gyro_noise_rad_s: float | None = None
    noise_quantile: float = 0.05
    k_accel: float = 4.0
    accel_threshold_min_m_s2: float = 0.03
    accel_threshold_max_m_s2: float = 0.3
    accel_noise_m_s2: float | None = None
    accel_norm_tol_m_s2: float = 1.0
    gravity_m_s2: float | None = None
    min_duration_s: float = 1.0
    close_gap_s: float = 0.0
    trim_s: float = 0.25
    max_rotation_rad_s: float | None = 0.005
    mag_max_rotation_rad_s: float | None = 0.1
    drift_block_s: float = 2.0
    k_inst: float = 3.0

    def __post_init__(self) -> None:
        for name in ("window_s", "k_gyro", "k_accel", "k_inst", "drift_block_s", "gyro_threshold_min_rad_s",
                     "gyro_threshold_max_rad_s", "accel_threshold_min_m_s2", "accel_threshold_max_m_s2",
                     "accel_norm_tol_m_s2"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ImuError(f"QuasiStaticParams.{name} must be a positive number, got {v!r}")
        for name in ("max_rotation_rad_s", "mag_max_rotation_rad_s"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ImuError(f"QuasiStaticParams.{name} must be positive or None, got {v}")
        if self.gyro_threshold_min_rad_s > self.gyro_threshold_max_rad_s:
            raise ImuError("QuasiStaticParams: gyro_threshold_min_rad_s > gyro_threshold_max_rad_s")
        if self.accel_threshold_min_m_s2 > self.accel_threshold_max_m_s2:
            raise ImuError("QuasiStaticParams: accel_threshold_min_m_s2 > accel_threshold_max_m_s2")
        if not 0.0 < self.noise_quantile < 1.0:
            raise ImuError(f"QuasiStaticParams.noise_quantile must be in (0, 1), got {self.noise_quantile}")
        for name in ("min_duration_s", "close_gap_s", "trim_s"):
            if getattr(self, name) < 0:
                raise ImuError(f"QuasiStaticParams.{name} must be >= 0, got {getattr(self, name)}")

    def window_samples(self, rate_hz: float) -> int:
        """Samples per window at ``rate_hz`` (at least 3)."""
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ImuError(f"quasi-static detector: rate_hz must be positive, got {rate_hz}")
        return max(3, round(self.window_s * rate_hz))


# --- offline --------------------------------------------------------------------------------------------------

def _rolling_std(x: np.ndarray, n: int) -> np.ndarray:
    """RMS over columns of the std over trailing windows of n samples; (N - n + 1,) for x (N, k)."""
    c1 = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x - x.mean(axis=0)]), axis=0)
    c2 = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), (x - x.mean(axis=0)) ** 2]), axis=0)
    s1 = c1[n:] - c1[:-n]
    s2 = c2[n:] - c2[:-n]
    var = np.maximum(s2 / n - (s1 / n) ** 2, 0.0)
    return np.sqrt(var.mean(axis=1))


def _rolling_mean(x: np.ndarray, n: int) -> np.ndarray:
    c = np.cumsum(np.concatenate([[0.0], x]))
    return (c[n:] - c[:-n]) / n


@dataclass(frozen=True)
class _Windows:
    gyro_std: np.ndarray  # (M,) window i covers samples [i, i + n)
    accel_std: np.ndarray
    accel_norm: np.ndarray
    bad: np.ndarray  # window contains a data gap or a saturated sample
    n: int


def _windows(rec: Recording, params: QuasiStaticParams) -> tuple[_Windows, np.ndarray]:
    s = imu_samples(rec)
    n = params.window_samples(rec.gyro.rate_hz)
    if len(s) < n:
        raise ImuError(f"{rec.meta.source or 'recording'}: {len(s)} gyro samples, fewer than one quasi-static "
                       f"window ({n}); lower QuasiStaticParams.window_s")
    dt = np.diff(s.t_ns)
    gap = np.concatenate([[False], dt > 5 * np.median(dt)]).astype(np.float64)
    sat = (s.gyro_saturated | s.accel_saturated).astype(np.float64)
    # a window [i, i+n) is bad if a gap lies between its samples or one is saturated
    gap_in = _rolling_mean(gap[1:], n - 1) > 0 if n > 1 else np.zeros(len(s) - n + 1, bool)
    bad = gap_in | (_rolling_mean(sat, n) > 0)
    w = _Windows(
        gyro_std=_rolling_std(s.gyro_rad_s, n),
        accel_std=_rolling_std(s.accel_m_s2, n),
        accel_norm=_rolling_mean(np.linalg.norm(s.accel_m_s2, axis=1), n),
        bad=bad,
        n=n,
    )
    return w, s.t_ns


def _noise_level(std: np.ndarray, n: int, q: float) -> float:
    """A low quantile of the window std over non-overlapping windows."""
    return float(np.quantile(std[::n], q)) if std[::n].size else float(np.min(std))


def thresholds(rec: Recording, params: QuasiStaticParams = QuasiStaticParams()) -> dict[str, float]:
    """The thresholds the offline detector uses on ``rec``: gyro (rad/s), accel std (m/s²), gravity (m/s²)."""
    w, _ = _windows(rec, params)
    return _thresholds(w, params)


def _thresholds(w: _Windows, params: QuasiStaticParams) -> dict[str, float]:
    sg = params.gyro_noise_rad_s if params.gyro_noise_rad_s is not None else _noise_level(
        w.gyro_std[~w.bad] if (~w.bad).any() else w.gyro_std, w.n, params.noise_quantile)
    sa = params.accel_noise_m_s2 if params.accel_noise_m_s2 is not None else _noise_level(
        w.accel_std[~w.bad] if (~w.bad).any() else w.accel_std, w.n, params.noise_quantile)
    thr_g = float(np.clip(params.k_gyro * sg, params.gyro_threshold_min_rad_s, params.gyro_threshold_max_rad_s))
    thr_a = float(np.clip(params.k_accel * sa, params.accel_threshold_min_m_s2, params.accel_threshold_max_m_s2))
    if params.gravity_m_s2 is not None:
        g = float(params.gravity_m_s2)
    else:
        quiet = (w.gyro_std < thr_g) & (w.accel_std < thr_a) & ~w.bad
        g = float(np.median(w.accel_norm[quiet])) if quiet.any() else G0
        if abs(g - G0) > params.accel_norm_tol_m_s2:
            g = G0
    return {"gyro_noise_rad_s": float(sg), "gyro_threshold_rad_s": thr_g, "accel_noise_m_s2": float(sa),
            "accel_threshold_m_s2": thr_a, "gravity_m_s2": g}


def quasi_static(rec: Recording, params: QuasiStaticParams = QuasiStaticParams()) -> pd.DataFrame:
    """Offline quasi-static periods of ``rec``.

    Returns an interval table: ``start_ns, end_ns`` (int64, half-open, gyro clock) and ``gyro_x, gyro_y,
    gyro_z`` = the mean gyro reading over the period (rad/s, frame b: the bias if the device is truly still).
    """
    w, t = _windows(rec, params)
    thr = _thresholds(w, params)
    still = ((w.gyro_std < thr["gyro_threshold_rad_s"]) & (w.accel_std < thr["accel_threshold_m_s2"])
             & (np.abs(w.accel_norm - thr["gravity_m_s2"]) < params.accel_norm_tol_m_s2) & ~w.bad)
    # sample j is covered by windows i in [j - n + 1, j]
    n = w.n
    c = np.cumsum(np.concatenate([[0], still.astype(np.int64)]))
    j = np.arange(t.size)
    lo = np.clip(j - n + 1, 0, still.size)
    hi = np.clip(j + 1, 0, still.size)
    covered = (c[hi] - c[lo]) > 0
    rate = rec.gyro.rate_hz
    trim = round(params.trim_s * rate)
    if trim > 0:
        # erode: keep a sample only if the samples within ±trim are covered too
        cc = np.cumsum(np.concatenate([[0], (~covered).astype(np.int64)]))
        lo2 = np.clip(j - trim, 0, t.size)
        hi2 = np.clip(j + trim + 1, 0, t.size)
        covered = covered & ((cc[hi2] - cc[lo2]) == 0)
    iv = mask_to_intervals(t, covered)
    if params.close_gap_s > 0:
        iv = close_gaps(iv, round(params.close_gap_s * 1e9))
    iv = drop_short(iv, round(params.min_duration_s * 1e9))
    iv = _drop_rotating_blocks(rec, iv, params)
    iv = drop_short(iv, round(params.min_duration_s * 1e9))
    return _with_means(rec, iv)


def _implied_rate(t_ns: np.ndarray, v: np.ndarray) -> float:
    """Rotation rate (rad/s) implied by the least-squares drift of a body-frame vector (K, 3) held fixed in n:
    ‖dv/dt‖ / ‖v‖ (the rate component perpendicular to v)."""
    if v.shape[0] < 3:
        return 0.0
    ts = (t_ns - t_ns[0]) * 1e-9
    tc = ts - ts.mean()
    den = float((tc * tc).sum())
    if den <= 0:
        return 0.0
    slope = (tc[:, None] * (v - v.mean(axis=0))).sum(axis=0) / den
    return float(np.linalg.norm(slope) / max(float(np.linalg.norm(v.mean(axis=0))), 1e-12))


def _drop_rotating_blocks(rec: Recording, iv: pd.DataFrame, params: QuasiStaticParams) -> pd.DataFrame:
    """Cut each period into blocks of ``drift_block_s`` and drop the blocks where the accelerometer (gravity)
    or the magnetometer drifts in b as a rotation faster than ``max_rotation_rad_s`` would make it: a smooth
    slow turn (panning) has a low gyro std but its mean gyro is not the bias."""
    if len(iv) == 0:
        return iv
    blk = round(params.drift_block_s * 1e9)
    keep_s: list[int] = []
    keep_e: list[int] = []
    for s0, e0 in zip(iv[START_NS].to_numpy(np.int64), iv[END_NS].to_numpy(np.int64)):
        nb = max(1, int((e0 - s0) // blk))
        edges = np.linspace(s0, e0, nb + 1).astype(np.int64)
        for a, b in itertools.pairwise(edges):
            ok = True
            for st, lim in ((rec.accel, params.max_rotation_rad_s), (rec.mag, params.mag_max_rotation_rad_s)):
                if st is None or lim is None:
                    continue
                i0, i1 = np.searchsorted(st.t_ns, [a, b])
                if i1 - i0 >= 3 and _implied_rate(st.t_ns[i0:i1], st.values[i0:i1]) > lim:
                    ok = False
            if ok:
                if keep_e and keep_e[-1] == a:
                    keep_e[-1] = int(b)
                else:
                    keep_s.append(int(a))
                    keep_e.append(int(b))
    return pd.DataFrame({START_NS: np.array(keep_s, np.int64), END_NS: np.array(keep_e, np.int64)})


def _with_means(rec: Recording, iv: pd.DataFrame) -> pd.DataFrame:
    t = rec.gyro.t_ns
    g = rec.gyro.values
    means = np.zeros((len(iv), 3))
    for k, (s0, e0) in enumerate(zip(iv[START_NS].to_numpy(), iv[END_NS].to_numpy())):
        i0, i1 = np.searchsorted(t, [s0, e0])
        means[k] = g[i0:i1].mean(axis=0)
    out = pd.DataFrame({START_NS: iv[START_NS].to_numpy(np.int64), END_NS: iv[END_NS].to_numpy(np.int64)})
    for a, col in enumerate(("gyro_x", "gyro_y", "gyro_z")):
        out[col] = means[:, a]
    return out


def quasi_static_mask(rec: Recording, params: QuasiStaticParams = QuasiStaticParams()) -> np.ndarray:
    """(N_gyro,) bool: gyro samples inside an offline quasi-static period."""
    return intervals_to_mask(rec.gyro.t_ns, quasi_static(rec, params))


# --- causal ---------------------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _causal_kernel(gyro, accel, n, cfg, buf, sums, istate, fstate, out):  # pragma: no cover - numba
    """Trailing-window still test per sample; state (buf, sums, istate, fstate) updated in place.

    cfg = [k_g, thr_g_min, thr_g_max, noise_g (<=0: running min), k_a, thr_a_min, thr_a_max, noise_a,
    g, norm_tol, k_inst, max_rot (<=0: off), dt_half]. buf (n, 7): gyro 3, accel 3, accel norm.
    sums (17,): Σx (7), Σx² (7), Σ accel over the newest n//2 samples (3).
    istate = [count, pos]; fstate = [running min gyro std, running min accel std].
    """
    h = n // 2
    for i in range(gyro.shape[0]):
        pos = istate[1]
        row = np.empty(7)
        for a in range(3):
            row[a] = gyro[i, a]
            row[3 + a] = accel[i, a]
        row[6] = np.sqrt(accel[i, 0] ** 2 + accel[i, 1] ** 2 + accel[i, 2] ** 2)
        if istate[0] >= h:
            ph = (pos - h) % n
            for a in range(3):
                sums[14 + a] -= buf[ph, 3 + a]
        if istate[0] >= n:
            for c in range(7):
                old = buf[pos, c]
                sums[c] -= old
                sums[7 + c] -= old * old
        for c in range(7):
            buf[pos, c] = row[c]
            sums[c] += row[c]
            sums[7 + c] += row[c] * row[c]
        for a in range(3):
            sums[14 + a] += row[3 + a]
        istate[1] = (pos + 1) % n
        if istate[0] < n:
            istate[0] += 1
        if istate[0] < n:
            out[i] = False
            continue
        vg = 0.0
        va = 0.0
        for a in range(3):
            m = sums[a] / n
            vg += max(sums[7 + a] / n - m * m, 0.0)
            m = sums[3 + a] / n
            va += max(sums[10 + a] / n - m * m, 0.0)
        sg = np.sqrt(vg / 3.0)
        sa = np.sqrt(va / 3.0)
        if sg < fstate[0]:
            fstate[0] = sg
        if sa < fstate[1]:
            fstate[1] = sa
        ng = cfg[3] if cfg[3] > 0 else fstate[0]
        na = cfg[7] if cfg[7] > 0 else fstate[1]
        thr_g = min(max(cfg[0] * ng, cfg[1]), cfg[2])
        thr_a = min(max(cfg[4] * na, cfg[5]), cfg[6])
        norm_mean = sums[6] / n
        ok = (sg < thr_g) and (sa < thr_a) and (abs(norm_mean - cfg[8]) < cfg[9])
        if ok:
            # motion onset: the newest sample far from the window mean
            for a in range(3):
                if abs(row[a] - sums[a] / n) > cfg[10] * thr_g or abs(row[3 + a] - sums[3 + a] / n) > cfg[10] * thr_a:
                    ok = False
        if ok and cfg[11] > 0:
            # gravity drifting in b between the older and the newer half of the window: a slow turn
            d2 = 0.0
            f2 = 0.0
            for a in range(3):
                new_m = sums[14 + a] / h
                old_m = (sums[3 + a] - sums[14 + a]) / (n - h)
                d2 += (new_m - old_m) ** 2
                f2 += (sums[3 + a] / n) ** 2
            if np.sqrt(d2) / max(np.sqrt(f2), 1e-12) / cfg[12] > cfg[11]:
                ok = False
        out[i] = ok


class QuasiStaticDetector:
    """Streaming causal quasi-static detector (trailing window of ``window_s`` at ``rate_hz``).

    ``update(gyro_rad_s (3,), accel_m_s2 (3,)) -> bool`` per gyro sample (accelerometer at the gyro time).
    The first ``n - 1`` samples return False. Same kernel as :func:`quasi_static_causal`. ``rate_hz``: the
    gyro's sample rate (Hz; no default — phones run at 100–200 Hz, the iPhone 4S at 107.5).
    """

    def __init__(self, params: QuasiStaticParams, rate_hz: float) -> None:
        self.params = params
        self.rate_hz = float(rate_hz)
        self.n = params.window_samples(rate_hz)
        self._cfg = _causal_cfg(params, self.n, self.rate_hz)
        self._buf = np.zeros((self.n, 7))
        self._sums = np.zeros(17)
        self._istate = np.zeros(2, np.int64)
        self._fstate = np.full(2, np.inf)
        self._out = np.zeros(1, np.bool_)
        self._g1 = np.zeros((1, 3))
        self._a1 = np.zeros((1, 3))

    def update(self, gyro_rad_s: np.ndarray, accel_m_s2: np.ndarray) -> bool:
        g = self._g1
        a = self._a1
        g[0, :] = gyro_rad_s
        a[0, :] = accel_m_s2
        _causal_kernel(g, a, self.n, self._cfg, self._buf, self._sums, self._istate, self._fstate, self._out)
        return bool(self._out[0])

    def run(self, gyro_rad_s: np.ndarray, accel_m_s2: np.ndarray) -> np.ndarray:
        """Feed a block of samples (K, 3), (K, 3); returns (K,) bool (continues the stream)."""
        g = np.require(np.asarray(gyro_rad_s, dtype=np.float64).reshape(-1, 3), requirements=["C", "W"])
        a = np.require(np.asarray(accel_m_s2, dtype=np.float64).reshape(-1, 3), requirements=["C", "W"])
        out = np.zeros(g.shape[0], np.bool_)
        _causal_kernel(g, a, self.n, self._cfg, self._buf, self._sums, self._istate, self._fstate, out)
        return out

    @property
    def gyro_noise_rad_s(self) -> float:
        """Current noise level in use (given, or the running minimum of the window std; inf before a window)."""
        return float(self._cfg[3]) if self._cfg[3] > 0 else float(self._fstate[0])


def _causal_cfg(params: QuasiStaticParams, n: int, rate_hz: float) -> np.ndarray:
    return np.array([
        params.k_gyro, params.gyro_threshold_min_rad_s, params.gyro_threshold_max_rad_s,
        params.gyro_noise_rad_s if params.gyro_noise_rad_s is not None else -1.0,
        params.k_accel, params.accel_threshold_min_m_s2, params.accel_threshold_max_m_s2,
        params.accel_noise_m_s2 if params.accel_noise_m_s2 is not None else -1.0,
        params.gravity_m_s2 if params.gravity_m_s2 is not None else G0,
        params.accel_norm_tol_m_s2, params.k_inst,
        params.max_rotation_rad_s if params.max_rotation_rad_s is not None else -1.0,
        n / 2.0 / rate_hz,  # time between the centres of the two halves of the window
    ], dtype=np.float64)


def quasi_static_causal(rec: Recording, params: QuasiStaticParams = QuasiStaticParams()) -> np.ndarray:
    """(N_gyro,) bool: causal quasi-static flag per gyro sample (trailing window; past samples only).

    The accelerometer is interpolated to the gyro times (:func:`imu.align.imu_samples`; the interpolation looks
    at most one accelerometer sample ahead). Saturated samples are never quasi-static.
    """
    s = imu_samples(rec)
    det = QuasiStaticDetector(params, rec.gyro.rate_hz)
    out = det.run(s.gyro_rad_s, s.accel_m_s2)
    return out & ~(s.gyro_saturated | s.accel_saturated)


__all__ = ["QuasiStaticDetector", "QuasiStaticParams", "quasi_static",
           "quasi_static_causal", "quasi_static_mask", "thresholds"]
