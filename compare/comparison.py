"""Score several estimators on one log against the reference and every independent truth: :func:`compare_log`.

The tidy metrics table (:attr:`Comparison.table`) has one row per (estimator, target, axis):
``log, estimator, target, status, message, axis`` + :data:`compare.metrics.SCORE_COLUMNS` (rad/s, seconds;
with each axis's ``resolution_rad_s``, ``judged_at_rad_s`` and ``verdict``) + ``run_time_s``. ``target`` is
'reference' (the smoothed reference), 'truth' (the log's recorded truth: simulated, or measured like the tyrex
mocap-derived bias with its half-spread) or 'static' (the mean gyro over the log's long still periods,
:mod:`compare.static`). ``estimator`` 'reference' is the smoothed reference itself scored against each
independent truth: how the reference fared. An estimator that failed or does not apply gets rows with status
'failed' / 'not_applicable' and its message, and the others go on.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from compare.errors import CompareError
from compare.estimators import Estimator, EstimatorNotApplicable, SensorAware
from compare.metrics import DEG, SCORE_COLUMNS, MetricParams, Score, check_bias_table, score, scores_frame
from compare.reference import RefTrack, Target, smoothed_reference, truth_target
from compare.static import StaticParams, static_target
from imu.atomic import atomic_write, check_writable
from imu.columns import AXES, T_NS
from imu.errors import ImuError
from imu.jsonio import dumps
from imu.recording import Recording
from imu.sensor import SensorModel

#: Columns of :attr:`Comparison.table`.
TABLE_COLUMNS = ("log", "estimator", "target", "status", "message", *SCORE_COLUMNS, "run_time_s")


@dataclass(frozen=True)
class CompareParams:
    """Settings of a comparison.

    - ``metrics``: scoring settings (threshold etc.).
    - ``reference``: 'smoother' (run :func:`smoother.smooth`) or 'none' (score against truth only).
    - ``smoother``: ``smoother.SmootherParams`` or None for its defaults.
    - ``truth_hz``: truth bias thinned to this rate (Hz) for scoring.
    - ``sensor``: the physical sensor of the log (:class:`imu.sensor.SensorModel`, e.g. from a device file),
      given to the smoother and to every estimator that takes one (:class:`SensorAware`); None = their defaults.
    - ``static``: settings of the still-period truth ('static' target), or None to score against no still
      period.
    """

    metrics: MetricParams = field(default_factory=MetricParams)
    reference: str = "smoother"
    smoother: Any = None
    truth_hz: float = 10.0
    sensor: SensorModel | None = None
    static: StaticParams | None = field(default_factory=StaticParams)

    def __post_init__(self) -> None:
        if self.reference not in ("smoother", "none"):
            raise CompareError(f"CompareParams.reference must be 'smoother' or 'none', got '{self.reference}'")


@dataclass(frozen=True, eq=False)
class EstimateResult:
    """One estimator's run on one log: ``status`` 'ok' | 'failed' | 'not_applicable', ``table`` (bias table)
    when ok, ``run_time_s`` wall seconds."""

    name: str
    status: str
    message: str = ""
    table: pd.DataFrame | None = field(default=None, repr=False)
    run_time_s: float = float("nan")


@dataclass(frozen=True, eq=False)
class Comparison:
    """Everything :func:`compare_log` found for one log (see the module docstring for :attr:`table`).
    ``truth``: the recorded truth's bias table (plots, tracks); ``targets``: every independent truth scored
    against."""

    log: str
    t0_ns: int
    reference: RefTrack | None
    reference_message: str
    truth: pd.DataFrame | None
    estimates: tuple[EstimateResult, ...]
    scores: tuple[Score, ...]
    params: CompareParams
    targets: tuple[Target, ...] = ()

    @property
    def table(self) -> pd.DataFrame:
        run_time = {e.name: e.run_time_s for e in self.estimates}
        if self.reference is not None:
            run_time.setdefault("reference", float(self.reference.diagnostics.get("total_s", float("nan"))))
        parts = [scores_frame(list(self.scores), log=self.log)]
        for e in self.estimates:
            if e.status != "ok":
                parts.append(pd.DataFrame({"log": self.log, "estimator": e.name, "target": "",
                                           "status": e.status, "message": e.message, "axis": list(AXES)}))
        df = pd.concat([p for p in parts if len(p)], ignore_index=True) if any(len(p) for p in parts) else \
            pd.DataFrame(columns=list(TABLE_COLUMNS))
        df["run_time_s"] = df["estimator"].map(run_time).astype(float)
        return df.reindex(columns=list(TABLE_COLUMNS))

    def summary_rows(self) -> list[dict[str, Any]]:
        """One dict per (estimator, target): status, overall verdict and its reason (``message``), per-axis
        convergence time (s), errors, resolution and judged-at threshold in deg/s, and per-axis verdicts."""
        out = []
        nan = float("nan")
        for s in self.scores:
            t = s.table.set_index("axis") if not s.table.empty else None
            row: dict[str, Any] = {"estimator": s.estimator, "target": s.target, "status": s.status,
                                   "verdict": s.verdict, "message": s.message}
            for ax in AXES:
                def get(c: str, ax: str = ax, t: pd.DataFrame | None = t) -> float:
                    return float(t.loc[ax, c]) if t is not None else nan

                row[f"conv_time_{ax}_s"] = get("conv_time_s")
                row[f"rms_after_{ax}_deg_s"] = get("rms_err_after_rad_s") / DEG
                row[f"rms_all_{ax}_deg_s"] = get("rms_err_all_rad_s") / DEG
                row[f"rms_late_{ax}_deg_s"] = get("rms_err_late_rad_s") / DEG
                row[f"max_abs_{ax}_deg_s"] = get("max_abs_err_all_rad_s") / DEG
                row[f"share_in_2sigma_{ax}"] = get("share_in_2sigma")
                row[f"resolution_{ax}_deg_s"] = get("resolution_rad_s") / DEG
                row[f"judged_at_{ax}_deg_s"] = get("judged_at_rad_s") / DEG
                row[f"verdict_{ax}"] = str(t.loc[ax, "verdict"]) if t is not None else "undecided"
            out.append(row)
        return out

    def format_table(self) -> str:
        """The metrics as a fixed-width text table (deg/s and s) with each score's verdict, then one line per
        score judged at a coarser threshold than the user's (why), failed estimators and notes."""
        head = (f"{'estimator':<12} {'target':<9} {'conv x/y/z (s)':>15} {'RMS after x/y/z':>18} "
                f"{'RMS all x/y/z':>18} {'2nd half x/y/z':>18} {'resolution x/y/z':>18} {'in 2σ':>6}  verdict")
        lines = [f"log: {self.log}", head, "-" * len(head)]

        def f3(v: list[float], fmt: str) -> str:
            return "/".join("-" if not math.isfinite(x) else format(x, fmt) for x in v)

        reasons: dict[str, str] = {}
        for r in self.summary_rows():
            conv = f3([r[f"conv_time_{a}_s"] for a in AXES], ".0f")
            rms = f3([r[f"rms_after_{a}_deg_s"] for a in AXES], ".3f")
            rall = f3([r[f"rms_all_{a}_deg_s"] for a in AXES], ".3f")
            rlate = f3([r[f"rms_late_{a}_deg_s"] for a in AXES], ".3f")
            res = f3([r[f"resolution_{a}_deg_s"] for a in AXES], ".3f")
            sh = [r[f"share_in_2sigma_{a}"] for a in AXES]
            share = "-" if not all(math.isfinite(x) for x in sh) else f"{100 * float(np.mean(sh)):.0f}%"
            if r["status"] != "ok":
                verdict = r["status"]
            else:
                worst = [a for a in AXES if r[f"verdict_{a}"] == r["verdict"]]
                verdict = r["verdict"] + ("" if len(worst) == 3 else " " + ",".join(worst))
            lines.append(f"{r['estimator']:<12} {r['target']:<9} {conv:>15} {rms:>18} {rall:>18} {rlate:>18} "
                         f"{res:>18} {share:>6}  {verdict}")
            if r["message"] and r["target"] not in reasons:  # one line per target (its σ, not the estimate's span)
                reasons[r["target"]] = f"vs {r['target']}: {r['message']}"
        for e in self.estimates:
            if e.status != "ok":
                lines.append(f"{e.name:<12} {'':<9} {e.status}: {e.message}")
        lines += [f"judged coarser {w}" for w in reasons.values()]
        lines += self.disagreements()
        for tg in self.targets:
            lines.append(f"target {tg.description}")
        if self.reference_message:
            lines.append(f"note: {self.reference_message}")
        m = self.params.metrics
        thr = m.threshold_rad_s / DEG
        lines.append(f"(errors in deg/s; convergence: |error| stays below {thr:.3f} deg/s, time since log start; "
                     f"resolution: {m.resolution_k:g} σ of the target)")
        lines.append(f"(verdict: the 2nd-half RMS judged at max({thr:.2f}, resolution): pass / fail when more than "
                     f"{m.undecided_k:g} target σ below / above it, else undecided; named axes carry the verdict)")
        return "\n".join(lines)

    def disagreements(self) -> list[str]:
        """One line per (estimator, independent truth) whose verdict on some axis is pass against one and fail
        against the other of the reference and that truth, with how far the reference itself is from the truth
        there (the reference is an estimator too: where they disagree, its own score says which to believe)."""
        by = {(s.estimator, s.target): s.table.set_index("axis") for s in self.scores
              if s.status == "ok" and not s.table.empty}
        out = []
        for (est, tgt), tt in by.items():
            if tgt == "reference" or est == "reference" or (est, "reference") not in by:
                continue
            tr = by[(est, "reference")]
            axes = [a for a in AXES if {str(tr.loc[a, "verdict"]), str(tt.loc[a, "verdict"])} == {"pass", "fail"}]
            if not axes:
                continue
            rt = by.get(("reference", tgt))
            parts = []
            for a in axes:
                p = f"{a}: {tr.loc[a, 'verdict']} vs reference, {tt.loc[a, 'verdict']} vs {tgt}"
                if rt is not None:
                    p += (f" (the reference is {float(rt.loc[a, 'rms_err_late_rad_s']) / DEG:.3f} deg/s from "
                          f"{tgt}: {rt.loc[a, 'verdict']})")
                parts.append(p)
            out.append(f"note: {est} {'; '.join(parts)}")
        return out

    def to_json(self) -> dict[str, Any]:
        """Plain-data result: settings, reference status, per-(estimator, target) summary, tidy rows."""
        ref = None
        if self.reference is not None:
            ref = {"status": self.reference.status, "message": self.reference.message,
                   "diagnostics": _plain(dict(self.reference.diagnostics))}
        return {
            "log": self.log,
            "threshold_deg_s": self.params.metrics.threshold_rad_s / DEG,
            "verdict_rule": {"statistic": "rms_err_late_rad_s", "resolution_k": self.params.metrics.resolution_k,
                             "undecided_k": self.params.metrics.undecided_k},
            "targets": [{"name": t.name, "description": t.description} for t in self.targets],
            "notes": self.disagreements(),
            "reference": ref,
            "reference_message": self.reference_message,
            "estimators": [{"name": e.name, "status": e.status, "message": e.message,
                            "run_time_s": e.run_time_s} for e in self.estimates],
            "summary": _plain(self.summary_rows()),
            "metrics": _plain(self.table.to_dict(orient="records")),
            "units": {"_rad_s": "rad/s", "_deg_s": "deg/s", "_s": "seconds since log start"},
        }

    def write(self, outdir: str | Path, overwrite: bool = False, plot: bool = True) -> list[Path]:
        """Write ``metrics.json``, ``metrics.csv``, ``tracks.parquet`` (every bias track, long form with an
        ``estimator`` column) and ``bias.png`` into ``outdir`` atomically; refuses to replace existing files
        unless ``overwrite``."""
        out = Path(outdir)
        names = ["metrics.json", "metrics.csv", "tracks.parquet"] + (["bias.png"] if plot else [])
        for n in names:  # check everything before writing anything
            check_writable(out / n, overwrite)
        out.mkdir(parents=True, exist_ok=True)
        text = dumps(self.to_json())  # strict JSON: NaN/inf -> null

        def write_json(p: Path) -> None:
            p.write_text(text, encoding="utf-8")

        paths = [atomic_write(out / "metrics.json", write_json, overwrite)]
        table = self.table
        paths.append(atomic_write(out / "metrics.csv", lambda p: table.to_csv(p, index=False), overwrite))
        tracks = self.tracks()
        paths.append(atomic_write(out / "tracks.parquet", lambda p: tracks.to_parquet(p, index=False), overwrite))
        if plot:
            from compare.plots import plot_comparison

            paths.append(plot_comparison(self, out / "bias.png", overwrite=overwrite))
        return paths

    def tracks(self) -> pd.DataFrame:
        """All bias tracks in one long table: ``estimator`` ('reference', 'truth', or an estimator name)
        + bias-table columns."""
        parts = []
        if self.reference is not None:
            parts.append(self.reference.table.assign(estimator="reference"))
        if self.truth is not None:
            parts.append(self.truth.assign(estimator="truth"))
        for e in self.estimates:
            if e.table is not None:
                parts.append(e.table.assign(estimator=e.name))
        if not parts:
            return pd.DataFrame(columns=["estimator", T_NS])
        df = pd.concat(parts, ignore_index=True)
        cols = ["estimator", *[c for c in df.columns if c != "estimator"]]
        return df[cols]


def _plain(x: Any) -> Any:
    """JSON-safe copy: numpy scalars to Python, nan/inf to None."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, str | int | float | bool) or x is None:
        return x
    return str(x)


def describe_error(err: BaseException) -> str:
    """One line: the exception type and message, and where it was raised (file:line in function)."""
    import traceback

    where = ""
    tb = traceback.extract_tb(err.__traceback__)
    if tb:
        f = tb[-1]
        where = f" (at {Path(f.filename).name}:{f.lineno} in {f.name})"
    return " ".join(f"{type(err).__name__}: {err}{where}".split())


def distrust(s: Score, reference: RefTrack) -> Score:
    """A score against a reference whose solve did not converge: undecided on every axis, whatever its sigma
    says (the sigma of an unconverged solve is not a measure of its error)."""
    if s.status == "no_overlap":
        return s
    table = s.table.assign(verdict="undecided")
    msg = (f"the reference did not converge (status '{reference.status}': {reference.message}); "
           "every verdict against it is undecided")
    return dataclasses.replace(s, message=msg, table=table)


def run_estimator(est: Estimator, rec: Recording) -> EstimateResult:
    """Run one estimator, catching its failure into the result (status 'failed' with the message)."""
    t = time.perf_counter()
    try:
        df = check_bias_table(est.estimate(rec), f"estimator '{est.name}'")
    except EstimatorNotApplicable as err:
        return EstimateResult(est.name, "not_applicable", str(err))
    except Exception as err:  # any estimator's failure must not stop the others
        return EstimateResult(est.name, "failed", describe_error(err), None, time.perf_counter() - t)
    return EstimateResult(est.name, "ok", "", df, time.perf_counter() - t)


def compare_log(rec: Recording, estimators: Sequence[Estimator], params: CompareParams = CompareParams(),
                log: str | None = None, reference: RefTrack | None = None,
                progress: bool = False) -> Comparison:
    """Run ``estimators`` on ``rec`` and score each against the reference and every independent truth the log
    has (:func:`independent_targets`); score the reference against those truths too.

    ``reference``: a precomputed reference; otherwise one is computed per ``params.reference``. A failed
    reference is reported in ``reference_message`` (scores against truth still run). Nothing raises for one
    estimator's failure; :class:`CompareError` only for unusable settings.
    """
    name = log or rec.meta.source or "log"
    names = [e.name for e in estimators]
    if len(set(names)) != len(names):
        raise CompareError(f"estimator names must be unique, got {names}")
    ref_msg = ""
    if reference is None and params.reference == "smoother":
        t = time.perf_counter()
        try:
            reference = smoothed_reference(rec, params.smoother, progress=progress, sensor=params.sensor)
        except CompareError as err:
            ref_msg = str(err)
        except Exception as err:  # a crash in the smoother must not hide the other scores
            ref_msg = f"the reference smoother failed: {describe_error(err)}"
        else:
            diag = dict(reference.diagnostics)
            diag.setdefault("total_s", time.perf_counter() - t)
            reference = RefTrack(reference.table, reference.constraints, reference.status, reference.message, diag)
    if reference is not None and reference.status == "failed":
        ref_msg = f"reference failed: {reference.message}; scores against the reference skipped"
    elif reference is not None and reference.status != "ok":
        ref_msg = f"reference status '{reference.status}': {reference.message}"
    targets = independent_targets(rec, params)
    if params.sensor is not None:
        estimators = [e.with_sensor(params.sensor) if isinstance(e, SensorAware) else e for e in estimators]
    results = tuple(run_estimator(e, rec) for e in estimators)
    use_ref = reference is not None and reference.status != "failed"
    scores: list[Score] = []
    for r in results:
        if r.table is None:
            continue
        if use_ref and reference is not None:
            s = score(r.table, reference.table, estimator=r.name, target_kind="reference", t0_ns=rec.t0_ns,
                      params=params.metrics)
            scores.append(distrust(s, reference) if reference.status != "ok" else s)
        scores += [score_against(r.table, r.name, tg, rec.t0_ns, params.metrics) for tg in targets]
    if use_ref and reference is not None:
        scores += [score_against(reference.table, "reference", tg, rec.t0_ns, params.metrics) for tg in targets]
    truth = next((tg.table for tg in targets if tg.name == "truth"), None)
    return Comparison(name, rec.t0_ns, reference, ref_msg, truth, results, tuple(scores), params, targets)


def independent_targets(rec: Recording, params: CompareParams) -> tuple[Target, ...]:
    """The log's independent truths: its recorded truth ('truth') and its long still periods ('static'; none
    where the still detector cannot run on the log)."""
    out = [truth_target(rec, params.truth_hz)]
    if params.static is not None:
        try:
            out.append(static_target(rec, params.static))
        except ImuError:  # e.g. too few samples for one detector window: no still-period truth
            pass
    return tuple(t for t in out if t is not None)


def score_against(table: pd.DataFrame, name: str, target: Target, t0_ns: int, params: MetricParams) -> Score:
    """Score the bias table of ``name`` against an independent truth."""
    return score(table, target.table, estimator=name, target_kind=target.name, t0_ns=t0_ns, params=params,
                 target_sigma_rad_s=target.sigma_rad_s, within=target.within)
