"""`gyroref` answers mistakes, interrupts and careless outputs in one line (issue 18 items 2-3), in-process
via ``compare.cli.main``; a subprocess only for the real Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from io_helpers import imu_floats, raw_mcap, walk_arrays

from compare.cli import cli_words, main
from imu.io import _ros2 as r2
from imu.io import write_mcap
from imu.sim import simulate_scenario


def _run(capsys, *args):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _strict(text: str):
    def no_constant(c):
        raise AssertionError(f"not strict JSON: {c}")

    return json.loads(text, parse_constant=no_constant)


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("manners") / "walk.mcap"
    write_mcap(simulate_scenario("handheld-indoor", seed=5, duration_s=30.0), p)
    return p


# --- manners -----------------------------------------------------------------------------------------------
def test_version_and_bare_help(capsys):
    from importlib.metadata import version

    rc, out, err = _run(capsys, "--version")
    assert rc == 0 and out == f"gyroref {version('gyroref')}\n" and err == ""
    rc, out, err = _run(capsys)
    assert rc == 0 and err == ""
    assert "Usage: gyroref" in out and all(c in out for c in ("info", "smooth", "compare", "study"))


@pytest.mark.parametrize(("args", "message", "hint"), [
    (["comapre", "x.mcap"], "No such command 'comapre'. Did you mean 'compare'?", "'gyroref --help'"),
    (["compare", "x.mcap", "--forse"], "No such option: --forse. Did you mean --force?", "'gyroref compare --help'"),
    (["smooth"], "Missing argument 'log'.", "'gyroref smooth --help'"),
    (["simulate", "--rate", "0", "-o", "x.mcap"], "Invalid value for '--rate': must be > 0, got 0",
     "'gyroref simulate --help'"),
    (["study", "--example", "paper-sim", "--workers", "0"], "Invalid value for '--workers': must be >= 1, got 0",
     "'gyroref study --help'"),
    (["compare", "x.mcap", "--threshold", "abc"],
     "Invalid value for '--threshold': Input should be a valid number, unable to parse string as a number",
     "'gyroref compare --help'"),
])
def test_usage_mistakes_are_two_lines_with_a_hint(capsys, args, message, hint):
    rc, out, err = _run(capsys, *args)
    assert rc == 2 and out == ""
    assert err.splitlines() == [f"gyroref: error: {message}", f"hint: {hint} lists the "
                                f"{'commands' if hint == repr('gyroref --help') else 'options'}"]


def test_library_option_names_become_cli_flags():
    assert cli_words("x: pass gyro_unit='deg/s' (or check_units=False)") == \
        "x: pass --gyro-unit deg/s (or --no-check-units)"
    assert cli_words("several gyro topics: /a, /b; pass gyro_topic=") == \
        "several gyro topics: /a, /b; pass --gyro-topic"
    assert cli_words("output exists; pass overwrite=True (CLI: --force) to replace it") == \
        "output exists; pass --force to replace it"
    assert cli_words("read with repair=True to skip it") == "read with --repair to skip it"
    assert cli_words("gyro_columns=['gx', 'gy', 'gz']") == "--gyro-columns gx,gy,gz"


def test_unit_hint_names_the_flag_that_fixes_it(tmp_path, capsys):
    t, g, a, _, _ = walk_arrays()
    p = raw_mcap(tmp_path / "degs.mcap", {"/imu": (r2.IMU, t, imu_floats(np.rad2deg(g) * 2, a))})
    rc, out, err = _run(capsys, "info", p)
    assert rc == 1 and err.count("\n") == 1
    assert err.startswith(f"gyroref: error: {p}:/imu: gyro values look like deg/s") and "--gyro-unit deg/s" in err
    rc, out, err = _run(capsys, "info", p, "--gyro-unit", "deg/s")
    assert rc == 0 and "[mcap]" in out
    rc, out, err = _run(capsys, "info", p, "--layout", "generic")  # a CSV option on an MCAP: one line, the flags
    assert rc == 1 and err.count("\n") == 1
    assert "option not understood by the mcap reader: --layout (it takes: --gyro-topic, --accel-topic" in err
    assert "--mag-topic, --repair/--no-repair, --gyro-unit" in err


def test_generic_csv_is_readable_from_the_cli(tmp_path, capsys):
    rec = simulate_scenario("handheld-indoor", seed=2, duration_s=10.0)
    g = rec.gyro.values
    acc = np.column_stack([np.interp(rec.gyro.t_ns, rec.accel.t_ns, rec.accel.values[:, j]) for j in range(3)])
    df = pd.DataFrame({"t_ms": rec.gyro.t_ns / 1e6, "gx": g[:, 0], "gy": g[:, 1], "gz": g[:, 2],
                       "ax": acc[:, 0], "ay": acc[:, 1], "az": acc[:, 2]})
    p = tmp_path / "walk.csv"
    df.to_csv(p, sep=";", index=False)
    opts = ["--layout", "generic", "--time-column", "t_ms", "--time-unit", "ms", "--gyro-columns", "gx,gy,gz",
            "--accel-columns", "ax,ay,az", "--delimiter", ";"]
    rc, out, err = _run(capsys, "info", p, "--json", *opts)
    assert rc == 0, err
    d = _strict(out)
    assert d["format"] == "csv" and d["streams"]["gyro"]["samples"] == len(rec.gyro)
    assert abs(d["streams"]["gyro"]["rate_hz"] - 200.0) < 1.0
    rc, out, err = _run(capsys, "info", p)  # without the layout: one line naming the flags
    assert rc == 1 and err.count("\n") == 1 and "CSV layout not recognised" in err
    assert "--layout generic with --time-column, --gyro-columns, --accel-columns" in err


def test_repair_warning_is_one_line(sim_log, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(sim_log.read_bytes()[:400_000])
    rc, _, err = _run(capsys, "filter", cut, "-o", tmp_path / "ekf.csv")
    assert rc == 0 and (tmp_path / "ekf.csv").is_file()
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"gyroref: warning: {cut}: truncated MCAP — the record at byte")
    assert "RepairWarning" not in err and "warnings.warn" not in err


def test_info_json_is_strict(sim_log, capsys):
    rc, out, _ = _run(capsys, "info", sim_log, "--json")
    d = _strict(out)
    assert rc == 0 and d["streams"]["gyro"]["samples"] == 6001
    assert "NaN" not in out and "Infinity" not in out


def test_strict_json_converts_non_finite():
    from imu.jsonio import dumps

    text = dumps({"a": float("nan"), "b": [np.float64(np.inf), np.int64(3), np.bool_(True)], "c": Path("x")})
    assert json.loads(text) == {"a": None, "b": [None, 3, True], "c": "x"}


# --- Ctrl-C ------------------------------------------------------------------------------------------------
def test_interrupt_exits_130_and_leaves_no_partial_output(tmp_path, capsys, monkeypatch):
    import imu.io.mcap as mc

    def write_then_interrupt(fh, *args, **kw):
        fh.write(b"\x89MCAP0\r\n half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(mc, "write_chunks", write_then_interrupt)
    out = tmp_path / "o"
    out.mkdir()
    rc, stdout, err = _run(capsys, "simulate", "-o", out / "sim.mcap", "--duration", "5")
    assert rc == 130 and stdout == "" and err == "gyroref: interrupted\n"
    assert list(out.iterdir()) == []  # neither the output nor its temporary file


def test_real_ctrl_c_during_smooth(tmp_path):
    """A real SIGINT while the smoother runs: exit 130, one line, no output file (no traceback)."""
    log = write_mcap(simulate_scenario("handheld-indoor", seed=6, duration_s=300.0), tmp_path / "long.mcap")
    out = tmp_path / "ref.parquet"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    p = subprocess.Popen([sys.executable, "-c", "import sys; from compare.cli import main; sys.exit(main())",
                          "smooth", str(log), "-o", str(out)], stderr=subprocess.PIPE, env=env)
    assert p.stderr is not None
    seen = b""
    while b"smoother" not in seen:  # the smoother has started (its progress bar)
        chunk = p.stderr.read1(4096)
        assert chunk, f"gyroref ended before the smoother started: {seen.decode()[-500:]}"
        seen += chunk
    p.send_signal(signal.SIGINT)
    rest = p.stderr.read().decode()
    assert p.wait(timeout=120) == 130
    lines = [ln for ln in rest.replace("\r", "\n").splitlines() if ln.strip()]
    assert lines[-1] == "gyroref: interrupted" and "Traceback" not in rest
    assert sorted(x.name for x in tmp_path.iterdir()) == ["long.mcap"]


# --- nothing lost ------------------------------------------------------------------------------------------
def test_output_equal_to_input_is_refused_even_with_force(sim_log, tmp_path, capsys):
    before = sim_log.read_bytes()
    other = sim_log.parent / "sub" / ".." / sim_log.name  # the same file by another spelling
    for target in (sim_log, other):
        rc, _, err = _run(capsys, "filter", sim_log, "-o", target, "--force")
        assert rc == 1 and err.count("\n") == 1
        assert err.startswith(f"gyroref: error: {target}: the output is the input {sim_log}")
        assert "--force never replaces an input" in err
    link = tmp_path / "link.mcap"
    link.symlink_to(sim_log)
    rc, _, err = _run(capsys, "smooth", sim_log, "-o", link, "--force")
    assert rc == 1 and "the output is the input" in err
    assert sim_log.read_bytes() == before


def test_compare_output_folder_must_not_be_or_be_inside_the_input(tmp_path, capsys):
    log = tmp_path / "sensorlogger"
    log.mkdir()
    (log / "Gyroscope.csv").write_text("time,seconds_elapsed,z,y,x\n")
    for out in (log, log / "results"):
        rc, _, err = _run(capsys, "compare", log, "-o", out, "--force")
        assert rc == 1 and err.count("\n") == 1
        assert "the output is" in err and f"the input {log}" in err
    assert sorted(x.name for x in log.iterdir()) == ["Gyroscope.csv"]


def test_outputs_are_checked_before_the_work(sim_log, tmp_path, capsys):
    folder = tmp_path / "ref.parquet"
    folder.mkdir()
    rc, out, err = _run(capsys, "smooth", sim_log, "-o", folder)
    assert rc == 1 and out == "" and err == f"gyroref: error: {folder}: is a folder; give a file path for this output\n"
    afile = tmp_path / "results.txt"
    afile.write_text("mine")
    rc, out, err = _run(capsys, "compare", sim_log, "-o", afile)
    assert rc == 1 and out == "" and err.count("\n") == 1
    assert err.startswith(f"gyroref: error: {afile}: exists and is a file; -o takes a folder")
    rc, out, err = _run(capsys, "smooth", sim_log, "-o", afile / "ref.parquet")
    assert rc == 1 and err.count("\n") == 1 and f"{afile} is a file, not a folder" in err
    assert afile.read_text() == "mine"


def test_read_only_folder_is_refused_before_the_work(sim_log, capsys):
    """/proc takes no new files, not even from root: the probe fails before any smoothing."""
    target = Path("/proc/gyroref-test/ref.parquet")
    if not Path("/proc").is_dir():
        pytest.skip("no /proc on this system")
    rc, out, err = _run(capsys, "smooth", sim_log, "-o", target)
    assert rc == 1 and out == "" and err.count("\n") == 1
    assert err.startswith(f"gyroref: error: {target}: cannot write into /proc (")
    assert err.rstrip().endswith("choose another output path")


def test_compare_estimate_missing_file_and_metrics_json_strict(sim_log, tmp_path, capsys):
    rc, out, err = _run(capsys, "compare", sim_log, "-o", tmp_path / "c", "--estimate", tmp_path / "nope.csv")
    assert rc == 1 and out == "" and err == f"gyroref: error: --estimate {tmp_path / 'nope.csv'}: no such file\n"
    assert not (tmp_path / "c").exists()
    rc, out, err = _run(capsys, "compare", sim_log, "-o", tmp_path / "c", "--reference", "none")
    assert rc == 0, err
    text = (tmp_path / "c" / "metrics.json").read_text()
    js = _strict(text)
    assert "NaN" not in text and js["threshold_deg_s"] == pytest.approx(0.1, abs=1e-12)


def test_manifest_with_invalid_json_names_line_and_column(tmp_path, capsys):
    m = tmp_path / "logs.json"
    m.write_text('[\n  {"path": "a.mcap",}\n]\n')
    rc, out, err = _run(capsys, "study", m, "-o", tmp_path / "s")
    assert rc == 1 and out == ""
    assert err == (f"gyroref: error: manifest {m}: invalid JSON at line 2, column 21: Expecting property name "
                   "enclosed in double quotes\n")


# --- studies -----------------------------------------------------------------------------------------------
def test_study_keeps_identical_copies_carries_repairs_and_resumes_after_ctrl_c(sim_log, tmp_path, capfd,
                                                                               monkeypatch):
    import compare.study as cs

    logs = tmp_path / "logs"
    logs.mkdir()
    data = sim_log.read_bytes()
    (logs / "a.mcap").write_bytes(data)
    (logs / "b.mcap").write_bytes(data)  # byte-identical copy: still its own log and rows
    bad = bytearray(data)
    i = bad.index(b"zstd", len(bad) // 3)  # a chunk in the middle made corrupt: skipped, a repair
    bad[i + 40 : i + 60] = b"\xff" * 20
    (logs / "c.mcap").write_bytes(bytes(bad))
    real_write = cs.write_part
    written: list[str] = []

    def interrupt_on_second(outdir, res):
        if written:
            raise KeyboardInterrupt
        written.append(res.key)
        real_write(outdir, res)

    monkeypatch.setattr(cs, "write_part", interrupt_on_second)
    out = tmp_path / "study"
    args = ["study", logs, "-o", out, "--estimator", "ekf", "--reference", "none", "--workers", "1", "--no-report"]
    assert main([str(a) for a in args]) == 130
    _, err = capfd.readouterr()
    assert err.splitlines()[-1] == "gyroref: interrupted; rerun the same command to resume (finished logs are kept)"
    assert [p.name for p in (out / "parts").glob("*.parquet") if ".curves" not in p.name] == [f"{written[0]}.parquet"]
    monkeypatch.setattr(cs, "write_part", real_write)
    assert main([str(a) for a in args]) == 0
    text, err = capfd.readouterr()
    assert "3 logs (2 run, 1 already done, 0 failed)" in text
    assert "note: 1 of 3 logs were read with repairs (see the 'repairs' column)" in text
    for noise in ("Traceback", "distributed.", "Port ", "RepairWarning", "warnings.warn"):
        assert noise not in err
    t = pd.read_parquet(out / "results.parquet")
    assert sorted(t["log"].unique()) == ["a.mcap", "b.mcap", "c.mcap"] and t["key"].nunique() == 3
    rep = t.groupby("log")["repairs"].agg(set)
    assert rep["a.mcap"] == {""} and rep["b.mcap"] == {""}
    (c_rep,) = rep["c.mcap"]
    assert "corrupt chunk at byte" in c_rep and "skipped" in c_rep
    ekf_a = t[(t["log"] == "a.mcap") & (t["estimator"] == "ekf")].reset_index(drop=True)
    ekf_b = t[(t["log"] == "b.mcap") & (t["estimator"] == "ekf")].reset_index(drop=True)
    assert len(ekf_a) > 0
    np.testing.assert_allclose(ekf_a["rms_err_all_rad_s"], ekf_b["rms_err_all_rad_s"], rtol=0, atol=0)


def _degs_log(path: Path, seed: int) -> Path:
    """A simulated walk (its still period gives a 'static' target) as an MCAP whose gyro values are deg/s,
    declared as nothing."""
    rec = simulate_scenario("handheld-indoor", seed=seed, duration_s=20.0)
    t = rec.gyro.t_ns
    acc = np.column_stack([np.interp(t, rec.accel.t_ns, rec.accel.values[:, j]) for j in range(3)])
    return raw_mcap(path, {"/imu": (r2.IMU, t, imu_floats(np.rad2deg(rec.gyro.values), acc))})


def _study_args(source, out):
    return ["study", source, "-o", out, "--estimator", "ekf", "--reference", "none", "--workers", "1", "--no-report"]


def _statuses(out: Path) -> dict[str, str]:
    t = pd.read_parquet(out / "results.parquet")
    return {log: ",".join(sorted(set(g["status"]))) for log, g in t.groupby("log")}


def test_study_reader_flags_apply_to_every_log_of_a_folder(tmp_path, capfd):
    logs = tmp_path / "logs"
    logs.mkdir()
    _degs_log(logs / "a.mcap", 0)
    _degs_log(logs / "b.mcap", 1)
    assert main([str(a) for a in _study_args(logs, tmp_path / "s1")]) == 0
    text, _ = capfd.readouterr()
    assert "2 logs (2 run, 0 already done, 2 failed)" in text
    t = pd.read_parquet(tmp_path / "s1" / "results.parquet")
    assert set(t["status"]) == {"error"} and t["message"].str.contains("gyro values look like deg/s").all()
    assert main([str(a) for a in _study_args(logs, tmp_path / "s2")] + ["--gyro-unit", "deg/s"]) == 0
    text, err = capfd.readouterr()
    assert "2 logs (2 run, 0 already done, 0 failed)" in text and "Traceback" not in err
    assert _statuses(tmp_path / "s2") == {"a.mcap": "ok", "b.mcap": "ok"}


@pytest.mark.parametrize("kind", ["csv", "json"])
def test_manifest_gives_per_log_reader_options_over_the_flags(tmp_path, capfd, kind):
    _degs_log(tmp_path / "a.mcap", 0)
    _degs_log(tmp_path / "b.mcap", 1)
    m = tmp_path / f"logs.{kind}"
    if kind == "csv":
        m.write_text('path,name,options\na.mcap,a,"{""gyro_unit"": ""deg/s""}"\nb.mcap,b,\n')
    else:
        m.write_text(json.dumps([{"path": "a.mcap", "name": "a", "options": {"gyro_unit": "deg/s"}},
                                 {"path": "b.mcap", "name": "b"}]))
    # the flag says rad/s for every log; log a's own option says deg/s and wins
    assert main([str(a) for a in _study_args(m, tmp_path / "s")] + ["--gyro-unit", "rad/s"]) == 0
    text, _ = capfd.readouterr()
    assert "2 logs (2 run, 0 already done, 1 failed)" in text
    assert _statuses(tmp_path / "s") == {"a": "ok", "b": "error"}
    marker = json.loads((tmp_path / "s" / "study.json").read_text())
    assert [x["options"] for x in marker["logs"]] == [[["gyro_unit", "deg/s"]], [["gyro_unit", "rad/s"]]]


@pytest.mark.parametrize(("name", "text", "message"), [
    ("bad.csv", "path,options\na.mcap,{gyro_unit: deg/s}\n",
     "row 0: 'options' is not a JSON object (Expecting property name enclosed in double quotes at column 2): "
     "'{gyro_unit: deg/s}'; write e.g. {\"gyro_unit\": \"deg/s\"}"),
    ("bad.json", '[{"path": "a.mcap", "options": ["deg/s"]}]',
     "row 0 'options': reader options must be an object of name: value, e.g. {\"gyro_unit\": \"deg/s\"}; "
     "got ['deg/s']"),
    ("nested.json", '[{"path": "a.mcap", "options": {"gyro_unit": {"x": 1}}}]',
     "row 0 'options': reader option 'gyro_unit' must be a string, number, boolean or list of strings; "
     "got {'x': 1}"),
])
def test_bad_manifest_options_are_one_line(tmp_path, capsys, name, text, message):
    m = tmp_path / name
    m.write_text(text)
    rc, out, err = _run(capsys, "study", m, "-o", tmp_path / "s")
    assert rc == 1 and out == "" and err == f"gyroref: error: manifest {m}: {message}\n"
    assert not (tmp_path / "s").exists()


def test_reader_flags_on_a_simulated_study_are_refused(tmp_path, capsys):
    rc, out, err = _run(capsys, "study", "--example", "paper-sim", "--gyro-unit", "deg/s", "-o", tmp_path / "s")
    assert rc == 1 and out == ""
    assert err == ("gyroref: error: reader options (--gyro-unit) given, but every log of the study is simulated; "
                   "they apply to files only\n")


# --- a closed stdout (gyroref ... | head) --------------------------------------------------------------------
@pytest.mark.parametrize("args", [[], ["--help"], ["--version"], ["simulate", "--list"], ["study", "--help"],
                                  ["info", "LOG"]])
def test_closed_stdout_exits_quietly(sim_log, args):
    """The reader of the pipe is gone before gyroref writes (its read end closed first): exit 141, nothing on
    stderr (no traceback, no 'Exception ignored')."""
    r, w = os.pipe()
    os.close(r)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    try:
        p = subprocess.run([sys.executable, "-c", "import sys; from compare.cli import main; sys.exit(main())",
                            *[str(sim_log) if a == "LOG" else a for a in args]],
                           stdout=w, stderr=subprocess.PIPE, env=env, timeout=300)
    finally:
        os.close(w)
    assert (p.returncode, p.stderr.decode()) == (141, "")


# --- the bias file's topic -----------------------------------------------------------------------------------
def test_estimate_topic_hint_names_the_flag_and_the_flag_works(sim_log, tmp_path, capsys):
    from imu.io.sidecar import write_bias_mcap

    t = np.arange(0, 30_000_000_000, 100_000_000, dtype=np.int64)
    track = write_bias_mcap(pd.DataFrame({"t_ns": t, "bias_x": 0.01, "bias_y": 0.0, "bias_z": -0.01}),
                            tmp_path / "track.mcap", topic="/my/bias")
    base = ["compare", sim_log, "--reference", "none", "--estimate", track]
    rc, out, err = _run(capsys, *base, "-o", tmp_path / "c1")
    assert rc == 0, err
    (row,) = [ln for ln in out.splitlines() if ln.startswith("track ")]
    assert (f"failed: ImuError: {track}: no bias topic '/gyroref/bias'; topics: /my/bias; pass topic=/my/bias "
            "(CLI: --estimate-topic)") in row
    assert "; pass --estimate-topic /my/bias (at sidecar.py" in cli_words(row)
    rc, out, err = _run(capsys, *base, "-o", tmp_path / "c2", "--estimate-topic", "/my/bias")
    assert rc == 0, err
    rows = [ln.split() for ln in out.splitlines() if ln.startswith("track ")]
    assert [r[:2] for r in rows] == [["track", "truth"], ["track", "static"]]


def test_an_interrupt_a_library_swallowed_still_commits_no_output(tmp_path):
    """After Ctrl-C (the CLI's handler sets imu.atomic.INTERRUPTED) no output is committed, even when the
    interrupted code carried on as if nothing happened: the write raises KeyboardInterrupt and leaves no file."""
    from imu.atomic import INTERRUPTED, atomic_write

    INTERRUPTED.set()
    try:
        with pytest.raises(KeyboardInterrupt):
            atomic_write(tmp_path / "ref.csv", lambda p: p.write_text("bias"))
    finally:
        INTERRUPTED.clear()
    assert list(tmp_path.iterdir()) == []
    atomic_write(tmp_path / "ref.csv", lambda p: p.write_text("bias"))  # and without the flag it writes
    assert (tmp_path / "ref.csv").read_text() == "bias"
