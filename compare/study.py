"""Studies: every log × every estimator on Dask distributed, into one tidy table — resumable.

A study is a list of :class:`LogSpec` (files/folders, or simulator specs ``sim:<scenario>:seed=<n>``) and
:class:`StudyParams`. :func:`run_study` submits one task per log to a Dask cluster (a ``LocalCluster`` of
process workers by default, or an existing scheduler by address), and as each task finishes writes its rows
atomically to ``<outdir>/parts/<key>.parquet`` (and the error curves to ``<key>.curves.parquet``). The key of a
log is a hash of its content (file bytes; folder: every file's path and bytes; sim spec: the spec and the
simulator's source), of its path and name (two identical copies are two logs, two rows sets), and of the
study parameters and gyroref's own source code (every ``.py`` of ``imu``, ``smoother``, ``filter``,
``compare``: a changed default or a fixed bug is a different result), so a rerun — also after Ctrl-C —
skips finished logs and recomputes only what changed. A failing log becomes one error row (status 'error',
its message) and the study goes on; rerun with ``retry_errors=True`` to try failed logs again. At the end
every part is combined into ``<outdir>/results.parquet`` and ``<outdir>/curves.parquet``.

Tidy table columns (:data:`RESULT_COLUMNS`): ``key, log, source, device, mode, environment, duration_s`` +
the comparison table's columns (``estimator, target, status, message, axis``, metrics in rad/s and s, each
axis's ``resolution_rad_s``, ``judged_at_rad_s`` and ``verdict`` — '' on rows that are no score — and
``run_time_s``) + ``log_time_s`` (wall time of the whole log's task) + ``repairs`` (what the reader repaired
in this log, ``"; "``-joined; empty for none).

Reader options (:attr:`LogSpec.options`, e.g. ``gyro_unit``, ``gyro_topic``, the generic CSV layout) come per
log from a manifest's ``options`` (:func:`read_manifest`) and for every file log of the study from
:func:`with_reader_options` (the CLI's reader flags); a log's own win. They are part of its key.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import time
import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from compare.comparison import TABLE_COLUMNS, CompareParams, compare_log, describe_error
from compare.errors import CompareError
from compare.estimators import DEFAULT_ESTIMATORS, get_estimator
from imu.atomic import atomic_write, check_writable
from imu.jsonio import dumps
from imu.recording import Recording

LABEL_COLUMNS = ("key", "log", "source", "device", "mode", "environment", "duration_s")
RESULT_COLUMNS = (*LABEL_COLUMNS, *[c for c in TABLE_COLUMNS if c != "log"], "log_time_s", "repairs")
CURVE_COLUMNS = ("key", "log", "device", "mode", "environment", "estimator", "target", "t_s",
                 "err_x", "err_y", "err_z")

#: File suffixes a study folder scan takes as logs (sub-folders are taken as folder-format logs).
LOG_SUFFIXES = (".mcap", ".bag", ".hdf5", ".h5", ".zip", ".csv")
SIM_PREFIX = "sim:"


@dataclass(frozen=True)
class LogSpec:
    """One log of a study.

    ``source``: a path (file or folder any reader of :func:`imu.read` knows) or a simulator spec
    ``sim:<scenario>:seed=<n>[:duration=<s>]``. ``name`` (default: derived from the source), ``device``,
    ``mode``, ``environment``: labels; empty ones are filled from the log's metadata. ``options``: keyword
    options for the reader (:func:`imu.read`, e.g. ``(("gyro_unit", "deg/s"),)``; list values as tuples),
    sorted by name; not used by simulator specs. ``device_profile``: a device profile file (``.toml``/``.json``,
    :class:`smoother.device.DeviceProfile`) for this log's smoother, or '' (the study's); its content is part of
    the log's key.
    """

    source: str
    name: str = ""
    device: str = ""
    mode: str = ""
    environment: str = ""
    options: tuple[tuple[str, Any], ...] = ()
    device_profile: str = ""

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        if self.is_sim:
            return self.source[len(SIM_PREFIX):]
        return Path(self.source).name

    @property
    def is_sim(self) -> bool:
        return self.source.startswith(SIM_PREFIX)

    def sim_args(self) -> dict[str, Any]:
        """Parse ``sim:<scenario>[:seed=<n>][:duration=<s>][:rate=<hz>]``."""
        parts = self.source[len(SIM_PREFIX):].split(":")
        args: dict[str, Any] = {"name": parts[0], "seed": 0}
        for p in parts[1:]:
            k, _, v = p.partition("=")
            if k == "seed":
                args["seed"] = int(v)
            elif k in ("duration", "rate"):
                args[f"{k}_s" if k == "duration" else "rate_hz"] = float(v)
            else:
                raise CompareError(f"log spec '{self.source}': unknown option '{p}' "
                                   "(use seed=<int>, duration=<s>, rate=<hz>)")
        return args


def load_log(spec: LogSpec) -> Recording:
    """Read or simulate the log of ``spec``."""
    if spec.is_sim:
        from imu.sim import simulate_scenario

        return simulate_scenario(**spec.sim_args())
    import imu

    return imu.read(spec.source, **{k: list(v) if isinstance(v, tuple) else v for k, v in spec.options})


def with_device_profile(params: CompareParams, spec: LogSpec) -> CompareParams:
    """``params`` with the smoother's device profile of ``spec`` (its ``device_profile`` file) when it has one."""
    if not spec.device_profile:
        return params
    from smoother import SmootherParams
    from smoother.device import DeviceProfile

    base = params.smoother if params.smoother is not None else SmootherParams()
    prof = DeviceProfile.load(spec.device_profile)
    return dataclasses.replace(params, smoother=dataclasses.replace(base, device=prof))


def reader_options(options: Any, where: str) -> tuple[tuple[str, Any], ...]:
    """``options`` (a mapping of reader option -> str, number, bool or list of str) as :attr:`LogSpec.options`;
    :class:`CompareError` naming ``where`` for anything else."""
    if not isinstance(options, dict) or not all(isinstance(k, str) and k for k in options):
        raise CompareError(f"{where}: reader options must be an object of name: value, e.g. "
                           f'{{"gyro_unit": "deg/s"}}; got {options!r}')
    out = []
    for k, v in sorted(options.items()):
        if isinstance(v, list) and all(isinstance(x, str) for x in v):
            v = tuple(v)
        elif not isinstance(v, str | int | float | bool) and v is not None:
            raise CompareError(f"{where}: reader option {k!r} must be a string, number, boolean or list of "
                               f"strings; got {v!r}")
        out.append((k, v))
    return tuple(out)


def with_reader_options(specs: Sequence[LogSpec], options: dict[str, Any]) -> list[LogSpec]:
    """``specs`` with the reader ``options`` given for the whole study (the CLI's reader flags) added to every
    file log; a log's own options (a manifest's ``options``) win over them. Simulator specs are left as they
    are; :class:`CompareError` when options are given and no log is a file (they would be ignored)."""
    if not options:
        return list(specs)
    if all(s.is_sim for s in specs):
        raise CompareError(f"reader options ({', '.join(k + '=' for k in sorted(options))}) given, but every log "
                           "of the study is simulated; they apply to files only")
    common = dict(reader_options(options, "study reader options"))
    return [s if s.is_sim else dataclasses.replace(s, options=tuple(sorted({**common, **dict(s.options)}.items())))
            for s in specs]


def _hash_path(h: Any, p: Path) -> None:
    if p.is_dir():
        for f in sorted(x for x in p.rglob("*") if x.is_file()):
            h.update(str(f.relative_to(p)).encode())
            _hash_file(h, f)
    else:
        _hash_file(h, p)


def _hash_file(h: Any, f: Path) -> None:
    with f.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)


def _code_hash() -> str:
    """sha256 of gyroref's source (the ``.py`` files of imu, smoother, filter, compare), cached per process."""
    global _CODE_HASH
    if _CODE_HASH is None:
        import compare
        import filter as filt
        import imu
        import smoother

        h = hashlib.sha256()
        for pkg in (imu, smoother, filt, compare):
            root = Path(str(pkg.__file__)).parent
            for f in sorted(root.rglob("*.py")):
                h.update(str(f.relative_to(root.parent)).encode())
                h.update(f.read_bytes())
        _CODE_HASH = h.hexdigest()
    return _CODE_HASH


_CODE_HASH: str | None = None


def _sim_code_hash() -> str:
    import imu.sim

    h = hashlib.sha256()
    for f in sorted(Path(imu.sim.__file__).parent.rglob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()


def content_hash(spec: LogSpec) -> str:
    """sha256 of the log's content (see the module docstring); :class:`CompareError` for a missing path."""
    h = hashlib.sha256()
    if spec.is_sim:
        h.update(spec.source.encode())
        h.update(_sim_code_hash().encode())
    else:
        p = Path(spec.source)
        if not p.exists():
            raise CompareError(f"study log {p}: no such file or folder")
        _hash_path(h, p)
    h.update(repr(spec.options).encode())
    if spec.device_profile:
        try:
            h.update(Path(spec.device_profile).read_bytes())
        except OSError as err:
            raise CompareError(f"study log {spec.label}: device profile {spec.device_profile}: cannot read it "
                               f"({err.strerror})") from None
    return h.hexdigest()


@dataclass(frozen=True)
class StudyParams:
    """What a study runs on every log: ``estimators`` (registered names, see
    :func:`compare.estimators.estimator_names`) and ``compare`` (reference, smoother and metric settings)."""

    estimators: tuple[str, ...] = DEFAULT_ESTIMATORS
    compare: CompareParams = field(default_factory=CompareParams)

    def fingerprint(self) -> str:
        """Stable text of every setting and of the code that applies them (part of each log's key)."""
        from importlib.metadata import version

        try:
            v = version("gyroref")
        except Exception:  # not installed (running from a source tree)
            v = "unknown"
        return json.dumps({"gyroref": v, "code": _code_hash(), "params": repr(self)}, sort_keys=True)


def job_key(content: str, params: StudyParams, where: str = "") -> str:
    """The resumability key of one log: hash of its content hash, ``where`` (its path and name: see
    :func:`log_key`) and the parameters' fingerprint."""
    return hashlib.sha256((content + "\n" + where + "\n" + params.fingerprint()).encode()).hexdigest()[:24]


def log_key(spec: LogSpec, params: StudyParams) -> str:
    """The key of ``spec`` in a study: per path and name, so identical copies are kept apart."""
    return job_key(content_hash(spec), params, f"{spec.source}\n{spec.label}")


@dataclass(frozen=True, eq=False)
class JobResult:
    """What one log's task returns: ``rows`` (tidy, :data:`RESULT_COLUMNS`), ``curves``
    (:data:`CURVE_COLUMNS`), ``status`` ('ok' | 'error'), ``message``, wall ``seconds``."""

    key: str
    status: str
    message: str
    rows: pd.DataFrame
    curves: pd.DataFrame
    seconds: float


def error_rows(key: str, spec: LogSpec, message: str, seconds: float = float("nan")) -> pd.DataFrame:
    """The one row that stands for a log that failed."""
    row: dict[str, Any] = dict.fromkeys(RESULT_COLUMNS)
    row.update({"key": key, "log": spec.label, "source": spec.source, "device": spec.device,
                "mode": spec.mode, "environment": spec.environment, "estimator": "", "target": "",
                "status": "error", "message": message, "axis": "", "log_time_s": seconds})
    return normalise(pd.DataFrame([row]))


def normalise(df: pd.DataFrame) -> pd.DataFrame:
    """Fixed columns and dtypes of the tidy table (so parts concatenate and parquet stays typed)."""
    df = df.reindex(columns=list(RESULT_COLUMNS))
    text = ("key", "log", "source", "device", "mode", "environment", "estimator", "target", "status",
            "message", "axis", "verdict", "repairs")
    for c in text:
        df[c] = df[c].astype(object).fillna("").astype(str)
    df["converged"] = df["converged"].astype("boolean")
    df["n_epochs"] = pd.to_numeric(df["n_epochs"]).astype("Int64")
    for c in RESULT_COLUMNS:
        if c not in text and c not in ("converged", "n_epochs"):
            df[c] = pd.to_numeric(df[c]).astype(float)
    return df


def run_job(spec: LogSpec, params: StudyParams, key: str) -> JobResult:
    """Run one log of a study (in a worker): read/simulate, compare, tidy rows. Never raises: any failure
    becomes an error row."""
    t = time.perf_counter()
    try:
        with warnings.catch_warnings():  # (in a worker) repairs go to the 'repairs' column, not the terminal
            warnings.simplefilter("ignore")
            rec = load_log(spec)
            ests = [get_estimator(n) for n in params.estimators]
            cmp = compare_log(rec, ests, with_device_profile(params.compare, spec), log=spec.label)
    except Exception as err:  # a bad log must not stop the study
        msg = describe_error(err)
        return JobResult(key, "error", msg, error_rows(key, spec, msg, time.perf_counter() - t),
                         pd.DataFrame(columns=list(CURVE_COLUMNS)), time.perf_counter() - t)
    labels = {"key": key, "log": spec.label, "source": spec.source,
              "device": spec.device or rec.meta.device, "mode": spec.mode or rec.meta.carry_mode,
              "environment": spec.environment or rec.meta.environment, "duration_s": rec.duration_s}
    rows = cmp.table.drop(columns=["log"])
    for i, (k, v) in enumerate(labels.items()):
        rows.insert(i, k, v)
    seconds = time.perf_counter() - t
    rows["log_time_s"] = seconds
    rows["repairs"] = "; ".join(rec.repairs)
    if cmp.reference_message:  # the reference's trouble is recorded on every row of this log
        rows["message"] = [m if m else f"note: {cmp.reference_message}" for m in rows["message"]]
    curves = [s.curve.assign(estimator=s.estimator, target=s.target) for s in cmp.scores if len(s.curve)]
    cdf = pd.concat(curves, ignore_index=True) if curves else pd.DataFrame(columns=list(CURVE_COLUMNS))
    for k in ("key", "log", "device", "mode", "environment"):
        cdf[k] = labels[k]
    return JobResult(key, "ok", "", normalise(rows), cdf.reindex(columns=list(CURVE_COLUMNS)), seconds)


@dataclass(frozen=True, eq=False)
class StudyResult:
    """The outcome of :func:`run_study`: ``table`` (tidy, all logs, including earlier runs), ``curves``,
    counts of logs run / skipped (already done) / failed, and the written paths."""

    outdir: Path
    table: pd.DataFrame
    curves: pd.DataFrame
    n_logs: int
    n_run: int
    n_skipped: int
    n_errors: int
    wall_s: float
    paths: tuple[Path, ...] = field(default=())

    @property
    def n_repaired(self) -> int:
        """Number of logs read with repairs (their rows carry them in the ``repairs`` column)."""
        if self.table.empty:
            return 0
        return int(self.table.groupby("key")["repairs"].agg(lambda s: bool((s != "").any())).sum())

    def describe(self) -> str:
        text = (f"study {self.outdir}: {self.n_logs} logs ({self.n_run} run, {self.n_skipped} already done, "
                f"{self.n_errors} failed) in {self.wall_s:.1f} s; table: {self.outdir / 'results.parquet'}")
        if self.n_repaired:
            text += (f"\nnote: {self.n_repaired} of {self.n_logs} logs were read with repairs (see the 'repairs' "
                     "column); their results stand on repaired data")
        return text


def parts_dir(outdir: Path) -> Path:
    return outdir / "parts"


def done_keys(outdir: Path, include_errors: bool = True) -> set[str]:
    """Keys of logs with a finished part in ``outdir`` (error parts too unless ``include_errors`` is False)."""
    d = parts_dir(outdir)
    if not d.exists():
        return set()
    keys = set()
    for p in d.glob("*.parquet"):
        if p.name.endswith(".curves.parquet"):
            continue
        if not include_errors:
            st = pd.read_parquet(p, columns=["status"])["status"]
            if len(st) and (st == "error").all():
                continue
        keys.add(p.stem)
    return keys


def write_part(outdir: Path, res: JobResult) -> None:
    """Store one finished log atomically (curves first, so a present rows-part means a complete log)."""
    d = parts_dir(outdir)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write(d / f"{res.key}.curves.parquet", lambda p: res.curves.to_parquet(p, index=False), True)
    atomic_write(d / f"{res.key}.parquet", lambda p: res.rows.to_parquet(p, index=False), True)


def collect(outdir: Path, keys: Iterable[str] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """All stored parts (or those of ``keys``) as (table, curves)."""
    d = parts_dir(outdir)
    want = None if keys is None else set(keys)
    rows, curves = [], []
    for p in sorted(d.glob("*.parquet")) if d.exists() else []:
        if p.name.endswith(".curves.parquet"):
            continue
        if want is not None and p.stem not in want:
            continue
        rows.append(pd.read_parquet(p))
        c = d / f"{p.stem}.curves.parquet"
        if c.exists():
            curves.append(pd.read_parquet(c))
    table = normalise(pd.concat(rows, ignore_index=True)) if rows else normalise(pd.DataFrame())
    curves = [c for c in curves if len(c)]
    cdf = pd.concat(curves, ignore_index=True) if curves else pd.DataFrame(columns=list(CURVE_COLUMNS))
    return table, cdf


STUDY_MARKER = "study.json"


def _check_outdir(outdir: Path) -> None:
    """A study folder is ours (has the marker) or empty/new: never mix a study into someone's folder; and it
    can be written (checked before any work)."""
    if outdir.exists() and not outdir.is_dir():
        raise CompareError(f"study output {outdir} exists and is a file; -o takes a folder")
    check_writable(outdir / STUDY_MARKER, True)
    if outdir.exists() and any(outdir.iterdir()) and not (outdir / STUDY_MARKER).exists():
        raise CompareError(f"study output folder {outdir} exists, is not empty and is not a gyroref study "
                           f"(no {STUDY_MARKER}); choose another -o folder")


def run_study(specs: Sequence[LogSpec], outdir: str | Path, params: StudyParams = StudyParams(), *,
              scheduler: str | None = None, workers: int = 2, progress: bool = True,
              retry_errors: bool = False, client: Any = None) -> StudyResult:
    """Run every log in ``specs`` × every estimator on Dask; resumable (see the module docstring).

    ``scheduler``: address of an existing Dask scheduler; otherwise a ``LocalCluster`` of ``workers`` process
    workers (one thread each) is started and closed. ``client``: an existing ``distributed.Client`` to use.
    """
    t_start = time.perf_counter()
    out = Path(outdir)
    _check_outdir(out)
    if not specs:
        raise CompareError("the study has no logs (empty folder or manifest?)")
    labels = [s.label for s in specs]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise CompareError(f"study logs must have unique names; repeated: {dup} (give 'name' in the manifest)")
    for n in params.estimators:
        get_estimator(n)  # unknown names fail here, before any work
    out.mkdir(parents=True, exist_ok=True)
    marker = {"params": params.fingerprint(), "logs": [dataclasses.asdict(s) for s in specs]}
    text = dumps(marker)

    def write_marker(p: Path) -> None:
        p.write_text(text, encoding="utf-8")

    atomic_write(out / STUDY_MARKER, write_marker, True)

    keys: dict[str, str] = {}
    pre_errors: list[JobResult] = []
    for s in specs:
        try:
            keys[s.label] = log_key(s, params)
        except Exception as err:  # e.g. a missing file: an error row keyed by its name
            k = "missing-" + hashlib.sha256(s.source.encode()).hexdigest()[:16]
            keys[s.label] = k
            pre_errors.append(JobResult(k, "error", str(err), error_rows(k, s, str(err)),
                                        pd.DataFrame(columns=list(CURVE_COLUMNS)), 0.0))
    for r in pre_errors:
        write_part(out, r)
    pre = {r.key for r in pre_errors}
    done = done_keys(out, include_errors=not retry_errors)
    todo = [s for s in specs if keys[s.label] not in done and keys[s.label] not in pre]
    if todo:
        with _quiet("distributed", "tornado", "bokeh"):  # Dask's chatter stays out of the terminal
            _run_on_dask(todo, keys, params, out, scheduler, workers, progress, client)
    table, curves = collect(out, keys.values())
    paths = _write_combined(out, table, curves)
    n_err_total = failed_logs(table)
    return StudyResult(out, table, curves, len(specs), len(todo), len(specs) - len(todo) - len(pre_errors),
                       n_err_total, time.perf_counter() - t_start, paths)


def failed_logs(table: pd.DataFrame) -> int:
    """Number of logs whose only row is an error row."""
    if table.empty:
        return 0
    return int(table.groupby("key")["status"].agg(lambda s: bool((s == "error").all())).sum())


def _run_on_dask(todo: Sequence[LogSpec], keys: dict[str, str], params: StudyParams, out: Path,
                 scheduler: str | None, workers: int, progress: bool, client: Any) -> int:
    from distributed import Client, LocalCluster, as_completed
    from tqdm.auto import tqdm

    own_cluster = None
    if client is None:
        if scheduler:
            try:
                client = Client(scheduler, timeout="20s")
            except OSError as err:  # (TimeoutError included) one line, not Dask's traceback
                raise CompareError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler there "
                                   f"({' '.join(str(err).split())[:200]}); check the address or omit --scheduler"
                                   ) from None
        else:
            if workers < 1:
                raise CompareError(f"--workers must be >= 1, got {workers}")
            with warnings.catch_warnings():  # "port in use" and friends stay out of the terminal
                warnings.simplefilter("ignore")
                own_cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(own_cluster)
        own_client = True
    else:
        own_client = False
    n_err = 0
    try:
        futs = {client.submit(run_job, s, params, keys[s.label], key=f"gyroref-{keys[s.label]}", pure=False): s
                for s in todo}
        bar = tqdm(total=len(futs), desc="study", unit="log", disable=not progress)
        for fut in as_completed(futs):
            spec = futs[fut]
            try:
                res = fut.result()
            except Exception as err:  # worker died (e.g. a crash in native code): an error row
                msg = f"{type(err).__name__}: {err}"
                res = JobResult(keys[spec.label], "error", msg, error_rows(keys[spec.label], spec, msg),
                                pd.DataFrame(columns=list(CURVE_COLUMNS)), float("nan"))
            write_part(out, res)
            n_err += res.status == "error"
            bar.set_postfix_str(f"{spec.label}: {res.status}", refresh=False)
            bar.update(1)
        bar.close()
    finally:
        with warnings.catch_warnings():  # no "killing workers" on the way out
            warnings.simplefilter("ignore")
            if own_client:
                client.close()
            if own_cluster is not None:
                own_cluster.close()
    return n_err


@contextlib.contextmanager
def _quiet(*names: str) -> Iterator[None]:
    """Loggers ``names`` at ERROR for the duration (Dask's shutdown chatter), restored afterwards."""
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    try:
        yield
    finally:
        for lg, lv in zip(loggers, levels):
            lg.setLevel(lv)


def _write_combined(out: Path, table: pd.DataFrame, curves: pd.DataFrame) -> tuple[Path, ...]:
    p1 = atomic_write(out / "results.parquet", lambda p: table.to_parquet(p, index=False), True)
    p2 = atomic_write(out / "curves.parquet", lambda p: curves.to_parquet(p, index=False), True)
    return (p1, p2)


# --- where the logs come from -----------------------------------------------------------------------------

def scan_folder(folder: str | Path) -> list[LogSpec]:
    """Logs directly inside ``folder``: files with :data:`LOG_SUFFIXES` and sub-folders (a folder format:
    tyrex sequence, rosbag2, EuRoC, Sensor Logger). Hidden entries and study outputs are skipped."""
    d = Path(folder)
    if not d.is_dir():
        raise CompareError(f"{d}: not a folder of logs")
    specs = []
    for p in sorted(d.iterdir()):
        if p.name.startswith(".") or (p.is_dir() and (p / STUDY_MARKER).exists()):
            continue
        if p.is_dir() or p.suffix.lower() in LOG_SUFFIXES:
            specs.append(LogSpec(str(p)))
    return specs


def read_manifest(path: str | Path) -> list[LogSpec]:
    """A manifest: CSV/TSV with a ``path`` (relative to the manifest's folder, or absolute) or ``source``
    (e.g. a ``sim:`` spec) column and optional ``name, device, mode, environment, options, device_profile``; or
    JSON: a list of objects with the same keys. ``options``: the log's reader options (:attr:`LogSpec.options`),
    in JSON an object (``"options": {"gyro_unit": "deg/s", "gyro_columns": ["gx", "gy", "gz"]}``), in a CSV cell
    the same object as JSON text (empty: none). ``device_profile``: the log's device profile file
    (:attr:`LogSpec.device_profile`; relative to the manifest's folder, or absolute)."""
    p = Path(path)
    if not p.exists():
        raise CompareError(f"manifest {p}: no such file")
    if p.suffix.lower() == ".json":
        try:
            items = json.loads(p.read_text())
        except json.JSONDecodeError as err:
            raise CompareError(f"manifest {p}: invalid JSON at line {err.lineno}, column {err.colno}: {err.msg}"
                               ) from None
        except UnicodeDecodeError as err:
            raise CompareError(f"manifest {p}: not UTF-8 text ({err.reason} at byte {err.start})") from None
        if not isinstance(items, list):
            raise CompareError(f"manifest {p}: expected a JSON list of objects")
        df = pd.DataFrame(items)
    elif p.suffix.lower() in (".csv", ".tsv"):
        try:
            df = pd.read_csv(p, sep="\t" if p.suffix.lower() == ".tsv" else ",", dtype=str, keep_default_na=False)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
            raise CompareError(f"manifest {p}: cannot parse: {' '.join(str(err).split())}") from None
    else:
        raise CompareError(f"manifest {p}: unknown type '{p.suffix}' (use .csv, .tsv or .json)")
    if "path" not in df.columns and "source" not in df.columns:
        raise CompareError(f"manifest {p}: needs a 'path' or 'source' column; it has {list(df.columns)}")
    specs = []
    for i, r in df.fillna("").iterrows():
        src = str(r.get("source", "") or "")
        if not src:
            q = Path(str(r.get("path", "")))
            if not str(q):
                raise CompareError(f"manifest {p}: row {i} has neither path nor source")
            src = str(q if q.is_absolute() else (p.parent / q))
        specs.append(LogSpec(src, name=str(r.get("name", "") or ""), device=str(r.get("device", "") or ""),
                             mode=str(r.get("mode", "") or ""), environment=str(r.get("environment", "") or ""),
                             options=_manifest_options(r.get("options", ""), f"manifest {p}: row {i}"),
                             device_profile=_manifest_profile(r.get("device_profile", ""), p)))
    return specs


def _manifest_profile(cell: Any, manifest: Path) -> str:
    """A manifest's ``device_profile`` entry (a path, relative to the manifest's folder or absolute; '' none),
    checked now: a bad file stops the study before any work (:class:`smoother.errors.SmootherError` naming the
    file and the key)."""
    text = str(cell or "").strip()
    if not text:
        return ""
    from smoother.device import DeviceProfile

    q = Path(text)
    path = q if q.is_absolute() else manifest.parent / q
    DeviceProfile.load(path)
    return str(path)


def _manifest_options(cell: Any, where: str) -> tuple[tuple[str, Any], ...]:
    """A manifest's ``options`` entry (JSON object, or its JSON text in a CSV cell) as :attr:`LogSpec.options`."""
    if isinstance(cell, str):
        if not cell.strip():
            return ()
        try:
            cell = json.loads(cell)
        except json.JSONDecodeError as err:
            raise CompareError(f"{where}: 'options' is not a JSON object ({err.msg} at column {err.colno}): "
                               f"{cell!r}; write e.g. {{\"gyro_unit\": \"deg/s\"}}") from None
    return reader_options(cell, f"{where} 'options'")
