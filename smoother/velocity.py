"""How long a walk keeps its travel direction, measured from the log itself (no truth, no carry-mode label).

The smoother's zero-mean velocity prior treats the keyframe velocities as independent draws around 0. That is
right for a walker looping in a small room (the direction decorrelates within a few seconds) and wrong along
straight legs (the mean velocity is non-zero for tens of seconds), where the prior pulls the tilt and the bias
(bench/RESULTS.md, "Session 2, round 2"). The statistic here tells the two apart.

Travel direction from the attitude: the device's yaw relative to the walking direction is about constant per
carry mode, so the stride mean of a horizontal body axis (projected on the n-frame east/north plane) follows
the walking direction, whatever the swing within the stride. Its unit vector u(t) on a regular grid gives the
non-centred autocorrelation c(τ) = Σ u(t)·u(t+τ) / Σ |u|²; the integral time ∫ c dτ (up to the first lag
where c ≤ 0, at most ``max_lag_s``) is the travel-direction correlation time. A straight walk gives
``max_lag_s``; a loop of period P gives ~P/4 or less.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smoother.kinematics import windowed_means

__all__ = ["DirectionCorrelation", "auto_horizontal_factor", "autocorrelation_times", "travel_direction_correlation"]


@dataclass(frozen=True)
class DirectionCorrelation:
    """Result of :func:`travel_direction_correlation` / :func:`autocorrelation_times`.

    integral_s: ∫ c(τ) dτ (s) up to the first lag with c ≤ 0 or ``max_lag_s``; efold_s: first lag with
    c < 1/e (s; ``max_lag_s`` when it never drops); max_lag_s: the largest lag used (s); axis: body axis
    (0, 1, 2) whose stride-mean horizontal projection was used (-1 for plain vectors); straightness: mean
    length of the stride-mean projection (0..1; low = the axis is near vertical, the direction unreliable);
    n: grid points used; status: 'ok' | 'too_short' | 'no_direction'.
    """

    integral_s: float
    efold_s: float
    max_lag_s: float
    axis: int
    straightness: float
    n: int
    status: str

    def as_dict(self) -> dict[str, object]:
        return {
            "integral_s": self.integral_s,
            "efold_s": self.efold_s,
            "max_lag_s": self.max_lag_s,
            "axis": self.axis,
            "straightness": self.straightness,
            "n": self.n,
            "status": self.status,
        }


def autocorrelation_times(
    x: np.ndarray, step_s: float, max_lag_s: float = 60.0, axis: int = -1, straightness: float = 1.0
) -> DirectionCorrelation:
    """Non-centred autocorrelation times of vectors ``x`` (M, k) on a regular grid of ``step_s`` (s); rows with
    NaN are skipped pairwise. Lags up to min(``max_lag_s``, half the span)."""
    x = np.asarray(x, dtype=np.float64)
    M = len(x)
    L = int(min(max_lag_s / step_s, M // 2))
    if L < 2:
        return DirectionCorrelation(float("nan"), float("nan"), 0.0, axis, straightness, M, "too_short")
    ok = np.isfinite(x).all(axis=1)
    xz = np.where(ok[:, None], x, 0.0)
    c = np.empty(L + 1)
    for k in range(L + 1):
        a, b = xz[: M - k], xz[k:]
        w = ok[: M - k] & ok[k:]
        den = 0.5 * (np.sum(a[w] ** 2) + np.sum(b[w] ** 2))
        c[k] = np.sum(a[w] * b[w]) / den if den > 0 else np.nan
    c = np.nan_to_num(c, nan=0.0)
    neg = np.flatnonzero(c <= 0.0)
    end = int(neg[0]) if len(neg) else L
    integral = float(np.sum(0.5 * (c[1 : end + 1] + c[:end])) * step_s)
    below = np.flatnonzero(c < np.exp(-1.0))
    if len(below):
        j = int(below[0])
        # linear interpolation between lags j-1 and j
        frac = (c[j - 1] - np.exp(-1.0)) / max(c[j - 1] - c[j], 1e-12)
        efold = float((j - 1 + frac) * step_s)
    else:
        efold = float(L * step_s)
    return DirectionCorrelation(integral, efold, float(L * step_s), axis, straightness, int(ok.sum()), "ok")


def travel_direction_correlation(
    t_s: np.ndarray,
    R_nb: np.ndarray,
    stride_s: float,
    step_s: float = 0.5,
    max_lag_s: float = 60.0,
    min_straightness: float = 0.2,
) -> DirectionCorrelation:
    """Travel-direction correlation time from the attitude R_nb (N, 3, 3) (n = ENU, gravity-aligned) at
    sample times ``t_s`` (N,) s.

    Each body axis is projected on the horizontal plane and averaged over one stride (``stride_s``) at grid
    centres every ``step_s``; the axis with the longest mean projection is the direction's carrier; its unit
    vector (grid points whose projection is shorter than ``min_straightness`` are skipped) goes to
    :func:`autocorrelation_times`.
    """
    t_s = np.asarray(t_s, dtype=np.float64)
    if len(t_s) < 2 or t_s[-1] - t_s[0] < 4 * step_s:
        return DirectionCorrelation(float("nan"), float("nan"), 0.0, -1, 0.0, 0, "too_short")
    h = np.asarray(R_nb, dtype=np.float64)[:, :2, :]  # east/north components of each body axis (N, 2, 3)
    centres = np.arange(t_s[0] + 0.5 * stride_s, t_s[-1] - 0.5 * stride_s + 1e-9, step_s)
    if len(centres) < 4:
        return DirectionCorrelation(float("nan"), float("nan"), 0.0, -1, 0.0, 0, "too_short")
    means, _, _ = windowed_means(t_s, np.ascontiguousarray(h).reshape(len(t_s), 6), centres, stride_s)
    means = means.reshape(len(centres), 2, 3)
    length = np.linalg.norm(means, axis=1)  # (M, 3)
    mean_len = np.nanmean(length, axis=0)
    axis = int(np.nanargmax(mean_len))
    straight = float(mean_len[axis])
    u = means[:, :, axis] / length[:, axis : axis + 1]
    u[~(length[:, axis] >= min_straightness)] = np.nan
    if np.isfinite(u).all(axis=1).sum() < 4:
        return DirectionCorrelation(float("nan"), float("nan"), 0.0, axis, straight, 0, "no_direction")
    return autocorrelation_times(u, step_s, max_lag_s, axis, straight)


def auto_horizontal_factor(
    integral_s: float, threshold_s: float, loose: float, tight: float = 1.0, keyframe_hz: float = 2.0
) -> float:
    """Horizontal velocity-prior factor from the travel-direction correlation time ``integral_s`` (s): ``tight``
    at or below ``threshold_s`` (or when not measured), above it ``loose``, or when ``loose`` is 0 the
    independent-draw equivalent √(2 · integral_s · keyframe_hz) of a velocity correlated over that time (the
    zero-mean prior on K keyframes then carries the information of the K / (2 T f_kf) independent ones), at
    least ``tight``."""
    if not np.isfinite(integral_s) or integral_s <= threshold_s:
        return float(tight)
    if loose > 0:
        return float(loose)
    return float(max(tight, np.sqrt(2.0 * integral_s * keyframe_hz)))
