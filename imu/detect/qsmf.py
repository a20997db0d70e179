"""Quasi-static magnetic field (QSMF) periods: the field is constant in the navigation frame.

Two criteria, both needed (REAL-DATA-NOTES pitfall 4):

1. **magnitude** — ‖m − h‖ is stable (std over a window below ``norm_tol``);
2. **rotation consistency** — the field, rotated into a frame that follows the gyro-integrated attitude
   (a pseudo-navigation frame), stays put: in the body frame d(m − h)/dt = −ω × (m − h). A field that turns or
   changes in ``n`` moves in the pseudo-navigation frame even when its magnitude does not change.

``h`` is the constant hard-iron offset in b (µT); by default it is fitted from the log together with the gyro bias
(:func:`imu.detect.field.fit_field_model`), so an uncalibrated magnetometer (Nexus 5: ~400 µT on z) works and a
gyro bias of several deg/s does not matter over the windows used. Tolerances are
``clip(max(k × noise, median_k × median statistic), floor, ceiling)`` (:func:`tolerances`).

Offline (:func:`qsmf`):

- a sample passes when the window of ``window_s`` centred on it passes both criteria (the window centred on a
  sharp field transition holds half the old and half the new field and fails);
- a **step test** catches small or slow transitions that pass the windows: the pseudo-navigation field averaged
  over ``step_window_s`` after each sample minus the average before it; the half-maximum part of each excursion
  above ``clip(step_k × median, step_min_uT, step_max_uT)`` is excluded;
- gaps are closed when the field before and after agrees (``join_tol_uT``): a transient disturbance (a steel
  door) does not split a period, a real change of field does;
- a period whose smoothed magnitude drifts beyond ``period_norm_tol_uT`` from its running mean is split;
- periods shorter than ``min_duration_s`` are dropped.

Timestamps are the magnetometer's: apply :func:`imu.detect.apply_time_offsets` first to put it on the gyro
clock (on the Nexus 5 running walks this lifts the coverage from ~0.4 to >0.9).

Causal (:func:`qsmf_causal`, :class:`QsmfDetector`): per magnetometer sample, the tracked (low-passed) field
propagated by the gyro over the step is compared with the new reading (residual and magnitude); a period starts
after ``confirm_s`` of passing samples and survives failing stretches up to ``max_gap_s`` (those samples return
-1); a drift test against copies of the tracked field anchored every ``anchor_s`` ends a period on a slow field
change — which needs bias-corrected rates (see ``QsmfParams.ref_allow_raw_rad_s``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from imu._jit import numba
from imu.columns import END_NS, START_NS
from imu.detect.field import fit_field_model, gyro_angle_integral, integrate_gyro, interp_quat, rotate
from imu.detect.intervals import drop_short, gap_after, runs, runs_split_at_gaps, sample_ends
from imu.detect.period_join import same_field
from imu.errors import ImuError
from imu.recording import Recording


@dataclass(frozen=True)
class QsmfParams:
    """Settings of the QSMF detector (µT, s, rad/s).

    - ``window_s`` (1.0): centred window of the offline stability tests.
    - ``hard_iron`` ('auto'): constant offset in b, µT: 'auto' (fitted from the log), 'none' (zero) or 3 numbers.
    - ``use_fit_bias`` (True): integrate the gyro minus the bias implied by the field fit (ignored when an axis
      exceeds ``max_fit_bias_rad_s``, 0.175 = 10 deg/s: the fit failed, e.g. a disturbed walk).
    - ``dev_k`` (4.0), ``dev_min_uT`` (1.0), ``dev_max_uT`` (4.0): tolerance on the RMS deviation of the
      pseudo-navigation field from its window mean.
    - ``norm_k`` (4.0), ``norm_min_uT`` (0.6), ``norm_max_uT`` (3.0): tolerance on the std of ‖m − h‖.
    - ``median_k`` (2.0): each tolerance is at least this × the median of its window statistic over the log
      (see :func:`tolerances`).
    - ``close_gap_s`` (0.5), ``join_tol_uT`` (3.0): offline gap closing and its continuity test. A disturbance
      of length d fails every window that touches it and the step test around it, so it leaves a gap of up to
      d + ``window_s`` + ``step_window_s``: gaps up to ``close_gap_s + window_s + step_window_s`` are closed
      when the field before and after agrees (pseudo-navigation frame and magnitude, ``join_tol_uT``). The
      closed gap's samples are inside the period (they may be disturbed: give them a robust loss) but do not
      move its magnitude reference.
    - ``period_norm_tol_uT`` (3.0): offline split where the smoothed magnitude leaves the period's mean by this.
    - ``step_window_s`` (1.0), ``step_k`` (2.5), ``step_min_uT`` (1.5), ``step_max_uT`` (8.0): offline step test
      — the pseudo-navigation field averaged over ``step_window_s`` before and after each sample; where the
      difference exceeds ``clip(step_k × its median over the log, min, max)``, the half-maximum part of that
      excursion is excluded (a slow or small field transition that passes the window tests is cut there).
    - ``min_duration_s`` (1.0): shorter periods dropped (offline).
    - causal: ``alpha`` (0.2) low-pass gain of the tracked field, ``rot_tol_uT`` (3.0) step residual,
      ``causal_norm_tol_uT`` (3.0), ``confirm_s`` (0.5), ``max_gap_s`` (0.5); drift test: the tracked field vs
      copies of it anchored every ``anchor_s`` (2.0) and since propagated by the gyro alone must agree within
      ``ref_tol_uT`` (3.0) + ``ref_allow_rad_s`` (0.01 rad/s, the gyro-bias error allowed) × ‖m‖ × elapsed,
      else the period ends (a slow transition); ``ref_allow_raw_rad_s`` (0.25 ≈ 14 deg/s: a phone's bias of up
      to ±8 deg/s per axis) replaces it when the rates are not bias-corrected — without a bias estimate a slow
      field change cannot be told from gyro drift, so only the step and magnitude tests act then.
    """

    window_s: float = 1.0
    hard_iron: str | tuple[float, float, float] = "auto"
    use_fit_bias: bool = True
    max_fit_bias_rad_s: float = 0.175
    dev_k: float = 4.0
    dev_min_uT: float = 1.0
    dev_max_uT: float = 4.0
    norm_k: float = 4.0
    norm_min_uT: float = 0.6
    norm_max_uT: float = 3.0
    median_k: float = 2.0
    close_gap_s: float = 0.5
    join_tol_uT: float = 3.0
    period_norm_tol_uT: float = 3.0
    step_window_s: float = 1.0
    step_k: float = 2.5
    step_min_uT: float = 1.5
    step_max_uT: float = 8.0
    min_duration_s: float = 1.0
    alpha: float = 0.2
    rot_tol_uT: float = 3.0
    causal_norm_tol_uT: float = 3.0
    confirm_s: float = 0.5
    max_gap_s: float = 0.5
    anchor_s: float = 2.0
    ref_tol_uT: float = 3.0
    ref_allow_rad_s: float = 0.01
    ref_allow_raw_rad_s: float = 0.25

    def __post_init__(self) -> None:
        if isinstance(self.hard_iron, str):
            if self.hard_iron not in ("auto", "none"):
                raise ImuError(f"QsmfParams.hard_iron must be 'auto', 'none' or 3 numbers (µT), "
                               f"got {self.hard_iron!r}")
        else:
            h = np.asarray(self.hard_iron, dtype=np.float64)
            if h.shape != (3,) or not np.isfinite(h).all():
                raise ImuError(f"QsmfParams.hard_iron must be 3 finite numbers (µT), got {self.hard_iron!r}")
        for name in ("window_s", "dev_k", "dev_min_uT", "dev_max_uT", "norm_k", "norm_min_uT", "norm_max_uT",
                     "join_tol_uT", "period_norm_tol_uT", "rot_tol_uT", "step_window_s", "step_k",
                     "step_min_uT", "step_max_uT", "median_k", "anchor_s", "ref_tol_uT",
                     "ref_allow_rad_s", "ref_allow_raw_rad_s", "causal_norm_tol_uT",
                     "max_fit_bias_rad_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ImuError(f"QsmfParams.{name} must be a positive number, got {v!r}")
        if not 0.0 < self.alpha <= 1.0:
            raise ImuError(f"QsmfParams.alpha must be in (0, 1], got {self.alpha}")
        for name in ("close_gap_s", "min_duration_s", "confirm_s", "max_gap_s"):
            if getattr(self, name) < 0:
                raise ImuError(f"QsmfParams.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def join_gap_s(self) -> float:
        """The longest gap (s) between two periods that may still be one field (gap closing here, period joins
        in the estimators; :mod:`imu.detect.period_join`): ``close_gap_s + window_s + step_window_s``."""
        return self.close_gap_s + self.window_s + self.step_window_s


def _need_mag(rec: Recording) -> None:
    if rec.mag is None:
        raise ImuError(f"{rec.meta.source or 'recording'}: no magnetometer stream; QSMF detection needs one")


def hard_iron_and_bias(rec: Recording, params: QsmfParams = QsmfParams()) -> tuple[np.ndarray, np.ndarray]:
    """The hard-iron offset (3,) µT and the gyro bias (3,) rad/s the detector uses on ``rec``."""
    _need_mag(rec)
    fit = None
    if params.hard_iron == "auto" or params.use_fit_bias:
        try:
            fit = fit_field_model(rec)
        except ImuError:
            fit = None
    if isinstance(params.hard_iron, str):
        h = fit.hard_iron_uT if (params.hard_iron == "auto" and fit is not None) else np.zeros(3)
    else:
        h = np.asarray(params.hard_iron, dtype=np.float64)
    b = np.zeros(3)
    if (params.use_fit_bias and fit is not None
            and np.abs(fit.gyro_bias_rad_s).max() < params.max_fit_bias_rad_s):
        b = fit.gyro_bias_rad_s
    return np.asarray(h, dtype=np.float64), np.asarray(b, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class QsmfSignals:
    """Per magnetometer sample: ``t_ns`` (K,), compensated field ``u_uT`` (K,3) = m − h (b), its
    pseudo-navigation-frame version ``un_uT`` (K,3), ``norm_uT`` (K,), ``valid`` (K,) (inside the gyro span)."""

    t_ns: np.ndarray
    u_uT: np.ndarray
    un_uT: np.ndarray
    norm_uT: np.ndarray
    valid: np.ndarray
    hard_iron_uT: np.ndarray
    gyro_bias_rad_s: np.ndarray


def qsmf_signals(rec: Recording, params: QsmfParams = QsmfParams()) -> QsmfSignals:
    """The signals the offline detector thresholds (for plots and diagnostics)."""
    _need_mag(rec)
    assert rec.mag is not None
    h, b = hard_iron_and_bias(rec, params)
    tg = rec.gyro.t_ns
    q = integrate_gyro(tg, rec.gyro.values, b)
    tm = rec.mag.t_ns
    valid = (tm >= tg[0]) & (tm <= tg[-1])
    qm = interp_quat(tg, q, np.clip(tm, tg[0], tg[-1]))
    u = rec.mag.values - h
    return QsmfSignals(tm, u, rotate(qm, u), np.linalg.norm(u, axis=1), valid, h, b)


def _win_sums(x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=np.float64).reshape(x.shape[0], -1)
    x0 = x - x.mean(axis=0)
    c1 = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x0]), axis=0)
    c2 = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x0 * x0]), axis=0)
    return c1[n:] - c1[:-n], c2[n:] - c2[:-n]


def _win_dev(x: np.ndarray, n: int) -> np.ndarray:
    """sqrt(sum over columns of the variance) over trailing windows [i, i + n); (K - n + 1,)."""
    s1, s2 = _win_sums(x, n)
    return np.sqrt(np.maximum(s2 / n - (s1 / n) ** 2, 0.0).sum(axis=1))


def _noise(x: np.ndarray) -> float:
    """Per-sample noise std from second differences (robust), x (K, k) -> RMS over columns."""
    if x.shape[0] < 5:
        return 0.0
    d2 = x[2:] - 2 * x[1:-1] + x[:-2]
    mad = 1.4826 * np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return float(np.sqrt(np.mean((mad / np.sqrt(6.0)) ** 2)))


def step_statistic(un_uT: np.ndarray, n: int) -> np.ndarray:
    """‖mean(un[i:i+n]) − mean(un[i-n:i])‖ per sample (K,), µT; 0 within n samples of the ends."""
    k = un_uT.shape[0]
    out = np.zeros(k)
    if k < 2 * n + 1:
        return out
    c = np.cumsum(np.vstack([np.zeros((1, 3)), un_uT - un_uT.mean(axis=0)]), axis=0)
    i = np.arange(n, k - n + 1)
    d = np.linalg.norm((c[i + n] - c[i]) / n - (c[i] - c[i - n]) / n, axis=1)
    out[i[:-1]] = d[:-1]
    out[i[-1] if i[-1] < k else k - 1] = d[-1]
    return out


def tolerances(sig: QsmfSignals, params: QsmfParams = QsmfParams(), dev: np.ndarray | None = None,
               nstd: np.ndarray | None = None) -> dict[str, float]:
    """Noise levels and tolerances (µT) the offline detector uses for these signals.

    ``tol = clip(max(k × noise, median_k × median window statistic), min, max)``: the noise (from second
    differences) sets the floor for a clean sensor; the median window statistic lets the tolerance follow what
    the device does to a constant field while moving (soft iron, residual hard iron, gyro scale errors).
    """
    nd = _noise(sig.un_uT[sig.valid]) * np.sqrt(3.0)
    nn = _noise(sig.norm_uT[sig.valid][:, None])
    md = float(np.median(dev)) if dev is not None and dev.size else 0.0
    mn = float(np.median(nstd)) if nstd is not None and nstd.size else 0.0
    return {
        "dev_noise_uT": nd, "norm_noise_uT": nn, "dev_median_uT": md, "norm_median_uT": mn,
        "dev_tol_uT": float(np.clip(max(params.dev_k * nd, params.median_k * md), params.dev_min_uT,
                                    params.dev_max_uT)),
        "norm_tol_uT": float(np.clip(max(params.norm_k * nn, params.median_k * mn), params.norm_min_uT,
                                     params.norm_max_uT)),
    }


def qsmf_mask(rec: Recording, params: QsmfParams = QsmfParams()) -> tuple[QsmfSignals, np.ndarray]:
    """Offline per-magnetometer-sample QSMF flag before gap closing: (signals, (K,) bool)."""
    sig = qsmf_signals(rec, params)
    assert rec.mag is not None
    n = max(3, round(params.window_s * rec.mag.rate_hz))
    k = sig.t_ns.size
    if k < n:
        return sig, np.zeros(k, bool)
    dev = _win_dev(sig.un_uT, n)
    nstd = _win_dev(sig.norm_uT[:, None], n)
    tol = tolerances(sig, params, dev, nstd)
    dt = np.diff(sig.t_ns)
    gap = dt > 5 * np.median(dt)
    cg = np.cumsum(np.concatenate([[0], gap.astype(np.int64)]))
    has_gap = (cg[n - 1:] - cg[: k - n + 1]) > 0
    cv = np.cumsum(np.concatenate([[0], (~sig.valid).astype(np.int64)]))
    invalid = (cv[n:] - cv[:-n]) > 0
    ok = (dev < tol["dev_tol_uT"]) & (nstd < tol["norm_tol_uT"]) & ~has_gap & ~invalid
    # centred: sample j is judged by the window [j - n//2, j - n//2 + n); the edges by the first/last window
    j = np.clip(np.arange(k) - n // 2, 0, ok.size - 1)
    mask = ok[j]
    ns = max(3, round(params.step_window_s * rec.mag.rate_hz))
    step = step_statistic(sig.un_uT, ns)
    inner = step[step > 0]
    if inner.size:
        tol_s = float(np.clip(params.step_k * np.median(inner), params.step_min_uT, params.step_max_uT))
        cut = np.zeros(k, bool)
        r0, r1 = runs(step > tol_s)
        for a, b in zip(r0, r1):
            # the half-maximum part of each step (where the field actually changes), at least ±0.1 s
            cut[a:b] = step[a:b] > max(tol_s, 0.5 * float(step[a:b].max()))
        w = max(1, round(0.1 * rec.mag.rate_hz))
        cut = np.convolve(cut.astype(np.float64), np.ones(2 * w + 1), mode="same") > 0.5
        mask = mask & ~cut
    return sig, mask


def _join_and_split(sig: QsmfSignals, mask: np.ndarray, params: QsmfParams, rate_hz: float) -> list[tuple[int, int]]:
    """Index runs [i0, i1) after gap closing with a continuity test and magnitude-drift splitting."""
    i0s, i1s = runs_split_at_gaps(mask, sig.t_ns)
    segs = list(zip(i0s.tolist(), i1s.tolist()))
    if not segs:
        return []
    t = sig.t_ns
    gcum = np.concatenate([[0], np.cumsum(gap_after(t))])
    m_edge = max(2, round(0.25 * rate_hz))
    max_gap = round(params.join_gap_s * 1e9)
    merged = [segs[0]]
    for a, b in segs[1:]:
        pa, pb = merged[-1]
        # never across a data gap (the field there is unknown)
        gap_ok = (t[a] - t[pb - 1] <= max_gap + (t[pb] - t[pb - 1] if pb < t.size else 0)
                  and gcum[a] - gcum[pb - 1] == 0)
        if gap_ok and params.close_gap_s > 0:
            before = sig.un_uT[max(pa, pb - m_edge):pb].mean(axis=0)
            after = sig.un_uT[a:min(b, a + m_edge)].mean(axis=0)
            nb = sig.norm_uT[max(pa, pb - m_edge):pb].mean()
            na = sig.norm_uT[a:min(b, a + m_edge)].mean()
            if same_field(after, before, params.join_tol_uT, na, nb):
                merged[-1] = (pa, b)
                continue
        merged.append((a, b))
    out: list[tuple[int, int]] = []
    w = max(1, round(0.5 * rate_hz))
    for a, b in merged:
        good = mask[a:b]  # the samples of a closed gap are inside the period but do not move its reference
        nrm = np.where(good, sig.norm_uT[a:b], np.nan)
        # moving average over the passing samples only
        ok = (~np.isnan(nrm)).astype(np.float64)
        num = np.convolve(np.nan_to_num(nrm), np.ones(w), mode="same")
        den = np.convolve(ok, np.ones(w), mode="same")
        sm = num / np.maximum(den, 1.0)
        start = a
        for i in _norm_drift_splits(np.ascontiguousarray(good), sm, w, float(params.period_norm_tol_uT)).tolist():
            out.append((start, a + i))
            start = a + i
        out.append((start, b))
    return out


@numba.njit(cache=True)
def _norm_drift_splits(good: np.ndarray, sm: np.ndarray, w: int, tol: float) -> np.ndarray:  # pragma: no cover
    """Offsets where the smoothed magnitude ``sm`` of the passing samples (``good``) leaves the running mean
    of the current piece by more than ``tol`` (after at least ``w`` samples in it); compiled."""
    out = np.empty(sm.size, np.int64)
    n = 0
    ssum = 0.0
    cnt = 0
    for i in range(sm.size):
        if not good[i]:
            continue
        if cnt >= w and abs(sm[i] - ssum / cnt) > tol:
            out[n] = i
            n += 1
            ssum = 0.0
            cnt = 0
        ssum += sm[i]
        cnt += 1
    return out[:n]


def qsmf(rec: Recording, params: QsmfParams = QsmfParams()) -> pd.DataFrame:
    """Offline QSMF periods of ``rec`` (see the module docstring).

    Returns an interval table: ``start_ns, end_ns`` (int64, half-open, magnetometer clock), ``field_norm_uT``
    (median ‖m − h‖ over the period, µT) and ``n_samples`` (magnetometer samples in it).
    """
    _need_mag(rec)
    assert rec.mag is not None
    sig, mask = qsmf_mask(rec, params)
    segs = _join_and_split(sig, mask, params, rec.mag.rate_hz)
    ends = sample_ends(sig.t_ns)
    g = gap_after(sig.t_ns)
    if sig.t_ns.size > 1:
        ends = np.where(g, sig.t_ns + max(int(np.median(np.diff(sig.t_ns))), 1), ends)
    rows = [(int(sig.t_ns[a]), int(ends[b - 1]), float(np.median(sig.norm_uT[a:b])), int(b - a))
            for a, b in segs if b > a]
    df = pd.DataFrame(rows, columns=[START_NS, END_NS, "field_norm_uT", "n_samples"])
    df = df.astype({START_NS: np.int64, END_NS: np.int64, "field_norm_uT": np.float64, "n_samples": np.int64})
    return drop_short(df, round(params.min_duration_s * 1e9))


def coverage(rec: Recording, periods: pd.DataFrame) -> float:
    """Fraction of the magnetometer span covered by ``periods``."""
    _need_mag(rec)
    assert rec.mag is not None
    span = int(sample_ends(rec.mag.t_ns)[-1] - rec.mag.t_ns[0])
    tot = int((periods[END_NS] - periods[START_NS]).sum()) if len(periods) else 0
    return tot / span if span > 0 else 0.0


# --- causal ---------------------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _rot(px, py, pz, vx, vy, vz):  # pragma: no cover - numba
    """exp([p×]) v (Rodrigues)."""
    th = np.sqrt(px * px + py * py + pz * pz)
    if th < 1e-12:
        return vx, vy, vz
    ax, ay, az = px / th, py / th, pz / th
    c = np.cos(th)
    s = np.sin(th)
    dot = ax * vx + ay * vy + az * vz
    return (vx * c + (ay * vz - az * vy) * s + ax * dot * (1 - c),
            vy * c + (az * vx - ax * vz) * s + ay * dot * (1 - c),
            vz * c + (ax * vy - ay * vx) * s + az * dot * (1 - c))


@numba.njit(cache=True)
def _causal_kernel(u, w, dt, cfg, fst, ist, out):  # pragma: no cover - numba
    """Per magnetometer step: u (K,3) µT (hard-iron removed), w (K,3) mean gyro over the step, dt (K,) s.

    cfg = [alpha, rot_tol, norm_tol, confirm_n, max_gap_n, anchor_n, ref_tol, ref_allow_rad_s];
    fst = [v (3), norm_ema, ref_sum, ref_cnt, p_a (3), p_b (3)];
    ist = [initialised, in_period, pass_count, fail_count, current_id, next_id, has_b, steps_since_anchor].
    The body sees a field fixed in n as v_k = exp(−[ω dt×]) v_{k−1}. ``v`` is the tracked (low-passed) field;
    ``p_a``/``p_b`` are copies of it anchored at the last two anchor times and since then only propagated by
    the gyro: a field that drifts in n (a slow transition) separates v from them. out (K,) int64.
    """
    alpha = cfg[0]
    for k in range(u.shape[0]):
        nu = np.sqrt(u[k, 0] ** 2 + u[k, 1] ** 2 + u[k, 2] ** 2)
        if ist[0] == 0:
            fst[0], fst[1], fst[2] = u[k, 0], u[k, 1], u[k, 2]
            fst[3] = nu
            ist[0] = 1
            out[k] = -1
            continue
        px, py, pz = -w[k, 0] * dt[k], -w[k, 1] * dt[k], -w[k, 2] * dt[k]
        qx, qy, qz = _rot(px, py, pz, fst[0], fst[1], fst[2])
        fst[6], fst[7], fst[8] = _rot(px, py, pz, fst[6], fst[7], fst[8])
        fst[9], fst[10], fst[11] = _rot(px, py, pz, fst[9], fst[10], fst[11])
        rx, ry, rz = u[k, 0] - qx, u[k, 1] - qy, u[k, 2] - qz
        r = np.sqrt(rx * rx + ry * ry + rz * rz)
        nd = abs(nu - fst[4] / fst[5]) if ist[1] == 1 else abs(nu - fst[3])
        ok = (r < cfg[1]) and (nd < cfg[2])
        if ist[1] == 1 and not ok:
            fst[0], fst[1], fst[2] = qx, qy, qz
        else:
            fst[0], fst[1], fst[2] = qx + alpha * rx, qy + alpha * ry, qz + alpha * rz
        fst[3] += alpha * (nu - fst[3])
        if ist[1] == 1:
            # drift against the anchored copies (tolerance grows with the allowed gyro-bias error)
            ist[7] += 1
            if ist[7] >= cfg[5]:
                fst[9], fst[10], fst[11] = fst[6], fst[7], fst[8]
                fst[6], fst[7], fst[8] = fst[0], fst[1], fst[2]
                ist[6] = 1
                ist[7] = 0
            if ist[6] == 1:
                el = (ist[7] + cfg[5]) * dt[k]
                ddx, ddy, ddz = fst[0] - fst[9], fst[1] - fst[10], fst[2] - fst[11]
            else:
                el = ist[7] * dt[k]
                ddx, ddy, ddz = fst[0] - fst[6], fst[1] - fst[7], fst[2] - fst[8]
            drift = np.sqrt(ddx * ddx + ddy * ddy + ddz * ddz)
            if drift > cfg[6] + cfg[7] * nu * el:
                ist[1] = 0
                ist[2] = 0
                ist[3] = 0
                out[k] = -1
                continue
            if ok:
                ist[3] = 0
                fst[4] += nu
                fst[5] += 1.0
                out[k] = ist[4]
            else:
                ist[3] += 1
                out[k] = -1
                if ist[3] > cfg[4]:
                    ist[1] = 0
                    ist[2] = 0
                    ist[3] = 0
                    fst[0], fst[1], fst[2] = u[k, 0], u[k, 1], u[k, 2]
                    fst[3] = nu
        else:
            if ok:
                ist[2] += 1
                if ist[2] >= cfg[3]:
                    ist[1] = 1
                    ist[3] = 0
                    ist[4] = ist[5]
                    ist[5] += 1
                    ist[6] = 0
                    ist[7] = 0
                    fst[6], fst[7], fst[8] = fst[0], fst[1], fst[2]
                    fst[4] = nu
                    fst[5] = 1.0
                    out[k] = ist[4]
                else:
                    out[k] = -1
            else:
                ist[2] = 0
                out[k] = -1


class QsmfDetector:
    """Streaming causal QSMF detector at magnetometer rate ``rate_hz`` (Hz; no default — the Nexus 5 runs at
    49.6 Hz, the iPhone 4S at 38.5).

    ``update(mag_uT (3,), gyro_rad_s (3,) | None, dt_s=None) -> int``: the period id (0, 1, ...) the sample
    belongs to, or -1. ``gyro_rad_s`` is the mean (bias-corrected if you can) angular rate over the step since
    the previous magnetometer sample; None means no rotation info (treated as zero rate: only use it for a
    device you know is not rotating). ``dt_s`` defaults to 1 / rate_hz. ``hard_iron_uT`` is subtracted from the
    readings (default: ``params.hard_iron`` if it is 3 numbers, else zero). ``bias_corrected``: whether the
    rates you pass have the gyro bias removed; if not, the drift test allows ``params.ref_allow_raw_rad_s``
    of bias instead of ``params.ref_allow_rad_s`` (it then only catches faster field changes).
    """

    def __init__(self, params: QsmfParams, rate_hz: float,
                 hard_iron_uT: np.ndarray | None = None, bias_corrected: bool = True) -> None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ImuError(f"QsmfDetector: rate_hz must be positive, got {rate_hz}")
        self.params = params
        self.rate_hz = float(rate_hz)
        if hard_iron_uT is not None:
            self.hard_iron_uT = np.asarray(hard_iron_uT, dtype=np.float64).reshape(3)
        elif not isinstance(params.hard_iron, str):
            self.hard_iron_uT = np.asarray(params.hard_iron, dtype=np.float64)
        else:
            self.hard_iron_uT = np.zeros(3)
        self._cfg = np.array([params.alpha, params.rot_tol_uT, params.causal_norm_tol_uT,
                              max(1, round(params.confirm_s * rate_hz)), round(params.max_gap_s * rate_hz),
                              max(1, round(params.anchor_s * rate_hz)), params.ref_tol_uT,
                              params.ref_allow_rad_s if bias_corrected else params.ref_allow_raw_rad_s],
                             dtype=np.float64)
        self._fst = np.zeros(12)
        self._ist = np.zeros(8, np.int64)
        self._out = np.zeros(1, np.int64)
        self._u1 = np.zeros((1, 3))
        self._w1 = np.zeros((1, 3))
        self._dt1 = np.zeros(1)

    def update(self, mag_uT: np.ndarray, gyro_rad_s: np.ndarray | None = None, dt_s: float | None = None) -> int:
        u, w, dt = self._u1, self._w1, self._dt1
        u[0, :] = np.asarray(mag_uT, dtype=np.float64).reshape(3) - self.hard_iron_uT
        w[0, :] = 0.0 if gyro_rad_s is None else gyro_rad_s
        dt[0] = 1.0 / self.rate_hz if dt_s is None else float(dt_s)
        _causal_kernel(u, w, dt, self._cfg, self._fst, self._ist, self._out)
        return int(self._out[0])

    def run(self, mag_uT: np.ndarray, gyro_rad_s: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
        """Feed a block: mag (K,3) µT, gyro (K,3) mean rate per step, dt (K,) s; returns (K,) int64 ids."""
        u = np.require(np.asarray(mag_uT, dtype=np.float64).reshape(-1, 3) - self.hard_iron_uT,
                       requirements=["C", "W"])
        w = np.require(np.asarray(gyro_rad_s, dtype=np.float64).reshape(-1, 3), requirements=["C", "W"])
        dt = np.require(np.asarray(dt_s, dtype=np.float64).reshape(-1), requirements=["C", "W"])
        out = np.zeros(u.shape[0], np.int64)
        _causal_kernel(u, w, dt, self._cfg, self._fst, self._ist, out)
        return out

    @property
    def in_period(self) -> bool:
        return bool(self._ist[1])


def mag_step_gyro(rec: Recording, bias_rad_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Causal gyro input per magnetometer sample: mean rate over (t_{k-1}, t_k] minus ``bias_rad_s`` ((3,) or
    (K, 3) per sample) (K,3) rad/s, and dt (K,) s.

    The first sample gets zero rate and dt = the median interval; magnetometer samples outside the gyro span
    get zero rate (before the bias is removed).
    """
    _need_mag(rec)
    assert rec.mag is not None
    tg, th = gyro_angle_integral(rec)
    tm = rec.mag.t_ns
    rel = (tg - tg[0]).astype(np.float64)
    tq = (np.clip(tm, tg[0], tg[-1]) - tg[0]).astype(np.float64)
    ang = np.column_stack([np.interp(tq, rel, th[:, j]) for j in range(3)])
    dt = np.empty(tm.size)
    dt[1:] = np.diff(tm) * 1e-9
    dt[0] = float(np.median(dt[1:])) if tm.size > 1 else 0.02
    w = np.zeros((tm.size, 3))
    w[1:] = (ang[1:] - ang[:-1]) / dt[1:, None]
    if bias_rad_s is not None:
        w = w - np.asarray(bias_rad_s, dtype=np.float64).reshape(-1, 3)
    return w, dt


def qsmf_causal(rec: Recording, params: QsmfParams = QsmfParams(), hard_iron_uT: np.ndarray | None = None,
                gyro_bias_rad_s: np.ndarray | str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Causal QSMF per magnetometer sample: ``(in_period (K,) bool, period_id (K,) int64, -1 outside)``.

    Detection uses past samples only. The hard-iron offset is a calibration input: ``hard_iron_uT`` if given,
    else ``params.hard_iron`` ('auto': fitted over the whole log, like the device's own hard-iron calibration).
    The gyro bias removed from the rates:

    - None (default): the device's own real-time estimate (``rec.device_bias``) when the log has one, else
      none — the drift test then allows ``params.ref_allow_raw_rad_s`` of bias (weaker on slow transitions);
    - 3 numbers (rad/s): that constant (e.g. a filter's converged estimate);
    - ``'fit'``: the bias fitted from the field over the whole log (:func:`hard_iron_and_bias`) — a
      calibration step that looks ahead, for offline studies of the causal detector only.
    """
    _need_mag(rec)
    assert rec.mag is not None
    if hard_iron_uT is None:
        hard_iron_uT, _ = hard_iron_and_bias(rec, QsmfParams(hard_iron=params.hard_iron, use_fit_bias=False))
    corrected = True
    bias: np.ndarray | None
    if isinstance(gyro_bias_rad_s, str):
        if gyro_bias_rad_s != "fit":
            raise ImuError(f"qsmf_causal: gyro_bias_rad_s must be None, 3 numbers or 'fit', got {gyro_bias_rad_s!r}")
        bias = hard_iron_and_bias(rec, params)[1]
    elif gyro_bias_rad_s is not None:
        bias = np.asarray(gyro_bias_rad_s, dtype=np.float64).reshape(3)
    elif rec.device_bias is not None:
        bias = rec.device_bias.interp(rec.mag.t_ns)
    else:
        bias, corrected = None, False
    det = QsmfDetector(params, rec.mag.rate_hz, hard_iron_uT, bias_corrected=corrected)
    w, dt = mag_step_gyro(rec, bias)
    ids = det.run(rec.mag.values, w, dt)
    return ids >= 0, ids
