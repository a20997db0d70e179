"""Scores of a gyro-bias estimate against a target bias table (the smoothed reference, or truth).

Pure functions over bias tables (``t_ns``, ``bias_x/y/z`` rad/s frame b, optional ``sigma_x/y/z`` 1-sigma
rad/s; see :mod:`imu.columns`). Nothing here mutates its inputs.

Definitions (per axis; error ``e(t) = estimate(t) - target(t)`` at the estimate's epochs that lie inside the
target's time span — the target is linearly interpolated, never extrapolated):

- **convergence time** ``conv_time_s``: the first epoch after which ``|e|`` stays below
  ``MetricParams.threshold_rad_s`` (default 0.1 deg/s) up to the end, in seconds since ``t0_ns`` (the log's
  start). ``nan`` (and ``converged=False``) when the last epoch is above the threshold.
- **after convergence** (``mean_err_after_rad_s``, ``rms_err_after_rad_s``, ``max_abs_err_after_rad_s``): over
  the epochs from the convergence time on (as the paper's error statistics); ``nan`` when not converged.
- ``rms_err_all_rad_s`` / ``max_abs_err_all_rad_s``: over every scored epoch; ``final_err_rad_s``: the last one.
- ``rms_err_late_rad_s``: over the second half of the scored span (a convergence-free figure for logs where
  the threshold is never met, e.g. real walks judged against a mocap bias good to ±0.2 deg/s).
- ``share_in_2sigma``: share of epochs with ``|e| <= 2 sqrt(sigma_est² + sigma_target²)`` — the estimate's own
  2-sigma band, widened by the target's uncertainty (zero for truth); ``nan`` when the estimate has no sigma.
- **judgeable**: the target is precise enough to judge at the threshold: its median sigma over the scored
  epochs ``<= MetricParams.precise_fraction × threshold``. A target without sigma columns is taken as exact
  only when ``target_kind == 'truth'``. When not judgeable the score's status says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from compare.errors import CompareError
from imu.columns import AXES, BIAS, SIGMA, T_NS

DEG = math.pi / 180.0

#: Columns of a score table (one row per axis). ``_rad_s`` columns are rad/s; times in seconds.
SCORE_COLUMNS = (
    "axis", "n_epochs", "converged", "conv_time_s", "mean_err_after_rad_s", "rms_err_after_rad_s",
    "max_abs_err_after_rad_s", "rms_err_all_rad_s", "max_abs_err_all_rad_s", "rms_err_late_rad_s",
    "final_err_rad_s",
    "share_in_2sigma", "target_sigma_median_rad_s", "judgeable",
)

#: Score status values.
STATUSES = ("ok", "not_judgeable", "no_overlap")


@dataclass(frozen=True)
class MetricParams:
    """Scoring settings.

    - ``threshold_rad_s``: convergence threshold on |error| (rad/s); default 0.1 deg/s (the paper's level).
    - ``precise_fraction``: the target is precise enough to judge when its median sigma is at most this
      fraction of the threshold (default 1/3: sigma "well below" the threshold).
    - ``curve_hz``: rate of the error curves kept for convergence plots (Hz).
    """

    threshold_rad_s: float = 0.1 * DEG
    precise_fraction: float = 1.0 / 3.0
    curve_hz: float = 1.0

    def __post_init__(self) -> None:
        if not (self.threshold_rad_s > 0 and math.isfinite(self.threshold_rad_s)):
            raise CompareError(f"MetricParams.threshold_rad_s must be a positive number, got {self.threshold_rad_s}")
        if not self.precise_fraction > 0:
            raise CompareError(f"MetricParams.precise_fraction must be > 0, got {self.precise_fraction}")
        if not self.curve_hz > 0:
            raise CompareError(f"MetricParams.curve_hz must be > 0, got {self.curve_hz}")


@dataclass(frozen=True, eq=False)
class Score:
    """The score of one estimate against one target.

    ``table``: one row per axis with :data:`SCORE_COLUMNS`. ``curve``: the error at ``curve_hz``:
    columns ``t_s`` (since ``t0_ns``) and ``err_x/y/z`` (rad/s, signed). ``status`` in :data:`STATUSES`.
    """

    estimator: str
    target: str
    status: str
    message: str
    table: pd.DataFrame
    curve: pd.DataFrame = field(repr=False)


def check_bias_table(df: pd.DataFrame, what: str) -> pd.DataFrame:
    """Validate a bias table and return a clean copy sorted by time (rows with non-finite bias dropped).

    Raises :class:`CompareError` naming ``what`` when columns are missing or no finite rows remain.
    """
    if not isinstance(df, pd.DataFrame):
        raise CompareError(f"{what}: expected a DataFrame bias table, got {type(df).__name__}")
    missing = [c for c in (T_NS, *BIAS) if c not in df.columns]
    if missing:
        raise CompareError(f"{what}: bias table lacks columns {missing}; it has {list(df.columns)} "
                           f"(need {T_NS} in int ns and {', '.join(BIAS)} in rad/s)")
    cols = [T_NS, *BIAS] + [c for c in SIGMA if c in df.columns]
    out = df[cols].copy()
    if not np.issubdtype(out[T_NS].dtype, np.integer):
        raise CompareError(f"{what}: column {T_NS} must be integer nanoseconds, got dtype {out[T_NS].dtype}")
    out[T_NS] = out[T_NS].astype(np.int64)
    ok = np.isfinite(out[list(BIAS)].to_numpy(np.float64)).all(axis=1)
    out = out[ok].sort_values(T_NS, kind="stable").drop_duplicates(T_NS, keep="last").reset_index(drop=True)
    if out.empty:
        raise CompareError(f"{what}: bias table has no finite rows")
    return out


def has_sigma(df: pd.DataFrame) -> bool:
    """True when all three sigma columns are present."""
    return all(c in df.columns for c in SIGMA)


def interp_table(df: pd.DataFrame, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Bias (M, 3) and sigma (M, 3) or None of a bias table at ``t_ns`` (linear; held at the ends)."""
    ts = (df[T_NS].to_numpy(np.int64) - int(df[T_NS].iloc[0])).astype(np.float64)
    tq = (np.asarray(t_ns, np.int64) - int(df[T_NS].iloc[0])).astype(np.float64)
    b = np.column_stack([np.interp(tq, ts, df[c].to_numpy(np.float64)) for c in BIAS])
    s = None
    if has_sigma(df):
        s = np.column_stack([np.interp(tq, ts, df[c].to_numpy(np.float64)) for c in SIGMA])
    return b, s


def convergence_index(abs_err: np.ndarray, threshold: float) -> int | None:
    """Index of the first sample after which ``abs_err`` (N,) stays below ``threshold``; None if the last
    sample is not below it."""
    above = np.flatnonzero(~(abs_err < threshold))
    if above.size == 0:
        return 0
    last = int(above[-1])
    return None if last == abs_err.size - 1 else last + 1


def axis_metrics(t_s: np.ndarray, err: np.ndarray, band: np.ndarray | None, target_sigma: np.ndarray | None,
                 params: MetricParams, target_exact: bool) -> dict[str, float | bool | int]:
    """Metrics of one axis: ``t_s`` (N,) seconds, ``err`` (N,) rad/s, ``band`` (N,) 1-sigma of the
    comparison or None, ``target_sigma`` (N,) or None. Keys are :data:`SCORE_COLUMNS` without ``axis``."""
    a = np.abs(err)
    k = convergence_index(a, params.threshold_rad_s)
    late = min(int(np.searchsorted(t_s, 0.5 * (t_s[0] + t_s[-1]))), err.size - 1)
    nan = float("nan")
    if target_sigma is not None:
        tsig = float(np.median(target_sigma))
    else:
        tsig = 0.0 if target_exact else nan
    out: dict[str, float | bool | int] = {
        "n_epochs": int(err.size),
        "converged": k is not None,
        "conv_time_s": float(t_s[k]) if k is not None else nan,
        "mean_err_after_rad_s": float(np.mean(err[k:])) if k is not None else nan,
        "rms_err_after_rad_s": float(np.sqrt(np.mean(err[k:] ** 2))) if k is not None else nan,
        "max_abs_err_after_rad_s": float(np.max(a[k:])) if k is not None else nan,
        "rms_err_all_rad_s": float(np.sqrt(np.mean(err**2))),
        "max_abs_err_all_rad_s": float(np.max(a)),
        "rms_err_late_rad_s": float(np.sqrt(np.mean(err[late:] ** 2))),
        "final_err_rad_s": float(err[-1]),
        "share_in_2sigma": float(np.mean(a <= 2.0 * band)) if band is not None else nan,
        "target_sigma_median_rad_s": tsig,
        "judgeable": bool(np.isfinite(tsig) and tsig <= params.precise_fraction * params.threshold_rad_s),
    }
    return out


def error_curve(t_s: np.ndarray, err: np.ndarray, hz: float) -> pd.DataFrame:
    """The signed error (N, 3) sampled at ``hz`` (nearest epoch at or after each grid time): columns ``t_s``,
    ``err_x/y/z`` (rad/s)."""
    if t_s.size == 0:
        return pd.DataFrame({"t_s": [], **{f"err_{a}": [] for a in AXES}})
    grid = np.arange(math.ceil(t_s[0] * hz) / hz, t_s[-1] + 1e-9, 1.0 / hz)
    idx = np.unique(np.clip(np.searchsorted(t_s, grid - 1e-9), 0, t_s.size - 1))
    return pd.DataFrame({"t_s": t_s[idx], **{f"err_{a}": err[idx, j] for j, a in enumerate(AXES)}})


def score(estimate: pd.DataFrame, target: pd.DataFrame, *, estimator: str = "estimate",
          target_kind: str = "reference", t0_ns: int | None = None,
          params: MetricParams = MetricParams()) -> Score:
    """Score ``estimate`` against ``target`` (both bias tables; see the module docstring for definitions).

    ``t0_ns``: origin of the convergence times (the log's start; default the estimate's first epoch).
    ``target_kind``: 'reference' or 'truth' (a truth table without sigma counts as exact).
    A score with no overlapping epochs has status 'no_overlap' and an empty table — not an exception.
    """
    est = check_bias_table(estimate, f"estimate '{estimator}'")
    tgt = check_bias_table(target, f"{target_kind} for '{estimator}'")
    t0 = int(est[T_NS].iloc[0]) if t0_ns is None else int(t0_ns)
    t = est[T_NS].to_numpy(np.int64)
    inside = (t >= int(tgt[T_NS].iloc[0])) & (t <= int(tgt[T_NS].iloc[-1]))
    empty = pd.DataFrame({c: [] for c in SCORE_COLUMNS})
    if not inside.any():
        return Score(estimator, target_kind, "no_overlap",
                     f"estimate '{estimator}' ({t[0]}..{t[-1]} ns) does not overlap the {target_kind} "
                     f"({int(tgt[T_NS].iloc[0])}..{int(tgt[T_NS].iloc[-1])} ns)",
                     empty, error_curve(np.array([]), np.zeros((0, 3)), params.curve_hz))
    t = t[inside]
    e_b = est.loc[inside, list(BIAS)].to_numpy(np.float64)
    e_s = est.loc[inside, list(SIGMA)].to_numpy(np.float64) if has_sigma(est) else None
    g_b, g_s = interp_table(tgt, t)
    err = e_b - g_b
    t_s = (t - t0) * 1e-9
    band = None
    if e_s is not None:
        band = np.sqrt(e_s**2 + (g_s**2 if g_s is not None else 0.0))
    rows: list[dict[str, object]] = []
    bad: list[str] = []
    sigs: list[str] = []
    for j, ax in enumerate(AXES):
        m = axis_metrics(t_s, err[:, j], None if band is None else band[:, j],
                         None if g_s is None else g_s[:, j], params, target_kind == "truth")
        rows.append({"axis": ax, **m})
        if not m["judgeable"]:
            bad.append(ax)
        sigs.append(f"{ax}: {float(m['target_sigma_median_rad_s']) / DEG:.3f}")
    table = pd.DataFrame(rows, columns=list(SCORE_COLUMNS))
    if bad:
        sig = ", ".join(sigs)
        status = "not_judgeable"
        message = (f"the {target_kind} is not precise enough to judge '{estimator}' on axis "
                   f"{', '.join(bad)} (median sigma deg/s {sig}; need <= "
                   f"{params.precise_fraction * params.threshold_rad_s / DEG:.3f} = precise_fraction × "
                   "threshold; raise MetricParams.threshold_rad_s or get a longer/richer log)")
    else:
        status, message = "ok", ""
    return Score(estimator, target_kind, status, message, table, error_curve(t_s, err, params.curve_hz))


def truth_table(t_ns: np.ndarray, bias_rad_s: np.ndarray, hz: float | None = None) -> pd.DataFrame:
    """A bias table (no sigma) from truth samples ``t_ns`` (N,) and ``bias_rad_s`` (N, 3), optionally thinned
    to about ``hz`` (every k-th sample) to keep scoring cheap."""
    t = np.asarray(t_ns, np.int64)
    b = np.asarray(bias_rad_s, np.float64)
    if hz is not None and t.size > 2:
        dt = float(np.median(np.diff(t))) * 1e-9
        step = max(1, round(1.0 / (hz * dt)))
        idx = np.unique(np.r_[np.arange(0, t.size, step), t.size - 1])
        t, b = t[idx], b[idx]
    return pd.DataFrame({T_NS: t, **{c: b[:, j] for j, c in enumerate(BIAS)}})


def scores_frame(scores: list[Score], **labels: object) -> pd.DataFrame:
    """Tidy table of many scores: label columns (e.g. log=...), ``estimator``, ``target``, ``status``,
    ``message``, then :data:`SCORE_COLUMNS`."""
    frames = []
    for s in scores:
        t = s.table.copy()
        if t.empty:
            t = pd.DataFrame({"axis": list(AXES)}).reindex(columns=list(SCORE_COLUMNS))
        t.insert(0, "message", s.message)
        t.insert(0, "status", s.status)
        t.insert(0, "target", s.target)
        t.insert(0, "estimator", s.estimator)
        for i, (k, v) in enumerate(labels.items()):
            t.insert(i, k, v)
        frames.append(t)
    if not frames:
        return pd.DataFrame(columns=[*labels, "estimator", "target", "status", "message", *SCORE_COLUMNS])
    return pd.concat(frames, ignore_index=True)
