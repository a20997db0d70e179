"""Aggregated tables, figures and the self-contained HTML report of a study.

Aggregation pools the per-log scores (rows of the tidy study table whose status is 'ok'), whatever their verdict:
``rms_after_deg_s`` = sqrt(mean over logs of the per-log RMS²) after convergence (logs that converged),
``rms_all_deg_s`` likewise over all epochs, ``conv_time_median_s`` over converged logs, ``converged_share`` =
share of logs that converged, ``max_abs_deg_s`` the largest error seen; ``n_pass``, ``n_fail``,
``n_undecided`` count the log-axes of each verdict and ``judged_at_median_deg_s`` is the median threshold they
were judged at (see :mod:`compare.metrics`). Errors are shown in deg/s (the tidy table keeps rad/s).

Verdicts are counted per log (a log's verdict against a target is its worst axis) by device, carry mode and
environment (:func:`verdict_counts`). Every headline that pools RMS figures says how many of the pooled logs are
undecided, in a ``verdicts`` column beside the figures: an undecided score is never averaged in silently.

The report (``report.html``) inlines its images as base64 PNG and its CSS; it loads nothing from the network.
A tiny inline script checks that every image decoded and records the count in ``<body data-images-ok>``
(a render test reads it), logging a console error for a broken image.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from compare.metrics import DEG, worst_verdict
from compare.plots import new_figure
from imu.atomic import atomic_write
from imu.columns import AXES

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

SCORED = ("ok",)
AGG_COLUMNS = ("n_logs", "converged_share", "conv_time_median_s", "rms_after_deg_s", "rms_all_deg_s",
               "rms_late_deg_s", "max_abs_deg_s", "share_in_2sigma", "n_pass", "n_fail", "n_undecided",
               "judged_at_median_deg_s")
#: Targets in the order tables show them (others follow, sorted).
TARGET_ORDER = ("reference", "truth", "static")
VERDICT_COLUMNS = ("logs", "pass", "fail", "undecided", "judged_at_median_deg_s")
GROUPINGS = {"device": ["device"], "mode": ["environment", "mode"], "environment": ["environment"],
             "estimator": []}


def scored_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The score rows (not errors, failures or skipped estimators)."""
    return table[table["status"].isin(SCORED)]


def _pool(g: pd.DataFrame) -> pd.Series:
    conv = g["converged"].fillna(False).astype(bool)
    after = g.loc[conv, "rms_err_after_rad_s"].to_numpy(float)
    allr = g["rms_err_all_rad_s"].to_numpy(float)
    late = g["rms_err_late_rad_s"].to_numpy(float)
    s2 = g["share_in_2sigma"].to_numpy(float)
    v = g["verdict"].astype(str)
    at = g["judged_at_rad_s"].to_numpy(float)
    return pd.Series({
        "n_logs": int(g["key"].nunique()),
        "converged_share": float(conv.mean()) if len(g) else math.nan,
        "conv_time_median_s": float(np.median(g.loc[conv, "conv_time_s"])) if conv.any() else math.nan,
        "rms_after_deg_s": float(np.sqrt(np.mean(after**2))) / DEG if after.size else math.nan,
        "rms_all_deg_s": float(np.sqrt(np.mean(allr**2))) / DEG if allr.size else math.nan,
        "rms_late_deg_s": float(np.sqrt(np.mean(late**2))) / DEG if late.size else math.nan,
        "max_abs_deg_s": float(np.nanmax(g["max_abs_err_all_rad_s"])) / DEG if len(g) else math.nan,
        "share_in_2sigma": float(np.nanmean(s2)) if np.isfinite(s2).any() else math.nan,
        "n_pass": int((v == "pass").sum()),
        "n_fail": int((v == "fail").sum()),
        "n_undecided": int((~v.isin(("pass", "fail"))).sum()),
        "judged_at_median_deg_s": float(np.nanmedian(at)) / DEG if np.isfinite(at).any() else math.nan,
    })


def targets_of(table: pd.DataFrame) -> list[str]:
    """The targets scored in ``table``, in :data:`TARGET_ORDER` (others after, sorted)."""
    got = set(scored_rows(table)["target"])
    return [t for t in TARGET_ORDER if t in got] + sorted(got - set(TARGET_ORDER))


def log_verdicts(table: pd.DataFrame) -> pd.DataFrame:
    """One row per scored (log, estimator, target): labels and ``verdict`` (the worst axis) and
    ``judged_at_deg_s`` (the largest judged-at threshold of its axes)."""
    rows = scored_rows(table)
    keys = ["key", "log", "device", "mode", "environment", "estimator", "target"]
    if rows.empty:
        return pd.DataFrame(columns=[*keys, "verdict", "judged_at_deg_s"])
    g = rows.groupby(keys, sort=True, dropna=False)
    out = g["verdict"].agg(worst_verdict).to_frame("verdict")
    out["judged_at_deg_s"] = g["judged_at_rad_s"].max() / DEG
    return out.reset_index()


def verdict_counts(table: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """Verdicts per log counted by ``by`` + estimator + target: columns :data:`VERDICT_COLUMNS` (logs, how many
    pass / fail / undecided, the median of each log's coarsest judged-at threshold in deg/s)."""
    lv = log_verdicts(table)
    keys = [*by, "estimator", "target"]
    if lv.empty:
        return pd.DataFrame(columns=[*keys, *VERDICT_COLUMNS])

    def count(g: pd.DataFrame) -> pd.Series:
        v = g["verdict"]
        return pd.Series({"logs": len(g), "pass": int((v == "pass").sum()), "fail": int((v == "fail").sum()),
                          "undecided": int((v == "undecided").sum()),
                          "judged_at_median_deg_s": float(np.nanmedian(g["judged_at_deg_s"]))
                          if np.isfinite(g["judged_at_deg_s"]).any() else math.nan})

    out = lv.groupby(keys, sort=True, dropna=False)[list(lv.columns)].apply(count).reset_index()
    out = out.astype({c: int for c in ("logs", "pass", "fail", "undecided")})
    return out[[*keys, *VERDICT_COLUMNS]]


def verdict_summary(table: pd.DataFrame) -> str:
    """Two lines for the terminal: the per-log verdicts of the estimators against each target, and of the
    reference against each independent truth ('' when nothing was scored)."""
    lv = log_verdicts(table)
    if lv.empty:
        return ""
    est = lv[lv["estimator"] != "reference"]
    ref = lv[lv["estimator"] == "reference"]
    lines = ["verdicts (logs × estimators): " + "; ".join(
        f"vs {t} {verdict_text(est[est['target'] == t])}" for t in targets_of(table) if (est["target"] == t).any())]
    if len(ref):
        lines.append("the reference itself: " + "; ".join(
            f"vs {t} {verdict_text(ref[ref['target'] == t])}" for t in targets_of(table) if (ref["target"] == t).any()))
    return "\n".join(lines)


def verdict_text(lv: pd.DataFrame) -> str:
    """'3 pass, 1 fail, 2 undecided' of the per-log verdicts ``lv`` (zero counts left out); '' when empty."""
    parts = [f"{int((lv['verdict'] == v).sum())} {v}" for v in ("pass", "fail", "undecided")
             if (lv["verdict"] == v).any()]
    return ", ".join(parts)


def aggregate(table: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """Pooled scores grouped by ``by`` + estimator, target, axis (columns :data:`AGG_COLUMNS`)."""
    rows = scored_rows(table)
    keys = [*by, "estimator", "target", "axis"]
    if rows.empty:
        return pd.DataFrame(columns=[*keys, *AGG_COLUMNS])
    out = rows.groupby(keys, sort=True, dropna=False)[list(rows.columns)].apply(_pool).reset_index()
    return out[[*keys, *AGG_COLUMNS]]


def wide(agg: pd.DataFrame, value: str = "rms_after_deg_s") -> pd.DataFrame:
    """Axes as columns (``<value>_x/y/z``) for reading: one row per group, estimator and target."""
    keys = [c for c in agg.columns if c not in (*AGG_COLUMNS, "axis")]
    if agg.empty:
        return pd.DataFrame(columns=[*keys, *[f"{value}_{a}" for a in AXES]])
    w = agg.pivot(index=keys, columns="axis", values=value)  # only the groups that exist
    w.columns = [f"{value}_{a}" for a in w.columns]
    n = agg.groupby(keys)["n_logs"].max().astype(int)
    w.insert(0, "n_logs", n)
    return w.reset_index()


def error_table(table: pd.DataFrame) -> pd.DataFrame:
    """Logs that failed and estimators that failed on a log: log, estimator, status, message."""
    bad = table[table["status"].isin(("error", "failed"))]
    return bad[["log", "source", "estimator", "status", "message"]].drop_duplicates().reset_index(drop=True)


# --- figures --------------------------------------------------------------------------------------------

def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _log_y(ax: Axes) -> None:
    """Log y axis with decade ticks only (minor log ticks are slow to lay out and add little here)."""
    from matplotlib.ticker import LogLocator, NullLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=6))
    ax.yaxis.set_minor_locator(NullLocator())


def bar_figure(table: pd.DataFrame, environment: str, target: str) -> bytes | None:
    """Bars as the paper's Figures 5–6: RMS error after convergence (deg/s) per carry mode, one panel per axis,
    one bar per estimator, for one environment and target. None when there is nothing to show."""
    agg = aggregate(table[table["environment"] == environment], ["mode"])
    agg = agg[agg["target"] == target]
    if agg.empty:
        return None
    modes = sorted(agg["mode"].unique())
    ests = [e for e in agg["estimator"].unique()]
    fig = new_figure(11, 7.5)
    axs = fig.subplots(3, 1, sharex=True)
    width = 0.8 / max(1, len(ests))
    x = np.arange(len(modes))
    for j, ax in enumerate(axs):
        for i, e in enumerate(ests):
            d = agg[(agg["estimator"] == e) & (agg["axis"] == AXES[j])].set_index("mode")
            v = [float(d.loc[m, "rms_after_deg_s"]) if m in d.index else np.nan for m in modes]
            ax.bar(x + (i - (len(ests) - 1) / 2) * width, v, width, label=e)
        ax.set_ylabel(f"RMS {AXES[j]} (deg/s)")
        ax.grid(True, axis="y", alpha=0.3)
    axs[-1].set_xticks(x, modes)
    axs[0].legend(fontsize=8, ncol=min(6, len(ests)))
    axs[0].set_title(f"RMS gyro-bias error after convergence vs {target}: {environment or '(no environment)'} "
                     "(no bar: never converged)")
    fig.subplots_adjust(left=0.08, right=0.98, top=0.95, bottom=0.07, hspace=0.12)
    return _png(fig)


def convergence_figure(curves: pd.DataFrame, target: str, threshold_deg_s: float = 0.1) -> bytes | None:
    """Median |error| (deg/s, log scale) over logs vs time since log start, per estimator, one panel per axis."""
    c = curves[curves["target"] == target]
    if c.empty:
        return None
    fig = new_figure(11, 7.5)
    axs = fig.subplots(3, 1, sharex=True)
    for j, ax in enumerate(axs):
        for e, g in c.groupby("estimator", sort=True):
            tb = np.floor(g["t_s"].to_numpy(float))
            v = np.abs(g[f"err_{AXES[j]}"].to_numpy(float)) / DEG
            s = pd.Series(v).groupby(tb).median()
            ax.plot(s.index, s.to_numpy(), lw=1.2, label=str(e))
        ax.axhline(threshold_deg_s, color="k", ls=":", lw=1)
        _log_y(ax)
        ax.set_ylabel(f"|error| {AXES[j]} (deg/s)")
        ax.grid(True, alpha=0.3)
    axs[-1].set_xlabel("time since log start (s)")
    axs[0].legend(fontsize=8, ncol=6)
    axs[0].set_title(f"convergence: median |error| over logs vs {target} (dotted: threshold)")
    fig.subplots_adjust(left=0.08, right=0.98, top=0.95, bottom=0.07, hspace=0.12)
    return _png(fig)


# --- outputs --------------------------------------------------------------------------------------------

def _fmt(v: object) -> str:
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.3f}"
    return str(v)


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub-markdown table of ``df`` (floats to 3 decimals, nan empty)."""
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in df.itertuples(index=False):
        lines.append("| " + " | ".join(_fmt(v) for v in r) + " |")
    return "\n".join(lines)


def headline(table: pd.DataFrame) -> pd.DataFrame:
    """Per estimator × mode × environment: RMS after convergence x/y/z (deg/s) against each target, logs
    converged / scored, median convergence time (s), and the per-log verdicts the RMS pools ('<target>
    verdicts')."""
    agg = aggregate(table, ["mode", "environment"])
    if agg.empty:
        return pd.DataFrame()
    lv = log_verdicts(table)
    parts = []
    for tgt in targets_of(table):
        a = agg[agg["target"] == tgt]
        if a.empty:
            continue
        w = wide(a.drop(columns=["target"]), "rms_after_deg_s")
        w = w.rename(columns={f"rms_after_deg_s_{x}": f"{tgt} RMS {x}" for x in AXES}).drop(columns="n_logs")
        conv = a.groupby(["mode", "environment", "estimator"]).agg(
            conv=("converged_share", "mean"), t=("conv_time_median_s", "median"), n=("n_logs", "max"))
        conv["n"] = conv["n"].astype(int)
        w = w.merge(conv.rename(columns={"conv": f"{tgt} conv share", "t": f"{tgt} conv s", "n": "logs"}),
                    left_on=["mode", "environment", "estimator"], right_index=True)
        vt = lv[lv["target"] == tgt].groupby(["mode", "environment", "estimator"])[["verdict"]].apply(verdict_text)
        w[f"{tgt} verdicts"] = [vt.get(k, "") for k in zip(w["mode"], w["environment"], w["estimator"])]
        parts.append(w.set_index(["estimator", "mode", "environment"]))
    out = pd.concat(parts, axis=1)
    out = out.loc[:, ~out.columns.duplicated()]
    return out.reset_index().sort_values(["estimator", "environment", "mode"], ignore_index=True)


def _xyz(g: pd.DataFrame, metric: str) -> str:
    """'x/y/z' of pooled RMS (deg/s). metric 'after': after convergence, '(v)' = never converged (RMS over all
    epochs instead), 'v*' = only some logs converged; metric 'late': over the second half of each log."""
    out = []
    for a in AXES:
        r = g[g["axis"] == a]
        if r.empty:
            out.append("-")
        elif metric == "late":
            out.append(f"{float(r['rms_late_deg_s'].iloc[0]):.3f}")
        elif float(r["converged_share"].iloc[0]) == 1.0:
            out.append(f"{float(r['rms_after_deg_s'].iloc[0]):.3f}")
        elif float(r["converged_share"].iloc[0]) == 0.0:
            out.append(f"({float(r['rms_all_deg_s'].iloc[0]):.2f})")
        else:
            out.append(f"{float(r['rms_after_deg_s'].iloc[0]):.3f}*")
    return "/".join(out)


def compact_headline(table: pd.DataFrame, by: Sequence[str] = ("environment", "mode"),
                     metric: str = "after") -> pd.DataFrame:
    """One row per ``by`` × estimator: pooled RMS error x/y/z (deg/s) against the reference and against truth
    in one cell each (see :func:`_xyz` for ``metric``), the median convergence time (s, slowest axis), the
    share of log-axes converged, and the verdicts of the logs pooled ('verdicts vs <target>': undecided ones
    are pooled too, and counted there)."""
    agg = aggregate(table, list(by))
    if agg.empty:
        return pd.DataFrame()
    lv = log_verdicts(table)
    label = "RMS after conv." if metric == "after" else "RMS 2nd half"
    rows = []
    for key, g in agg.groupby([*by, "estimator"], sort=True):
        key = key if isinstance(key, tuple) else (key,)
        row: dict[str, object] = dict(zip([*by, "estimator"], key))
        row["logs"] = int(g["n_logs"].max())
        sel = np.ones(len(lv), bool)
        for c, v in zip([*by, "estimator"], key):
            sel &= (lv[c] == v).to_numpy()
        for tgt in targets_of(table):
            gt = g[g["target"] == tgt]
            row[f"{label} vs {tgt} x/y/z"] = _xyz(gt, metric) if len(gt) else ""
            row[f"verdicts vs {tgt}"] = verdict_text(lv[sel & (lv["target"] == tgt).to_numpy()])
            conv = gt["conv_time_median_s"].to_numpy(float)
            row[f"conv {tgt} (s)"] = float(np.nanmax(conv)) if np.isfinite(conv).any() else math.nan
            row[f"converged {tgt}"] = f"{gt['converged_share'].mean():.0%}" if len(gt) else ""
        rows.append(row)
    return pd.DataFrame(rows)


def write_report(outdir: str | Path, table: pd.DataFrame, curves: pd.DataFrame, title: str = "gyroref study",
                 threshold_deg_s: float = 0.1) -> list[Path]:
    """Write the aggregated tables (``by_<grouping>.csv``), figures (``fig_*.png``) and ``report.html`` into
    ``outdir`` (a study folder: these outputs are replaced on each run)."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    aggs = {}
    verdicts = {}
    for name, by in GROUPINGS.items():
        agg = aggregate(table, by)
        aggs[name] = agg
        paths.append(_write_csv(out / f"by_{name}.csv", agg))
        verdicts[name] = verdict_counts(table, by)
        paths.append(_write_csv(out / f"verdicts_by_{name}.csv", verdicts[name]))
    head = headline(table)
    paths.append(_write_csv(out / "headline.csv", head))
    figs: list[tuple[str, bytes]] = []
    envs = sorted(set(scored_rows(table)["environment"]))
    for tgt in targets_of(table):
        for env in envs:
            png = bar_figure(table, env, tgt)
            if png:
                figs.append((f"fig_bars_{tgt}_{env or 'none'}", png))
        png = convergence_figure(curves, tgt, threshold_deg_s)
        if png:
            figs.append((f"fig_convergence_{tgt}", png))
    for name, png in figs:
        paths.append(_write_bytes(out / f"{name}.png", png))
    doc = render_html(title, table, head, aggs, figs, verdicts)
    paths.append(_write_bytes(out / "report.html", doc.encode("utf-8")))
    return paths


def _write_csv(path: Path, df: pd.DataFrame) -> Path:
    def w(p: Path) -> None:
        df.to_csv(p, index=False)

    return atomic_write(path, w, True)


def _write_bytes(path: Path, data: bytes) -> Path:
    def w(p: Path) -> None:
        p.write_bytes(data)

    return atomic_write(path, w, True)


_CSS = """body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px;color:#222}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0 1.5em}
th,td{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#f0f0f0}
td:first-child,th:first-child{text-align:left}img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}
.err{color:#a00}"""

_CHECK = """<script>
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img'), ok = 0;
  imgs.forEach(function (im) {
    if (im.complete && im.naturalWidth > 0) { ok += 1; } else { console.error('image failed: ' + im.alt); }
  });
  document.body.setAttribute('data-images-ok', ok + '/' + imgs.length);
});
</script>"""


def _html_table(df: pd.DataFrame) -> str:
    if df.empty:
        return "<p><i>(none)</i></p>"
    return df.to_html(index=False, float_format=lambda v: "" if not math.isfinite(v) else f"{v:.3f}",
                      na_rep="", border=0, escape=True)


def render_html(title: str, table: pd.DataFrame, head: pd.DataFrame, aggs: dict[str, pd.DataFrame],
                figs: list[tuple[str, bytes]], verdicts: dict[str, pd.DataFrame] | None = None) -> str:
    """The report document (self-contained)."""
    logs = table.drop_duplicates("key")
    n_err = int(table.groupby("key")["status"].agg(lambda s: (s == "error").all()).sum()) if len(table) else 0
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
             f"<style>{_CSS}</style></head><body>", f"<h1>{html.escape(title)}</h1>",
             f"<p>{len(logs)} logs, {n_err} failed; estimators: "
             f"{html.escape(', '.join(sorted(set(scored_rows(table)['estimator']))))}. Errors in deg/s; "
             "convergence time in s since log start; RMS after convergence pooled over logs.</p>",
             "<h2>Headline: estimator × carry mode × environment</h2>",
             "<p>RMS after convergence x/y/z (deg/s); (v): never converged, RMS over all epochs; "
             "v*: only some logs converged. The RMS pools every scored log, <b>undecided ones included</b>: the "
             "verdicts column beside it counts the logs that pass, fail and are undecided (a verdict is judged "
             "on the 2nd-half RMS at the larger of the threshold and the target's resolution, 2σ of the target; "
             "undecided: the target cannot tell which side of that threshold the estimate is).</p>",
             _html_table(compact_headline(table)),
             "<h2>RMS over the second half of each log (deg/s)</h2>",
             _html_table(compact_headline(table, metric="late")),
             "<h2>Headline (all columns)</h2>", _html_table(head)]
    for name, vc in (verdicts or {}).items():
        parts += [f"<h2>Verdicts by {html.escape(name)} (logs; judged-at threshold median, deg/s)</h2>",
                  _html_table(vc)]
    for name, agg in aggs.items():
        parts += [f"<h2>By {html.escape(name)} (RMS after convergence, deg/s)</h2>",
                  _html_table(wide(agg, "rms_after_deg_s"))]
    for name, png in figs:
        b64 = base64.b64encode(png).decode("ascii")
        parts += [f"<h3>{html.escape(name)}</h3>", f"<img alt='{html.escape(name)}' src='data:image/png;base64,{b64}'>"]
    errs = error_table(table)
    parts += ["<h2 class='err'>Failures</h2>", _html_table(errs), _CHECK, "</body></html>"]
    return "\n".join(parts)
