"""The library side of ``gyroref compare`` and ``gyroref study`` (the CLI in :mod:`compare.cli` is a thin
wrapper): each returns the text to print and raises the packages' errors for bad input."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from compare.errors import CompareError
from compare.metrics import DEG, MetricParams
from imu.sensor import SensorModel

if TYPE_CHECKING:
    from smoother.device import DeviceProfile

COMPARE_OUTPUTS = ("metrics.json", "metrics.csv", "tracks.parquet", "bias.png")
PEERS = ("vqf", "offline_vqf", "fusion")
#: the EKF's warm-ups (kernel group -> ``module:function``) that :func:`run_compare` runs in background processes on a
#: cold cache: the causal detectors and the EKF kernel, in two processes (the kernel is the long one).
EKF_WARMUPS = {"imu.detect": "filter.warmup:warm_detectors", "filter": "filter.warmup:warm_kernel"}


def run_compare(log: Path, out: Path | None = None, *, peers: bool = False, estimators: Sequence[str] = (),
                files: Sequence[Path] = (), reference: str = "smoother", threshold_deg_s: float = 0.1,
                force: bool = False, sensor: SensorModel | None = None,
                read_options: Mapping[str, Any] | None = None, estimate_topic: str = "/gyroref/bias",
                device_profile: DeviceProfile | None = None) -> str:
    """Smooth, filter (and peers) on ``log``, score, write outputs into ``out``; return the printed text.

    ``files``: bias series to score (:class:`compare.estimators.FileEstimator`; ``estimate_topic`` is the
    topic of the ``.mcap`` ones). ``device_profile``: the smoother's (``SmootherParams.device``).

    Checked before any work: ``log`` and every ``files`` entry exist; the output folder is not the log nor
    inside it (a log folder is never written into), no output is an input (even with ``force``), and every
    output is new (or ``force``) and writable. An interruption while writing removes the outputs it created.
    """
    import imu
    from compare.comparison import CompareParams, compare_log
    from compare.estimators import FileEstimator, get_estimator
    from imu._warm import warm_in_background
    from imu.atomic import check_not_input, check_writable

    outdir = out if out is not None else Path(f"{Path(log).name}-compare")
    if not Path(log).exists():
        raise CompareError(f"{log}: no such file or folder")
    for f in files:
        if not Path(f).is_file():
            raise CompareError(f"--estimate {f}: no such file")
    if outdir.exists() and not outdir.is_dir():
        raise CompareError(f"{outdir}: exists and is a file; -o takes a folder (give a new or existing folder)")
    inputs = [Path(log), *files]
    check_not_input(outdir, inputs)
    for n in COMPARE_OUTPUTS:  # fail before the work, not after it
        check_not_input(outdir / n, inputs)
        check_writable(outdir / n, force)
    names = ["ekf", "device", *(PEERS if peers else ()), *estimators]
    names = list(dict.fromkeys(names))
    ests = [get_estimator(n) for n in names]
    for f in files:
        ests.append(FileEstimator(str(f), topic=estimate_topic, name=Path(f).stem))
    params = CompareParams(metrics=MetricParams(threshold_rad_s=threshold_deg_s * DEG), reference=reference,
                           sensor=sensor, smoother=_smoother_params(device_profile))
    # a cold kernel cache: compile the EKF in a second process while this one reads the log and runs the smoother
    warm = warm_in_background(EKF_WARMUPS) if reference == "smoother" and "ekf" in names else None
    try:
        rec = imu.read(str(log), **dict(read_options or {}))
        cmp = compare_log(rec, ests, params, log=Path(log).name, progress=True)
    finally:
        if warm is not None:
            warm.stop()  # (finished normally: the EKF joined it already) an error or Ctrl-C: do not leave it running
    new = [outdir / n for n in COMPARE_OUTPUTS if not (outdir / n).exists()]
    try:
        paths = cmp.write(outdir, overwrite=force)
    except BaseException:  # (Ctrl-C between two files) no partial set of outputs is left behind
        for p in new:
            p.unlink(missing_ok=True)
        raise
    return cmp.format_table() + "\nwrote " + ", ".join(str(p) for p in paths)


def run_study(source: Path | None, *, example: str | None = None, out: Path | None = None,
              scheduler: str | None = None, workers: int = 2, estimators: Sequence[str] = (),
              reference: str = "smoother", real_dir: Path | None = None, duration_s: float | None = None,
              retry_errors: bool = False, report: bool = True, sensor: SensorModel | None = None,
              read_options: Mapping[str, Any] | None = None, device_profile: DeviceProfile | None = None) -> str:
    """Build the log list (folder, manifest or built-in example), run the study, write the report.

    ``read_options``: reader options for every file log (a manifest's per-log ``options`` win over them).
    ``device_profile``: the smoother's for every log (a manifest's per-log ``device_profile`` wins).
    """
    from compare import examples
    from compare.comparison import CompareParams
    from compare.estimators import DEFAULT_ESTIMATORS
    from compare.report import verdict_summary, write_report
    from compare.study import StudyParams, read_manifest, scan_folder, with_reader_options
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
    specs = with_reader_options(specs, dict(read_options or {}))
    params = StudyParams(estimators=tuple(estimators) or DEFAULT_ESTIMATORS,
                         compare=CompareParams(reference=reference, sensor=sensor,
                                               smoother=_smoother_params(device_profile)))
    outdir = out if out is not None else Path(f"study-{name}")
    res = _run(specs, outdir, params, scheduler=scheduler, workers=workers, retry_errors=retry_errors)
    text = res.describe()
    summary = verdict_summary(res.table)
    text += f"\n{summary}" if summary else ""
    if report:
        paths = write_report(outdir, res.table, res.curves, title=f"gyroref study: {name}")
        text += f"\nreport: {paths[-1]}"
    return text


def _smoother_params(device_profile: DeviceProfile | None) -> Any:
    """``SmootherParams(device=device_profile)``, or None (the smoother's defaults) without a profile."""
    if device_profile is None:
        return None
    from smoother import SmootherParams

    return SmootherParams(device=device_profile)


def run_device_profile(logs: Sequence[Path], out: Path, *, name: str = "", force: bool = False,
                       sensor: SensorModel | None = None, read_options: Mapping[str, Any] | None = None) -> str:
    """``gyroref device-profile``: smooth every log, combine their gyro-matrix estimates into a device profile
    (:func:`smoother.device.estimate_profile`), write it to ``out`` (.toml/.json, atomically); return the text
    to print (the profile with units and 1σ, the skipped logs).

    Checked before any work: ``out`` is a .toml/.json path, not one of the logs, new (or ``force``) and
    writable. A log that cannot be read or smoothed, or whose smoother result has no gyro-matrix estimate, is
    reported (a warning) and skipped; :class:`CompareError` when fewer than two logs remain. A log given twice
    (the same file after resolving links) counts once; logs whose recordings name different devices
    (``meta.device``) are combined with a warning: a profile is one device's.
    """
    import warnings

    from tqdm.auto import tqdm

    import imu
    from compare.reference import with_sensor
    from imu.atomic import check_not_input, check_writable
    from imu.errors import ImuError
    from imu.settings import SETTINGS_SUFFIXES
    from smoother import SmootherParams, smooth
    from smoother.device import MIN_LOGS, GyroMatrixEstimate, estimate_profile
    from smoother.errors import SmootherError

    if out.suffix.lower() not in SETTINGS_SUFFIXES:
        raise CompareError(f"{out}: unknown output type '{out.suffix}'; a device profile is .toml or .json")
    check_not_input(out, logs)
    check_writable(out, force)
    unique: dict[Path, Path] = {}
    for log in logs:
        if Path(log).resolve() in unique:
            warnings.warn(f"{log}: given more than once; counted once", stacklevel=2)
        unique.setdefault(Path(log).resolve(), Path(log))
    logs = list(unique.values())
    devices: dict[str, str] = {}
    params, extra = with_sensor(smooth, SmootherParams(), sensor)
    ests: list[GyroMatrixEstimate] = []
    skipped: list[str] = []
    device = ""
    bar = tqdm(logs, desc="device profile", unit="log", leave=False)
    for log in bar:
        bar.set_postfix_str(Path(log).name)
        try:
            rec = imu.read(str(log), **dict(read_options or {}))
            ref = smooth(rec, params, **extra)
            if ref.status == "failed":
                raise SmootherError(f"the smoother failed: {ref.message}")
            ests.append(GyroMatrixEstimate.from_reference(ref, str(log)))
            device = device or rec.meta.device
            devices.setdefault(rec.meta.device or "unknown", str(log))
        except (ImuError, SmootherError) as err:
            msg = f"{log}: skipped ({' '.join(str(err).split())})"
            skipped.append(msg)
            bar.clear()
            warnings.warn(msg, stacklevel=2)
    bar.close()
    if len(devices) > 1:
        warnings.warn("device profile: the logs name different devices ("
                      + ", ".join(f"'{d}' in {p}" for d, p in devices.items())
                      + "); a profile is one device's: pass the logs of one device", stacklevel=2)
    if len(ests) < MIN_LOGS:
        raise CompareError(f"device profile: {len(ests)} of {len(logs)} logs gave a gyro-matrix estimate; "
                           f"need at least {MIN_LOGS} logs of the device")
    try:
        prof = estimate_profile(ests, name=name or device or "device")
    except SmootherError as err:
        raise CompareError(f"device profile: {err}") from None
    prof.save(out, overwrite=force)
    lines = [prof.describe()]
    if skipped:
        lines.append(f"skipped {len(skipped)} of {len(logs)} logs (the warnings above say why)")
    lines.append(f"wrote {out}")
    return "\n".join(lines)
