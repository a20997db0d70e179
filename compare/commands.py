"""The library side of ``gyroref compare`` and ``gyroref study`` (the CLI in :mod:`compare.cli` is a thin
wrapper): each returns the text to print and raises the packages' errors for bad input."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from compare.errors import CompareError
from compare.metrics import DEG, MetricParams

COMPARE_OUTPUTS = ("metrics.json", "metrics.csv", "tracks.parquet", "bias.png")
PEERS = ("vqf", "offline_vqf", "fusion")


def run_compare(log: Path, out: Path | None = None, *, peers: bool = False, estimators: Sequence[str] = (),
                files: Sequence[Path] = (), reference: str = "smoother", threshold_deg_s: float = 0.1,
                force: bool = False) -> str:
    """Smooth, filter (and peers) on ``log``, score, write outputs into ``out``; return the printed text."""
    import imu
    from compare.comparison import CompareParams, compare_log
    from compare.estimators import FileEstimator, get_estimator
    from imu.atomic import check_writable

    outdir = out if out is not None else Path(f"{Path(log).name}-compare")
    for n in COMPARE_OUTPUTS:  # fail before the work, not after it
        check_writable(outdir / n, force)
    names = ["ekf", "device", *(PEERS if peers else ()), *estimators]
    names = list(dict.fromkeys(names))
    ests = [get_estimator(n) for n in names]
    for f in files:
        ests.append(FileEstimator(str(f), name=Path(f).stem))
    params = CompareParams(metrics=MetricParams(threshold_rad_s=threshold_deg_s * DEG), reference=reference)
    rec = imu.read(str(log))
    cmp = compare_log(rec, ests, params, log=Path(log).name, progress=True)
    paths = cmp.write(outdir, overwrite=force)
    return cmp.format_table() + "\nwrote " + ", ".join(str(p) for p in paths)


def run_study(source: Path | None, *, example: str | None = None, out: Path | None = None,
              scheduler: str | None = None, workers: int = 2, estimators: Sequence[str] = (),
              reference: str = "smoother", real_dir: Path | None = None, duration_s: float | None = None,
              retry_errors: bool = False, report: bool = True) -> str:
    """Build the log list (folder, manifest or built-in example), run the study, write the report."""
    from compare import examples
    from compare.comparison import CompareParams
    from compare.estimators import DEFAULT_ESTIMATORS
    from compare.report import verdict_summary, write_report
    from compare.study import StudyParams, read_manifest, scan_folder
    from compare.study import run_study as _run

    if (source is None) == (example is None):
        raise CompareError("give a folder or manifest of logs, or --example NAME "
                           f"(one of: {', '.join(examples.EXAMPLES)}), not both")
    if example is not None:
        if example == "paper-sim":
            specs = examples.paper_sim(duration_s=duration_s)
        elif example == "real":
            specs = examples.real(real_dir)
        else:
            raise CompareError(f"unknown --example '{example}'; known: {', '.join(examples.EXAMPLES)}")
        name = example
    elif source is not None:
        specs = scan_folder(source) if Path(source).is_dir() else read_manifest(source)
        name = Path(source).stem
    params = StudyParams(estimators=tuple(estimators) or DEFAULT_ESTIMATORS,
                         compare=CompareParams(reference=reference))
    outdir = out if out is not None else Path(f"study-{name}")
    res = _run(specs, outdir, params, scheduler=scheduler, workers=workers, retry_errors=retry_errors)
    text = res.describe()
    summary = verdict_summary(res.table)
    text += f"\n{summary}" if summary else ""
    if report:
        paths = write_report(outdir, res.table, res.curves, title=f"gyroref study: {name}")
        text += f"\nreport: {paths[-1]}"
    return text
