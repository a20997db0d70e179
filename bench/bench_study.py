"""Benchmarks of compare/: the headline tables (every estimator × carry mode × environment, simulated protocol and
real recordings) and the study's scaling on 1 vs 2 Dask workers. Prints markdown for bench/RESULTS.md.

    python bench/bench_study.py headline-sim [--duration S]    # the paper's 12 scenarios
    python bench/bench_study.py headline-real                  # ../shared/data/real
    python bench/bench_study.py scaling [--logs 24] [--duration S]

Study folders go to ``--work`` (default /tmp/gyroref-bench); a rerun resumes (delete the folder to recompute).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import time
from pathlib import Path

import pandas as pd

from compare import examples
from compare.report import aggregate, compact_headline, markdown_table, write_report
from compare.study import LogSpec, StudyParams, run_study


def machine() -> str:
    try:
        cpu = next(ln.split(":", 1)[1].strip() for ln in subprocess.run(
            ["lscpu"], capture_output=True, text=True, check=False).stdout.splitlines()
            if ln.startswith("Model name"))
    except StopIteration:
        cpu = platform.processor()
    load = os.getloadavg()
    return (f"{cpu}, nproc {os.cpu_count()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
            f"load avg {load[0]:.1f}/{load[1]:.1f}/{load[2]:.1f}")


def tables_md(table: pd.DataFrame, late: bool) -> str:
    """Per estimator × environment, then × carry mode × environment (compact x/y/z cells, deg/s)."""
    parts = ["RMS after convergence, x/y/z deg/s; `(v)` never converged: RMS over all epochs; `v*` only some "
             "logs converged. conv = median convergence time (s, slowest axis).\n",
             markdown_table(compact_headline(table, ("environment",))), "",
             markdown_table(compact_headline(table, ("environment", "mode")))]
    if late:
        parts += ["", "RMS over the second half of each log, x/y/z deg/s (no convergence needed):\n",
                  markdown_table(compact_headline(table, ("environment",), metric="late")), "",
                  markdown_table(compact_headline(table, ("environment", "mode"), metric="late"))]
    return "\n".join(parts)


def sigma_md(table: pd.DataFrame) -> str:
    """Sigma honesty: mean share of epochs with |error vs truth| <= 2 sigma (estimate's sigma, widened by the
    truth's own when it has one), per environment × estimator, x/y/z (estimators without sigma omitted)."""
    agg = aggregate(table, ["environment"])
    agg = agg[(agg["target"] == "truth") & agg["share_in_2sigma"].notna()]
    if agg.empty:
        return "(no estimator with sigma scored against truth)"
    w = agg.pivot(index=["environment", "estimator"], columns="axis", values="share_in_2sigma")
    w = w.rename(columns={a: f"in 2σ {a}" for a in "xyz"}).reset_index()
    return markdown_table(w)


def errors_md(table: pd.DataFrame) -> str:
    bad = table[table["status"].isin(("error", "failed"))][["log", "estimator", "status", "message"]]
    if bad.empty:
        return "(no failures)"
    bad = bad.drop_duplicates().assign(message=lambda d: d["message"].str.slice(0, 140))
    return markdown_table(bad)


def run_headline(specs: list[LogSpec], work: Path, name: str, workers: int, late: bool = False) -> None:
    out = work / name
    t = time.perf_counter()
    res = run_study(specs, out, StudyParams(), workers=workers)
    wall = time.perf_counter() - t
    write_report(out, res.table, res.curves, title=f"gyroref bench: {name}")
    print(f"### {name}: {res.n_logs} logs, {workers} workers, {wall:.0f} s wall ({res.n_skipped} resumed)\n")
    print(f"machine: {machine()}\n")
    print(tables_md(res.table, late=late), "\n")
    print("sigma honesty vs truth (share of epochs inside 2σ; 0.95 is honest):\n")
    print(sigma_md(res.table), "\n")
    print("failures:\n")
    print(errors_md(res.table), "\n")


def run_scaling(n_logs: int, duration_s: float, work: Path) -> None:
    scen = [f"{m}-{e}" for e in examples.ENVIRONMENTS for m in examples.MODES]
    specs = [LogSpec(f"sim:{scen[i % len(scen)]}:seed={100 + i}:duration={duration_s:g}", name=f"log{i:02d}")
             for i in range(n_logs)]
    rows = []
    for w in (1, 2):
        out = work / f"scaling-{w}"
        if out.exists():
            shutil.rmtree(out)  # scaling needs a cold run
        t = time.perf_counter()
        res = run_study(specs, out, StudyParams(), workers=w)
        wall = time.perf_counter() - t
        cpu = res.table.drop_duplicates("key")["log_time_s"].sum()
        rows.append({"workers": w, "logs": n_logs, "log length (s)": duration_s, "wall (s)": wall,
                     "sum of task times (s)": cpu, "failed": res.n_errors, "load avg": os.getloadavg()[0]})
    df = pd.DataFrame(rows)
    t1, t2 = df["wall (s)"].iloc[0], df["wall (s)"].iloc[1]
    print(f"machine: {machine()}\n")
    print(markdown_table(df))
    print(f"\nspeed-up {t1 / t2:.2f}x on 2 workers, parallel efficiency {t1 / (2 * t2):.0%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["headline-sim", "headline-real", "scaling"])
    ap.add_argument("--duration", type=float, default=None, help="simulated log length (s)")
    ap.add_argument("--logs", type=int, default=24)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/gyroref-bench"))
    a = ap.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    if a.what == "headline-sim":
        run_headline(examples.paper_sim(duration_s=a.duration), a.work, "paper-sim", a.workers)
    elif a.what == "headline-real":
        run_headline(examples.real(), a.work, "real", a.workers, late=True)
    else:
        run_scaling(a.logs, a.duration or 60.0, a.work)


if __name__ == "__main__":
    main()
