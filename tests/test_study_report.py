"""Aggregated tables and the self-contained HTML report (rendered in headless Chromium where available)."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest
from test_compare_estimators import still_log

from compare.comparison import compare_log
from compare.estimators import DeviceEstimator, bias_frame
from compare.metrics import DEG
from compare.peers import FusionEstimator, VqfEstimator
from compare.reference import RefTrack, empty_constraints
from compare.report import (
    aggregate,
    compact_headline,
    headline,
    log_verdicts,
    markdown_table,
    verdict_counts,
    verdict_summary,
    wide,
    write_report,
)
from compare.study import LogSpec, error_rows, normalise

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def study_like_table() -> tuple[pd.DataFrame, pd.DataFrame]:
    """A tidy study table from four small synthetic logs (two modes × two environments) + one error row."""
    rows, curves = [], []
    for i, (mode, env) in enumerate([("handheld", "outdoor"), ("pocket", "outdoor"), ("handheld", "indoor"),
                                     ("pocket", "indoor")]):
        bias = (1.0 + 0.1 * i, -0.5, 0.8)
        rec = still_log(bias, seconds=30.0, seed=i, device_bias=True)
        t = rec.gyro.t_ns[::50]
        ref = RefTrack(bias_frame(t, np.tile(np.radians(bias), (t.size, 1)), np.full((t.size, 3), 0.005 * DEG)),
                       empty_constraints())
        cmp = compare_log(rec, [VqfEstimator(), FusionEstimator(), DeviceEstimator()], log=f"{mode}-{env}",
                          reference=ref)
        tab = cmp.table.drop(columns="log")
        for k, v in {"key": f"k{i}", "log": f"{mode}-{env}", "source": "synthetic", "device": "synthetic",
                     "mode": mode, "environment": env, "duration_s": 30.0}.items():
            tab[k] = v
        rows.append(normalise(tab))
        for s in cmp.scores:
            curves.append(s.curve.assign(key=f"k{i}", log=f"{mode}-{env}", device="synthetic", mode=mode,
                                         environment=env, estimator=s.estimator, target=s.target))
    rows.append(error_rows("kbad", LogSpec("/x/bad.mcap"), "ImuError: /x/bad.mcap: not an MCAP file"))
    return pd.concat(rows, ignore_index=True), pd.concat(curves, ignore_index=True)


@pytest.fixture(scope="module")
def study_table() -> tuple[pd.DataFrame, pd.DataFrame]:
    return study_like_table()


@pytest.fixture(scope="module")
def report_dir(study_table, tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    table, curves = study_table
    return d, write_report(d, table, curves, title="synthetic study")


def test_aggregates_pool_rms_over_logs(study_table) -> None:
    table, _ = study_table
    agg = aggregate(table, ["mode"])
    dev = agg[(agg["estimator"] == "device") & (agg["target"] == "truth")]
    # the device estimate is off by exactly 0.05 deg/s on every axis of every log
    np.testing.assert_allclose(dev["rms_after_deg_s"], 0.05, rtol=1e-6)
    assert set(dev["n_logs"]) == {2}
    fus = agg[(agg["estimator"] == "fusion") & (agg["target"] == "truth") & (agg["axis"] == "x")]
    assert (fus["converged_share"] == 1.0).all()  # biases below its 3 deg/s threshold: it converges
    w = wide(aggregate(table, ["environment"]))
    assert {"rms_after_deg_s_x", "rms_after_deg_s_y", "rms_after_deg_s_z"} <= set(w.columns)
    h = headline(table)
    assert {"reference RMS x", "truth RMS z", "logs"} <= set(h.columns)
    assert len(h) == 4 * 4  # (vqf, fusion, device, reference) × 2 modes × 2 environments
    md = markdown_table(h.head(2))
    assert md.count("\n") == 3 and md.startswith("| estimator")


def test_verdicts_are_counted_per_log_and_the_headline_says_how_many_are_undecided(study_table) -> None:
    table, _ = study_table
    vc = verdict_counts(table, ["environment"]).set_index(["environment", "estimator", "target"])
    # the device estimate is 0.05 deg/s off: a pass against the exact truth on each of the 2 logs per environment
    assert tuple(vc.loc[("indoor", "device", "truth"), ["logs", "pass", "fail", "undecided"]]) == (2, 2, 0, 0)
    assert vc.loc[("indoor", "device", "truth"), "judged_at_median_deg_s"] == pytest.approx(0.1)
    # one axis of one log undecided -> that log is undecided, and the headline beside its pooled RMS says so
    t2 = table.copy()
    one = (t2["log"] == "pocket-indoor") & (t2["estimator"] == "vqf") & (t2["target"] == "reference")
    t2.loc[one & (t2["axis"] == "y"), "verdict"] = "undecided"
    lv = log_verdicts(t2).set_index(["log", "estimator", "target"])
    assert lv.loc[("pocket-indoor", "vqf", "reference"), "verdict"] == "undecided"
    assert lv.loc[("handheld-indoor", "vqf", "reference"), "verdict"] == "pass"
    ch = compact_headline(t2, ("environment",)).set_index(["environment", "estimator"])
    assert ch.loc[("indoor", "vqf"), "verdicts vs reference"] == "1 pass, 1 undecided"
    assert ch.loc[("outdoor", "vqf"), "verdicts vs reference"] == "2 pass"
    assert verdict_summary(t2).splitlines() == [
        "verdicts (logs × estimators): vs reference 7 pass, 4 fail, 1 undecided; vs truth 8 pass, 4 fail; "
        "vs static 8 pass, 4 fail", "the reference itself: vs truth 4 pass; vs static 4 pass"]
    assert tuple(verdict_counts(t2, ["mode"]).set_index(["mode", "estimator", "target"]).loc[
        ("pocket", "vqf", "reference"), ["pass", "undecided"]]) == (1, 1)


def test_report_is_self_contained_and_lists_failures(report_dir) -> None:
    d, paths = report_dir
    names = {p.name for p in paths}
    assert {"report.html", "by_mode.csv", "by_device.csv", "by_environment.csv", "by_estimator.csv"} <= names
    assert any(n.startswith("fig_bars_truth_outdoor") for n in names)
    assert "fig_convergence_reference.png" in names
    doc = (d / "report.html").read_text()
    assert "synthetic study" in doc
    assert "not an MCAP file" in doc
    assert "undecided ones included" in doc and "Verdicts by mode" in doc
    assert {"verdicts_by_mode.csv", "verdicts_by_device.csv", "verdicts_by_environment.csv"} <= names
    srcs = re.findall(r"src='([^']*)'", doc)
    assert len(srcs) >= 4 and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "http://" not in doc and "https://" not in doc  # nothing to fetch


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed")
def test_report_renders_in_headless_chromium(report_dir, tmp_path) -> None:
    d, _ = report_dir
    n_img = (d / "report.html").read_text().count("<img ")
    assert n_img >= 4
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--no-first-run", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr", "--v=0",
           "--virtual-time-budget=5000", "--dump-dom", (d / "report.html").as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f'data-images-ok="{n_img}/{n_img}"' in proc.stdout  # every inlined image decoded
    console = [ln for ln in proc.stderr.splitlines() if ":CONSOLE" in ln or "Uncaught" in ln]
    assert console == []
