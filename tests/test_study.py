"""A real study on a 2-worker Dask LocalCluster: simulated logs + a corrupt file, error row, resumability."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from compare.cli import main
from compare.errors import CompareError
from compare.metrics import DEG
from compare.study import LogSpec, StudyParams, content_hash, read_manifest, run_study, scan_folder

SIM = [("handheld", "outdoor", 1), ("pocket", "indoor", 2), ("dangling", "outdoor", 3), ("belt", "indoor", 4),
       ("backpack", "outdoor", 5)]
DURATION = 60.0
ESTIMATORS = ("ekf", "device", "vqf", "offline_vqf", "fusion")


@pytest.fixture(scope="module")
def study_inputs(tmp_path_factory):
    from imu.io import write_mcap
    from imu.sim import simulate_scenario

    d = tmp_path_factory.mktemp("study_in")
    # warm numba's on-disk cache (EKF kernel, smoother kinematics) in this process, so the worker processes load
    # compiled code instead of each compiling it again (matters on a fresh CI checkout)
    from compare.comparison import compare_log
    from compare.estimators import EkfEstimator

    compare_log(simulate_scenario("belt-outdoor", seed=9, duration_s=10.0), [EkfEstimator()])
    write_mcap(simulate_scenario("phoning-indoor", seed=6, duration_s=DURATION), d / "phoning.mcap")
    (d / "corrupt.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)  # magic, then garbage
    rows = [{"source": f"sim:{m}-{e}:seed={s}:duration={DURATION:g}", "name": f"{m}-{e}"} for m, e, s in SIM]
    rows += [{"path": "phoning.mcap", "name": "phoning-file"}, {"path": "corrupt.mcap", "name": "corrupt"}]
    pd.DataFrame(rows).reindex(columns=["path", "source", "name"]).to_csv(d / "all.csv", index=False)
    pd.DataFrame(rows[:3] + rows[-1:]).reindex(columns=["path", "source", "name"]).to_csv(d / "first.csv",
                                                                                          index=False)
    return d


def test_manifest_and_folder_specs(study_inputs) -> None:
    specs = read_manifest(study_inputs / "all.csv")
    assert len(specs) == 7 and specs[0].is_sim and specs[0].sim_args()["duration_s"] == DURATION
    assert specs[-1].source == str(study_inputs / "corrupt.mcap")
    assert [s.label for s in scan_folder(study_inputs)] == ["all.csv", "corrupt.mcap", "first.csv", "phoning.mcap"]
    # the key follows the content, not the name
    a = content_hash(LogSpec(str(study_inputs / "phoning.mcap")))
    assert a == content_hash(LogSpec(str(study_inputs / "phoning.mcap"), name="other"))
    assert a != content_hash(LogSpec(str(study_inputs / "corrupt.mcap")))
    with pytest.raises(CompareError, match="unknown option"):
        LogSpec("sim:belt-indoor:speed=3").sim_args()


def test_study_on_local_cluster_with_error_row_and_resume(study_inputs, tmp_path, capsys, monkeypatch) -> None:
    # the key of a sim log includes the simulator's source; pin it so edits to imu/sim during the test's run
    # (several engineers share the tree) do not invalidate finished work (keys are computed in this process)
    monkeypatch.setattr("compare.study._sim_code_hash", lambda: "pinned-for-test")
    out = tmp_path / "study"
    params = StudyParams(estimators=ESTIMATORS)
    # 1) part of the logs (3 simulated + the corrupt file), on run_study's own 2-worker LocalCluster
    first = run_study(read_manifest(study_inputs / "first.csv"), out, params, workers=2, progress=False)
    assert (first.n_run, first.n_skipped, first.n_errors) == (4, 0, 1)

    old_key = first.table.loc[first.table["log"] == "corrupt", "key"].iloc[0]
    (study_inputs / "corrupt.mcap").write_bytes(b"not an mcap at all")  # changed content -> new key, rerun

    # 2) all logs through the CLI: only the 3 new ones and the changed file run; the report is written
    rc = main(["study", str(study_inputs / "all.csv"), "-o", str(out), "--workers", "2",
               *[a for e in ESTIMATORS for a in ("--estimator", e)]])
    assert rc == 0
    table = pd.read_parquet(out / "results.parquet")
    assert table["key"].nunique() == 7
    per_log = table.groupby("log")["status"].agg(set)
    assert per_log["corrupt"] == {"error"}
    err = table[table["log"] == "corrupt"]
    assert len(err) == 1 and "corrupt.mcap" in err["message"].iloc[0] and err["key"].iloc[0] != old_key
    ok_logs = [x for x in per_log.index if x != "corrupt"]
    assert len(ok_logs) == 6
    for log in ok_logs:
        t = table[table["log"] == log]
        assert set(t["estimator"]) == {*ESTIMATORS, "reference"}
        assert set(t.loc[t["estimator"] == "device", "status"]) == {"not_applicable"}
        assert set(t["axis"]) == {"x", "y", "z"}
        assert t["mode"].iloc[0] != "" and t["environment"].iloc[0] in ("outdoor", "indoor")
        # alignment/sign/unit sanity against truth (biases are several deg/s, so any slip in time, sign or
        # unit shows as > 1 deg/s); the accuracy itself is the smoother's and the peers' own business
        ov = t[(t["estimator"] == "offline_vqf") & (t["target"] == "truth")]
        assert (ov["status"] == "ok").all() and (ov["rms_err_all_rad_s"] < 1.0 * DEG).all()
        ref = t[(t["estimator"] == "reference") & (t["target"] == "truth")]
        assert (ref["rms_err_all_rad_s"] < 1.0 * DEG).all()
    phon = table[table["log"] == "phoning-file"]
    assert (phon["mode"] == "phoning").all() and (phon["environment"] == "indoor").all()  # from the file's metadata
    assert (out / "report.html").exists() and (out / "by_mode.csv").exists()
    curves = pd.read_parquet(out / "curves.parquet")
    assert set(curves["log"]) == set(ok_logs) and np.isfinite(curves["err_x"]).all()

    out_text = capsys.readouterr().out
    assert "7 logs (4 run, 3 already done, 1 failed)" in out_text
    # every score row carries a verdict with its resolution; the terminal counts the verdicts per log
    scored = table[table["status"] == "ok"]
    assert set(scored["verdict"]) <= {"pass", "fail", "undecided"} and (scored["resolution_rad_s"] >= 0).all()
    assert (table.loc[table["status"] != "ok", "verdict"] == "").all()
    assert "verdicts (logs × estimators): vs reference" in out_text and "the reference itself: vs truth" in out_text
    assert (out / "verdicts_by_mode.csv").exists()

    # 3) nothing changed: everything skipped (no cluster needed)
    again = run_study(read_manifest(study_inputs / "all.csv"), out, params, workers=2, progress=False)
    assert (again.n_run, again.n_skipped) == (0, 7)
    pd.testing.assert_frame_equal(again.table.sort_values(["key", "estimator", "target", "axis"],
                                                          ignore_index=True),
                                  table.sort_values(["key", "estimator", "target", "axis"], ignore_index=True))


def test_study_refuses_foreign_folder_and_unknown_estimator(tmp_path) -> None:
    (tmp_path / "mine.txt").write_text("user data")
    with pytest.raises(CompareError, match="not a gyroref study"):
        run_study([LogSpec("sim:belt-indoor")], tmp_path, progress=False)
    with pytest.raises(CompareError, match="unknown estimator 'nope'"):
        run_study([LogSpec("sim:belt-indoor")], tmp_path / "new", StudyParams(estimators=("nope",)),
                  progress=False)


def test_builtin_paper_sim_study() -> None:
    """The simulated protocol study: 12 logs, every carry mode indoors and outdoors (no real recordings needed)."""
    from compare import examples

    sim = examples.paper_sim(duration_s=90)
    assert len({s.label for s in sim}) == 12 and all(s.sim_args()["duration_s"] == 90 for s in sim)
    assert {(s.mode, s.environment) for s in sim} == {(m, e) for m in examples.MODES for e in examples.ENVIRONMENTS}


def test_builtin_real_study(real_dir) -> None:
    from compare import examples

    real = examples.real(real_dir)
    tyrex = [s for s in real if s.label.startswith("tyrex-")]
    root = real_dir / "tyrex-smartphone-attitude"
    qualisys = {f.name.lower() for f in (root / "qualisys").iterdir()}
    walks = {p.name for sub in ("android", "ios") for p in (root / sub).iterdir()
             if f"{p.name}.mat.gz".lower() in qualisys}
    assert walks and not any(w.startswith("calib_") for w in walks)
    # every walk with mocap truth (both layouts), and nothing else (not the static calib_* recordings)
    assert {s.source.rsplit("/", 1)[-1] for s in tyrex} == walks and all(s.mode for s in tyrex)
    by_device = {d: sum(s.device == d for s in tyrex) for d in {s.device for s in tyrex}}
    n_android = sum(1 for p in (root / "android").iterdir() if p.name in walks)
    assert by_device == {"LGE Nexus 5": n_android, "Apple iPhone 4S": len(walks) - n_android}
    assert {s.mode for s in tyrex} <= {"handheld", "phoning", "pocket", "dangling", "running-hand", "running-pocket"}
    assert len({s.label for s in real}) == len(real)
    with pytest.raises(CompareError, match="--real-dir"):
        examples.real(real_dir / "nope")


def test_job_key_changes_with_the_code(monkeypatch) -> None:
    """A study resumes a log only when its content, the settings and gyroref's own source are unchanged: a changed
    default inside the smoother or the filter (not in StudyParams) must not serve the old result."""
    import compare.study as cs

    params = cs.StudyParams()
    k0 = cs.job_key("abc", params)
    assert cs.job_key("abc", params) == k0 and len(cs._code_hash()) == 64
    monkeypatch.setattr(cs, "_CODE_HASH", "0" * 64)
    assert cs.job_key("abc", params) != k0
