"""The ``gyroref`` command line: thin typed commands over the library API.

Heavy imports (gtsam, numba, dask, matplotlib) happen inside the commands so ``gyroref --help`` is instant.
Manners (:func:`main`): known errors (``ImuError``, ``SmootherError``, ``FilterError``, ``CompareError``) and
usage mistakes print as ``gyroref: error: ...`` (+ ``hint: ...``) on stderr — no traceback — and exit 1 (2 for
usage); library option names in messages are shown as the CLI flags (``gyro_unit='deg/s'`` -> ``--gyro-unit
deg/s``); warnings print as one ``gyroref: warning: ...`` line; Ctrl-C exits 130 with ``gyroref: interrupted``
(outputs are written atomically, so nothing partial is left; a study resumes where it stopped); a stdout
closed early (``gyroref ... | head``) exits 141 without a word.
"""

from __future__ import annotations

import functools
import inspect
import re
import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

if TYPE_CHECKING:
    from imu.sensor import SensorModel
    from smoother.device import DeviceProfile

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="gyroref: offline reference gyro biases, the real-time EKF, and scoring studies.",
                  epilog="Decompression of a log is bounded: GYROREF_DECOMPRESS_RATIO (default 64 x the file size, "
                         "+ 64 MiB) and GYROREF_DECOMPRESS_MAX_MB (default 4096) raise the limit for a genuine file.")

_FORCE = typer.Option("--force", help="Replace existing outputs (never an input).")
_SENSOR = typer.Option("--sensor", help="Device file (.toml/.json) of the physical sensor: noise densities, bias "
                       "random walks, ranges (imu.sensor.SensorModel; see data/sensors/phone-default.toml).")


_DEVICE_PROFILE = typer.Option("--device-profile", help="Device profile (.toml/.json) from `gyroref device-profile`: "
                               "the smoother's gyro-matrix prior is centred on the device's measured scale "
                               "(smoother.device.DeviceProfile).")


def _device_profile(path: Path | None) -> DeviceProfile | None:
    from smoother.device import DeviceProfile

    return None if path is None else DeviceProfile.load(path)


def _sensor(path: Path | None) -> SensorModel | None:
    from imu.sensor import SensorModel

    return None if path is None else SensorModel.load(path)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("gyroref")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "unknown (not installed)"


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"gyroref {_version()}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_show_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """gyroref: offline reference gyro biases, the real-time EKF, and scoring studies."""


def _positive(value: float | None) -> float | None:
    if value is not None and not value > 0:
        raise typer.BadParameter(f"must be > 0, got {value:g}")
    return value


def _at_least_one(value: int) -> int:
    if value < 1:
        raise typer.BadParameter(f"must be >= 1, got {value}")
    return value


# --- options of the commands that read a log (forwarded to imu.read: only those given) ---------------------

def _csv_list(value: str | None) -> list[str] | None:
    return None if value is None else [c.strip() for c in value.split(",")]


#: library reader option -> (CLI flag, type, help, converter)
_READ_OPTIONS: dict[str, tuple[str, Any, str, Callable[[Any], Any] | None]] = {
    "gyro_topic": ("--gyro-topic", str, "MCAP/bag: the gyro (sensor_msgs/Imu) topic (default: found by schema).",
                   None),
    "accel_topic": ("--accel-topic", str, "MCAP/bag: the accelerometer topic.", None),
    "mag_topic": ("--mag-topic", str, "MCAP/bag: the magnetometer topic.", None),
    "gyro_unit": ("--gyro-unit", str, "What the gyro values really hold: rad/s or deg/s.", None),
    "accel_unit": ("--accel-unit", str, "Accelerometer unit: m/s^2, g or mg.", None),
    "mag_unit": ("--mag-unit", str, "Magnetometer unit: uT, T, G, mG or nT.", None),
    "layout": ("--layout", str, "CSV: auto, xio or generic (generic needs --time-column, --gyro-columns, "
               "--accel-columns).", None),
    "time_column": ("--time-column", str, "CSV generic: the time column.", None),
    "time_unit": ("--time-unit", str, "CSV generic: time unit s, ms, us or ns (default s).", None),
    "gyro_columns": ("--gyro-columns", str, "CSV generic: the 3 gyro columns, comma-separated (x,y,z).",
                     _csv_list),
    "accel_columns": ("--accel-columns", str, "CSV generic: the 3 accelerometer columns, comma-separated.",
                      _csv_list),
    "mag_columns": ("--mag-columns", str, "CSV generic: the 3 magnetometer columns, comma-separated.", _csv_list),
    "delimiter": ("--delimiter", str, "CSV: the field delimiter (default ',').", None),
    "repair": ("--repair/--no-repair", bool, "Repair what can be repaired, with a warning (default); "
               "--no-repair makes every repair an error.", None),
    "check_units": ("--check-units/--no-check-units", bool, "Check that the values are plausible in their "
                    "declared units (default).", None),
}
_PANEL = "Reading the log"


def _reads_log(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Add the reader options (:data:`_READ_OPTIONS`) to a command; it gets them as ``read_options`` (a dict
    of the options the user gave, for :func:`imu.read`)."""
    sig = inspect.signature(fn)
    extra = []
    for name, (flag, typ, help_, _) in _READ_OPTIONS.items():
        opt = typer.Option(flag, help=help_, rich_help_panel=_PANEL, show_default=False)
        extra.append(inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=None,
                                       annotation=Annotated[typ | None, opt]))

    @functools.wraps(fn)
    def wrapper(*args: Any, **kw: Any) -> Any:
        given = {}
        for name, (_, _, _, conv) in _READ_OPTIONS.items():
            v = kw.pop(name, None)
            if v is not None:
                given[name] = conv(v) if conv else v
        return fn(*args, read_options=given, **kw)

    params = [p for p in sig.parameters.values() if p.name != "read_options"]
    wrapper.__signature__ = sig.replace(parameters=[*params, *extra])  # type: ignore[attr-defined]
    wrapper.__annotations__ = {k: v for k, v in fn.__annotations__.items() if k != "read_options"}
    wrapper.__annotations__.update({p.name: p.annotation for p in extra})
    return wrapper


def _read(log: Path, read_options: dict[str, Any]) -> Any:
    import imu

    return imu.read(str(log), **read_options)


@app.command()
@_reads_log
def info(
    path: Annotated[Path, typer.Argument(help="A log: MCAP, ROS 1 bag, rosbag2 dir, EuRoC, Sensor Logger, tyrex, "
                                              "CSV.")],
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
    read_options: dict[str, Any] | None = None,
) -> None:
    """Streams, rates, duration, gaps, repairs, and the detected quasi-static and QSMF periods."""
    from imu.info import describe, format_info

    d = describe(str(path), **(read_options or {}))
    if json_out:
        from imu.jsonio import dumps

        typer.echo(dumps(d))
    else:
        typer.echo(format_info(d))


@app.command()
def simulate(
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Output MCAP path.")] = None,
    scenario: Annotated[str, typer.Option(help="Scenario name (see --list).")] = "handheld-outdoor",
    seed: Annotated[int, typer.Option(help="Random seed (the log is a pure function of it).")] = 0,
    duration: Annotated[float | None, typer.Option("--duration", callback=_positive,
                                                   help="Seconds (overrides the scenario).")] = None,
    rate: Annotated[float | None, typer.Option("--rate", callback=_positive,
                                               help="IMU rate in Hz (overrides the scenario).")] = None,
    truth_rate: Annotated[float | None, typer.Option("--truth-rate", callback=_positive,
                                                     help="Keep truth only at this rate, Hz (smaller files; "
                                                          "default: every gyro sample).")] = None,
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
        raise typer.BadParameter("give -o OUT.mcap (or --list)", param_hint="'-o' / '--out'")
    from imu.io import write_mcap

    _check_out(out, force, (), (".mcap",))
    rec = simulate_scenario(scenario, seed=seed, duration_s=duration, rate_hz=rate, truth_rate_hz=truth_rate,
                            sensor=_sensor(sensor))
    write_mcap(rec, out, overwrite=force)
    typer.echo(f"wrote {out}: {scenario}, seed {seed}, {rec.duration_s:.1f} s, {len(rec.gyro)} gyro samples")


def _check_out(out: Path, force: bool, inputs: tuple[Path, ...] = (), suffixes: tuple[str, ...] | None = None
               ) -> None:
    """Fail before the work, not after it: the output must be of a known type, not an input, new (or
    --force) and writable."""
    from imu.atomic import check_not_input, check_writable
    from imu.errors import ImuError
    from imu.tables import TABLE_SUFFIXES

    allowed = suffixes or TABLE_SUFFIXES
    if out.suffix.lower() not in allowed:
        raise ImuError(f"{out}: unknown output type '{out.suffix}'; use one of {', '.join(allowed)}")
    check_not_input(out, inputs)
    check_writable(out, force)


@app.command()
@_reads_log
def smooth(
    log: Annotated[Path, typer.Argument(help="Input log.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Output: .parquet, .csv or .mcap (sidecar).")],
    keyframe_hz: Annotated[float | None, typer.Option(callback=_positive,
                                                      help="Keyframe rate (default: SmootherParams).")] = None,
    sensor: Annotated[Path | None, _SENSOR] = None,
    device_profile: Annotated[Path | None, _DEVICE_PROFILE] = None,
    force: Annotated[bool, _FORCE] = False,
    read_options: dict[str, Any] | None = None,
) -> None:
    """The offline reference: smoothed gyro bias with marginal sigma at every keyframe."""
    import dataclasses

    from compare.reference import with_sensor
    from smoother import SmootherParams
    from smoother import smooth as run_smooth

    _check_out(out, force, (log,))
    params = SmootherParams(device=_device_profile(device_profile))
    if keyframe_hz is not None:
        params = dataclasses.replace(params, keyframe_hz=keyframe_hz)
    params, extra = with_sensor(run_smooth, params, _sensor(sensor))
    rec = _read(log, read_options or {})
    ref = run_smooth(rec, params, progress=True, **extra)
    ref.write(out, overwrite=force)
    typer.echo(ref.describe())
    if params.device is not None:
        typer.echo(f"  gyro-matrix prior: device profile '{params.device.name}' ({params.device.n_logs} logs, "
                   f"{device_profile})")


@app.command(name="filter")
@_reads_log
def filter_(
    log: Annotated[Path, typer.Argument(help="Input log.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Output: .parquet, .csv or .mcap (sidecar).")],
    sensor: Annotated[Path | None, _SENSOR] = None,
    force: Annotated[bool, _FORCE] = False,
    read_options: dict[str, Any] | None = None,
) -> None:
    """Run the real-time EKF over a log and write its bias track."""
    from compare.reference import with_sensor
    from filter import FilterParams, run

    _check_out(out, force, (log,))
    params, extra = with_sensor(run, FilterParams(), _sensor(sensor))
    rec = _read(log, read_options or {})
    track = run(rec, params, **extra)
    track.write(out, overwrite=force)
    typer.echo(track.describe())


@app.command(name="compare")
@_reads_log
def compare_(
    log: Annotated[Path, typer.Argument(help="Input log (any format `gyroref info` reads).")],
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Output folder (default: <log>-compare).")] = None,
    peers: Annotated[bool, typer.Option("--peers", help="Also run VQF, offlineVQF and x-io Fusion.")] = False,
    estimator: Annotated[list[str] | None, typer.Option(
        "--estimator", help="Add a registered estimator by name (repeatable).")] = None,
    estimate: Annotated[list[Path] | None, typer.Option(
        "--estimate", help="Score a bias series from a file: .csv/.parquet/.mcap (repeatable).")] = None,
    estimate_topic: Annotated[str, typer.Option(
        "--estimate-topic", help="The Vector3Stamped bias topic of the --estimate .mcap files (sigma on "
                                 "<topic>/sigma when present).")] = "/gyroref/bias",
    reference: Annotated[str, typer.Option(help="'smoother' or 'none' (score against truth only).")] = "smoother",
    threshold: Annotated[float, typer.Option(callback=_positive, help="Convergence threshold, deg/s.")] = 0.1,
    sensor: Annotated[Path | None, _SENSOR] = None,
    device_profile: Annotated[Path | None, _DEVICE_PROFILE] = None,
    force: Annotated[bool, _FORCE] = False,
    read_options: dict[str, Any] | None = None,
) -> None:
    """Smooth, filter (and peers), score against the reference and truth; write metrics JSON/CSV and a plot."""
    from compare.commands import run_compare

    typer.echo(run_compare(log, out, peers=peers, estimators=estimator or [], files=estimate or [],
                           reference=reference, threshold_deg_s=threshold, force=force, sensor=_sensor(sensor),
                           read_options=read_options or {}, estimate_topic=estimate_topic,
                           device_profile=_device_profile(device_profile)))


_STUDY_HELP = "\n\n".join([
    "Every log x every estimator on Dask into one tidy parquet table, aggregated tables, figures, HTML.",
    "Resumable: rerun the same command after an interruption and finished logs are skipped.",
    "The reader flags (--gyro-unit, --gyro-topic, --layout generic ...) apply to every log of the folder or "
    "manifest. A manifest can give a log its own reader options in an 'options' entry, which win over the flags: "
    "in a JSON manifest an object, e.g. {\"path\": \"a.csv\", \"options\": {\"layout\": \"generic\", "
    "\"time_column\": \"t\", \"gyro_columns\": [\"gx\", \"gy\", \"gz\"], \"accel_columns\": [\"ax\", \"ay\", "
    "\"az\"]}}; in a CSV manifest the same object as JSON text in an 'options' column. The names are the "
    "flags' without '--', with '_' for '-' (gyro_unit, time_column).",
    "--device-profile FILE gives every log the smoother's device profile; a manifest's 'device_profile' column "
    "(a path, relative to the manifest) gives a log its own, which wins.",
])


@app.command(help=_STUDY_HELP)
@_reads_log
def study(
    source: Annotated[Path | None, typer.Argument(help="A folder of logs or a manifest (.csv/.tsv/.json).")] = None,
    example: Annotated[str | None, typer.Option("--example", help="Built-in study: 'paper-sim' or 'real'.")] = None,
    out: Annotated[Path | None, typer.Option("-o", "--out", help="Output folder (default: study-<name>).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Address of an existing Dask scheduler.")] = None,
    workers: Annotated[int, typer.Option(
        "--workers", callback=_at_least_one, help="LocalCluster process workers (ignored with --scheduler).")] = 2,
    estimator: Annotated[list[str] | None, typer.Option(
        "--estimator", help="Estimators to run (repeatable; default: ekf, device, vqf, offline_vqf, fusion).")] = None,
    reference: Annotated[str, typer.Option(help="'smoother' or 'none' (score against truth only).")] = "smoother",
    real_dir: Annotated[Path | None, typer.Option(
        "--real-dir", envvar="GYROREF_REAL_DIR",
        help="Real recordings for --example real (default <repo>/../shared/data/real).")] = None,
    duration: Annotated[float | None, typer.Option("--duration", callback=_positive,
                                                   help="Simulated log length, s (paper-sim).")] = None,
    retry_errors: Annotated[bool, typer.Option("--retry-errors", help="Rerun logs that failed before.")] = False,
    report: Annotated[bool, typer.Option("--report/--no-report", help="Write tables, figures, report.html.")] = True,
    sensor: Annotated[Path | None, _SENSOR] = None,
    device_profile: Annotated[Path | None, _DEVICE_PROFILE] = None,
    read_options: dict[str, Any] | None = None,
) -> None:
    """Every log x every estimator on Dask (the help text: :data:`_STUDY_HELP`)."""
    from compare.commands import run_study

    typer.echo(run_study(source, example=example, out=out, scheduler=scheduler, workers=workers,
                         estimators=estimator or [], reference=reference, real_dir=real_dir, duration_s=duration,
                         retry_errors=retry_errors, report=report, sensor=_sensor(sensor),
                         read_options=read_options or {}, device_profile=_device_profile(device_profile)))


@app.command(name="device-profile")
@_reads_log
def device_profile_(
    logs: Annotated[list[Path], typer.Argument(help="Two or more logs of one device (any format `gyroref info` "
                                                    "reads).")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Output profile: .toml or .json.")],
    name: Annotated[str, typer.Option("--name", help="The device's name in the profile (default: the first "
                                                     "log's device label).")] = "",
    sensor: Annotated[Path | None, _SENSOR] = None,
    force: Annotated[bool, _FORCE] = False,
    read_options: dict[str, Any] | None = None,
) -> None:
    """Estimate a device profile (gyro scale and misalignment, with 1σ) once from several logs of one device;
    `smooth`, `compare` and `study` reuse it with --device-profile. A log that cannot be read or smoothed is
    reported and skipped."""
    from compare.commands import run_device_profile

    typer.echo(run_device_profile(logs, out, name=name, force=force, sensor=_sensor(sensor),
                                  read_options=read_options or {}))


# --- main: one line per problem ---------------------------------------------------------------------------

try:  # typer >= 0.2x vendors click
    from typer._click.exceptions import ClickException, NoArgsIsHelpError, UsageError
    from typer._click.utils import PacifyFlushWrapper
except ImportError:  # pragma: no cover - older typer uses click itself
    from click.exceptions import ClickException, NoArgsIsHelpError, UsageError  # type: ignore[assignment]
    from click.utils import PacifyFlushWrapper  # type: ignore[no-redef]


def _known_errors() -> tuple[type[BaseException], ...]:
    from compare.errors import CompareError
    from filter.errors import FilterError
    from imu.errors import ImuError
    from smoother.errors import SmootherError

    return (ImuError, SmootherError, FilterError, CompareError)


_OPT = "|".join(_READ_OPTIONS)
_LIB_OPTION = re.compile(rf"\b({_OPT})=(?:'([^']*)'|\"([^\"]*)\"|\[([^\]]*)\])?")


def cli_words(msg: str) -> str:
    """A library message as the CLI user reads it: one line, reader options named as the CLI flags."""
    msg = " ".join(str(msg).split())
    msg = msg.replace("overwrite=True (CLI: --force)", "--force")
    msg = msg.replace("repair=True", "--repair").replace("repair=False", "--no-repair")
    msg = msg.replace("check_units=False", "--no-check-units")
    # imu.io.sidecar's hint for a bias file's topic
    msg = re.sub(r"\btopic=(\S*) \(CLI: (--estimate-topic)\)", lambda m: f"{m[2]} {m[1]}".rstrip(), msg)

    def flag(m: re.Match[str]) -> str:
        name, q1, q2, lst = m.groups()
        value = q1 if q1 is not None else q2 if q2 is not None else None
        if lst is not None:
            value = ",".join(x.strip().strip("'\"") for x in lst.split(","))
        return _READ_OPTIONS[name][0] + (f" {value}" if value else "")

    return _LIB_OPTION.sub(flag, msg)


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    print(f"gyroref: warning: {cli_words(str(message))}", file=sys.stderr)


@contextmanager
def _manners() -> Iterator[None]:
    """Warnings as one ``gyroref: warning:`` line (restored afterwards; Dask's loggers: see compare.study)."""
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        yield


def _usage(err: UsageError) -> int:
    ctx = err.ctx
    path = ctx.command_path if ctx is not None and ctx.command_path else "gyroref"
    if not path.startswith("gyroref"):
        path = "gyroref" + path[path.find(" "):] if " " in path else "gyroref"
    msg = " ".join(err.format_message().split())
    msg = re.sub(r" \(Possible options: (.+)\)$", lambda m: f". Did you mean {' or '.join(m[1].split(', '))}?", msg)
    print(f"gyroref: error: {msg}", file=sys.stderr)
    print(f"hint: '{path} --help' lists the {'commands' if path == 'gyroref' else 'options'}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Console entry point: run the app; return its exit code (0 ok, 1 error, 2 usage, 130 interrupted, 141
    stdout closed early, as by ``| head``: quietly).

    Known errors and usage mistakes become one line on stderr (plus a hint for usage), never a traceback.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    _fixed_mmap_threshold()
    try:
        return _main(args)
    except BrokenPipeError:
        return _closed_stdout()
    except SystemExit:
        if _stdout_gone():
            return _closed_stdout()
        raise


#: glibc's M_MMAP_THRESHOLD (malloc.h) and the value the CLI fixes it at: its default, 128 KiB.
_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES = -3, 128 * 1024


def _fixed_mmap_threshold() -> None:
    """On glibc, keep every allocation of 128 KiB or more in its own mapping, returned to the system when freed.

    glibc's default threshold is dynamic: each freed mapping raises it to that block's size, so the next blocks
    of the size come from the heap, whose freed holes the process keeps. Reading an hour's MCAP frees and
    allocates hundreds of such blocks (per-chunk pieces, then the joined streams): ``gyroref smooth`` on an hour
    of 200 Hz IMU peaked at 585 MB with the dynamic threshold, 515 MB with it fixed (the same output). A user's
    own ``MALLOC_MMAP_THRESHOLD_`` wins; elsewhere than glibc nothing is done."""
    import ctypes
    import os

    if not sys.platform.startswith("linux") or "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)


def _stdout_gone() -> bool:
    """Whether a ``SystemExit`` was click's or rich's answer to EPIPE (click wraps the streams in a
    ``PacifyFlushWrapper``, rich points stdout at /dev/null; both then exit 1)."""
    import os

    if isinstance(sys.stdout, PacifyFlushWrapper):
        return True
    try:
        return os.path.samestat(os.fstat(sys.stdout.fileno()), os.stat(os.devnull))
    except (OSError, ValueError, AttributeError):  # a captured stdout has no descriptor
        return False


def _closed_stdout() -> int:
    """``gyroref ... | head``: the reader went away. Exit quietly with 141 (128 + SIGPIPE, as a shell reports
    a process killed by it), and point stdout at /dev/null so the interpreter's last flush cannot complain."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.__stdout__.fileno() if sys.__stdout__ is not None else 1)
    except (OSError, ValueError):  # stdout without a file descriptor (captured in tests)
        pass
    return 141


@contextmanager
def _sigint() -> Iterator[None]:
    """Ctrl-C raises ``KeyboardInterrupt`` as usual and also sets :data:`imu.atomic.INTERRUPTED`, so that no output
    is committed and the exit code is 130 even where a library swallowed the exception (main thread only)."""
    import signal
    import threading

    from imu.atomic import INTERRUPTED

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        INTERRUPTED.set()
        raise KeyboardInterrupt

    INTERRUPTED.clear()
    old = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _close_bars() -> None:
    """Close the progress bars an error or Ctrl-C left open, so that the message starts on its own line."""
    tq = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tq, "tqdm", None), "_instances", None) or []):
        try:
            bar.close()
        except Exception:  # a bar that cannot redraw must not hide the message
            pass


def _main(args: list[str]) -> int:
    from imu.atomic import INTERRUPTED

    code = 0
    with _manners(), _sigint():
        try:
            if not args:
                typer.echo(typer.main.get_command(app).get_help(typer.Context(typer.main.get_command(app),
                                                                              info_name="gyroref")))
                return 0
            rv = app(args=args, standalone_mode=False, prog_name="gyroref")
            code = 130 if INTERRUPTED.is_set() else rv if isinstance(rv, int) else 0
        except KeyboardInterrupt:
            _close_bars()
            code = 130
        except NoArgsIsHelpError as err:
            if err.ctx is not None:
                typer.echo(err.ctx.get_help())
            return 0
        except UsageError as err:
            return _usage(err)
        except _known_errors() as err:
            _close_bars()
            print(f"gyroref: error: {cli_words(str(err))}", file=sys.stderr)
            return 1
        except typer.Abort:
            _close_bars()
            if not INTERRUPTED.is_set():
                print("gyroref: aborted", file=sys.stderr)
                return 1
            code = 130
        except ClickException as err:
            print(f"gyroref: error: {cli_words(err.format_message())}", file=sys.stderr)
            return 1
        except FileNotFoundError as err:
            print(f"gyroref: error: {err.filename or err}: no such file", file=sys.stderr)
            return 1
        except PermissionError as err:
            print(f"gyroref: error: {err.filename or err}: permission denied; choose another path", file=sys.stderr)
            return 1
    if code == 130:
        _close_bars()
        resume = "; rerun the same command to resume (finished logs are kept)" if "study" in args else ""
        print(f"gyroref: interrupted{resume}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
