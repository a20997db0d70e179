"""Verdicts with their resolution on the real tyrex Android walks (mocap truth), one walk at a time, in process.
Prints markdown: per walk the 2nd-half RMS, resolution and verdict of each (estimator, target), then the counts.

    python bench/bench_verdict.py [--reference smoother|none] [--work DIR] [--real-dir DIR]

Each walk's metrics go to ``--work`` (default /tmp/gyroref-bench-verdict/<reference>); a rerun reuses them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from compare import examples
from compare.comparison import CompareParams, compare_log
from compare.estimators import get_estimator
from compare.metrics import DEG
from compare.report import markdown_table, worst_verdict
from compare.study import LogSpec, load_log


def walk_table(spec: LogSpec, reference: str, work: Path) -> pd.DataFrame:
    """The tidy metrics of one walk (cached as CSV in ``work``)."""
    path = work / f"{spec.label}.csv"
    if path.exists():
        return pd.read_csv(path, keep_default_na=False, na_values=[""])
    rec = load_log(spec)
    cmp = compare_log(rec, [get_estimator("ekf"), get_estimator("device")], CompareParams(reference=reference),
                      log=spec.label)
    t = cmp.table
    work.mkdir(parents=True, exist_ok=True)
    t.to_csv(path, index=False)
    return t


def xyz(g: pd.DataFrame, col: str) -> str:
    return "/".join(f"{float(g.loc[a, col]) / DEG:.2f}" for a in "xyz")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reference", choices=["smoother", "none"], default="none")
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--real-dir", type=Path, default=None)
    a = ap.parse_args()
    work = a.work or Path("/tmp/gyroref-bench-verdict") / a.reference
    specs = [s for s in examples.real(a.real_dir) if s.device == "nexus5"]
    rows = []
    for s in specs:
        t = walk_table(s, a.reference, work)
        t = t[t["status"] == "ok"]
        for (est, tgt), g in t.groupby(["estimator", "target"], sort=False):
            g = g.set_index("axis")
            rows.append({"walk": s.label, "estimator": est, "target": tgt,
                         "2nd half x/y/z (deg/s)": xyz(g, "rms_err_late_rad_s"),
                         "resolution x/y/z (deg/s)": xyz(g, "resolution_rad_s"),
                         "verdict x/y/z": "/".join(str(g.loc[ax, "verdict"]) for ax in "xyz"),
                         "verdict": worst_verdict(g["verdict"])})
    df = pd.DataFrame(rows)
    print(markdown_table(df))
    print()
    counts = df.groupby(["estimator", "target"])["verdict"].value_counts().unstack(fill_value=0).reset_index()
    print(markdown_table(counts))


if __name__ == "__main__":
    main()
