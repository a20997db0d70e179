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
  2-sigma band, widened by the target's uncertainty ``sigma_target`` (below; zero for simulated truth); ``nan``
  when the estimate has no sigma.

**Resolution and verdict** (per axis; :func:`judge`). The target's 1-sigma uncertainty ``sigma_target`` is the
median of its sigma column over the scored epochs (the smoothed reference's marginal sigma; a still period's
noise over its length, :mod:`compare.static`), combined in quadrature with a stated uncertainty of a measured
truth (``target_sigma_rad_s``: e.g. the tyrex mocap half-spread, half the difference of the medians of the two
halves of the walk, which is one draw of the 1-sigma error of the whole-walk median, so it counts as 1 sigma;
see :data:`compare.reference.SPREAD_KEYS`); simulated truth has 0. Then

- ``resolution_rad_s`` = ``MetricParams.resolution_k`` (2) × sigma_target: the smallest error the target can
  tell from zero on this log (an error below it is within the target's own 2-sigma).
- ``judged_at_rad_s`` = max(threshold, resolution): a target too coarse for the user's threshold judges at its
  resolution instead, and the score's ``message`` says so in one line.
- ``verdict`` on the judged error ``E`` = ``rms_err_late_rad_s`` (RMS over the second half of the scored span:
  the settled error, defined on every log, converged or not). The target's own error moves an RMS by at most
  its offset, ~sigma_target, so the true error lies in ``E ± u`` with ``u = MetricParams.undecided_k`` (1) ×
  sigma_target: **pass** when ``E + u <= judged_at`` (within it unless the target errs by more than 1 sigma),
  **fail** when ``E - u > judged_at``, **undecided** when the interval straddles ``judged_at`` (the target
  cannot tell which side the estimate is on), and when the target's uncertainty is unknown (a reference
  without sigma columns) or its judged error is not finite. At the coarsest judged threshold (the resolution,
  2 sigma) a pass means ``E <= 1 sigma`` and a fail ``E > 3 sigma``. With exact truth ``u = 0``: pass iff
  ``E <= threshold``.
- a score's overall verdict (:attr:`Score.verdict`) is its worst axis: fail, else undecided, else pass.

``within``: an interval table (``start_ns, end_ns``) restricting the scored epochs to where the target holds (a
still period's mean gyro is a truth of the bias during that period only).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from compare.errors import CompareError
from imu.columns import AXES, BIAS, END_NS, SIGMA, START_NS, T_NS

DEG = math.pi / 180.0

#: Columns of a score table (one row per axis). ``_rad_s`` columns are rad/s; times in seconds.
SCORE_COLUMNS = (
    "axis", "n_epochs", "converged", "conv_time_s", "mean_err_after_rad_s", "rms_err_after_rad_s",
    "max_abs_err_after_rad_s", "rms_err_all_rad_s", "max_abs_err_all_rad_s", "rms_err_late_rad_s",
    "final_err_rad_s",
    "share_in_2sigma", "target_sigma_median_rad_s", "resolution_rad_s", "judged_at_rad_s", "verdict",
)

#: Score status values (whether it could be computed; how the estimate did is the verdict).
STATUSES = ("ok", "no_overlap")

#: Verdicts, best first (a score's overall verdict is the worst of its axes).
VERDICTS = ("pass", "undecided", "fail")


@dataclass(frozen=True)
class MetricParams:
    """Scoring settings (see the module docstring for the verdict rule).

    - ``threshold_rad_s``: convergence threshold on |error| and the user's verdict threshold (rad/s); default
      0.1 deg/s (the paper's level).
    - ``resolution_k``: resolution = this × the target's 1-sigma (2: an error below 2 sigma of the target is
      indistinguishable from zero at ~95 %).
    - ``undecided_k``: half-width of the undecided band around the judged threshold, in target sigma (1: the
      RMS of ``estimate - target`` differs from the RMS of the true error by the target's offset, ~1 sigma).
    - ``curve_hz``: rate of the error curves kept for convergence plots (Hz).
    """

    threshold_rad_s: float = 0.1 * DEG
    resolution_k: float = 2.0
    undecided_k: float = 1.0
    curve_hz: float = 1.0

    def __post_init__(self) -> None:
        if not (self.threshold_rad_s > 0 and math.isfinite(self.threshold_rad_s)):
            raise CompareError(f"MetricParams.threshold_rad_s must be a positive number, got {self.threshold_rad_s}")
        if not (self.resolution_k > 0 and math.isfinite(self.resolution_k)):
            raise CompareError(f"MetricParams.resolution_k must be a positive number, got {self.resolution_k}")
        if not (self.undecided_k >= 0 and math.isfinite(self.undecided_k)):
            raise CompareError(f"MetricParams.undecided_k must be a number >= 0, got {self.undecided_k}")
        if not self.curve_hz > 0:
            raise CompareError(f"MetricParams.curve_hz must be > 0, got {self.curve_hz}")


@dataclass(frozen=True, eq=False)
class Score:
    """The score of one estimate against one target.

    ``table``: one row per axis with :data:`SCORE_COLUMNS`. ``curve``: the error at ``curve_hz``:
    columns ``t_s`` (since ``t0_ns``) and ``err_x/y/z`` (rad/s, signed). ``status`` in :data:`STATUSES`;
    ``message``: why the verdict was judged at a coarser threshold than the user's (one line), or why there is
    no score; empty otherwise.
    """

    estimator: str
    target: str
    status: str
    message: str
    table: pd.DataFrame
    curve: pd.DataFrame = field(repr=False)

    @property
    def verdict(self) -> str:
        """The worst axis verdict ('pass' | 'undecided' | 'fail'); 'undecided' for a score with no rows."""
        return worst_verdict(self.table["verdict"]) if "verdict" in self.table and len(self.table) else "undecided"


def worst_verdict(verdicts: Iterable[object]) -> str:
    """The worst of ``verdicts`` (fail, else undecided, else pass); 'undecided' when there are none."""
    vs = {str(v) for v in verdicts}
    if not vs:
        return "undecided"
    return max(vs, key=lambda v: VERDICTS.index(v) if v in VERDICTS else VERDICTS.index("undecided"))


def judge(err_rad_s: float, sigma_target_rad_s: float, params: MetricParams) -> tuple[float, float, str]:
    """(resolution, judged_at, verdict) of one axis: judged error ``err_rad_s`` (rad/s, >= 0) against a target
    with 1-sigma uncertainty ``sigma_target_rad_s`` (nan: unknown). See the module docstring."""
    res = params.resolution_k * sigma_target_rad_s
    if not math.isfinite(res):
        return float("nan"), float("nan"), "undecided"
    at = max(params.threshold_rad_s, res)
    u = params.undecided_k * sigma_target_rad_s
    if not math.isfinite(err_rad_s):
        return res, at, "undecided"
    if err_rad_s + u <= at:
        return res, at, "pass"
    if err_rad_s - u > at:
        return res, at, "fail"
    return res, at, "undecided"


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


def axis_metrics(t_s: np.ndarray, err: np.ndarray, band: np.ndarray | None, sigma_target_rad_s: float,
                 params: MetricParams) -> dict[str, float | bool | int | str]:
    """Metrics of one axis: ``t_s`` (N,) seconds, ``err`` (N,) rad/s, ``band`` (N,) 1-sigma of the
    comparison or None, ``sigma_target_rad_s`` the target's 1-sigma (nan: unknown). Keys are
    :data:`SCORE_COLUMNS` without ``axis``."""
    a = np.abs(err)
    k = convergence_index(a, params.threshold_rad_s)
    late = min(int(np.searchsorted(t_s, 0.5 * (t_s[0] + t_s[-1]))), err.size - 1)
    nan = float("nan")
    rms_late = float(np.sqrt(np.mean(err[late:] ** 2)))
    res, at, verdict = judge(rms_late, sigma_target_rad_s, params)
    out: dict[str, float | bool | int | str] = {
        "n_epochs": int(err.size),
        "converged": k is not None,
        "conv_time_s": float(t_s[k]) if k is not None else nan,
        "mean_err_after_rad_s": float(np.mean(err[k:])) if k is not None else nan,
        "rms_err_after_rad_s": float(np.sqrt(np.mean(err[k:] ** 2))) if k is not None else nan,
        "max_abs_err_after_rad_s": float(np.max(a[k:])) if k is not None else nan,
        "rms_err_all_rad_s": float(np.sqrt(np.mean(err**2))),
        "max_abs_err_all_rad_s": float(np.max(a)),
        "rms_err_late_rad_s": rms_late,
        "final_err_rad_s": float(err[-1]),
        "share_in_2sigma": float(np.mean(a <= 2.0 * band)) if band is not None else nan,
        "target_sigma_median_rad_s": sigma_target_rad_s,
        "resolution_rad_s": res,
        "judged_at_rad_s": at,
        "verdict": verdict,
    }
    return out


def _xyz(v: Iterable[float], fmt: str = ".2f") -> str:
    return "/".join("?" if not math.isfinite(x) else format(x, fmt) for x in v)


def coarse_reason(table: pd.DataFrame, target: str, span_s: float, params: MetricParams) -> str:
    """One line saying why a score was judged at a coarser threshold than the user's, or '' when it was not:
    e.g. "reference σ 0.08/0.08/0.03 deg/s over this 2.0-min log: judged at 0.16/0.16/0.10 deg/s, not 0.10"."""
    sig = table["target_sigma_median_rad_s"].to_numpy(np.float64)
    at = table["judged_at_rad_s"].to_numpy(np.float64)
    thr = params.threshold_rad_s
    where = f"over this {span_s / 60.0:.1f}-min log" if span_s >= 60.0 else f"over the {span_s:.0f} s scored"
    if not np.isfinite(sig).all():
        return (f"{target} has no sigma {where}: its resolution is unknown, every verdict is undecided "
                "(give the target sigma_x/y/z columns)")
    if not (at > thr * (1.0 + 1e-9)).any():
        return ""
    return (f"{target} σ {_xyz(sig / DEG)} deg/s {where}: judged at {_xyz(at / DEG)} deg/s, "
            f"not {thr / DEG:.2f}")


def in_intervals(t_ns: np.ndarray, iv: pd.DataFrame) -> np.ndarray:
    """(N,) bool: ``t_ns`` inside any half-open interval ``[start_ns, end_ns)`` of ``iv``."""
    s = np.sort(iv[START_NS].to_numpy(np.int64))
    e = iv[END_NS].to_numpy(np.int64)[np.argsort(iv[START_NS].to_numpy(np.int64))]
    i = np.searchsorted(s, np.asarray(t_ns, np.int64), side="right") - 1
    ok = i >= 0
    out = np.zeros(np.shape(t_ns), bool)
    out[ok] = np.asarray(t_ns, np.int64)[ok] < e[i[ok]]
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
          target_kind: str = "reference", t0_ns: int | None = None, params: MetricParams = MetricParams(),
          target_sigma_rad_s: np.ndarray | None = None, within: pd.DataFrame | None = None) -> Score:
    """Score ``estimate`` against ``target`` (both bias tables; see the module docstring for definitions).

    ``t0_ns``: origin of the convergence times (the log's start; default the estimate's first epoch).
    ``target_kind``: the target's name ('reference', 'truth', 'static', ...); a target without sigma columns is
    exact when it is 'truth' (simulated), of unknown uncertainty otherwise. ``target_sigma_rad_s``: (3,)
    stated 1-sigma uncertainty of a measured truth (e.g. the mocap half-spread), combined with its sigma.
    ``within``: intervals the scored epochs must lie in. A score with no overlapping epochs has status
    'no_overlap' and an empty table — not an exception.
    """
    est = check_bias_table(estimate, f"estimate '{estimator}'")
    tgt = check_bias_table(target, f"{target_kind} for '{estimator}'")
    t0 = int(est[T_NS].iloc[0]) if t0_ns is None else int(t0_ns)
    t = est[T_NS].to_numpy(np.int64)
    inside = (t >= int(tgt[T_NS].iloc[0])) & (t <= int(tgt[T_NS].iloc[-1]))
    if within is not None:
        inside &= in_intervals(t, within)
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
    h = np.zeros(3) if target_sigma_rad_s is None else np.asarray(target_sigma_rad_s, np.float64)
    if g_s is not None:
        g_s = np.sqrt(g_s**2 + h**2)
        sig_t = np.median(g_s, axis=0)
    elif target_kind == "truth" or target_sigma_rad_s is not None:
        g_s = np.tile(h, (t.size, 1)) if target_sigma_rad_s is not None else None
        sig_t = h
    else:
        sig_t = np.full(3, np.nan)
    err = e_b - g_b
    t_s = (t - t0) * 1e-9
    band = None
    if e_s is not None:
        band = np.sqrt(e_s**2 + (g_s**2 if g_s is not None else 0.0))
    rows = [{"axis": ax, **axis_metrics(t_s, err[:, j], None if band is None else band[:, j], float(sig_t[j]),
                                        params)} for j, ax in enumerate(AXES)]
    table = pd.DataFrame(rows, columns=list(SCORE_COLUMNS))
    span_s = float(t_s[-1] - t_s[0])
    if within is not None and t_s.size > 1:  # scattered periods: the time actually scored
        span_s = float(t_s.size * np.median(np.diff(t_s)))
    message = coarse_reason(table, target_kind, span_s, params)
    return Score(estimator, target_kind, "ok", message, table, error_curve(t_s, err, params.curve_hz))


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
