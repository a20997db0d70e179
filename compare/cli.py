"""The ``gyroref`` command line: thin typed commands over the library API.

Heavy imports (gtsam, numba, dask, matplotlib) happen inside the commands so ``gyroref --help`` is instant.
Known errors (``ImuError``, ``SmootherError``, ``FilterError``, ``CompareError``) print as one line on stderr
and exit 1 — no traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from imu.sensor import SensorModel

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="gyroref: offline reference gyro biases, the real-time EKF, and scoring studies.")

_FORCE = typer.Option("--force", help="Replace existing outputs.")
_SENSOR = typer.Option("--sensor", help="Device file (.toml/.json) of the physical sensor: noise densities, bias "
                       "random walks, ranges (imu.sensor.SensorModel; see data/sensors/phone-default.toml).")


def _sensor(path: Path | None) -> SensorModel | None:
    from imu.sensor import SensorModel

    return None if path is None else SensorModel.load(path)


@app.command()
def info(
    path: Annotated[Path, typer.Argument(help="A log: MCAP, ROS 1 bag, rosbag2 dir, EuRoC, Sensor Logger, tyrex.")],
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
) -> None:
    """Streams, rates, duration, gaps, repairs, and the detected quasi-static and QSMF periods."""
    from imu.info import describe, format_info

    d = describe(str(path))
    if json_out:
        import json

        typer.echo(json.dumps(d, indent=2, default=str))
    else:
        typer.echo(format_info(d))


@app.command()
def simulate(
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Output MCAP path.")] = None,
    scenario: Annotated[str, typer.Option(help="Scenario name (see --list).")] = "handheld-outdoor",
    seed: Annotated[int, typer.Option(help="Random seed (the log is a pure function of it).")] = 0,
    duration: Annotated[float | None, typer.Option("--duration", help="Seconds (overrides the scenario).")] = None,
    rate: Annotated[float | None, typer.Option("--rate", help="IMU rate in Hz (overrides the scenario).")] = None,
    truth_rate: Annotated[float | None, typer.Option("--truth-rate", help="Keep truth only at this rate, Hz "
                                                      "(smaller files; default: every gyro sample).")] = None,
    list_: Annotated[bool, typer.Option("--list", help="List the scenarios and exit.")] = False,
    sensor: Annotated[Path | None, _SENSOR] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Simulate a pedestrian log with ground truth and write it as ROS 2 MCAP.

    Modifiers may follow a scenario name: +nostill, +clip, +lag, +hardiron, +nexus5, +ideal, +nobias.
    """
    from imu.sim import list_scenarios, simulate_scenario

    if list_:
        from imu.sim.catalogue import MODIFIERS_HELP

        for name, desc in list_scenarios().items():
            typer.echo(f"{name:28s} {desc}")
        typer.echo(MODIFIERS_HELP)
        return
    if out is None:
        raise typer.BadParameter("give -o OUT.mcap (or --list)")
    from imu.io import write_mcap

    _check_out(out, force, (".mcap",))
    rec = simulate_scenario(scenario, seed=seed, duration_s=duration, rate_hz=rate, truth_rate_hz=truth_rate,
                            sensor=_sensor(sensor))
    write_mcap(rec, out, overwrite=force)
    typer.echo(f"wrote {out}: {scenario}, seed {seed}, {rec.duration_s:.1f} s, {len(rec.gyro)} gyro samples")


def _check_out(out: Path, force: bool, suffixes: tuple[str, ...] | None = None) -> None:
    """Fail before the work, not after it: the output must be new (or --force) and of a known type."""
    from imu.atomic import check_writable
    from imu.errors import ImuError
    from imu.tables import TABLE_SUFFIXES

    allowed = suffixes or TABLE_SUFFIXES
    if out.suffix.lower() not in allowed:
        raise ImuError(f"{out}: unknown output type '{out.suffix}'; use one of {', '.join(allowed)}")
    check_writable(out, force)


@app.command()
def smooth(
    log: Annotated[Path, typer.Argument(help="Input log.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Output: .parquet, .csv or .mcap (sidecar).")],
    keyframe_hz: Annotated[float | None, typer.Option(help="Keyframe rate (default: SmootherParams).")] = None,
    sensor: Annotated[Path | None, _SENSOR] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """The offline reference: smoothed gyro bias with marginal sigma at every keyframe."""
    import dataclasses

    import imu
    from compare.reference import with_sensor
    from smoother import SmootherParams
    from smoother import smooth as run_smooth

    _check_out(out, force)
    params = SmootherParams()
    if keyframe_hz is not None:
        params = dataclasses.replace(params, keyframe_hz=keyframe_hz)
    params, extra = with_sensor(run_smooth, params, _sensor(sensor))
    rec = imu.read(str(log))
    ref = run_smooth(rec, params, progress=True, **extra)
    ref.write(out, overwrite=force)
    typer.echo(ref.describe())


@app.command(name="filter")
def filter_(
    log: Annotated[Path, typer.Argument(help="Input log.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Output: .parquet, .csv or .mcap (sidecar).")],
    sensor: Annotated[Path | None, _SENSOR] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Run the real-time EKF over a log and write its bias track."""
    import imu
    from compare.reference import with_sensor
    from filter import FilterParams, run

    _check_out(out, force)
    params, extra = with_sensor(run, FilterParams(), _sensor(sensor))
    rec = imu.read(str(log))
    track = run(rec, params, **extra)
    track.write(out, overwrite=force)
    typer.echo(track.describe())


@app.command(name="compare")
def compare_(
    log: Annotated[Path, typer.Argument(help="Input log (any format `gyroref info` reads).")],
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Output folder (default: <log>-compare).")] = None,
    peers: Annotated[bool, typer.Option("--peers", help="Also run VQF, offlineVQF and x-io Fusion.")] = False,
    estimator: Annotated[list[str] | None, typer.Option(
        "--estimator", help="Add a registered estimator by name (repeatable).")] = None,
    estimate: Annotated[list[Path] | None, typer.Option(
        "--estimate", help="Score a bias series from a file: .csv/.parquet/.mcap (repeatable).")] = None,
    reference: Annotated[str, typer.Option(help="'smoother' or 'none' (score against truth only).")] = "smoother",
    threshold: Annotated[float, typer.Option(help="Convergence threshold, deg/s.")] = 0.1,
    sensor: Annotated[Path | None, _SENSOR] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Smooth, filter (and peers), score against the reference and truth; write metrics JSON/CSV and a plot."""
    from compare.commands import run_compare

    typer.echo(run_compare(log, out, peers=peers, estimators=estimator or [], files=estimate or [],
                           reference=reference, threshold_deg_s=threshold, force=force, sensor=_sensor(sensor)))


@app.command()
def study(
    source: Annotated[Path | None, typer.Argument(help="A folder of logs or a manifest (.csv/.tsv/.json).")] = None,
    example: Annotated[str | None, typer.Option("--example", help="Built-in study: 'paper-sim' or 'real'.")] = None,
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Output folder (default: study-<name>).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Address of an existing Dask scheduler.")] = None,
    workers: Annotated[int, typer.Option(
        "--workers", help="LocalCluster process workers (ignored with --scheduler).")] = 2,
    estimator: Annotated[list[str] | None, typer.Option(
        "--estimator", help="Estimators to run (repeatable; default: ekf, device, vqf, offline_vqf, fusion).")] = None,
    reference: Annotated[str, typer.Option(help="'smoother' or 'none' (score against truth only).")] = "smoother",
    real_dir: Annotated[Path | None, typer.Option(
        "--real-dir", envvar="GYROREF_REAL_DIR",
        help="Real recordings for --example real (default <repo>/../shared/data/real).")] = None,
    duration: Annotated[float | None, typer.Option("--duration", help="Simulated log length, s (paper-sim).")] = None,
    retry_errors: Annotated[bool, typer.Option("--retry-errors", help="Rerun logs that failed before.")] = False,
    report: Annotated[bool, typer.Option("--report/--no-report", help="Write tables, figures, report.html.")] = True,
    sensor: Annotated[Path | None, _SENSOR] = None,
) -> None:
    """Every log x every estimator on Dask into one tidy parquet table, aggregated tables, figures, HTML."""
    from compare.commands import run_study

    typer.echo(run_study(source, example=example, out=out, scheduler=scheduler, workers=workers,
                         estimators=estimator or [], reference=reference, real_dir=real_dir, duration_s=duration,
                         retry_errors=retry_errors, report=report, sensor=_sensor(sensor)))


_KNOWN_ERRORS: tuple[type[BaseException], ...] = ()


def _known_errors() -> tuple[type[BaseException], ...]:
    from compare.errors import CompareError
    from filter.errors import FilterError
    from imu.errors import ImuError
    from smoother.errors import SmootherError

    return (ImuError, SmootherError, FilterError, CompareError)


def main(argv: list[str] | None = None) -> int:
    """Console entry point: run the app; known errors become one line on stderr and exit code 1."""
    try:
        app(args=argv, standalone_mode=False)
    except _known_errors() as err:
        msg = " ".join(str(err).split())
        print(f"gyroref: error: {msg}", file=sys.stderr)
        return 1
    except typer.Abort:
        print("gyroref: aborted", file=sys.stderr)
        return 1
    except FileNotFoundError as err:
        print(f"gyroref: error: {err.filename or err}: no such file", file=sys.stderr)
        return 1
    except Exception as err:  # click usage errors
        import click

        if isinstance(err, click.ClickException):
            err.show()
            return 2
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
